"""Prism meshes as meshio meshes and VTU files for ParaView.

Node order. morphofold's prism (``morphofold.mesh.prism_mesh``) has nodes 0-2 on the basal triangle,
counter-clockwise seen from the apical side, and nodes 3-5 above them. That is exactly meshio's
``"wedge"`` order, which meshio takes from gmsh's prism (nodes 0-2 at parametric zeta = -1 at
(0,0), (1,0), (0,1), nodes 3-5 above them), so the connectivity goes into meshio unchanged.

VTK's linear wedge (``VTK_WEDGE`` = 13) wants the opposite turn: the right-hand normal of its
triangle (0, 1, 2) points *away* from triangle (3, 4, 5). meshio's VTU/VTK writers apply the
permutation :data:`VTK_WEDGE_ORDER` = [0, 2, 1, 3, 5, 4] on write and undo it on read
(nschloe/meshio#863; morphofold requires meshio >= 5.3), so ParaView's Cell Size filter gives
positive volumes for positive morphofold prisms (``tests/unit/test_io_vtk.py`` checks this on the
raw VTU connectivity with VTK's face orientation).

Formats that meshio does *not* permute (XDMF: ParaView's XDMF reader copies wedge connectivity
verbatim into VTK_WEDGE) must be given ``elements[:, VTK_WEDGE_ORDER]``: see
``morphofold.io.series.export_xdmf``.

VTK itself changed: VTK 9.7 (and the ParaView built on it) numbers its linear wedge like gmsh
and morphofold (its ``vtkWedge`` face 0 is (0, 2, 1), outward for a triangle (0, 1, 2) that
turns towards (3, 4, 5); Kitware's VTK merge request 12988, 2026). In memory, pyvista grids
for the pictures therefore take the order the *installed* VTK wants,
:func:`installed_vtk_wedge_order`, found by asking VTK; VTU files keep meshio's permutation.

All lengths are in micrometres (µm).
"""

from __future__ import annotations

import os
from pathlib import Path

import meshio
import numpy as np

from morphofold.io.atomic import atomic_path

__all__ = [
    "VTK_WEDGE_ORDER",
    "installed_vtk_wedge_order",
    "prism_mesh_to_meshio",
    "write_vtu",
    "read_vtu",
]

#: Permutation from morphofold / meshio / gmsh wedge order to VTK_WEDGE order (its own inverse).
VTK_WEDGE_ORDER = np.array([0, 2, 1, 3, 5, 4], dtype=np.intp)
_SAME_ORDER = np.arange(6, dtype=np.intp)


def installed_vtk_wedge_order() -> np.ndarray:
    """The permutation from morphofold's prism order to the linear-wedge order of the VTK that
    is installed: the identity for VTK >= 9.7's wedge (face 0 listed as (0, 2, 1)),
    :data:`VTK_WEDGE_ORDER` for the older one (face 0 listed as (0, 1, 2)). Needs ``vtk``."""
    from vtkmodules.vtkCommonDataModel import vtkWedge

    wedge = vtkWedge()
    for i in range(6):
        wedge.GetPointIds().SetId(i, i)
    face = wedge.GetFace(0)
    base = [face.GetPointId(k) for k in range(face.GetNumberOfPoints())]
    return _SAME_ORDER.copy() if base == [0, 2, 1] else VTK_WEDGE_ORDER.copy()


def _as_vtk_array(name: str, data: np.ndarray, rows: int, what: str) -> np.ndarray:
    """Check the leading size and give the array a dtype and rank VTU/XDMF can hold."""
    arr = np.asarray(data)
    if arr.ndim == 0 or arr.shape[0] != rows:
        raise ValueError(
            f"{what} {name!r} must have {rows} rows (one per {what.split()[0]}), "
            f"got shape {arr.shape}"
        )
    if arr.dtype == np.bool_:
        # VTU has no boolean arrays; 0/1 bytes are what ParaView thresholds on.
        arr = arr.astype(np.uint8)
    if arr.dtype.kind not in "iuf":
        raise ValueError(f"{what} {name!r}: dtype {arr.dtype} cannot go into VTK (numbers only)")
    if arr.ndim > 2:
        # VTU arrays are (rows, components): (E, 3, 3) tensors become 9 components, row-major,
        # which ParaView shows as a tensor (XX, XY, XZ, YX, ...).
        arr = arr.reshape(rows, -1)
    return np.ascontiguousarray(arr)


def prism_mesh_to_meshio(
    positions_um: np.ndarray,
    elements: np.ndarray,
    point_data: dict[str, np.ndarray] | None = None,
    cell_data: dict[str, np.ndarray] | None = None,
) -> meshio.Mesh:
    """A meshio mesh with one ``"wedge"`` cell block.

    Parameters
    ----------
    positions_um:
        (N, 3) float node positions in µm.
    elements:
        (E, 6) int node indices in morphofold's prism order (= meshio's wedge order, no
        permutation needed; see the module docstring).
    point_data:
        Arrays with N rows, one per node: (N,) scalars, (N, k) vectors, (N, 3, 3) tensors
        (stored as 9 components). Booleans are stored as uint8.
    cell_data:
        Arrays with E rows, one per element, same rules.

    Returns
    -------
    meshio.Mesh
        Points as float64, cells ``[CellBlock("wedge", elements)]``, cell data as meshio's
        one-list-entry-per-block dictionaries.
    """
    points = np.asarray(positions_um, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"positions_um must be (num_nodes, 3), got shape {points.shape}")
    cells = np.asarray(elements)
    if cells.ndim != 2 or cells.shape[1] != 6 or cells.dtype.kind not in "iu":
        raise ValueError(
            f"elements must be (num_elements, 6) integers, got {cells.dtype} {cells.shape}"
        )
    if cells.size and (cells.min() < 0 or cells.max() >= points.shape[0]):
        raise ValueError(f"element node index out of range 0..{points.shape[0] - 1}")
    n, e = points.shape[0], cells.shape[0]
    pdata = {k: _as_vtk_array(k, v, n, "node data") for k, v in (point_data or {}).items()}
    cdata = {k: [_as_vtk_array(k, v, e, "element data")] for k, v in (cell_data or {}).items()}
    return meshio.Mesh(
        points,
        [meshio.CellBlock("wedge", cells.astype(np.int64, copy=False))],
        point_data=pdata,
        cell_data=cdata,
    )


def write_vtu(
    path: str | os.PathLike[str],
    positions_um: np.ndarray,
    elements: np.ndarray,
    point_data: dict[str, np.ndarray] | None = None,
    cell_data: dict[str, np.ndarray] | None = None,
    *,
    binary: bool = True,
) -> Path:
    """Write a prism mesh as a VTU file, atomically (see ``morphofold.io.atomic.atomic_path``).

    Parameters
    ----------
    path:
        Target ``.vtu`` file; its folder must exist.
    positions_um, elements, point_data, cell_data:
        As for :func:`prism_mesh_to_meshio`.
    binary:
        zlib-compressed base64 arrays (default; bit-exact floats) or ASCII (11 significant
        digits, for reading by eye).

    Returns
    -------
    Path
        ``Path(path)``.
    """
    mesh = prism_mesh_to_meshio(positions_um, elements, point_data, cell_data)
    with atomic_path(path) as tmp:
        if binary:
            meshio.write(tmp, mesh, file_format="vtu", binary=True, compression="zlib")
        else:
            meshio.write(tmp, mesh, file_format="vtu", binary=False)
    return Path(path)


def read_vtu(
    path: str | os.PathLike[str],
) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Read a VTU file written by :func:`write_vtu`.

    Returns
    -------
    positions_um:
        (N, 3) float64.
    elements:
        (E, 6) int64 in morphofold order (meshio undoes the VTK permutation on read).
    point_data, cell_data:
        Name -> array (tensors come back as 9 components; booleans as uint8).
    """
    mesh = meshio.read(path, file_format="vtu")
    blocks = [b for b in mesh.cells if b.type == "wedge"]
    if len(blocks) != 1 or len(mesh.cells) != 1:
        kinds = ", ".join(b.type for b in mesh.cells) or "none"
        raise ValueError(f"{path}: expected one block of wedge cells, found: {kinds}")
    cell_data = {name: arrays[0] for name, arrays in mesh.cell_data.items()}
    return np.asarray(mesh.points), np.asarray(blocks[0].data), dict(mesh.point_data), cell_data
