"""Node-by-node comparison of a run with TissueFolding's own outputs, after rigid alignment.

TissueFolding rigidly rotates the whole tissue at the start of every step (reference README), so
positions are compared after a Kabsch alignment (best rotation + translation in the least-squares
sense) of ours onto TissueFolding's, step by step. The scale of each step is TissueFolding's own
shape change: the largest node distance between its step-k and its step-0 positions after the
same alignment. A run agrees within ``fraction`` when, at every compared step,
``max error <= fraction * max(shape change, floor_um)`` (the floor keeps steps without motion,
like step 0, from demanding an error of exactly zero).

Reference layout (one folder per case): ``positions.csv`` with ``step,time_s,node_id,x,y,z``,
node_id the 0-based order of the mesh file. Run layout: morphofold's ``series.pvd`` + frames;
each frame's ``input_node_id`` point data maps its nodes to the input mesh (identity if absent).
"""

from __future__ import annotations

import csv
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

__all__ = [
    "ComparisonInputError",
    "ReferencePositions",
    "StepError",
    "Comparison",
    "kabsch_align",
    "read_reference_positions",
    "read_run_positions",
    "compare_positions",
    "compare_run_with_reference",
]

POSITIONS_CSV = "positions.csv"
_COLUMNS = ("step", "time_s", "node_id", "x", "y", "z")


class ComparisonInputError(ValueError):
    """A missing or malformed run or reference file; the message names the file."""


@dataclass(frozen=True)
class ReferencePositions:
    """TissueFolding's node positions: (S,) steps and times (s), (S, N, 3) positions (µm)."""

    steps: np.ndarray
    times_s: np.ndarray
    positions_um: np.ndarray


@dataclass(frozen=True)
class StepError:
    step: int
    time_s: float
    max_error_um: float
    rms_error_um: float
    shape_change_um: float  # TissueFolding's own, step k against step 0 (aligned)

    def ratio(self, floor_um: float) -> float:
        return self.max_error_um / max(self.shape_change_um, floor_um)


@dataclass(frozen=True)
class Comparison:
    rows: tuple[StepError, ...]
    fraction: float
    floor_um: float

    @property
    def worst_ratio(self) -> float:
        return max((r.ratio(self.floor_um) for r in self.rows), default=0.0)

    @property
    def passed(self) -> bool:
        return all(r.ratio(self.floor_um) <= self.fraction for r in self.rows)


def kabsch_align(moving: np.ndarray, target: np.ndarray) -> np.ndarray:
    """``moving`` (N, 3) rigidly moved onto ``target`` (N, 3): R (x - c_m) + c_t, least squares."""
    moving = np.asarray(moving, float)
    target = np.asarray(target, float)
    cm, ct = moving.mean(axis=0), target.mean(axis=0)
    if len(moving) < 3:
        return moving - cm + ct
    rotation, _ = Rotation.align_vectors(target - ct, moving - cm)
    return rotation.apply(moving - cm) + ct


def read_reference_positions(path: str | os.PathLike[str]) -> ReferencePositions:
    """Read TissueFolding's ``positions.csv`` (a file, or a folder holding one)."""
    path = Path(path)
    if path.is_dir():
        path = path / POSITIONS_CSV
    if not path.is_file():
        raise ComparisonInputError(f"{path}: file not found")
    try:
        with path.open(newline="") as f:
            reader = csv.reader(f)
            header = tuple(h.strip() for h in next(reader, ()))
            if header[: len(_COLUMNS)] != _COLUMNS:
                raise ComparisonInputError(f"{path}:1: expected the header {','.join(_COLUMNS)}, got {','.join(header)!r}")
            rows = np.array([[float(v) for v in row[:6]] for row in reader if row], float)
    except (ValueError, IndexError) as exc:
        raise ComparisonInputError(f"{path}: not a positions table ({exc})") from None
    if rows.size == 0:
        raise ComparisonInputError(f"{path}: no positions")
    steps = np.unique(rows[:, 0]).astype(np.int64)
    nodes = int(rows[:, 2].max()) + 1
    if len(rows) != len(steps) * nodes:
        raise ComparisonInputError(f"{path}: {len(rows)} rows are not {len(steps)} steps x {nodes} nodes")
    order = np.lexsort((rows[:, 2], rows[:, 0]))
    rows = rows[order].reshape(len(steps), nodes, 6)
    return ReferencePositions(steps=steps, times_s=rows[:, 0, 1].copy(), positions_um=rows[:, :, 3:6].copy())


def read_run_positions(run_dir: str | os.PathLike[str]) -> tuple[np.ndarray, np.ndarray]:
    """(F,) frame times (s) and (F, N, 3) positions of a run, in input-mesh node order."""
    from morphofold.io.series import PVD_NAME, read_pvd
    from morphofold.io.vtk import read_vtu

    run_dir = Path(run_dir)
    pvd = run_dir / PVD_NAME
    if not pvd.is_file():
        raise ComparisonInputError(f"{pvd}: file not found (not a morphofold run folder)")
    try:
        frames = read_pvd(pvd)
    except (ValueError, OSError) as exc:
        raise ComparisonInputError(f"{pvd}: {exc}") from None
    times, positions = [], []
    for frame in frames:
        file = run_dir / frame.file
        if not file.is_file():
            raise ComparisonInputError(f"{file}: file not found (listed in {pvd})")
        points, _, point_data, _ = read_vtu(file)
        ids = point_data.get("input_node_id")
        ordered = np.empty_like(points)
        if ids is None:
            ordered = points
        else:
            ordered[np.asarray(ids, np.int64).reshape(-1)] = points
        times.append(frame.time_s)
        positions.append(ordered)
    if not positions:
        raise ComparisonInputError(f"{pvd}: lists no frame")
    return np.array(times), np.stack(positions)


def compare_positions(
    times_s: np.ndarray,
    positions_um: np.ndarray,
    reference: ReferencePositions,
    *,
    fraction: float = 0.01,
    floor_um: float = 1e-6,
    time_tolerance_s: float = 1e-3,
) -> Comparison:
    """Per-step errors at the reference steps whose time a run frame has (ours aligned onto TF's)."""
    positions_um = np.asarray(positions_um, float)
    if positions_um.shape[1] != reference.positions_um.shape[1]:
        raise ComparisonInputError(
            f"the run has {positions_um.shape[1]} nodes, the reference {reference.positions_um.shape[1]}"
        )
    initial = reference.positions_um[0]
    rows = []
    for step, t, ref in zip(reference.steps, reference.times_s, reference.positions_um):
        match = np.flatnonzero(np.abs(np.asarray(times_s) - t) <= time_tolerance_s)
        if match.size == 0:
            continue
        ours = kabsch_align(positions_um[match[0]], ref)
        err = np.linalg.norm(ours - ref, axis=1)
        change = np.linalg.norm(kabsch_align(initial, ref) - ref, axis=1).max()
        rows.append(StepError(int(step), float(t), float(err.max()), float(np.sqrt(np.mean(err**2))), float(change)))
    if not rows:
        raise ComparisonInputError("no run frame has the time of a reference step")
    return Comparison(tuple(rows), fraction, floor_um)


def compare_run_with_reference(run_dir, reference_dir, *, fraction: float = 0.01, floor_um: float = 1e-6) -> Comparison:
    """:func:`compare_positions` of a run folder against a reference folder (or its positions.csv)."""
    reference = read_reference_positions(reference_dir)
    times, positions = read_run_positions(run_dir)
    return compare_positions(times, positions, reference, fraction=fraction, floor_um=floor_um)
