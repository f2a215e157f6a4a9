"""Fold analysis of a run's output folder: what ``morphofold analyze DIR`` does.

:func:`open_run` reads a folder written by ``morphofold run`` (finished or still running: the
frames listed in ``series.pvd`` are used), :func:`analyze_run` detects the folds at the chosen
frames, places them on the midline and scores them (``morphofold.analysis.folds`` and ``.score``),
tracks them from frame to frame (``morphofold.analysis.fold_tracks``, over the analysed frames
in time order), and :func:`write_analysis` writes ``folds.csv`` and the ``"analysis"`` entry
of ``summary.json``, both atomically.

Times are simulation times in hours (the frames store seconds; h = s / 3600). A requested time
takes the nearest frame; a time further than half a frame interval outside the frames is an
error.

Note on a running folder: the runner rewrites ``summary.json`` at every checkpoint from its own
records, which drops the ``"analysis"`` entry; ``folds.csv`` stays. Analyse again when it ends.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import re
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from morphofold.analysis.fold_tracks import DETECTED, FoldTracker, FoldTracks, TrackingParameters
from morphofold.analysis.folds import DEFAULT_THRESHOLD_UM, FoldDetection, MidlineFold, detect_folds, midline_folds
from morphofold.analysis.score import FoldScore, fold_position_score
from morphofold.analysis.topology import mesh_from_frame
from morphofold.io.atomic import OutputDirError, atomic_write_text
from morphofold.io.series import PVD_NAME, Frame, read_pvd
from morphofold.io.summary import LOG_NAME, SUMMARY_NAME
from morphofold.io.vtk import read_vtu
from morphofold.mesh.prism_mesh import NodeSurface, PrismMesh

__all__ = [
    "FOLDS_CSV",
    "RunFolder",
    "TimeAnalysis",
    "RunAnalysis",
    "Kymograph",
    "open_run",
    "analyze_run",
    "kymograph",
    "track_run",
    "write_analysis",
    "folds_csv_text",
]

FOLDS_CSV = "folds.csv"
# morphofold.simulation.runner.SCENARIO_NAME; not imported from there, which would load the
# scenario schema and the simulation stack for reading a folder
SCENARIO_NAME = "scenario.toml"
SECONDS_PER_HOUR = 3600.0
RELATIVE_POSITION_DEFINITION = (
    "(x_fold - x_min) / (x_max - x_min): x of the fold's deepest apical midline point, x_min and "
    "x_max the current extent of the apical midline profile (0 at the low-x tip, 1 at the high-x tip)"
)
_LAYERS_RE = re.compile(r"layers \(cell data 'layer'\): (.*?); compartments: (.*?); placement")


def _names(text: str) -> tuple[str, ...]:
    pairs = [p.split(" = ", 1) for p in text.split(", ")]
    try:
        return tuple(name for _, name in sorted(((int(k), v) for k, v in pairs)))
    except ValueError:
        return ()


@dataclass
class RunFolder:
    """A morphofold output folder opened for analysis.

    Attributes
    ----------
    path:
        The folder.
    frames:
        The frames listed in ``series.pvd``, in time order.
    mesh:
        The reference mesh rebuilt from the first frame (see
        ``morphofold.analysis.topology.mesh_from_frame``).
    name:
        The scenario name (``scenario.toml``), or the folder name.
    scenario:
        The raw ``scenario.toml`` as a dict ({} when absent).
    """

    path: Path
    frames: list[Frame]
    mesh: PrismMesh
    name: str
    scenario: dict[str, Any] = field(default_factory=dict)
    _cache: dict[int, tuple[np.ndarray, dict[str, np.ndarray]]] = field(default_factory=dict, repr=False)

    @property
    def times_h(self) -> np.ndarray:
        return np.array([f.time_s / SECONDS_PER_HOUR for f in self.frames])

    def read(self, k: int) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """(positions_um (N, 3), cell data) of frame number ``k`` (position in :attr:`frames`)."""
        if k not in self._cache:
            positions, _, _, cell = read_vtu(self.path / self.frames[k].file)
            if len(self._cache) > 8:
                self._cache.pop(next(iter(self._cache)))
            self._cache[k] = (positions, cell)
        return self._cache[k]

    def frame_for(self, time_h: float) -> int:
        """Index of the frame nearest to ``time_h``; ValueError when it lies outside the frames."""
        t = self.times_h
        if not math.isfinite(time_h):
            raise ValueError(f"{self.path}: time {time_h!r} h is not a number")
        spacing = float(np.max(np.diff(t))) if t.size > 1 else 0.0
        slack = 0.5 * spacing + 1e-9
        if time_h < t[0] - slack or time_h > t[-1] + slack:
            raise ValueError(
                f"{self.path}: no frame at t = {time_h:g} h; the frames span {t[0]:g} h to {t[-1]:g} h"
            )
        return int(np.argmin(np.abs(t - time_h)))

    @property
    def fold_distance_um(self) -> float | None:
        """The scenario's ``analysis.fold_distance_um``, if the folder's scenario.toml has one."""
        value = self.scenario.get("analysis", {}).get("fold_distance_um")
        return float(value) if isinstance(value, (int, float)) else None


def open_run(run_dir: str | os.PathLike[str]) -> RunFolder:
    """Open an output folder; OutputDirError when it is not one or has no frame yet."""
    path = Path(run_dir).expanduser()
    if not path.is_dir():
        raise OutputDirError(f"{path}: no such output folder")
    pvd = path / PVD_NAME
    if not pvd.is_file():
        raise OutputDirError(f"{path}: not a morphofold output folder (no {PVD_NAME})")
    frames = read_pvd(pvd)
    if not frames:
        raise OutputDirError(f"{pvd}: lists no frames yet; nothing to analyse")
    scenario: dict[str, Any] = {}
    if (path / SCENARIO_NAME).is_file():
        try:
            scenario = tomllib.loads((path / SCENARIO_NAME).read_text(encoding="utf-8"))
        except tomllib.TOMLDecodeError as err:
            raise OutputDirError(f"{path / SCENARIO_NAME}: not valid TOML: {err}") from None
    mesh_table = scenario.get("mesh", {})
    half = mesh_table.get("half_domain", mesh_table.get("symmetric_y"))
    layer_names: tuple[str, ...] = ()
    compartment_names: tuple[str, ...] = ()
    if (path / LOG_NAME).is_file():
        with open(path / LOG_NAME, encoding="utf-8") as log:
            for _, line in zip(range(5), log):
                m = _LAYERS_RE.search(line)
                if m:
                    layer_names, compartment_names = _names(m.group(1)), _names(m.group(2))
                    break
    positions, elements, point, cell = read_vtu(path / frames[0].file)
    reference = positions - point["displacement"] if "displacement" in point else positions
    mesh = mesh_from_frame(
        reference, elements, half_domain=half if isinstance(half, bool) else None,
        element_layer=cell.get("layer"), layer_names=layer_names or None,
        element_compartment=cell.get("compartment"), compartment_names=compartment_names or None,
        source=str(path / frames[0].file),
    )
    name = scenario.get("scenario", {}).get("name") or path.name
    return RunFolder(path=path, frames=frames, mesh=mesh, name=str(name), scenario=scenario)


@dataclass(frozen=True)
class TimeAnalysis:
    """The folds at one analysed frame."""

    time_h: float
    frame: int
    detection: FoldDetection
    folds: list[MidlineFold]
    score: FoldScore | None

    def to_dict(self) -> dict[str, Any]:
        return {
            "time_h": self.time_h,
            "frame": self.frame,
            "fold_regions": self.detection.num_folds,
            "fold_count": len(self.folds),
            "folds": [
                {"id": f.fold_id, "x_um": f.x_um, "relative_position": f.relative_position, "depth_um": f.depth_um}
                for f in self.folds
            ],
            "fold_relative_positions": [f.relative_position for f in self.folds],
            "score_percent": None if self.score is None else self.score.score_percent,
            "deviations_percent": None if self.score is None else list(self.score.deviations_percent),
            "missing_folds": None if self.score is None else self.score.missing_count,
            "extra_fold_ids": None if self.score is None else [self.folds[k].fold_id for k in self.score.extra],
        }


@dataclass(frozen=True)
class RunAnalysis:
    """Result of :func:`analyze_run`: one :class:`TimeAnalysis` per analysed time, in time order."""

    run_dir: Path
    threshold_um: float
    experimental_positions: tuple[float, ...] | None
    times: list[TimeAnalysis]
    tracks: FoldTracks | None = None

    @property
    def times_h(self) -> list[float]:
        return [t.time_h for t in self.times]

    @property
    def final(self) -> TimeAnalysis:
        return self.times[-1]

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable record (the ``"analysis"`` entry of summary.json).

        ``fold_count`` counts the folds that reach the midline (those scored);
        ``fold_regions`` every detected region. With tracks, each fold has its ``track_id``,
        each time its ``tracked_count`` and the ``matched_track_ids`` of the experimental folds,
        and ``fold_tracks`` lists the tracks (``FoldTracks.to_dict``) with, per track, the
        experimental fold it is matched to at the last time it was detected and its deviation.
        """
        per_time = [t.to_dict() for t in self.times]
        if self.tracks is not None:
            counts = self.tracks.alive_counts
            for i, (t, entry) in enumerate(zip(self.times, per_time)):
                ids = [self.tracks.track_id_of(i, f.fold_id) for f in t.folds]
                for fold, tid in zip(entry["folds"], ids):
                    fold["track_id"] = tid
                entry["tracked_count"] = counts[i]
                if t.score is not None:
                    entry["matched_track_ids"] = [None if m < 0 else ids[m] for m in t.score.matched]
        final = {k: per_time[-1][k] for k in ("time_h", "fold_count", "fold_regions", "fold_relative_positions",
                                              "score_percent", "folds", "deviations_percent", "extra_fold_ids")}
        return {
            "times_h": self.times_h,
            "threshold_um": self.threshold_um,
            "experimental_positions": None if self.experimental_positions is None else list(self.experimental_positions),
            "relative_position": RELATIVE_POSITION_DEFINITION,
            "score": "sum over experimental folds of 100*|r_sim - r_exp| (%), 100 % per missing fold; extra folds not penalised",
            "per_time": per_time,
            "final": final,
            **({} if self.tracks is None else {"fold_tracks": self._tracks_dict()}),
        }

    def tracks_text(self) -> list[str]:
        """One line per fold track: id, birth and end (h), mean relative position, merge,
        the frames it was kept or bridged in (what ``morphofold analyze`` prints)."""
        if self.tracks is None:
            return []
        out = []
        for tr in self._tracks_dict()["tracks"]:
            text = (f"fold track {tr['id']}: {tr['birth_h']:g}-{tr['end_h']:g} h at r = "
                    f"{tr['mean_relative_position']:.3f} (mean)")
            if tr["merged_into"] is not None:
                text += f", merged into track {tr['merged_into']} at {tr['merged_h']:g} h"
            if tr["kept_h"]:
                text += f", kept at {', '.join(f'{h:g}' for h in tr['kept_h'])} h"
            if tr["bridged_h"]:
                text += f", bridged at {', '.join(f'{h:g}' for h in tr['bridged_h'])} h"
            if tr["deviation_percent"] is not None:
                text += f"; experimental fold {tr['experimental_fold']}, {tr['deviation_percent']:.1f} %"
            out.append(text)
        return out

    def _tracks_dict(self) -> dict[str, Any]:
        doc = self.tracks.to_dict()
        for entry, tr in zip(doc["tracks"], self.tracks.tracks):
            entry["experimental_fold"] = entry["deviation_percent"] = None
            scored = [(k, o) for k, o in zip(tr.frames, tr.observations) if o.kind == DETECTED and o.regions]
            if scored:  # the region it holds at the last frame it holds one
                k, o = scored[-1]
                exp, dev = _score_of_fold(self.times[k], o.fold_id if o.fold_id in o.regions else o.regions[0])
                entry["experimental_fold"], entry["deviation_percent"] = exp, dev
        return doc


def _score_of_fold(t: TimeAnalysis, fold_id: int) -> tuple[int | None, float | None]:
    """(experimental fold index, deviation %) of midline fold ``fold_id`` in ``t``'s score,
    (None, None) when it is unmatched (an extra fold) or there is no score."""
    if t.score is None:
        return None, None
    j = next(k for k, f in enumerate(t.folds) if f.fold_id == fold_id)
    if j not in t.score.matched:
        return None, None
    i = t.score.matched.index(j)
    return i, t.score.deviations_percent[i]


def _check_experimental(values: Sequence[float] | None) -> tuple[float, ...] | None:
    if values is None:
        return None
    out = tuple(float(v) for v in values)
    if not out:
        raise ValueError("experimental fold positions: give at least one relative DV position in [0, 1]")
    for v in out:
        if not (math.isfinite(v) and 0.0 <= v <= 1.0):
            raise ValueError(f"experimental fold positions: {v!r} is not a relative DV position in [0, 1]")
    return out


def analyze_time(run: RunFolder, k: int, *, threshold_um: float, experimental: tuple[float, ...] | None,
                 surfaces: tuple[str, ...] = ("apical",)) -> TimeAnalysis:
    """Detection, midline folds and score at frame number ``k``."""
    positions, _ = run.read(k)
    detection = detect_folds(run.mesh, positions, threshold_um=threshold_um, surfaces=surfaces)
    folds = midline_folds(run.mesh, positions, detection)
    score = None if experimental is None else fold_position_score([f.relative_position for f in folds], experimental)
    return TimeAnalysis(float(run.times_h[k]), k, detection, folds, score)


def analyze_run(
    run_dir: str | os.PathLike[str],
    *,
    experimental_positions: Sequence[float] | None = None,
    threshold_um: float = DEFAULT_THRESHOLD_UM,
    times_h: Sequence[float] | None = None,
    tracking: TrackingParameters | None = None,
) -> RunAnalysis:
    """Detect, place, score and track the folds of a run at ``times_h`` (default: every frame).

    Parameters
    ----------
    run_dir:
        An ``morphofold run`` output folder (finished or running).
    experimental_positions:
        Relative DV positions in [0, 1] of the experimental folds; None: no score.
    threshold_um:
        Pair distance of the fold detection (µm; 3 in the paper, 6 for loose folds).
    times_h:
        Simulation times (h); each takes the nearest frame.
    tracking:
        The fold tracker's settings (``morphofold.analysis.fold_tracks``; its threshold_um is
        replaced by ``threshold_um``); default: its defaults.

    Raises
    ------
    OutputDirError
        Not an output folder, or no frame yet.
    ValueError
        Bad positions, threshold or times.
    """
    run = open_run(run_dir)
    experimental = _check_experimental(experimental_positions)
    if not (isinstance(threshold_um, (int, float)) and math.isfinite(threshold_um) and threshold_um > 0):
        raise ValueError(f"fold threshold must be a positive distance in µm, got {threshold_um!r}")
    if times_h is None:
        picks = list(range(len(run.frames)))
    else:
        picks = sorted({run.frame_for(float(t)) for t in times_h})
        if not picks:
            raise ValueError("times: give at least one time in hours")
    times = [analyze_time(run, k, threshold_um=float(threshold_um), experimental=experimental) for k in picks]
    tracks = track_run(run, picks, threshold_um=float(threshold_um), detections=[t.detection for t in times],
                       parameters=tracking)
    return RunAnalysis(run.path, float(threshold_um), experimental, times, tracks)


def track_run(run: RunFolder, frames: Sequence[int], *, threshold_um: float,
              detections: Sequence[FoldDetection] | None = None,
              parameters: TrackingParameters | None = None) -> FoldTracks:
    """Track the folds over frame numbers ``frames`` (in time order) of ``run``; ``detections``
    (one per frame, at ``threshold_um``) are used when given, else detected here."""
    params = TrackingParameters(threshold_um) if parameters is None else replace(parameters, threshold_um=threshold_um)
    tracker = FoldTracker(params)
    times_h = run.times_h
    for i, k in enumerate(frames):
        positions, _ = run.read(k)
        if detections is not None:
            detection = detections[i]
        else:
            detection = detect_folds(run.mesh, positions, threshold_um=threshold_um)
        tracker.add_detection(float(times_h[k]), run.mesh, positions, detection)
    return tracker.finish()


# ---------------------------------------------------------------------------------------------
# Kymograph


@dataclass(frozen=True)
class Kymograph:
    """Positions over time of the apical nodes of each fold found at a reference time (Fig. S4E).

    Attributes
    ----------
    times_h:
        (T,) frame times (h).
    reference_time_h:
        The time whose fold regions select the nodes.
    fold_ids:
        The folds, in the ids of that time's detection.
    nodes:
        For each fold, (k,) apical node indices.
    x_um:
        For each fold, (T, k) current x (DV) of those nodes at every frame (µm).
    """

    times_h: np.ndarray
    reference_time_h: float
    fold_ids: list[int]
    nodes: list[np.ndarray]
    x_um: list[np.ndarray]


def kymograph(run: RunFolder, reference: TimeAnalysis, *, last_frame: int | None = None) -> Kymograph:
    """The x positions of the apical nodes of every fold of ``reference`` at each frame up to
    ``last_frame`` (default: all)."""
    mesh = run.mesh
    end = len(run.frames) if last_frame is None else last_frame + 1
    fold_ids = list(range(reference.detection.num_folds))
    nodes = []
    for fid in fold_ids:
        el = reference.detection.elements_of(fid)
        n = np.unique(mesh.elements[el].ravel())
        nodes.append(n[mesh.node_surface[n] == NodeSurface.APICAL])
    xs: list[list[np.ndarray]] = [[] for _ in fold_ids]
    for k in range(end):
        positions, _ = run.read(k)
        for i, n in enumerate(nodes):
            xs[i].append(positions[n, 0])
    return Kymograph(run.times_h[:end], reference.time_h, fold_ids, nodes,
                     [np.asarray(x).reshape(end, -1) for x in xs])


# ---------------------------------------------------------------------------------------------
# Writing


FOLDS_CSV_COLUMNS = ("time_h", "fold_id", "x_um", "relative_position", "depth_um", "track_id", "detection",
                     "experimental_fold", "deviation_percent")


def folds_csv_text(analysis: RunAnalysis) -> str:
    """``folds.csv``: one row per midline fold per analysed time, by x: the detected fold
    regions (``detection`` = "detected", as section 3.2 counts them) with their track and, when
    scored, the experimental fold each is matched to and its deviation (%; empty for an extra
    fold); with tracks, also the tracked folds no region stands for: a second trough of a
    region ("trough", ``fold_id`` that region) and a trough found at the keep distance only
    ("kept", ``fold_id`` a region of that wider detection); those are not scored."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(FOLDS_CSV_COLUMNS)
    tracks = analysis.tracks
    for i, t in enumerate(analysis.times):
        rows = []
        for f in t.folds:
            tid = None if tracks is None else tracks.track_id_of(i, f.fold_id)
            exp, dev = _score_of_fold(t, f.fold_id)
            rows.append((f.x_um, [f.fold_id, f"{f.x_um:.6g}", f"{f.relative_position:.6g}", f"{f.depth_um:.6g}",
                                  "" if tid is None else tid, DETECTED, "" if exp is None else exp,
                                  "" if dev is None else f"{dev:.6g}"]))
        for tid, o in ([] if tracks is None else tracks.observations_at(i)):
            if o.kind != DETECTED or not o.regions:
                rows.append((o.x_um, [o.fold_id, f"{o.x_um:.6g}", f"{o.relative_position:.6g}", f"{o.depth_um:.6g}",
                                      tid, "trough" if o.kind == DETECTED else o.kind, "", ""]))
        for _, row in sorted(rows, key=lambda r: r[0]):
            w.writerow([f"{t.time_h:.6g}", *row])
    return buf.getvalue()


def write_analysis(analysis: RunAnalysis) -> tuple[Path, Path | None]:
    """Write ``folds.csv`` and put ``analysis.to_dict()`` under ``"analysis"`` in summary.json.

    Both atomically; summary.json is left alone when the folder has none (returns None for it).
    """
    out = analysis.run_dir
    csv_path = atomic_write_text(out / FOLDS_CSV, folds_csv_text(analysis))
    summary_path = out / SUMMARY_NAME
    if not summary_path.is_file():
        return csv_path, None
    try:
        doc = json.loads(summary_path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as err:
        raise OutputDirError(f"{summary_path}: not valid JSON: {err}") from None
    if not isinstance(doc, dict):
        raise OutputDirError(f"{summary_path}: not a morphofold run summary")
    doc["analysis"] = analysis.to_dict()
    atomic_write_text(summary_path, json.dumps(doc, indent=1, allow_nan=False) + "\n")
    return csv_path, summary_path
