"""TissueFolding .mesh reader: the shipped meshes, tag conventions and malformed files."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from morphofold.mesh import (
    ElementPlacement,
    InvertedElementError,
    MeshInputError,
    MeshInputWarning,
    NodeSurface,
    read_tissuefolding_mesh,
    reference_jacobian_determinants,
)
from morphofold.physics.prism import GAUSS_WEIGHTS


def _mesh(tf_data, name, **kw):
    return read_tissuefolding_mesh(tf_data / "meshes" / f"{name}.mesh", **kw)


# --- shipped meshes ------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("name", "nodes", "elements", "placement_basal_apical_middle", "symmetric"),
    [
        # SinglePrism: nodes 0-2 and 4-5 basal, node 3 apical -> one element spanning (middle)
        ("SinglePrism", 6, 1, (0, 0, 1), False),
        # Wind48hrSymY_02: one row, basal z = 0 and apical z = 12.5 nodes -> all middle
        ("Wind48hrSymY_02", 40, 22, (0, 0, 22), True),
        ("Exp48hr-noPeri_04", 198, 204, (102, 102, 0), True),
        ("Exp48hr-noPeri_06", 652, 810, (270, 270, 270), True),
        ("Exp48hr-noPeri_08", 3576, 5440, (1088, 1088, 3264), True),
    ],
)
def test_shipped_meshes_load_with_counts(tf_data, name, nodes, elements, placement_basal_apical_middle, symmetric):
    mesh = _mesh(tf_data, name, symmetric_y=symmetric)
    assert (mesh.num_nodes, mesh.num_elements) == (nodes, elements)
    pl = mesh.element_placement
    counts = tuple(int((pl == p).sum()) for p in (ElementPlacement.BASAL, ElementPlacement.APICAL, ElementPlacement.MIDDLE))
    assert counts == placement_basal_apical_middle
    assert mesh.layer_names == ("basal", "middle", "apical")
    assert tuple(np.bincount(mesh.element_layer, minlength=3)) == (counts[0], counts[2], counts[1])
    det = reference_jacobian_determinants(mesh.positions_um, mesh.elements)
    assert det.min() > 0


def test_two_prisms_reference_mismatch_is_reported_and_can_be_accepted(tf_data):
    # TwoPrisms.mesh line 12 (element 1) lists node 2 in slot 1, but its reference coordinates
    # there, and its apical node 4 above, are those of node 1.
    path = tf_data / "meshes" / "TwoPrisms.mesh"
    with pytest.raises(MeshInputError, match=r"TwoPrisms.mesh:12: 1 element node\(s\)") as err:
        read_tissuefolding_mesh(path)
    assert "element 1 slot 1 (node 2) has reference (-32.2792, 4.81942, 0)" in str(err.value)
    with pytest.warns(MeshInputWarning, match="TwoPrisms.mesh:12"):
        mesh = read_tissuefolding_mesh(path, on_reference_mismatch="warn")
    assert (mesh.num_nodes, mesh.num_elements) == (8, 2)
    # nodes 0-2 and 6 basal, 3-5 and 7 apical: both elements span the thickness
    assert np.all(mesh.element_placement == ElementPlacement.MIDDLE)
    assert (mesh.node_surface == NodeSurface.BASAL).sum() == 4


def test_single_prism_tags_and_volume(tf_data):
    mesh = _mesh(tf_data, "SinglePrism")
    np.testing.assert_array_equal(mesh.node_surface, [0, 0, 0, 1, 0, 0])
    assert mesh.node_on_circumference.all() and not mesh.node_on_symmetry_line.any()
    np.testing.assert_array_equal(mesh.node_columns, [[0, 3], [1, 4], [2, 5]])
    det = reference_jacobian_determinants(mesh.positions_um, mesh.elements)
    # right triangle of legs 100 and 100, height 100
    assert float((det @ GAUSS_WEIGHTS).sum()) == pytest.approx(0.5 * 100 * 100 * 100, rel=1e-14)


@pytest.mark.parametrize(
    ("name", "levels", "columns", "file_circumference_columns", "symmetry_columns"),
    [
        ("Wind48hrSymY_02", 2, 20, 16, 8),
        ("Exp48hr-noPeri_04", 3, 66, 28, 13),
        ("Exp48hr-noPeri_06", 4, 163, 54, 24),
        ("Exp48hr-noPeri_08", 6, 596, 102, 45),
    ],
)
def test_half_meshes_columns_symmetry_and_circumference(
    tf_data, name, levels, columns, file_circumference_columns, symmetry_columns
):
    raw = _mesh(tf_data, name)
    mesh = _mesh(tf_data, name, symmetric_y=True)
    # columns: every node in one, same xy, basal first, z increasing
    cols = mesh.node_columns
    assert cols.shape == (columns, levels) and np.all(cols >= 0)
    assert np.array_equal(np.sort(cols.ravel()), np.arange(mesh.num_nodes))
    xy = mesh.positions_um[cols, :2]
    assert np.abs(xy - xy[:, :1]).max() == 0.0
    assert np.all(np.diff(mesh.positions_um[cols, 2], axis=1) > 0)
    assert np.all(mesh.node_surface[cols[:, 0]] == NodeSurface.BASAL)
    assert np.all(mesh.node_surface[cols[:, -1]] == NodeSurface.APICAL)
    # the file's atCircumference marks the whole planar boundary, the y = 0 cut included
    assert raw.node_on_circumference.sum() == levels * file_circumference_columns
    assert not raw.node_on_symmetry_line.any()
    # symmetric_y: the y = 0 nodes are the symmetry line; only the two ends of the cut stay
    # on the circumference
    y = mesh.positions_um[:, 1]
    assert y.min() == 0.0
    np.testing.assert_array_equal(mesh.node_on_symmetry_line, y == 0.0)
    assert mesh.node_on_symmetry_line.sum() == levels * symmetry_columns
    assert np.all(raw.node_on_circumference[mesh.node_on_symmetry_line])
    both = mesh.node_on_symmetry_line & mesh.node_on_circumference
    assert both.sum() == 2 * levels
    x = mesh.positions_um[:, 0]
    assert set(x[both]) == {x.min(), x.max()}
    assert mesh.node_on_circumference.sum() == levels * (file_circumference_columns - symmetry_columns + 2)
    # circumference is a property of whole columns
    assert np.all(mesh.node_on_circumference[cols] == mesh.node_on_circumference[cols[:, :1]])


def test_compartments_on_a_tf_mesh(tf_data):
    mesh = _mesh(tf_data, "Exp48hr-noPeri_08", symmetric_y=True, compartments=[("notum", 0.3), ("hinge", 0.5), ("pouch", 1.0)])
    x = mesh.element_centres_um()[:, 0]
    x_rel = (x - mesh.positions_um[:, 0].min()) / np.ptp(mesh.positions_um[:, 0])
    np.testing.assert_array_equal(mesh.element_compartment, np.searchsorted([0.3, 0.5], x_rel, side="right"))
    assert mesh.compartment_names == ("notum", "hinge", "pouch")


def test_symmetric_y_needs_a_half_mesh(tmp_path):
    text = _prism_text(y_shift=-1.0)
    path = tmp_path / "shifted.mesh"
    path.write_text(text)
    with pytest.raises(MeshInputError, match=r"shifted.mesh: symmetric_y: the smallest y is -1 µm"):
        read_tissuefolding_mesh(path, symmetric_y=True)


# --- orientation ---------------------------------------------------------------------------
def _swap_in_element_line(line: str, slots: list[tuple[int, int]]) -> str:
    """Swap node slots (and their reference coordinates) in a TF element line."""
    tok = line.split()
    for a, b in slots:
        tok[1 + a], tok[1 + b] = tok[1 + b], tok[1 + a]
        ra, rb = slice(7 + 3 * a, 10 + 3 * a), slice(7 + 3 * b, 10 + 3 * b)
        tok[ra], tok[rb] = tok[rb], tok[ra]
    return "\t".join(tok)


@pytest.mark.parametrize("slots", [[(1, 2), (4, 5)], [(0, 1)]], ids=["mirrored", "twisted"])
def test_swapped_nodes_raise_inverted_element_error(tf_data, tmp_path, slots):
    lines = (tf_data / "meshes" / "Exp48hr-noPeri_04.mesh").read_text().splitlines()
    # line 1: 198 nodes, lines 2-199 nodes, line 200: 204, element e on line 201 + e
    e = 37
    lines[200 + e] = _swap_in_element_line(lines[200 + e], slots)
    path = tmp_path / "swapped.mesh"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(InvertedElementError, match=rf"swapped.mesh:{201 + e}: 1 inverted .* elements {e}$") as err:
        read_tissuefolding_mesh(path, symmetric_y=True)
    assert err.value.element_ids.tolist() == [e]


# --- malformed files -----------------------------------------------------------------------
def _prism_text(y_shift: float = 0.0, flag: str | None = "0") -> str:
    """Two valid prisms (square 0..2 x 0..2 split along a diagonal, z 0..1)."""
    xy = [(0, 0), (2, 0), (2, 2), (0, 2)]
    nodes = [(x, y + y_shift, 0.0, 0) for x, y in xy] + [(x, y + y_shift, 1.0, 1) for x, y in xy]
    out = ["8"] + [f"{x} {y} {z} {p} 0 1" for x, y, z, p in nodes] + ["2"]
    for tri in ((0, 1, 2), (0, 2, 3)):
        conn = list(tri) + [t + 4 for t in tri]
        ref = " ".join(f"{v:g}" for n in conn for v in nodes[n][:3])
        out.append("1 " + " ".join(map(str, conn)) + " " + ref)
    if flag is not None:
        out.append(flag)
    return "\n".join(out) + "\n"


def test_valid_synthetic_file_loads(tmp_path):
    path = tmp_path / "ok.mesh"
    path.write_text(_prism_text())
    mesh = read_tissuefolding_mesh(path, require_final_flag=True)
    assert (mesh.num_nodes, mesh.num_elements) == (8, 2)
    det = reference_jacobian_determinants(mesh.positions_um, mesh.elements)
    assert float((det @ GAUSS_WEIGHTS).sum()) == pytest.approx(4.0, rel=1e-14)


def _edit(text: str, line: int, new: str | None) -> str:
    lines = text.splitlines()
    if new is None:
        del lines[line - 1]
    else:
        lines[line - 1] = new
    return "\n".join(lines) + "\n"


_ELEM1 = "1 0 1 2 4 5 6 0 0 0 2 0 0 2 2 0 0 0 1 2 0 1 2 2 1"
_BASE = _prism_text()


@pytest.mark.parametrize(
    ("text", "line", "message"),
    [
        (_edit(_BASE, 1, "eight"), 1, "the number of nodes must be an integer"),
        (_edit(_BASE, 1, "8 3"), 1, "expected one integer"),
        (_edit(_BASE, 4, "2 2 0 0 0"), 4, "node 2: expected 6 values"),
        (_edit(_BASE, 4, "2 two 0 0 0 1"), 4, "node 2 coordinates: 'two' is not a number"),
        (_edit(_BASE, 5, "0 2 0 5 0 1"), 5, r"node 3: tissuePlacement must be one of \(0, 1, 2\), got 5"),
        (_edit(_BASE, 6, "0 0 1 1 0 2"), 6, r"node 4: atCircumference must be one of \(0, 1\)"),
        (_edit(_BASE, 9, None), 9, "node 7: expected 6 values"),  # one node line missing
        (_edit(_BASE, 11, "3" + _ELEM1[1:]), 11, "element 0: shape type 3 is not supported"),
        (_edit(_BASE, 11, "1 0 1 2 4 5 6 0 0 0"), 11, "element 0: expected 25 values"),
        (_edit(_BASE, 11, _ELEM1.replace(" 6 ", " 9 ", 1)), 11, r"element 0: node index 9 out of range 0\.\.7"),
        (_edit(_BASE, 12, _ELEM1.replace("1 0 1 2", "1 0 x 2", 1)), 12, "element 1 node index 1 must be an integer"),
        (_edit(_BASE, 12, _ELEM1[:-1] + "nan?"), 12, "element 1 reference coordinates: 'nan\\?' is not a number"),
        (_edit(_BASE, 13, "2"), 13, "expected the final flag 0 or 1"),
        (_edit(_BASE, 13, "1"), 13, "unexpected end of file, expected peripodial weight 0 of 2"),
        (_BASE + "junk\n", 14, "unexpected content after the end of the mesh"),
        ("\n".join(_BASE.splitlines()[:11]) + "\n", 11, "unexpected end of file, expected element 1 of 2"),
    ],
)
def test_malformed_tf_files_name_the_line(tmp_path, text, line, message):
    path = tmp_path / "bad.mesh"
    path.write_text(text)
    with pytest.raises(MeshInputError, match=rf"bad.mesh:{line}: .*{message}"):
        read_tissuefolding_mesh(path)


def test_missing_final_flag(tmp_path, tf_data):
    path = tmp_path / "noflag.mesh"
    path.write_text(_prism_text(flag=None))
    assert read_tissuefolding_mesh(path).num_elements == 2  # tolerated by default
    with pytest.raises(MeshInputError, match=r"noflag.mesh:12: missing final flag"):
        read_tissuefolding_mesh(path, require_final_flag=True)
    # the shipped SinglePrism ends right after its element line (line 9)
    with pytest.raises(MeshInputError, match=r"SinglePrism.mesh:9: missing final flag"):
        read_tissuefolding_mesh(tf_data / "meshes" / "SinglePrism.mesh", require_final_flag=True)


def test_peripodial_weights_are_read(tmp_path):
    path = tmp_path / "weights.mesh"
    path.write_text(_prism_text(flag="1") + "0.5\n0.25\n")
    assert read_tissuefolding_mesh(path).num_elements == 2
    path.write_text(_prism_text(flag="1") + "0.5\n0.25\n0.1\n")
    with pytest.raises(MeshInputError, match=r"weights.mesh:16: unexpected content after the end"):
        read_tissuefolding_mesh(path)


def test_reference_mismatch_lists_element_and_node(tmp_path):
    path = tmp_path / "moved.mesh"
    path.write_text(_edit(_BASE, 4, "2.5 2 0 0 0 1"))  # node 2 moved, element lines unchanged
    with pytest.raises(MeshInputError, match=r"moved.mesh:11: 2 element node\(s\)") as err:
        read_tissuefolding_mesh(path)
    assert "line 11: element 0 slot 2 (node 2)" in str(err.value)
    assert "line 12: element 1 slot 1 (node 2)" in str(err.value)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(MeshInputWarning):
            read_tissuefolding_mesh(path, on_reference_mismatch="warn")
