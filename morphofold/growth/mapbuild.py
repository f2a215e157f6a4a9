"""Build a grid growth map from scattered measurements (Fig. S3D), so users can map their own data.

1. The grid (gx x gy points) spans a box (by default the data's xy bounding box); grid point
   (i, j) sits at relative position (i/(gx-1), j/(gy-1)), as in the growth-map format.
2. Each measurement goes to its nearest grid point; a grid point with measurements takes their
   mean (rates and angle).
3. Empty grid points are then visited from the data outward - in increasing grid (Chebyshev)
   distance to the nearest point that had data, ties in index order (i, then j) - and each takes
   the mean of its already filled immediate neighbours (the 8 around it). Filled points thus
   feed the filling of their neighbours, which fills extended empty patches (Fig. S3D ii). Every
   point at distance k has a neighbour at distance k - 1, so it always finds a filled neighbour.

Angles are averaged as numbers (like the rates), not as axes: measurements of one grid point
should agree on the orientation.
"""

from __future__ import annotations

import csv
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.ndimage import distance_transform_cdt

from morphofold.growth.gridmap import GrowthMap, write_growth_map

__all__ = ["FilledMap", "MeasurementError", "build_growth_map", "build_growth_map_file", "read_measurements"]


class MeasurementError(ValueError):
    """A malformed measurement table; the message is ``FILE:LINE: what``."""


@dataclass(frozen=True, eq=False)
class FilledMap:
    growth_map: GrowthMap
    had_data: np.ndarray  # (gx, gy) bool: grid points with at least one measurement
    visit_order: tuple[tuple[int, int], ...]  # the empty points in the order they were filled


def build_growth_map(
    x_um, y_um, rates_per_h, angles_deg, *, grid: tuple[int, int],
    box_um: tuple[float, float, float, float] | None = None,
) -> FilledMap:
    """A map of ``grid`` = (gx, gy) points from measurements at (x_um, y_um) (N,).

    ``rates_per_h`` (N, 3) or (N, 2) (r_z = 0), ``angles_deg`` (N,); ``box_um`` = (x_min, x_max,
    y_min, y_max), by default the data's bounding box.
    """
    x, y = np.asarray(x_um, float).ravel(), np.asarray(y_um, float).ravel()
    rates = np.asarray(rates_per_h, float)
    rates = rates.reshape(len(x), -1)
    if rates.shape[1] == 2:
        rates = np.column_stack([rates, np.zeros(len(x))])
    angles = np.asarray(angles_deg, float).ravel()
    if not (len(x) == len(y) == len(rates) == len(angles)) or rates.shape[1] != 3:
        raise ValueError("x, y, rates (N, 2 or 3) and angles need the same number of measurements")
    if len(x) == 0:
        raise ValueError("no measurements")
    gx, gy = grid
    if gx < 2 or gy < 2:
        raise ValueError(f"grid must be at least 2 x 2, got {gx} x {gy}")
    x0, x1, y0, y1 = box_um if box_um is not None else (x.min(), x.max(), y.min(), y.max())
    if not (x1 > x0 and y1 > y0):
        raise ValueError(f"the box must have x_max > x_min and y_max > y_min, got {(x0, x1, y0, y1)}")
    i = np.rint(np.clip((x - x0) / (x1 - x0), 0, 1) * (gx - 1)).astype(int)
    j = np.rint(np.clip((y - y0) / (y1 - y0), 0, 1) * (gy - 1)).astype(int)
    values = np.zeros((gx, gy, 4))  # rx, ry, rz, angle
    count = np.zeros((gx, gy))
    np.add.at(values, (i, j), np.column_stack([rates, angles]))
    np.add.at(count, (i, j), 1.0)
    had = count > 0
    values[had] /= count[had][:, None]
    # Chebyshev distance (in grid steps) of each point to the nearest point with data.
    dist = distance_transform_cdt(~had, metric="chessboard")
    empty = np.argwhere(~had)  # (K, 2), in (i, j) index order
    order = empty[np.lexsort((empty[:, 1], empty[:, 0], dist[~had]))] if len(empty) else empty
    filled = had.copy()
    for a, b in order:
        ia, ib = slice(max(a - 1, 0), a + 2), slice(max(b - 1, 0), b + 2)
        near = filled[ia, ib]
        values[a, b] = values[ia, ib][near].mean(axis=0)
        filled[a, b] = True
    gm = GrowthMap(values[..., :3].copy(), values[..., 3].copy())
    return FilledMap(gm, had, tuple((int(a), int(b)) for a, b in order))


def read_measurements(path: str | os.PathLike[str]) -> tuple[np.ndarray, ...]:
    """(x, y, rates (N, 3), angles) from a CSV with a header naming x_um, y_um, rx_per_h,
    ry_per_h, angle_deg and optionally rz_per_h (0 when absent)."""
    path = Path(path)
    needed = ("x_um", "y_um", "rx_per_h", "ry_per_h", "angle_deg")
    try:
        with open(path, newline="", encoding="utf-8") as f:
            reader = csv.DictReader(f)
            header = reader.fieldnames or []
            missing = [c for c in needed if c not in header]
            if missing:
                raise MeasurementError(f"{path}:1: missing column(s) {', '.join(missing)} (header: {', '.join(header)})")
            rows = []
            for row in reader:
                line = reader.line_num
                try:
                    rz = row.get("rz_per_h") or "0"
                    vals = [float(row[c]) for c in needed] + [float(rz)]
                except (TypeError, ValueError):
                    raise MeasurementError(f"{path}:{line}: expected numbers in {', '.join(needed)}, got {row}") from None
                if not np.all(np.isfinite(vals)):
                    raise MeasurementError(f"{path}:{line}: not a finite number in {row}")
                rows.append(vals)
    except OSError as exc:
        raise MeasurementError(f"{path}: cannot read: {exc.strerror or exc}") from None
    if not rows:
        raise MeasurementError(f"{path}: no measurements")
    a = np.array(rows)
    return a[:, 0], a[:, 1], a[:, [2, 3, 5]], a[:, 4]


def build_growth_map_file(measurements: str | os.PathLike[str], out: str | os.PathLike[str], *,
                          grid: tuple[int, int], box_um=None) -> FilledMap:
    """Read measurements (CSV), build the filled map, write it in TissueFolding's format."""
    x, y, rates, angles = read_measurements(measurements)
    filled = build_growth_map(x, y, rates, angles, grid=grid, box_um=box_um)
    write_growth_map(filled.growth_map, out)
    return filled
