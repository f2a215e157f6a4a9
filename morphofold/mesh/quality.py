"""Shape quality of the planar triangles of a prism mesh (the footprint every prism row repeats).

Two measures, the same for every mesh generator so they can be compared:

- the smallest interior angle of each triangle (60 degrees for an equilateral triangle);
- the radius ratio ``R / (2 r)`` of circumradius to twice the inradius (1 for an equilateral
  triangle, growing without bound as a triangle degenerates), the "aspect ratio" used here.

The triangles measured are the basal faces of the elements that have one on the basal surface
(nodes 0-2), so a mesh read from any source is measured the same way.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from morphofold.mesh.prism_mesh import PrismMesh

__all__ = ["TriangleQuality", "triangle_min_angles_deg", "triangle_radius_ratios", "footprint_quality"]


def _sides(xy: np.ndarray) -> np.ndarray:
    """(T, 3) side lengths of triangles (T, 3, 2): side k is opposite vertex k."""
    return np.stack(
        [
            np.linalg.norm(xy[:, 2] - xy[:, 1], axis=1),
            np.linalg.norm(xy[:, 0] - xy[:, 2], axis=1),
            np.linalg.norm(xy[:, 1] - xy[:, 0], axis=1),
        ],
        axis=1,
    )


def triangle_min_angles_deg(points_xy_um: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """(T,) smallest interior angle of every triangle, degrees."""
    a = _sides(points_xy_um[triangles])  # (T, 3)
    # law of cosines for the angle opposite each side; the smallest angle is opposite the
    # shortest side, but computing all three keeps round-off symmetric
    angles = []
    for k in range(3):
        b, c = a[:, (k + 1) % 3], a[:, (k + 2) % 3]
        cos = (b * b + c * c - a[:, k] ** 2) / (2.0 * b * c)
        angles.append(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))
    return np.min(np.stack(angles, axis=1), axis=1)


def triangle_radius_ratios(points_xy_um: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """(T,) radius ratio R / (2 r) (1 for equilateral, larger is worse; inf if degenerate)."""
    a = _sides(points_xy_um[triangles])  # (T, 3)
    s = 0.5 * a.sum(axis=1)
    area = np.sqrt(np.maximum(s * (s - a[:, 0]) * (s - a[:, 1]) * (s - a[:, 2]), 0.0))  # Heron
    with np.errstate(divide="ignore"):
        circumradius = a.prod(axis=1) / (4.0 * area)
        inradius = area / s
        return circumradius / (2.0 * inradius)


@dataclass(frozen=True)
class TriangleQuality:
    """Summary of a footprint's triangles."""

    num_triangles: int
    min_angle_deg: float
    mean_min_angle_deg: float
    max_radius_ratio: float
    mean_radius_ratio: float
    mean_side_um: float


def footprint_quality(mesh: PrismMesh) -> TriangleQuality:
    """Quality of the basal triangles of ``mesh`` (see the module docstring)."""
    tris = mesh.elements[mesh.element_has_exposed_basal_face, :3]  # (T, 3)
    xy = mesh.positions_um[:, :2]
    angles = triangle_min_angles_deg(xy, tris)
    ratios = triangle_radius_ratios(xy, tris)
    return TriangleQuality(
        num_triangles=int(tris.shape[0]),
        min_angle_deg=float(angles.min()),
        mean_min_angle_deg=float(angles.mean()),
        max_radius_ratio=float(ratios.max()),
        mean_radius_ratio=float(ratios.mean()),
        mean_side_um=float(_sides(xy[tris]).mean()),
    )
