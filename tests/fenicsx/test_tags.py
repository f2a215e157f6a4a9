"""PrismMesh -> DOLFINx mesh + MeshTags: every tag survives with the PrismMesh's counts, for a
gmsh mesh and for a TissueFolding .mesh file, and the input node order is recoverable."""

from __future__ import annotations

import numpy as np
import pytest

from morphofold.fenicsx import dolfinx_compat as compat  # DOLFINx through the compat module (keeps VTK working)
from morphofold.fenicsx.tags import FacetMarker, tagged_prism_mesh  # noqa: E402
from morphofold.mesh import NodeSurface, build_outline_mesh, read_tissuefolding_mesh  # noqa: E402

# the three quadrilateral faces of a prism (node order 0-2 basal, 3-5 apical)
_QUADS = ((0, 1, 4, 3), (1, 2, 5, 4), (2, 0, 3, 5))


def _expected_facet_counts(pm) -> dict[FacetMarker, int]:
    """Facet counts from the PrismMesh alone (NumPy): exposed triangles, and lateral quads used by
    one element only whose nodes are all on the symmetry line / all on the circumference."""
    quads = np.concatenate([pm.elements[:, list(q)] for q in _QUADS])  # (3E, 4)
    _, first, count = np.unique(np.sort(quads, axis=1), axis=0, return_index=True, return_counts=True)
    boundary = quads[first[count == 1]]
    sym = np.all(pm.node_on_symmetry_line[boundary], axis=1)
    circ = np.all(pm.node_on_circumference[boundary], axis=1) & ~sym
    return {
        FacetMarker.BASAL: int(pm.element_has_exposed_basal_face.sum()),
        FacetMarker.APICAL: int(pm.element_has_exposed_apical_face.sum()),
        FacetMarker.SYMMETRY_LINE: int(sym.sum()),
        FacetMarker.CIRCUMFERENCE: int(circ.sum()),
    }


def _check_tags_survive(pm):
    tagged = tagged_prism_mesh(pm)
    mesh = tagged.mesh
    # serial: every cell, vertex and node is local, and the input order is recoverable
    assert sorted(tagged.cell_input_element.tolist()) == list(range(pm.num_elements))
    assert sorted(tagged.vertex_input_node.tolist()) == list(range(pm.num_nodes))
    x = mesh.geometry.x
    np.testing.assert_array_equal(x[:, :3], pm.positions_um[tagged.geometry_input_node])
    # a vertex's position is that of its input node (the vertex -> node map is right)
    v_nodes = compat.vertex_geometry_nodes(mesh)
    np.testing.assert_array_equal(x[v_nodes, :3], pm.positions_um[tagged.vertex_input_node])
    # cells: counts per tag equal, and each cell carries its own element's tags
    for tags, values in (
        (tagged.cell_layer, pm.element_layer),
        (tagged.cell_compartment, pm.element_compartment),
        (tagged.cell_placement, pm.element_placement),
    ):
        assert tags.dim == 3 and tags.indices.size == pm.num_elements
        np.testing.assert_array_equal(np.bincount(tags.values), np.bincount(values))
        np.testing.assert_array_equal(tags.values, values[tagged.cell_input_element[tags.indices]])
    # facets: counts per marker equal the PrismMesh's
    expected = _expected_facet_counts(pm)
    got = {m: int(np.sum(tagged.facets.values == m)) for m in FacetMarker}
    assert got == expected
    assert tagged.facets.dim == 2
    # the tagged apical triangles have all vertices at the apical surface's nodes
    offsets, verts = compat.entity_vertices(mesh, 2)
    apical = tagged.facets.indices[tagged.facets.values == FacetMarker.APICAL]
    for f in apical[:50]:
        nodes = tagged.vertex_input_node[verts[offsets[f]:offsets[f + 1]]]
        assert len(nodes) == 3 and np.all(pm.node_surface[nodes] == NodeSurface.APICAL)
    # vertices
    np.testing.assert_array_equal(np.bincount(tagged.vertex_surface.values), np.bincount(pm.node_surface))
    assert tagged.vertex_symmetry_line.indices.size == pm.node_on_symmetry_line.sum()
    assert tagged.vertex_circumference.indices.size == pm.node_on_circumference.sum()
    assert tagged.layer_names == pm.layer_names
    return tagged, expected


def test_gmsh_half_ellipse_tags_survive():
    layers = [("basal_ecm", 0.5, 1), ("columnar", 4.0, 2), ("apical_actin", 0.5, 1)]
    pm = build_outline_mesh("ellipse", length_x_um=20.0, width_y_um=12.0, target_side_um=1.5, half_domain=True,
                            layers=layers, compartments=[("notum", 0.3), ("pouch", 1.0)])
    tagged, expected = _check_tags_survive(pm)
    # analytic counts: the cut is 20 µm at 1.5 µm -> 13 edges, times 4 rows; the curved
    # boundary's planar edges = circumference columns - 1 (an open chain between the cut ends)
    rows = 4
    p = int((pm.node_surface == NodeSurface.BASAL).sum())
    sym_nodes = int(pm.node_on_symmetry_line[:p].sum())
    circ_nodes = int(pm.node_on_circumference[:p].sum())
    assert expected[FacetMarker.SYMMETRY_LINE] == (sym_nodes - 1) * rows == 13 * rows
    assert expected[FacetMarker.CIRCUMFERENCE] == (circ_nodes - 1) * rows
    assert np.all(tagged.mesh.geometry.x[compat.vertex_geometry_nodes(tagged.mesh)][
        tagged.vertex_symmetry_line.indices, 1] == 0.0)


def test_rectangle_all_lateral_faces_are_circumference():
    pm = build_outline_mesh("rectangle", length_x_um=6.0, width_y_um=3.0, target_side_um=0.75,
                            layers=[("t", 1.0, 2)])
    _, expected = _check_tags_survive(pm)
    # perimeter 18 µm at 0.75 µm: 24 boundary edges, 2 rows
    assert expected[FacetMarker.CIRCUMFERENCE] == 24 * 2
    assert expected[FacetMarker.SYMMETRY_LINE] == 0


@pytest.mark.data
def test_tissuefolding_mesh_file_tags_survive(tf_data):
    pm = read_tissuefolding_mesh(tf_data / "meshes" / "Exp48hr-noPeri_04.mesh", symmetric_y=True)
    _, expected = _check_tags_survive(pm)
    assert expected[FacetMarker.APICAL] > 0 and expected[FacetMarker.SYMMETRY_LINE] > 0
    assert expected[FacetMarker.CIRCUMFERENCE] > 0


# --- two ranks -----------------------------------------------------------------------------
def _two_rank_check() -> None:
    """Run under mpirun -n 2: owned tagged entities summed over the ranks equal the counts."""
    from mpi4py import MPI

    comm = MPI.COMM_WORLD
    pm = build_outline_mesh("ellipse", length_x_um=20.0, width_y_um=12.0, target_side_um=1.5, half_domain=True,
                            layers=[("a", 0.5, 1), ("b", 4.0, 2)])
    tagged = tagged_prism_mesh(pm)
    assert comm.size == 2 and 0 < tagged.cell_input_element.size < pm.num_elements  # really split
    owned_facets = tagged.facets.indices < compat.num_owned_entities(tagged.mesh, 2)
    got = {m: comm.allreduce(int(np.sum(owned_facets & (tagged.facets.values == m)))) for m in FacetMarker}
    assert got == _expected_facet_counts(pm), got
    layers = comm.allreduce(np.bincount(tagged.cell_layer.values, minlength=len(pm.layer_names)))
    np.testing.assert_array_equal(layers, np.bincount(pm.element_layer))
    num_owned_vertices = compat.num_owned_entities(tagged.mesh, 0)
    for tags, flags in ((tagged.vertex_symmetry_line, pm.node_on_symmetry_line),
                        (tagged.vertex_circumference, pm.node_on_circumference)):
        assert comm.allreduce(int(np.sum(tags.indices < num_owned_vertices))) == flags.sum()
    # each rank's vertices map to input nodes at the right positions
    x = tagged.mesh.geometry.x[compat.vertex_geometry_nodes(tagged.mesh), :3]
    np.testing.assert_array_equal(x, pm.positions_um[tagged.vertex_input_node])
    if comm.rank == 0:
        print("two-rank tags ok")


def test_tags_on_two_ranks():
    import subprocess
    import sys
    from pathlib import Path

    from morphofold.mpi_launch import mpirun_command, mpirun_environment

    root = Path(__file__).resolve().parents[2]
    env = mpirun_environment()
    result = subprocess.run(
        [*mpirun_command(2), sys.executable, __file__],
        capture_output=True, text=True, timeout=300, env=env, cwd=root,
    )
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]
    assert "two-rank tags ok" in result.stdout


if __name__ == "__main__":
    _two_rank_check()
