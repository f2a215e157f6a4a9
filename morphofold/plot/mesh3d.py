"""The tissue as pyvista geometry: the prism grid, its boundary faces, the mirror image of a
half mesh and the material section along the AP midline (lengths in µm)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from morphofold.io.vtk import installed_vtk_wedge_order
from morphofold.mesh.prism_mesh import PrismMesh
from morphofold.plot.common import is_half_mesh, midline_y_um

__all__ = ["BoundaryFaces", "boundary_faces", "midline_cut", "mirrored", "polydata", "prism_grid"]


def prism_grid(mesh: PrismMesh, positions_um: np.ndarray | None = None,
               cell_data: Mapping[str, np.ndarray] | None = None):
    """A ``pyvista.UnstructuredGrid`` of VTK wedges for ``mesh`` at ``positions_um``.

    The connectivity is permuted with :func:`morphofold.io.vtk.installed_vtk_wedge_order` (the
    one place that knows VTK's wedge orders: VTK 9.7 changed it), so VTK's cell volumes are
    positive for positive prisms. The grid carries cell data ``layer``, ``compartment`` and any
    ``cell_data`` arrays given.
    """
    import pyvista as pv

    positions = mesh.positions_um if positions_um is None else np.asarray(positions_um, dtype=float)
    cells = mesh.elements[:, installed_vtk_wedge_order()]  # (E, 6) VTK node order
    grid = pv.UnstructuredGrid({pv.CellType.WEDGE: cells.astype(np.int64)}, np.asarray(positions, float))
    grid.cell_data["layer"] = mesh.element_layer.astype(np.int32)
    grid.cell_data["compartment"] = mesh.element_compartment.astype(np.int32)
    for name, values in (cell_data or {}).items():
        grid.cell_data[name] = np.asarray(values).reshape(mesh.num_elements, -1).squeeze()
    return grid


@dataclass(frozen=True)
class BoundaryFaces:
    """Boundary faces of the prism mesh, on the original node indices (computed once)."""

    apical: np.ndarray  # (A, 3) outward (+z) apical triangles
    apical_element: np.ndarray  # (A,)
    basal: np.ndarray  # (B, 3) outward (-z) basal triangles
    basal_element: np.ndarray  # (B,)
    lateral: np.ndarray  # (L, 4) outward side quads on the outline
    lateral_element: np.ndarray  # (L,)
    cut: np.ndarray  # (C, 4) side quads on the symmetry plane y = 0 (empty for a whole mesh)
    cut_element: np.ndarray  # (C,)


def boundary_faces(mesh: PrismMesh) -> BoundaryFaces:
    el = mesh.elements
    ap = np.flatnonzero(mesh.element_has_exposed_apical_face)
    ba = np.flatnonzero(mesh.element_has_exposed_basal_face)
    # side quads (a, b, b+3, a+3): outward for a counter-clockwise base (normal (b - a) x z)
    quads = np.concatenate([el[:, [a, b, b + 3, a + 3]] for a, b in ((0, 1), (1, 2), (2, 0))])  # (3E, 4)
    owner = np.tile(np.arange(mesh.num_elements), 3)
    _, inverse, count = np.unique(np.sort(quads, axis=1), axis=0, return_inverse=True, return_counts=True)
    boundary = count[inverse.ravel()] == 1
    on_cut = np.all(mesh.node_on_symmetry_line[quads], axis=1) & boundary
    side = boundary & ~on_cut
    return BoundaryFaces(el[ap, 3:], ap, el[ba][:, [0, 2, 1]], ba, quads[side], owner[side], quads[on_cut], owner[on_cut])


def polydata(points: np.ndarray, faces: Sequence[np.ndarray]):
    """PolyData of ``points`` with the given face blocks ((k, 3) triangles, (k, 4) quads)."""
    import pyvista as pv

    flat = [np.column_stack([np.full(len(f), f.shape[1]), f]).ravel() for f in faces if len(f)]
    return pv.PolyData(points, np.concatenate(flat) if flat else np.zeros(0, np.int64))


def mirrored(points: np.ndarray, blocks: list[np.ndarray]) -> tuple[np.ndarray, list[np.ndarray]]:
    """Points with their mirror image about y = 0 appended, and each face block twice (the
    copy reversed, so that its normals still point outwards)."""
    n = points.shape[0]
    pts = np.concatenate([points, points * np.array([1.0, -1.0, 1.0])])
    return pts, [np.concatenate([b, b[:, ::-1] + n]) for b in blocks]


def midline_cut(mesh: PrismMesh, positions_um: np.ndarray | None = None, *, faces: BoundaryFaces | None = None):
    """The tissue on the kept side of the AP midline, cut open there: ``(surface, on_cut, layer)``.

    ``surface`` is a ``pyvista.PolyData`` of the boundary of the tissue with reference
    y >= the cut (y = 0 for a half mesh, the middle of the reference y range otherwise) at
    ``positions_um``; ``on_cut`` (F,) marks its faces on the cut, ``layer`` (F,) the layer of
    the element each face belongs to. The cut is a *material* section, as in
    :func:`morphofold.plot.tissue.midline_profile`: the reference grid is clipped, the current
    positions travel along as point data (interpolated linearly on the cut edges) and the
    pieces are moved there.
    """
    positions = mesh.positions_um if positions_um is None else np.asarray(positions_um, dtype=float)
    if is_half_mesh(mesh):
        f = faces or boundary_faces(mesh)
        blocks = [(f.cut, f.cut_element, True), (f.apical, f.apical_element, False),
                  (f.basal, f.basal_element, False), (f.lateral, f.lateral_element, False)]
        blocks = [b for b in blocks if len(b[0])]
        poly = polydata(positions, [b[0] for b in blocks])  # faces kept in this order
        owner = np.concatenate([b[1] for b in blocks])
        on_cut = np.concatenate([np.full(len(b[0]), b[2]) for b in blocks])
        return poly, on_cut, mesh.element_layer[owner]
    y_cut = midline_y_um(mesh)
    grid = prism_grid(mesh)
    grid.point_data["current"] = positions
    piece = grid.clip(normal=(0.0, -1.0, 0.0), origin=(0.0, y_cut, 0.0), invert=True)
    poly = piece.extract_surface(algorithm=None)
    span = float(np.ptp(mesh.positions_um[:, 1])) + 1.0
    on_cut = np.abs(np.asarray(poly.cell_centers().points)[:, 1] - y_cut) < 1e-9 * span
    poly.points = np.asarray(poly.point_data["current"])
    return poly, on_cut, np.asarray(poly.cell_data["layer"])
