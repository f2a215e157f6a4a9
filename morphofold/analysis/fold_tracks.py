"""Fold tracking in time: each fold that reaches the midline keeps one identity (a *track*)
from frame to frame, with a birth and an end time, and folds that merge end in the survivor.

Detection (``morphofold.analysis.folds``, specification section 3.1) works on one frame at a
time; near the detection distance a fold can drop out for one frame and come back, and two
folds can join. The tracker reads the analysed frames in time order and, at each frame:

1. **Observations.** The folds of the frame's detection (distance ``threshold_um``) that reach
   the midline, each with its relative DV position r (as in section 3.2), its x (µm), depth
   (µm) and the set of apical midline points it holds. The midline points are material (nodes,
   or crossings of reference apical edges with the midline plane), numbered alike in every
   frame, so two observations that share points hold the same piece of tissue.
2. **Matching by position.** Each live track is matched one to one with an observation so that
   the summed |r_track - r_obs| is smallest (``scipy.optimize.linear_sum_assignment``), r_track
   the track's last observed position; a pair further apart than ``gate`` (a fraction of the
   DV length, dimensionless) is not a match.
3. **Material continuation and merging.** A track left unmatched whose last midline points lie
   in an observation of this frame continues in it when that observation is unmatched, and
   otherwise has *merged*: it ends, ``merged_into`` the track that continues in that
   observation (the survivor keeps its id; of several, the nearest in r continues).
4. **Hysteresis.** A track still unmatched is looked for in a second detection of the frame at
   the larger distance ``keep_threshold_um``: its folds that hold no midline point of a fold of
   step 1 are *kept* observations, matched as in step 2. They continue tracks but never start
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
the tracked fold count, ``detected_counts`` the frame-by-frame one.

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

from morphofold.analysis.folds import FoldDetection, detect_folds, midline_apical_points, midline_folds
from morphofold.mesh.prism_mesh import PrismMesh

__all__ = [
    "DEFAULT_GATE",
    "DEFAULT_KEEP_FACTOR",
    "DEFAULT_MAX_GAP_FRAMES",
    "DETECTED",
    "KEPT",
    "FoldObservation",
    "FoldTrack",
    "FoldTracker",
    "FoldTracks",
    "TrackingParameters",
    "midline_observations",
]

DEFAULT_GATE = 0.08  # largest jump of a fold between analysed frames, fraction of the DV length
DEFAULT_KEEP_FACTOR = 1.5  # keep_threshold_um = 1.5 x threshold_um unless given (4.5 µm at 3 µm)
DEFAULT_MAX_GAP_FRAMES = 1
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
    """

    threshold_um: float
    keep_threshold_um: float | None = None
    gate: float = DEFAULT_GATE
    max_gap_frames: int = DEFAULT_MAX_GAP_FRAMES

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

    @property
    def keep(self) -> float:
        """The keep (hysteresis) distance in µm."""
        return DEFAULT_KEEP_FACTOR * self.threshold_um if self.keep_threshold_um is None else float(self.keep_threshold_um)

    def to_dict(self) -> dict[str, Any]:
        return {"threshold_um": self.threshold_um, "keep_threshold_um": self.keep, "gate": self.gate,
                "max_gap_frames": self.max_gap_frames}


@dataclass(frozen=True)
class FoldObservation:
    """One fold at the midline in one frame.

    ``fold_id`` is its region id in the detection it comes from (``kind`` DETECTED: the
    frame's detection at threshold_um; KEPT: the one at keep_threshold_um); ``points`` the
    indices of its apical midline points (material, the same in every frame) and ``points_x_um``
    their current x (µm).
    """

    fold_id: int
    relative_position: float
    x_um: float
    depth_um: float
    points: np.ndarray
    points_x_um: np.ndarray
    kind: str = DETECTED


def midline_observations(mesh: PrismMesh, positions_um: np.ndarray, detection: FoldDetection, *,
                         kind: str = DETECTED, exclude_points: np.ndarray | None = None) -> list[FoldObservation]:
    """The folds of ``detection`` that reach the midline as observations, ordered by x; those
    holding any of ``exclude_points`` (midline point indices) are left out."""
    line = midline_apical_points(mesh, positions_um, detection.element_fold)
    out = []
    for f in midline_folds(mesh, positions_um, detection):
        points = np.flatnonzero(line.fold == f.fold_id)
        if exclude_points is not None and np.intersect1d(points, exclude_points).size:
            continue
        out.append(FoldObservation(f.fold_id, f.relative_position, f.x_um, f.depth_um, points,
                                   line.x_um[points], kind))
    return out


@dataclass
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
    detected_counts: list[int]

    def track_id_of(self, frame: int, fold_id: int, kind: str = DETECTED) -> int | None:
        """The track of the fold ``fold_id`` of frame number ``frame`` (into times_h), or None."""
        for tr in self.tracks:
            for k, o in zip(tr.frames, tr.observations):
                if k == frame and o.fold_id == fold_id and o.kind == kind:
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
            "detected_counts": self.detected_counts,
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
        """Add one frame: ``observations`` its detected midline folds; ``kept(points)`` the
        folds of the detection at the keep distance that hold none of the midline points
        ``points`` (called only when a track is left unmatched; None: no hysteresis)."""
        if self._times and not time_h > self._times[-1]:
            raise ValueError(f"fold tracking: frames must come in time order ({time_h:g} h after {self._times[-1]:g} h)")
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
        observations = midline_observations(mesh, positions_um, detection)
        keep = self.parameters.keep

        def kept(points: np.ndarray) -> list[FoldObservation]:
            wide = detect_folds(mesh, positions_um, threshold_um=keep, surfaces=detection.surfaces)
            return midline_observations(mesh, positions_um, wide, kind=KEPT, exclude_points=points)

        self.add_frame(time_h, observations, kept if keep > detection.threshold_um else None)

    def finish(self) -> FoldTracks:
        """The tracks; bridged frames after a track's last observation are dropped (a gap
        that the run's end leaves open is not bridged)."""
        for tr in self._tracks:
            tr.bridged = [k for k in tr.bridged if k < tr.frames[-1]]
            tr.ended = True
        return FoldTracks(np.array(self._times), list(self._tracks), self.parameters, list(self._detected))
