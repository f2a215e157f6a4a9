"""Cell volumes of written frames as VTK itself computes them (issue 23, item 3).

VTK 9.7 numbers its wedge like gmsh and morphofold; VTK <= 9.6 (every released ParaView, 5.11
to 6.1) the mirror image. A frame is written for one of them (MORPHOFOLD_VTK_WEDGE_ORDER) and
read back with VTK's own XML reader (pyvista.read); vtkCellSizeFilter's volume
(compute_cell_sizes) and vtkMeshQuality's scaled Jacobian must be positive for the convention
of the VTK installed here, and equal morphofold's own prism volumes."""

from __future__ import annotations

import numpy as np
import pytest

from morphofold.io.series import SeriesWriter, export_xdmf
from morphofold.io.vtk import (
    VTK_WEDGE_ORDER,
    WEDGE_ORDER_ENV,
    WEDGE_ORDER_FIELD,
    file_wedge_order,
    installed_vtk_wedge_order,
    read_vtu,
)
from tests.unit.test_io_vtk import make_tissue, morphofold_volumes


def _vtk_major_minor() -> tuple[int, int]:
    import vtk

    major, minor = vtk.vtkVersion.GetVTKVersion().split(".")[:2]
    return int(major), int(minor)


def _installed_convention() -> str:
    return "vtk9.7" if _vtk_major_minor() >= (9, 7) else "vtk9.6"


def _frame(tmp_path, monkeypatch, choice: str | None):
    if choice is None:
        monkeypatch.delenv(WEDGE_ORDER_ENV, raising=False)
    else:
        monkeypatch.setenv(WEDGE_ORDER_ENV, choice)
    pos, el = make_tissue(nx=4, ny=3, layers=3)
    # a deformed frame: bent and sheared, every prism still positive
    x = pos.copy()
    x[:, 2] += 0.02 * (pos[:, 0] - 20.0) ** 2 + 0.1 * pos[:, 1]
    x[:, 0] += 0.15 * pos[:, 2]
    assert np.all(morphofold_volumes(x, el) > 0)
    out = tmp_path / (choice or "default")
    out.mkdir()
    with SeriesWriter(out, resume=False) as series:
        frame = series.write_frame(0.0, x, el)
    return out, out / frame.file, x, el


def _vtk_volumes_and_jacobians(path):
    import pyvista as pv

    grid = pv.read(path)  # VTK's vtkXMLUnstructuredGridReader
    assert np.all(np.asarray(grid.celltypes) == pv.CellType.WEDGE)
    volume = np.asarray(grid.compute_cell_sizes(length=False, area=False, volume=True).cell_data["Volume"])
    quality = grid.cell_quality("scaled_jacobian") if hasattr(grid, "cell_quality") else \
        grid.compute_cell_quality("scaled_jacobian")
    name = "scaled_jacobian" if "scaled_jacobian" in quality.cell_data else "CellQuality"
    return volume, np.asarray(quality.cell_data[name]), grid


@pytest.mark.parametrize("choice", ["installed", None, "vtk9.6", "vtk9.7"])
def test_vtk_cell_volumes_of_a_written_frame(tmp_path, monkeypatch, choice):
    _, path, x, el = _frame(tmp_path, monkeypatch, choice)
    volume, jacobian, grid = _vtk_volumes_and_jacobians(path)
    expected = morphofold_volumes(x, el)
    written_for = {"installed": _installed_convention(), None: "vtk9.6"}.get(choice, choice)
    # positive where the file's convention is the installed VTK's, the mirror image otherwise
    sign = 1.0 if written_for == _installed_convention() else -1.0
    np.testing.assert_allclose(volume, sign * expected, rtol=1e-9)
    assert np.all(sign * jacobian > 0)
    # the file says how it was written, and morphofold reads its own order back from either
    np.testing.assert_array_equal(np.asarray(grid.field_data[WEDGE_ORDER_FIELD]), file_wedge_order(written_for))
    positions, elements, _, _ = read_vtu(path)
    np.testing.assert_array_equal(elements, el)
    np.testing.assert_array_equal(positions, x)


def test_the_default_is_the_order_of_released_paraview(monkeypatch):
    monkeypatch.delenv(WEDGE_ORDER_ENV, raising=False)
    np.testing.assert_array_equal(file_wedge_order(), VTK_WEDGE_ORDER)  # ParaView 5.11-6.1 (VTK <= 9.6)
    monkeypatch.setenv(WEDGE_ORDER_ENV, "installed")
    np.testing.assert_array_equal(file_wedge_order(), installed_vtk_wedge_order())
    monkeypatch.setenv(WEDGE_ORDER_ENV, "paraview")
    with pytest.raises(ValueError, match=f"{WEDGE_ORDER_ENV}='paraview': must be one of vtk9.6"):
        file_wedge_order()


def test_an_old_frame_without_the_field_reads_as_vtk96(tmp_path, monkeypatch):
    """Frames written before the field existed are VTK <= 9.6's order (meshio's permutation)."""
    import meshio

    pos, el = make_tissue()
    meshio.write(tmp_path / "old.vtu", meshio.Mesh(pos, [("wedge", el)]), file_format="vtu")
    np.testing.assert_array_equal(read_vtu(tmp_path / "old.vtu")[1], el)


def test_xdmf_topology_is_written_in_the_chosen_order(tmp_path, monkeypatch):
    import meshio

    out, _, _, el = _frame(tmp_path, monkeypatch, "vtk9.7")
    export_xdmf(out)
    with meshio.xdmf.TimeSeriesReader(out / "series.xdmf") as reader:
        _, cells = reader.read_points_cells()
    np.testing.assert_array_equal(cells[0].data, el[:, file_wedge_order("vtk9.7")])
