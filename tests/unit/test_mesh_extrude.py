"""Triangulation, extrusion into prism layers, compartments and the one-call builder."""

from __future__ import annotations

import time

import numpy as np
import pytest

from morphofold.datadir import resolve_data_path
from morphofold.mesh import (
    WING_DISC_LAYERS,
    ElementPlacement,
    MeshInputError,
    NodeSurface,
    build_outline_mesh,
    compartment_rule,
    ellipse_outline,
    extrude,
    half_outline,
    read_outline,
    rectangle_outline,
    reference_jacobian_determinants,
    scale_outline,
    triangulate_outline,
)
from morphofold.physics.prism import GAUSS_WEIGHTS

DISC = "tissuefolding/outlines/48hrDiscSymmetricOutline"  # relative to the data directory


@pytest.fixture(scope="module")
def disc(tf_data):
    return tf_data / "outlines" / "48hrDiscSymmetricOutline"


def _volume_um3(mesh) -> float:
    det = reference_jacobian_determinants(mesh.positions_um, mesh.elements)  # (E, Q)
    return float((det @ GAUSS_WEIGHTS).sum())


# --- triangulation -------------------------------------------------------------------------
def test_ellipse_area_converges_at_second_order():
    a, b = 20.0, 10.0
    hs = np.array([2.0, 1.0, 0.5, 0.25])
    errors = []
    for h in hs:
        planar = triangulate_outline(ellipse_outline(a, b), target_side_um=h)
        errors.append(abs(planar.triangle_areas_um2().sum() - np.pi * a * b) / (np.pi * a * b))
    order = np.polyfit(np.log(hs), np.log(errors), 1)[0]
    assert 1.9 < order < 2.1  # polygonal boundary: error ~ h^2
    assert errors[-1] < 1e-4


def test_rectangle_area_exact_and_quality():
    planar = triangulate_outline(rectangle_outline(7.0, 3.0), target_side_um=0.37)
    areas = planar.triangle_areas_um2()
    assert np.all(areas > 0)  # counter-clockwise
    assert areas.sum() == pytest.approx(21.0, rel=1e-13)
    assert planar.min_angles_deg().min() >= 28.0
    # no triangle larger than the equilateral one of the target side
    assert areas.max() <= np.sqrt(3) / 4 * 0.37**2 * (1 + 1e-9)
    # every node on the boundary of the rectangle, and only those, is on the circumference
    x, y = planar.points_um.T
    on_edge = np.isclose(np.abs(x), 3.5, atol=1e-12) | np.isclose(np.abs(y), 1.5, atol=1e-12)
    np.testing.assert_array_equal(planar.node_on_circumference, on_edge)
    assert not planar.node_on_symmetry_line.any()


def test_min_angle_on_the_half_wing_disc(disc):
    full = read_outline(disc)
    outline = half_outline(scale_outline(full, length_x_um=84.0, width_y_um=46.0))
    planar = triangulate_outline(outline, target_side_um=1.27)
    assert planar.min_angles_deg().min() >= 28.0
    # the boundary spacing follows the target side: the cut (84 µm long) has 66 pieces
    sym = planar.node_on_symmetry_line
    assert sym.sum() == 67


# --- extrusion -----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def ellipse_mesh():
    planar = triangulate_outline(ellipse_outline(6.0, 4.0), target_side_um=0.8)
    return planar, extrude(planar, WING_DISC_LAYERS)


def test_extruded_counts_order_and_z(ellipse_mesh):
    planar, mesh = ellipse_mesh
    p, t = planar.num_nodes, planar.num_triangles
    assert mesh.num_nodes == 5 * p and mesh.num_elements == 4 * t
    np.testing.assert_array_equal(mesh.elements[:, 3:] - mesh.elements[:, :3], p)
    z = mesh.positions_um[:, 2]
    np.testing.assert_allclose(np.unique(z), [0.0, 0.5, 6.75, 13.0, 13.5], rtol=0, atol=1e-15)
    # basal triangle counter-clockwise seen from +z
    xy = mesh.positions_um[mesh.elements[:, :3], :2]
    e1, e2 = xy[:, 1] - xy[:, 0], xy[:, 2] - xy[:, 0]
    assert np.all(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0] > 0)
    assert np.all(z[mesh.elements[:, 3:]] > z[mesh.elements[:, :3]])


def test_volume_equals_area_times_thickness(ellipse_mesh):
    planar, mesh = ellipse_mesh
    det = reference_jacobian_determinants(mesh.positions_um, mesh.elements)
    assert det.min() > 0
    area = planar.triangle_areas_um2().sum()
    assert _volume_um3(mesh) == pytest.approx(area * 13.5, rel=1e-12)
    # layer by layer
    for k, layer in enumerate(WING_DISC_LAYERS):
        sub = mesh.element_layer == k
        assert float((det[sub] @ GAUSS_WEIGHTS).sum()) == pytest.approx(area * layer.thickness_um, rel=1e-12)


def test_surface_layer_and_placement_tags(ellipse_mesh):
    planar, mesh = ellipse_mesh
    p, t = planar.num_nodes, planar.num_triangles
    surf = mesh.node_surface
    assert (surf == NodeSurface.BASAL).sum() == p == (surf == NodeSurface.APICAL).sum()
    assert (surf == NodeSurface.MID).sum() == 3 * p
    assert np.all(mesh.positions_um[surf == NodeSurface.BASAL, 2] == 0.0)
    assert mesh.layer_names == ("basal_ecm", "columnar", "apical_actin")
    np.testing.assert_array_equal(np.bincount(mesh.element_layer), [t, 2 * t, t])
    pl = mesh.element_placement
    assert (pl == ElementPlacement.BASAL).sum() == t and (pl == ElementPlacement.APICAL).sum() == t
    assert (pl == ElementPlacement.MIDDLE).sum() == 2 * t
    assert np.all(pl[mesh.element_layer == 0] == ElementPlacement.BASAL)
    assert mesh.element_has_exposed_apical_face.sum() == t == mesh.element_has_exposed_basal_face.sum()


def test_columns_and_circumference_on_every_row(ellipse_mesh):
    planar, mesh = ellipse_mesh
    p = planar.num_nodes
    cols = mesh.node_columns
    assert cols.shape == (p, 5)
    np.testing.assert_array_equal(mesh.positions_um[cols, :2], np.repeat(planar.points_um[:, None], 5, axis=1))
    assert np.all(np.diff(mesh.positions_um[cols, 2], axis=1) > 0)  # basal to apical
    n_circ = planar.node_on_circumference.sum()
    assert mesh.node_on_circumference.sum() == 5 * n_circ
    assert np.all(mesh.node_on_circumference[cols] == planar.node_on_circumference[:, None])
    r = np.hypot(mesh.positions_um[:, 0] / 6.0, mesh.positions_um[:, 1] / 4.0)
    assert np.all(r[mesh.node_on_circumference] > 1 - 1e-3)  # on the ellipse
    assert np.all(r[~mesh.node_on_circumference] < 1 - 1e-3)


def test_single_layer_one_row_spans_the_thickness():
    planar = triangulate_outline(rectangle_outline(2.0, 1.0), target_side_um=0.5)
    mesh = extrude(planar, [("tissue", 10.0, 1)])
    assert np.all(mesh.element_placement == ElementPlacement.MIDDLE)
    assert not np.any(mesh.node_surface == NodeSurface.MID)
    assert _volume_um3(mesh) == pytest.approx(20.0, rel=1e-13)


# --- half domain ---------------------------------------------------------------------------
def test_half_ellipse_mesh_area_symmetry_and_corner_tags():
    a, b, h = 10.0, 6.0, 0.5
    mesh = build_outline_mesh(
        "ellipse", length_x_um=2 * a, width_y_um=2 * b, target_side_um=h, half_domain=True, layers=[("t", 2.0, 1)]
    )
    y = mesh.positions_um[:, 1]
    assert y.min() == 0.0
    sym = mesh.node_on_symmetry_line
    np.testing.assert_array_equal(sym, y == 0.0)  # symmetry nodes at y = 0, and only those
    # 2 * a / h = 40 pieces on the cut: 41 nodes per level, 2 levels
    assert sym.sum() == 2 * 41
    area = _volume_um3(mesh) / 2.0
    assert area == pytest.approx(0.5 * np.pi * a * b, rel=1e-3)
    # the two ends of the cut are on both lines; the inside of the cut is not circumference
    both = sym & mesh.node_on_circumference
    assert both.sum() == 2 * 2
    np.testing.assert_array_equal(np.sort(np.abs(mesh.positions_um[both, 0])), [a, a, a, a])
    r = np.hypot(mesh.positions_um[:, 0] / a, y / b)
    circ = mesh.node_on_circumference
    assert np.all(r[circ] > 1 - 1e-3) and np.all(r[~circ] < 1 - 1e-3)


def test_full_and_half_disc_bounding_boxes(tf_data):
    # the builder resolves a data-relative name the same way as the tf_data fixture
    assert resolve_data_path(DISC) == (tf_data / "outlines" / "48hrDiscSymmetricOutline").resolve()
    full = build_outline_mesh(DISC, length_x_um=84.0, width_y_um=46.0, target_side_um=2.0, layers=[("t", 1.0, 1)])
    half = build_outline_mesh(
        DISC, length_x_um=84.0, width_y_um=46.0, target_side_um=2.0, half_domain=True, layers=[("t", 1.0, 1)]
    )
    lo, hi = full.positions_um.min(axis=0), full.positions_um.max(axis=0)
    assert tuple(lo) == (-42.0, -23.0, 0.0) and tuple(hi) == (42.0, 23.0, 1.0)
    lo, hi = half.positions_um.min(axis=0), half.positions_um.max(axis=0)
    assert tuple(lo) == (-42.0, 0.0, 0.0) and tuple(hi) == (42.0, 23.0, 1.0)
    assert _volume_um3(half) == pytest.approx(0.5 * _volume_um3(full), rel=2e-3)


# --- compartments --------------------------------------------------------------------------
def test_compartment_rule_area_fractions():
    planar = triangulate_outline(rectangle_outline(10.0, 4.0), target_side_um=0.25)
    rule = [("notum", 0.3), ("hinge", 0.5), ("pouch", 1.0)]
    mesh = extrude(planar, [("t", 1.0, 2)], compartments=rule)
    assert mesh.compartment_names == ("notum", "hinge", "pouch")
    det = reference_jacobian_determinants(mesh.positions_um, mesh.elements) @ GAUSS_WEIGHTS
    fractions = [det[mesh.compartment_mask(n)].sum() / det.sum() for n in mesh.compartment_names]
    # elements are assigned by their centre: the split lines are off by less than a triangle
    np.testing.assert_allclose(fractions, [0.3, 0.2, 0.5], atol=0.25 / 10.0)
    x_rel = (mesh.element_centres_um()[:, 0] + 5.0) / 10.0
    assert np.all(x_rel[mesh.compartment_mask("notum")] < 0.3)
    assert np.all((x_rel[mesh.compartment_mask("hinge")] >= 0.3) & (x_rel[mesh.compartment_mask("hinge")] < 0.5))
    assert np.all(x_rel[mesh.compartment_mask("pouch")] >= 0.5)


def test_default_single_compartment():
    mesh = build_outline_mesh("circle", length_x_um=4.0, width_y_um=4.0, target_side_um=1.0, layers=[("t", 1.0, 1)])
    assert mesh.compartment_names == ("tissue",)
    assert np.all(mesh.element_compartment == 0)


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ([], "at least one"),
        ([("a", 0.5), ("b", 0.4), ("c", 1.0)], r"compartments\[1\] \('b'\): upper bound 0.4 must be greater"),
        ([("a", 0.5), ("b", 0.9)], r"compartments\[1\] \('b'\): the last upper bound must be >= 1"),
        ([("a", 1.0), ("b", 2.0)], r"compartments\[0\] \('a'\): upper bound 1 >= 1 leaves"),
        ([("a", 0.5), ("a", 1.0)], "unique, repeated: a"),
        ([("", 1.0)], "non-empty string"),
        ([("a", "x")], "must be a number"),
        ([("a", 0.5, 3)], r"compartments\[0\]: expected a \(name, x_rel_upper_bound\) pair"),
        ("pouch", "expected a list"),
    ],
)
def test_compartment_rule_validation(spec, message):
    with pytest.raises(MeshInputError, match=message):
        compartment_rule(spec)


# --- layer validation ----------------------------------------------------------------------
@pytest.mark.parametrize(
    ("layers", "message"),
    [
        ([], "non-empty list"),
        ([("a", -1.0, 1)], r"layers\[0\] \('a'\): thickness_um must be a positive number"),
        ([("a", 1.0, 0)], r"layers\[0\] \('a'\): rows must be an integer >= 1"),
        ([("a", 1.0, 1.5)], "rows must be an integer"),
        ([("a", 1.0, 1), ("a", 2.0, 1)], "unique, repeated: a"),
        ([("a",)], r"layers\[0\]: expected \(name, thickness_um, rows\)"),
    ],
)
def test_layer_validation(layers, message):
    planar = triangulate_outline(rectangle_outline(), target_side_um=0.5)
    with pytest.raises(MeshInputError, match=message):
        extrude(planar, layers)


def test_builder_rejects_bad_outline_argument():
    with pytest.raises(MeshInputError, match="expected an Outline"):
        build_outline_mesh(3, length_x_um=1.0, width_y_um=1.0, target_side_um=0.5)
    with pytest.raises(FileNotFoundError, match="no_such_outline"):
        build_outline_mesh("no_such_outline", length_x_um=1.0, width_y_um=1.0, target_side_um=0.5)
    with pytest.raises(MeshInputError, match="target_side_um must be a positive"):
        build_outline_mesh("ellipse", length_x_um=1.0, width_y_um=1.0, target_side_um=0.0)


# --- speed: the 48 h half wing disc --------------------------------------------------------
def _build_disc(disc, h):
    return build_outline_mesh(
        disc,
        length_x_um=84.0,
        width_y_um=46.0,
        target_side_um=h,
        half_domain=True,
        compartments=[("notum", 0.3), ("hinge", 0.5), ("pouch", 1.0)],
    )


def test_half_wing_disc_12k_prisms_builds_fast(disc):
    _build_disc(disc, 2.0)  # warm imports and caches
    t0 = time.perf_counter()
    mesh = _build_disc(disc, 1.27)
    elapsed = time.perf_counter() - t0
    assert 11_000 < mesh.num_elements < 13_500
    assert elapsed < 2.0, f"{mesh.num_elements} prisms took {elapsed:.2f} s"
    assert set(np.unique(mesh.element_compartment)) == {0, 1, 2}


def test_half_wing_disc_200k_prisms_builds_in_time(disc):
    t0 = time.perf_counter()
    mesh = _build_disc(disc, 1.27 / 4)
    elapsed = time.perf_counter() - t0
    assert 180_000 < mesh.num_elements < 215_000
    assert elapsed < 30.0, f"{mesh.num_elements} prisms took {elapsed:.2f} s"
