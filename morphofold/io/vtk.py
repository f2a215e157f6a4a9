"""Prism meshes as meshio meshes and VTU files for ParaView.

Node order. morphofold's prism (``morphofold.mesh.prism_mesh``) has nodes 0-2 on the basal triangle,
counter-clockwise seen from the apical side, and nodes 3-5 above them. That is exactly meshio's
``"wedge"`` order, which meshio takes from gmsh's prism (nodes 0-2 at parametric zeta = -1 at
(0,0), (1,0), (0,1), nodes 3-5 above them), so the connectivity goes into meshio unchanged.

VTK's linear wedge (``VTK_WEDGE`` = 13) changed its node order in VTK 9.7.0 (Kitware's merge
request 12988, March 2026): up to VTK 9.6 its triangle (0, 1, 2) turns *away* from (3, 4, 5) (the
order of the old VTK documentation), from 9.7 on it turns towards it, as in gmsh, DOLFINx and
morphofold. The two orders are mirror images, so no connectivity is positive in both, and VTK
reads no flag or file version that would tell them apart (its XML and XDMF readers were not
changed; checked on VTK's repository). Files are therefore written for one convention, chosen by
the environment variable ``MORPHOFOLD_VTK_WEDGE_ORDER`` (:func:`file_wedge_order`):

``vtk9.6`` (default)
    The order of every released ParaView: 5.11 (VTK 9.2), 5.12 (9.3), 5.13 (9.3/9.4), 6.0 (9.5)
    and 6.1 (9.6), checked on the VTK commit each ParaView tag pins. meshio's VTU writer applies
    :data:`VTK_WEDGE_ORDER` = [0, 2, 1, 3, 5, 4] on write and undoes it on read
    (nschloe/meshio#863; morphofold requires meshio >= 5.3).
``vtk9.7``
    VTK >= 9.7 (the ``vtk`` wheel that pip installs beside pyvista, 9.7.x; ParaView built from
    its master branch after March 2026): morphofold's own order.
``installed``
    Whichever the ``vtk`` installed here uses (:func:`installed_vtk_wedge_order`).

Each VTU records the permutation it was written with as the field data array
``wedge_node_order`` (file connectivity = morphofold connectivity ``[:, wedge_node_order]``), so
:func:`read_vtu` returns morphofold's order for either (a file without it is ``vtk9.6``). The
pictures (``morphofold.plot.views3d``) build their grids in memory with the installed VTK's
order.

Formats that meshio does *not* permute (XDMF: ParaView's XDMF reader copies wedge connectivity
verbatim into VTK_WEDGE) are written as ``elements[:, file_wedge_order()]``: see
``morphofold.io.series.export_xdmf``.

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
    "WEDGE_ORDER_ENV",
    "WEDGE_ORDERS",
    "WEDGE_ORDER_FIELD",
    "file_wedge_order",
    "installed_vtk_wedge_order",
    "prism_mesh_to_meshio",
    "write_vtu",
    "read_vtu",
]

#: Permutation from morphofold / meshio / gmsh wedge order to VTK_WEDGE order (its own inverse).
VTK_WEDGE_ORDER = np.array([0, 2, 1, 3, 5, 4], dtype=np.intp)
_SAME_ORDER = np.arange(6, dtype=np.intp)

#: Environment variable choosing the wedge order of written files (see the module docstring).
WEDGE_ORDER_ENV = "MORPHOFOLD_VTK_WEDGE_ORDER"
#: Convention name -> permutation from morphofold's prism order to the file's wedge order.
WEDGE_ORDERS = {"vtk9.6": VTK_WEDGE_ORDER, "vtk9.7": _SAME_ORDER}
#: Name of the VTU field data array recording the permutation a file was written with.
WEDGE_ORDER_FIELD = "wedge_node_order"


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


def file_wedge_order(choice: str | None = None) -> np.ndarray:
    """The permutation from morphofold's prism order to the wedge order files are written in:
    ``choice`` (``"vtk9.6"``, ``"vtk9.7"`` or ``"installed"``), else ``$MORPHOFOLD_VTK_WEDGE_ORDER``,
    else ``"vtk9.6"`` (every released ParaView, 5.11 to 6.1). ValueError for another value."""
    named = choice if choice is not None else os.environ.get(WEDGE_ORDER_ENV, "").strip() or "vtk9.6"
    if named == "installed":
        return installed_vtk_wedge_order()
    if named not in WEDGE_ORDERS:
        source = "wedge order" if choice is not None else WEDGE_ORDER_ENV
        raise ValueError(f"{source}={named!r}: must be one of vtk9.6 (ParaView 5.11-6.1), vtk9.7 (VTK >= 9.7), installed")
    return WEDGE_ORDERS[named].copy()


def _add_wedge_order_field(path: Path, order: np.ndarray) -> None:
    # meshio 5.3's VTU writer writes no FieldData; the one small array goes in by hand, as the
    # first child of <UnstructuredGrid> (where VTK's reader looks for it).
    text = path.read_text(encoding="utf-8")
    tag = "<UnstructuredGrid>"
    at = text.index(tag) + len(tag)
    values = " ".join(str(int(i)) for i in order)
    field = (f'\n<FieldData>\n<DataArray type="Int32" Name="{WEDGE_ORDER_FIELD}" NumberOfTuples="6" '
             f'format="ascii">\n{values}\n</DataArray>\n</FieldData>')
    path.write_text(text[:at] + field + text[at:], encoding="utf-8")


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
    wedge_order: np.ndarray | None = None,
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
    wedge_order:
        Permutation from morphofold's order to the file's wedge order; None:
        :func:`file_wedge_order` (``$MORPHOFOLD_VTK_WEDGE_ORDER``, default ParaView 5.11-6.1's).
        Recorded in the file as field data ``wedge_node_order``.

    Returns
    -------
    Path
        ``Path(path)``.
    """
    order = file_wedge_order() if wedge_order is None else np.asarray(wedge_order, dtype=np.intp)
    if sorted(order.tolist()) != list(range(6)):
        raise ValueError(f"wedge_order must be a permutation of 0..5, got {order.tolist()}")
    mesh = prism_mesh_to_meshio(positions_um, elements, point_data, cell_data)
    # meshio permutes wedges by VTK_WEDGE_ORDER (its own inverse) on write: hand it the
    # connectivity that this permutation turns into elements[:, order].
    mesh.cells[0] = meshio.CellBlock("wedge", mesh.cells[0].data[:, order][:, VTK_WEDGE_ORDER])
    with atomic_path(path) as tmp:
        if binary:
            meshio.write(tmp, mesh, file_format="vtu", binary=True, compression="zlib")
        else:
            meshio.write(tmp, mesh, file_format="vtu", binary=False)
        _add_wedge_order_field(Path(tmp), order)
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
        (E, 6) int64 in morphofold order, whichever wedge order the file was written in (its
        ``wedge_node_order`` field data; none: VTK <= 9.6's).
    point_data, cell_data:
        Name -> array (tensors come back as 9 components; booleans as uint8).
    """
    mesh = meshio.read(path, file_format="vtu")
    blocks = [b for b in mesh.cells if b.type == "wedge"]
    if len(blocks) != 1 or len(mesh.cells) != 1:
        kinds = ", ".join(b.type for b in mesh.cells) or "none"
        raise ValueError(f"{path}: expected one block of wedge cells, found: {kinds}")
    cell_data = {name: arrays[0] for name, arrays in mesh.cell_data.items()}
    order = np.asarray(mesh.field_data.get(WEDGE_ORDER_FIELD, VTK_WEDGE_ORDER), dtype=np.intp).ravel()
    if sorted(order.tolist()) != list(range(6)):
        raise ValueError(f"{path}: field data {WEDGE_ORDER_FIELD} is not a permutation of 0..5: {order.tolist()}")
    in_file = np.asarray(blocks[0].data)[:, VTK_WEDGE_ORDER]  # meshio's un-permutation undone
    elements = np.empty_like(in_file)
    elements[:, order] = in_file  # in_file = elements[:, order]
    return np.asarray(mesh.points), elements, dict(mesh.point_data), cell_data
