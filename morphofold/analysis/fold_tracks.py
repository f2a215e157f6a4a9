"""Fold tracking in time: each fold that reaches the midline keeps one identity (a *track*)
from frame to frame, with a birth and an end time, and folds that merge end in the survivor.

Detection (``morphofold.analysis.folds``, specification section 3.1) works on one frame at a
time; near the detection distance a fold can drop out for one frame and come back, and two
folds can join. The tracker reads the analysed frames in time order and, at each frame:

1. **Observations: the troughs of the midline.** The apical midline line (material points:
   nodes, or crossings of reference apical edges with the midline plane, numbered alike in
   every frame, in reference-x order) is cut into troughs at its ridges, a ridge counting when
   it rises at least ``ridge_um`` above the higher of the two trough bottoms beside it
   (:func:`midline_troughs`). Every trough holding points of the frame's detected folds
   (distance ``threshold_um``) is one observation: its fold points, and at the deepest of them
   the position (x, µm; relative DV position r, as in section 3.2) and the depth (µm); the
   crest point of a ridge belongs to no trough (a fold marked up to the top of its wall does
   not make the trough beyond a fold; a region lying only on a crest has no track). A fold
   region that spans two troughs (two folds joined somewhere off the midline, or by a bounding
   box over the ridge) thus gives two observations, and two regions in one trough (a fold's
   flank detected apart from its bottom) one. The score of section 3.2 still counts the
   regions; each region belongs to the trough holding its deepest midline point.
2. **Matching by position.** Each live track is matched one to one with an observation so that
   the summed |r_track - r_obs| is smallest (``scipy.optimize.linear_sum_assignment``), r_track
   the track's last observed position; a pair further apart than ``gate`` (a fraction of the
   DV length, dimensionless) is not a match.
3. **Material continuation and merging.** A track left unmatched whose last midline points lie
   in an observation of this frame continues in it when that observation is unmatched, and
   otherwise has *merged*: it ends, ``merged_into`` the track that continues in that
   observation (the survivor keeps its id; of several, the nearest in r continues).
4. **Hysteresis.** A track still unmatched is looked for in a second detection of the frame at
   the larger distance ``keep_threshold_um``: its troughs that hold no fold point of step 1 are
   *kept* observations, matched as in step 2. They continue tracks but never start
   one, so a fold whose facing faces are between ``threshold_um`` and ``keep_threshold_um``
   apart lives on (hysteresis, as in an edge detector's two thresholds). The second detection
   is run only on frames where a track is unmatched.
5. **Gaps.** A track found in none of these stays alive for up to ``max_gap_frames`` frames
   (listed in its ``bridged_h``) and continues if it is seen again; otherwise it ends at the
   last time it was seen (``end_h``).
6. **Births.** Observations of step 1 left over start new tracks (``birth_h`` = that frame's
   time; for the first analysed frame, folds already there).

Track ids are 0, 1, 2, ... in order of birth, folds born at one frame by r. A track is *alive*
at a frame where it is observed (detected or kept) or bridged; ``alive_counts`` per frame is
the tracked fold count, ``trough_counts`` the number of troughs observed frame by frame (the
analysis' ``fold_count`` is the number of regions at the midline, as section 3.2 counts).

The fold-position score (section 3.2) stays a per-frame score of the detected folds; with the
tracks, the experimental fold each track is matched to and its deviation can be read per
track (``morphofold.analysis.run``'s ``folds.csv``).

Times in h, lengths in µm, positions r as fractions of the DV length at the midline.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.optimize import linear_sum_assignment

from morphofold.analysis.folds import FoldDetection, MidlineApical, detect_folds, midline_apical_points
from morphofold.mesh.prism_mesh import PrismMesh

__all__ = [
    "DEFAULT_GATE",
    "DEFAULT_KEEP_FACTOR",
    "DEFAULT_MAX_GAP_FRAMES",
    "DEFAULT_RIDGE_UM",
    "DETECTED",
    "KEPT",
    "FoldObservation",
    "FoldTrack",
    "FoldTracker",
    "FoldTracks",
    "TrackingParameters",
    "line_observations",
    "midline_observations",
    "midline_troughs",
]

DEFAULT_GATE = 0.08  # largest jump of a fold between analysed frames, fraction of the DV length
DEFAULT_KEEP_FACTOR = 1.5  # keep_threshold_um = 1.5 x threshold_um unless given (4.5 µm at 3 µm)
DEFAULT_MAX_GAP_FRAMES = 1
DEFAULT_RIDGE_UM = 2.0  # a ridge lower than this above the trough bottoms beside it joins them
DETECTED = "detected"  # an observation of the detection at threshold_um
KEPT = "kept"  # an observation of the detection at keep_threshold_um only (hysteresis)


@dataclass(frozen=True)
class TrackingParameters:
    """The tracker's settings.

    Attributes
    ----------
    threshold_um:
        The detection distance of the frames' detections (µm; section 3.1: 3, 6 for loose folds).
    keep_threshold_um:
        The hysteresis distance (µm, >= threshold_um): a live track continues in a fold found
        at this distance only; None: ``DEFAULT_KEEP_FACTOR`` x threshold_um.
    gate:
        Largest |r_track - r_obs| of a match, as a fraction of the DV length (dimensionless).
    max_gap_frames:
        Analysed frames a track may be missing in and still continue (0: none).
    ridge_um:
        Height (µm) a ridge of the apical midline must rise above the higher of the two trough
        bottoms beside it to keep them two troughs.
    """

    threshold_um: float
    keep_threshold_um: float | None = None
    gate: float = DEFAULT_GATE
    max_gap_frames: int = DEFAULT_MAX_GAP_FRAMES
    ridge_um: float = DEFAULT_RIDGE_UM

    def __post_init__(self):
        if not (np.isfinite(self.threshold_um) and self.threshold_um > 0):
            raise ValueError(f"fold threshold must be a positive distance in µm, got {self.threshold_um!r}")
        keep = self.keep
        if not (np.isfinite(keep) and keep >= self.threshold_um):
            raise ValueError(f"fold keep threshold must be a distance in µm >= the threshold "
                             f"{self.threshold_um:g} µm, got {self.keep_threshold_um!r}")
        if not (np.isfinite(self.gate) and 0 < self.gate <= 1):
            raise ValueError(f"fold tracking gate must be a fraction of the DV length in (0, 1], got {self.gate!r}")
        if not (isinstance(self.max_gap_frames, int) and self.max_gap_frames >= 0):
            raise ValueError(f"fold tracking max_gap_frames must be a whole number >= 0, got {self.max_gap_frames!r}")
        if not (np.isfinite(self.ridge_um) and self.ridge_um >= 0):
            raise ValueError(f"fold tracking ridge_um must be a height in µm >= 0, got {self.ridge_um!r}")

    @property
    def keep(self) -> float:
        """The keep (hysteresis) distance in µm."""
        if self.keep_threshold_um is None:
            return DEFAULT_KEEP_FACTOR * self.threshold_um
        return float(self.keep_threshold_um)

    def to_dict(self) -> dict[str, Any]:
        return {"threshold_um": self.threshold_um, "keep_threshold_um": self.keep, "gate": self.gate,
                "max_gap_frames": self.max_gap_frames, "ridge_um": self.ridge_um}


@dataclass(frozen=True)
class FoldObservation:
    """One fold (a trough of the apical midline holding fold points) in one frame.

    ``fold_id`` is the region id, in the detection it comes from (``kind`` DETECTED: the
    frame's detection at threshold_um; KEPT: the one at keep_threshold_um), of its deepest
    point; ``regions`` the regions whose deepest midline point lies in this trough (those the
    score of section 3.2 counts; empty for a second trough of a region); ``points`` the indices
    of its fold points on the midline line (material, the same in every frame) and
    ``points_x_um`` their current x (µm).
    """

    fold_id: int
    relative_position: float
    x_um: float
    depth_um: float
    points: np.ndarray
    points_x_um: np.ndarray
    kind: str = DETECTED
    regions: tuple[int, ...] = ()


def midline_troughs(z_um: np.ndarray, ridge_um: float = DEFAULT_RIDGE_UM) -> np.ndarray:
    """(P,) trough number (0, 1, ... along the line) of each point of a line of heights z (µm).

    The line is first cut at every local maximum; then, while the lowest-standing ridge rises
    less than ``ridge_um`` above the higher of the two bottoms beside it, those two troughs
    are joined (a topographic-prominence rule: wiggles of a trough's wall make no trough)."""
    z = np.asarray(z_um, dtype=np.float64)
    if z.size == 0:
        return np.zeros(0, np.int64)
    inner = np.arange(1, z.size - 1)
    peaks = inner[(z[inner] > z[inner - 1]) & (z[inner] >= z[inner + 1])]
    # segments [start_i, start_{i+1}); the peak itself ends the trough on its left
    starts = [0] + [int(p) + 1 for p in peaks]
    ends = starts[1:] + [z.size]
    bottoms = [float(z[a:b].min()) for a, b in zip(starts, ends)]
    ridges = [float(z[p]) for p in peaks]  # ridges[i] between segment i and i + 1
    while ridges:
        rise = [r - max(bottoms[i], bottoms[i + 1]) for i, r in enumerate(ridges)]
        i = int(np.argmin(rise))
        if rise[i] >= ridge_um:
            break
        bottoms[i] = min(bottoms[i], bottoms[i + 1])
        del bottoms[i + 1], starts[i + 1], ridges[i]
    label = np.zeros(z.size, np.int64)
    for k, a in enumerate(starts[1:], start=1):
        label[a:] = k
    return label


def midline_observations(mesh: PrismMesh, positions_um: np.ndarray, detection: FoldDetection, *,
                         kind: str = DETECTED, ridge_um: float = DEFAULT_RIDGE_UM,
                         exclude_points: np.ndarray | None = None) -> list[FoldObservation]:
    """The troughs of the apical midline holding points of ``detection``'s folds as
    observations, ordered by x (module docstring, step 1); troughs holding any of the midline
    points ``exclude_points`` are left out."""
    line = midline_apical_points(mesh, positions_um, detection.element_fold)
    return line_observations(line, kind=kind, ridge_um=ridge_um, exclude_points=exclude_points)


def line_observations(line: MidlineApical, *, kind: str = DETECTED, ridge_um: float = DEFAULT_RIDGE_UM,
                      exclude_points: np.ndarray | None = None) -> list[FoldObservation]:
    """:func:`midline_observations` of a midline line given as its points' current x, z (µm)
    and fold ids (-1: none), in material order."""
    if line.x_um.size == 0:
        return []
    x0, x1 = float(line.x_um.min()), float(line.x_um.max())
    span = x1 - x0 if x1 > x0 else 1.0
    z = line.z_um
    # the water depth, as morphofold.analysis.folds.midline_folds
    water = np.minimum(np.maximum.accumulate(z), np.maximum.accumulate(z[::-1])[::-1]) - z
    trough = midline_troughs(z, ridge_um)
    # the top of a ridge between two troughs belongs to neither: a fold marked up to the top of
    # its wall does not make the trough beyond the ridge a fold
    crest = np.zeros(z.size, bool)
    crest[:-1] = trough[1:] != trough[:-1]
    in_fold = (line.fold >= 0) & ~crest
    skip = set() if exclude_points is None else set(trough[np.asarray(exclude_points, np.int64)].tolist())
    region_trough = {}
    for fid in np.unique(line.fold[line.fold >= 0]):  # each region's deepest point, as midline_folds
        idx = np.flatnonzero(line.fold == fid)
        k = idx[np.argmin(z[idx])]
        if not crest[k]:
            region_trough[int(fid)] = int(trough[k])
    out = []
    for lab in np.unique(trough[in_fold]):
        if int(lab) in skip:
            continue
        points = np.flatnonzero((trough == lab) & in_fold)
        k = points[np.argmin(z[points])]
        regions = tuple(sorted(f for f, t in region_trough.items() if t == lab))
        out.append(FoldObservation(int(line.fold[k]), float((line.x_um[k] - x0) / span), float(line.x_um[k]),
                                   float(water[k]), points, line.x_um[points], kind, regions))
    return sorted(out, key=lambda o: o.x_um)


@dataclass(eq=False)  # tracks are compared by identity
class FoldTrack:
    """One fold in time.

    Attributes
    ----------
    track_id:
        Its id (0, 1, ... in birth order).
    frames:
        Indices (into :attr:`FoldTracks.times_h`) of the frames it is observed in.
    observations:
        Its observation at each of those frames.
    bridged:
        Frames it is alive in without an observation (gaps).
    merged_into:
        The track it merged into, or None.
    merged_at:
        The frame at which it merged (its observation there is the survivor's), or None.
    """

    track_id: int
    frames: list[int] = field(default_factory=list)
    observations: list[FoldObservation] = field(default_factory=list)
    bridged: list[int] = field(default_factory=list)
    merged_into: int | None = None
    merged_at: int | None = None
    ended: bool = False

    @property
    def last(self) -> FoldObservation:
        return self.observations[-1]

    @property
    def relative_positions(self) -> np.ndarray:
        return np.array([o.relative_position for o in self.observations])

    def alive_frames(self) -> list[int]:
        return sorted(self.frames + self.bridged)


@dataclass(frozen=True)
class FoldTracks:
    """The tracks of a run's analysed frames (:class:`FoldTracker` ``.finish()``)."""

    times_h: np.ndarray
    tracks: list[FoldTrack]
    parameters: TrackingParameters
    trough_counts: list[int]

    def track_id_of(self, frame: int, region_id: int) -> int | None:
        """The track of the detected fold region ``region_id`` of frame number ``frame`` (into
        times_h): the one observed in the trough of the region's deepest midline point."""
        for tr in self.tracks:
            for k, o in zip(tr.frames, tr.observations):
                if k == frame and o.kind == DETECTED and region_id in o.regions:
                    return tr.track_id
        return None

    def observations_at(self, frame: int) -> list[tuple[int, FoldObservation]]:
        """(track id, observation) of every track observed at frame number ``frame``, by x."""
        out = [(tr.track_id, o) for tr in self.tracks for k, o in zip(tr.frames, tr.observations) if k == frame]
        return sorted(out, key=lambda p: p[1].x_um)

    @property
    def alive_counts(self) -> list[int]:
        """Number of tracks alive at each analysed frame (the tracked fold count)."""
        counts = [0] * len(self.times_h)
        for tr in self.tracks:
            for k in tr.alive_frames():
                counts[k] += 1
        return counts

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable record (``summary.json`` -> analysis -> fold_tracks)."""
        t = self.times_h
        return {
            "parameters": self.parameters.to_dict(),
            "trough_counts": self.trough_counts,
            "tracked_counts": self.alive_counts,
            "tracks": [
                {
                    "id": tr.track_id,
                    "birth_h": float(t[tr.frames[0]]),
                    "end_h": float(t[tr.frames[-1]]),
                    "mean_relative_position": float(tr.relative_positions.mean()),
                    "merged_into": tr.merged_into,
                    "merged_h": None if tr.merged_at is None else float(t[tr.merged_at]),
                    "frames_detected": sum(o.kind == DETECTED for o in tr.observations),
                    "kept_h": [float(t[k]) for k, o in zip(tr.frames, tr.observations) if o.kind == KEPT],
                    "bridged_h": [float(t[k]) for k in tr.bridged],
                }
                for tr in self.tracks
            ],
        }


def _assign(tracks: Sequence[FoldTrack], obs: Sequence[FoldObservation], gate: float) -> list[tuple[int, int]]:
    """(track index, observation index) pairs of the smallest summed |dr| within ``gate``."""
    if not tracks or not obs:
        return []
    cost = np.abs(np.array([t.last.relative_position for t in tracks])[:, None]
                  - np.array([o.relative_position for o in obs])[None, :])
    rows, cols = linear_sum_assignment(np.where(cost <= gate, cost, 1e6))  # pairs beyond the gate cost too much
    return [(int(r), int(c)) for r, c in zip(rows, cols) if cost[r, c] <= gate]


class FoldTracker:
    """Incremental tracker: :meth:`add_frame` for each analysed frame in time order, then
    :meth:`finish` (module docstring)."""

    def __init__(self, parameters: TrackingParameters):
        self.parameters = parameters
        self._times: list[float] = []
        self._tracks: list[FoldTrack] = []
        self._detected: list[int] = []

    def _live(self) -> list[FoldTrack]:
        return [t for t in self._tracks if not t.ended]

    def add_frame(self, time_h: float, observations: Sequence[FoldObservation],
                  kept: Callable[[np.ndarray], Sequence[FoldObservation]] | None = None) -> None:
        """Add one frame: ``observations`` its detected troughs; ``kept(points)`` the troughs
        of the detection at the keep distance that hold none of the midline points ``points``
        (called only when a track is left unmatched; None: no hysteresis)."""
        if self._times and not time_h > self._times[-1]:
            raise ValueError(f"fold tracking: frames must come in time order "
                             f"({time_h:g} h after {self._times[-1]:g} h)")
        frame = len(self._times)
        self._times.append(float(time_h))
        self._detected.append(len(observations))
        gate = self.parameters.gate
        live = self._live()
        taken: dict[int, FoldTrack] = {}  # observation index -> track continuing in it
        for ti, oi in _assign(live, observations, gate):  # step 2
            taken[oi] = live[ti]
        left = [t for t in live if t not in taken.values()]
        # step 3: material continuation or merge
        held_by = []  # (|dr|, track, observation index) of each unmatched track holding material
        for tr in left:
            holders = [oi for oi, o in enumerate(observations) if np.intersect1d(o.points, tr.last.points).size]
            if holders:
                dr = [abs(observations[k].relative_position - tr.last.relative_position) for k in holders]
                held_by.append((min(dr), tr.track_id, tr, holders[int(np.argmin(dr))]))
        for _, _, tr, oi in sorted(held_by, key=lambda h: h[:2]):  # the nearest continues
            if oi in taken:
                tr.merged_into, tr.merged_at, tr.ended = taken[oi].track_id, frame, True
            else:
                taken[oi] = tr
        for oi, tr in taken.items():
            tr.frames.append(frame)
            tr.observations.append(observations[oi])
        left = [t for t in live if not t.ended and t not in taken.values()]
        if left and kept is not None:  # step 4: hysteresis
            held = np.concatenate([o.points for o in observations]) if observations else np.zeros(0, np.int64)
            weak = list(kept(held))
            for ti, oi in _assign(left, weak, gate):
                left[ti].frames.append(frame)
                left[ti].observations.append(weak[oi])
            left = [t for t in left if t.frames[-1] != frame]
        for tr in left:  # step 5: gaps
            missing = frame - tr.frames[-1]
            if missing <= self.parameters.max_gap_frames:
                tr.bridged.append(frame)
            else:
                tr.ended = True
        births = sorted((o for oi, o in enumerate(observations) if oi not in taken), key=lambda o: o.relative_position)
        for o in births:  # step 6
            self._tracks.append(FoldTrack(len(self._tracks), [frame], [o]))

    def add_detection(self, time_h: float, mesh: PrismMesh, positions_um: np.ndarray, detection: FoldDetection) -> None:
        """:meth:`add_frame` from a frame's detection at ``parameters.threshold_um``; the keep
        detection is run on the same positions when it is needed."""
        ridge = self.parameters.ridge_um
        observations = midline_observations(mesh, positions_um, detection, ridge_um=ridge)
        keep = self.parameters.keep

        def kept(points: np.ndarray) -> list[FoldObservation]:
            wide = detect_folds(mesh, positions_um, threshold_um=keep, surfaces=detection.surfaces)
            return midline_observations(mesh, positions_um, wide, kind=KEPT, ridge_um=ridge, exclude_points=points)

        self.add_frame(time_h, observations, kept if keep > detection.threshold_um else None)

    def finish(self) -> FoldTracks:
        """The tracks; bridged frames after a track's last observation are dropped (a gap
        that the run's end leaves open is not bridged)."""
        for tr in self._tracks:
            tr.bridged = [k for k in tr.bridged if k < tr.frames[-1]]
            tr.ended = True
        return FoldTracks(np.array(self._times), list(self._tracks), self.parameters, list(self._detected))
