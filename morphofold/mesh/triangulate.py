"""Quality triangulation of an outline with Shewchuk's Triangle (the ``triangle`` package).

The boundary is first resampled to the target side (:func:`morphofold.mesh.outline.resample_outline`);
Triangle then meshes the polygon with a maximum triangle area equal to that of the equilateral
triangle of the target side, ``sqrt(3)/4 h**2``, and a minimum angle (30 degrees by default).
Triangle may split boundary segments further (new points stay on the segments, so the enclosed
area is that of the resampled polygon); segment markers carry the boundary tags onto them:
marker 1 = circumference, 2 = symmetry line.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import triangle

from morphofold.mesh.errors import MeshInputError
from morphofold.mesh.outline import Outline, resample_outline

__all__ = ["PlanarMesh", "triangulate_outline", "check_target_side", "CIRCUMFERENCE_MARKER", "SYMMETRY_MARKER"]

CIRCUMFERENCE_MARKER = 1
SYMMETRY_MARKER = 2


@dataclass(frozen=True, eq=False)
class PlanarMesh:
    """A planar triangle mesh of the tissue's xy footprint.

    Attributes
    ----------
    points_um:
        (P, 2) float64 node positions (µm).
    triangles:
        (T, 3) int64 node indices, counter-clockwise seen from +z.
    node_on_circumference:
        (P,) bool: node on the outer boundary (the ends of a symmetry cut included).
    node_on_symmetry_line:
        (P,) bool: node on the y = 0 cut of a half domain.
    source:
        Description for error messages.
    """

    points_um: np.ndarray
    triangles: np.ndarray
    node_on_circumference: np.ndarray
    node_on_symmetry_line: np.ndarray
    source: str = "planar mesh"

    @property
    def num_nodes(self) -> int:
        return int(self.points_um.shape[0])

    @property
    def num_triangles(self) -> int:
        return int(self.triangles.shape[0])

    def triangle_areas_um2(self) -> np.ndarray:
        """(T,) signed areas (> 0 for counter-clockwise triangles), µm²."""
        p = self.points_um[self.triangles]  # (T, 3, 2)
        e1, e2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
        return 0.5 * (e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])

    def min_angles_deg(self) -> np.ndarray:
        """(T,) smallest interior angle of every triangle, degrees."""
        p = self.points_um[self.triangles]  # (T, 3, 2)
        angles = []
        for k in range(3):
            u = p[:, (k + 1) % 3] - p[:, k]
            v = p[:, (k + 2) % 3] - p[:, k]
            cos = np.sum(u * v, axis=1) / (np.linalg.norm(u, axis=1) * np.linalg.norm(v, axis=1))
            angles.append(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))
        return np.min(np.stack(angles, axis=1), axis=1)


#: Below this outline extent (µm) Triangle can crash the process; no tissue is that small.
MIN_EXTENT_UM = 1e-6
#: More triangles than this would exhaust a laptop's memory long before the solve.
MAX_TRIANGLES = 20_000_000


def check_target_side(outline: Outline, target_side_um: float) -> None:
    """MeshInputError unless ``target_side_um`` is positive, shorter than the outline and gives
    a mesh of at most :data:`MAX_TRIANGLES` triangles (shared by both mesh generators)."""
    lo, hi = outline.bounding_box()
    extent = float(np.max(hi - lo))
    if not (np.isfinite(target_side_um) and target_side_um > 0):
        raise MeshInputError(f"{outline.source}: target_side_um must be a positive number, got {target_side_um!r}")
    if not extent >= MIN_EXTENT_UM:
        raise MeshInputError(f"{outline.source}: outline extent {extent:g} µm is below {MIN_EXTENT_UM:g} µm")
    if target_side_um > extent:
        raise MeshInputError(
            f"{outline.source}: target_side_um = {target_side_um:g} µm is longer than the outline ({extent:g} µm)"
        )
    estimate = outline.area() / (np.sqrt(3.0) / 4.0 * target_side_um * target_side_um)
    if not estimate <= MAX_TRIANGLES:
        raise MeshInputError(
            f"{outline.source}: target_side_um = {target_side_um:g} µm gives about {estimate:.3g} "
            f"triangles (more than {MAX_TRIANGLES:,}): raise target_side_um"
        )


def triangulate_outline(
    outline: Outline, *, target_side_um: float, min_angle_deg: float = 30.0
) -> PlanarMesh:
    """Quality-mesh the outline (µm) to triangles of about ``target_side_um`` side.

    Parameters
    ----------
    outline:
        Closed simple outline in µm (scaled, possibly cut to a half domain).
    target_side_um:
        Target triangle side length, µm: boundary spacing and the side of the equilateral
        triangle whose area is the maximum triangle area.
    min_angle_deg:
        Minimum angle passed to Triangle (``q`` switch); Triangle guarantees it away from
        boundary corners sharper than it. At most 34 degrees, beyond which Triangle may not stop.
    """
    if not (np.isfinite(min_angle_deg) and 0.0 < min_angle_deg <= 34.0):
        raise MeshInputError(f"min_angle_deg must be in (0, 34] degrees, got {min_angle_deg!r}")
    check_target_side(outline, target_side_um)
    boundary = resample_outline(outline, target_side_um)
    n = boundary.num_points
    segments = np.stack([np.arange(n), (np.arange(n) + 1) % n], axis=1)  # (n, 2)
    markers = np.where(boundary.symmetry_edges, SYMMETRY_MARKER, CIRCUMFERENCE_MARKER)
    max_area = np.sqrt(3.0) / 4.0 * target_side_um**2
    # Triangle's command line takes plain decimals; 15 places suffice for any side >= 1e-4 µm.
    area_text = f"{max_area:.15f}".rstrip("0").rstrip(".")
    result = triangle.triangulate(
        {"vertices": boundary.points, "segments": segments, "segment_markers": markers[:, None]},
        f"pq{min_angle_deg:g}a{area_text}Q",
    )
    points = np.ascontiguousarray(result["vertices"], dtype=np.float64)
    tris = np.ascontiguousarray(result["triangles"], dtype=np.int64)
    seg = np.asarray(result["segments"], dtype=np.int64)
    seg_marker = np.asarray(result["segment_markers"]).ravel()
    circ = np.zeros(points.shape[0], dtype=bool)
    sym = np.zeros(points.shape[0], dtype=bool)
    circ[seg[seg_marker == CIRCUMFERENCE_MARKER].ravel()] = True
    sym[seg[seg_marker == SYMMETRY_MARKER].ravel()] = True
    # Convention: the ends of the symmetry cut are on both (outer boundary and y = 0).
    sym_nodes = np.flatnonzero(sym)
    points[sym_nodes, 1] = 0.0  # Triangle's split points on y = 0 are already exact; be sure
    mesh = PlanarMesh(
        points_um=points,
        triangles=tris,
        node_on_circumference=circ,
        node_on_symmetry_line=sym,
        source=f"{outline.source}, h = {target_side_um:g} µm",
    )
    if np.any(mesh.triangle_areas_um2() <= 0):
        raise RuntimeError(f"{mesh.source}: Triangle returned a clockwise or degenerate triangle")
    return mesh
