"""VTU output: meshio round trip, and positive volumes in VTK's own wedge order."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import meshio
import numpy as np
import pytest

from morphofold.io.vtk import VTK_WEDGE_ORDER, prism_mesh_to_meshio, read_vtu, write_vtu
from morphofold.mesh.prism_mesh import reference_jacobian_determinants
from morphofold.physics.prism import GAUSS_WEIGHTS

# vtkWedge faces (Common/DataModel/vtkWedge.cxx), each listed so that its right-hand normal
# points out of a valid VTK wedge, whose triangle (0, 1, 2) faces away from (3, 4, 5).
VTK_WEDGE_FACES = ((0, 1, 2), (3, 5, 4), (0, 3, 4, 1), (1, 4, 5, 2), (2, 5, 3, 0))


def vtk_wedge_volumes(points: np.ndarray, vtk_cells: np.ndarray) -> np.ndarray:
    """Signed volumes of wedges given in VTK node order (divergence theorem over the faces).

    Quadrilaterals are split into four triangles about their centroid, which is exact for
    planar faces. Positive for wedges that ParaView's Cell Size filter sees as positive.
    """
    X = points[vtk_cells]  # (E, 6, 3)
    vol = np.zeros(len(vtk_cells))
    for face in VTK_WEDGE_FACES:
        corners = X[:, list(face)]  # (E, k, 3)
        if len(face) == 3:
            tris = [corners]
        else:
            c = corners.mean(axis=1)
            tris = [np.stack([corners[:, i], corners[:, (i + 1) % 4], c], axis=1) for i in range(4)]
        for t in tris:
            vol += np.einsum("ei,ei->e", t[:, 0], np.cross(t[:, 1], t[:, 2])) / 6.0
    return vol


def make_tissue(nx=3, ny=2, layers=2, *, straight=False, seed=0):
    """A small layered prism mesh in morphofold order (basal CCW seen from apical), jittered.

    straight: apical nodes directly above basal ones (planar lateral faces), else tilted.
    """
    rng = np.random.default_rng(seed)
    gx, gy = np.meshgrid(np.arange(nx + 1) * 10.0, np.arange(ny + 1) * 8.0, indexing="ij")
    xy = np.column_stack([gx.ravel(), gy.ravel()])
    xy += rng.uniform(-1.5, 1.5, xy.shape)
    p = len(xy)
    tris = []
    for i in range(nx):
        for j in range(ny):
            a, b = i * (ny + 1) + j, (i + 1) * (ny + 1) + j
            c, d = b + 1, a + 1
            tris += [(a, b, c), (a, c, d)]  # counter-clockwise seen from +z
    tris = np.array(tris)
    thickness = 6.0 + rng.uniform(0.0, 3.0, p)
    layers_xyz = []
    for k in range(layers + 1):
        shift = 0.0 if (straight or k == 0) else rng.uniform(-1.0, 1.0, (p, 2))
        layers_xyz.append(np.column_stack([xy + shift, thickness * k / layers]))
    positions = np.concatenate(layers_xyz)
    elements = np.concatenate(
        [np.column_stack([tris + k * p, tris + (k + 1) * p]) for k in range(layers)]
    )
    assert np.all(reference_jacobian_determinants(positions, elements) > 0)
    return positions, elements


def morphofold_volumes(positions, elements):
    return reference_jacobian_determinants(positions, elements) @ GAUSS_WEIGHTS


def sample_data(positions, elements, seed=1):
    rng = np.random.default_rng(seed)
    n, e = len(positions), len(elements)
    point_data = {
        "displacement_um": rng.normal(size=(n, 3)),
        "node_surface": rng.integers(0, 3, n).astype(np.int8),
        "on_circumference": rng.integers(0, 2, n).astype(bool),
    }
    cell_data = {
        "layer": rng.integers(0, 3, e),
        "growth_rate_per_s": rng.normal(size=e) * 1e-5,
        "Fg": rng.normal(size=(e, 3, 3)),
    }
    return point_data, cell_data


def raw_vtu_cells(path):
    """Points, connectivity and cell types exactly as stored in an ASCII VTU file."""
    piece = ET.parse(path).getroot().find("UnstructuredGrid/Piece")
    points = np.array(piece.find("Points/DataArray").text.split(), dtype=float).reshape(-1, 3)
    arrays = {da.get("Name"): da for da in piece.find("Cells")}
    conn = np.array(arrays["connectivity"].text.split(), dtype=np.int64)
    offsets = np.array(arrays["offsets"].text.split(), dtype=np.int64)
    types = np.array(arrays["types"].text.split(), dtype=np.int64)
    return points, conn, offsets, types


def test_meshio_mesh_has_one_wedge_block_in_morphofold_order():
    pos, el = make_tissue()
    pd, cd = sample_data(pos, el)
    mesh = prism_mesh_to_meshio(pos, el, pd, cd)
    assert [b.type for b in mesh.cells] == ["wedge"]
    np.testing.assert_array_equal(mesh.cells[0].data, el)
    assert mesh.point_data["on_circumference"].dtype == np.uint8
    assert mesh.cell_data["Fg"][0].shape == (len(el), 9)


def test_vtu_round_trip_points_connectivity_and_data_are_equal(tmp_path):
    pos, el = make_tissue()
    pd, cd = sample_data(pos, el)
    path = write_vtu(tmp_path / "frame.vtu", pos, el, pd, cd)
    # Through meshio itself ...
    mesh = meshio.read(path)
    np.testing.assert_array_equal(mesh.points, pos)
    assert [b.type for b in mesh.cells] == ["wedge"]
    np.testing.assert_array_equal(mesh.cells[0].data, el)
    # ... and through read_vtu: binary VTU is bit-exact.
    p2, e2, pd2, cd2 = read_vtu(path)
    assert p2.dtype == np.float64 and np.array_equal(p2, pos)
    np.testing.assert_array_equal(e2, el)
    assert set(pd2) == set(pd) and set(cd2) == set(cd)
    np.testing.assert_array_equal(pd2["displacement_um"], pd["displacement_um"])
    np.testing.assert_array_equal(pd2["node_surface"], pd["node_surface"])
    np.testing.assert_array_equal(pd2["on_circumference"], pd["on_circumference"].astype(np.uint8))
    np.testing.assert_array_equal(cd2["layer"], cd["layer"])
    np.testing.assert_array_equal(cd2["growth_rate_per_s"], cd["growth_rate_per_s"])
    np.testing.assert_array_equal(cd2["Fg"], cd["Fg"].reshape(-1, 9))


@pytest.mark.parametrize("straight", [True, False])
def test_vtu_stores_vtk_wedge_order_with_positive_volumes(tmp_path, straight):
    pos, el = make_tissue(straight=straight)
    path = write_vtu(tmp_path / "frame.vtu", pos, el, binary=False)
    points, conn, offsets, types = raw_vtu_cells(path)
    assert np.all(types == 13)  # VTK_WEDGE
    np.testing.assert_array_equal(offsets, 6 * np.arange(1, len(el) + 1))
    vtk_cells = conn.reshape(-1, 6)
    # What meshio writes is our order permuted [0, 2, 1, 3, 5, 4] ...
    np.testing.assert_array_equal(vtk_cells, el[:, VTK_WEDGE_ORDER])
    # ... and VTK's volume formula gives positive volumes for it, equal to morphofold's own
    # (exact when lateral faces are planar, i.e. straight extrusion).
    vol_vtk = vtk_wedge_volumes(points, vtk_cells)
    vol_ours = morphofold_volumes(pos, el)
    assert np.all(vol_vtk > 0)
    rtol = 1e-9 if straight else 2e-2
    np.testing.assert_allclose(vol_vtk, vol_ours, rtol=rtol)
    # The formula does see orientation: our unpermuted order reads as inverted in VTK.
    assert np.all(vtk_wedge_volumes(points, el) < 0)


def test_vtu_binary_write_uses_the_same_permutation(tmp_path):
    pos, el = make_tissue()
    ascii_path = write_vtu(tmp_path / "a.vtu", pos, el, binary=False)
    binary_path = write_vtu(tmp_path / "b.vtu", pos, el)
    # meshio's reader undoes the permutation it applied; both must come back in our order.
    np.testing.assert_array_equal(meshio.read(ascii_path).cells[0].data, el)
    np.testing.assert_array_equal(meshio.read(binary_path).cells[0].data, el)
    assert 'format="binary"' in binary_path.read_text()


def test_write_vtu_rejects_bad_shapes_and_keeps_old_file(tmp_path):
    pos, el = make_tissue()
    path = write_vtu(tmp_path / "frame.vtu", pos, el)
    before = path.read_bytes()
    with pytest.raises(ValueError, match="node data 'u' must have"):
        write_vtu(path, pos, el, point_data={"u": np.zeros(len(pos) - 1)})
    with pytest.raises(ValueError, match="element data 'k' must have"):
        write_vtu(path, pos, el, cell_data={"k": np.zeros(len(el) + 1)})
    with pytest.raises(ValueError, match="out of range"):
        write_vtu(path, pos, el + len(pos))
    with pytest.raises(ValueError, match=r"\(num_elements, 6\)"):
        write_vtu(path, pos, el[:, :5])
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["frame.vtu"]
