"""The [tissuefolding_compat] rules, each alone on a case whose answer is known, and their
defaults: off in a scene written from scratch (the specification's behaviour)."""

from __future__ import annotations

import numpy as np
import pytest
from slab import slab_mesh

from morphofold.bespoke.engine import BespokeEngine
from morphofold.config import scenario_from_dict
from morphofold.config.schema.tissuefolding_compat import TISSUEFOLDING_COMPATIBLE, TissueFoldingCompat
from morphofold.growth import GrowthContext, UniformGrowth
from morphofold.growth.gridmap import GrowthMap, interpolate_growth_map, quarter_turn_corners
from morphofold.growth.rules import GrowthRules
from morphofold.physics.growth_kinematics import rotation_z

H = 3600.0


def test_scratch_scene_has_the_specification_rules():
    s = scenario_from_dict({"scenario": {"name": "t"}, "mesh": {"outline": "circle", "length_x_um": 20.0}},
                           check_files=False)
    assert s.tissuefolding_compat == TissueFoldingCompat()
    assert s.tissuefolding_compat.growth_window == "overlap"
    assert s.tissuefolding_compat.rotation_correction_min_deg == 0.0
    assert not (s.tissuefolding_compat.rotation_frame_basal_axis or s.tissuefolding_compat.grid_corner_quarter_turns
                or s.tissuefolding_compat.growth_map_box_mirrored_y)
    assert s.tissuefolding_compat.actin_z_growth
    assert s.tissuefolding_compat.grid_isotropic_corners == "dropped"
    # every default differs from what the importer sets
    for key, value in TISSUEFOLDING_COMPATIBLE.items():
        assert getattr(TissueFoldingCompat(), key) != value, key


def test_unknown_compat_key_is_rejected():
    with pytest.raises(Exception, match="rotation_threshold"):
        scenario_from_dict({"scenario": {"name": "t"}, "mesh": {"outline": "circle", "length_x_um": 20.0},
                            "tissuefolding_compat": {"rotation_threshold": 1.0}}, check_files=False)


@pytest.mark.parametrize(("rule", "window", "expected_s"), [
    ("overlap", (1000.0, 5000.0), 800.0),  # the part of [0, 1800] inside the window
    ("step_start", (1000.0, 5000.0), 0.0),  # the step starts before the window: nothing
    ("step_start", (0.0, 10.0), 1800.0),  # starts inside: the whole step, past the window's end
    ("step_start", (10.0, 5000.0), 0.0),  # TissueFolding's morphogenesis example, step 1
])
def test_growth_window_rule(rule, window, expected_s):
    ctx = GrowthContext(0.0, 1800.0, 1, np.zeros((1, 2)), window_rule=rule)
    assert ctx.active_s(*window) == expected_s


def test_quarter_turn_rule_on_one_cell():
    # corners (i,j), (i+1,j), (i,j+1), (i+1,j+1): near-isotropic first, then 10°, 70°, -100°
    rates = np.array([[[0.030, 0.0301, 0.0], [0.04, 0.01, 0.0], [0.05, 0.02, 0.0], [0.06, 0.03, 0.0]]])
    angles = np.array([[80.0, 10.0, 70.0, -100.0]])
    r, a = quarter_turn_corners(rates, angles)
    # reference: the first oriented corner (10°); the isotropic one is left alone
    np.testing.assert_allclose(a, [[80.0, 10.0, -20.0, -10.0]])
    np.testing.assert_allclose(r[0, :, :2], [[0.030, 0.0301], [0.04, 0.01], [0.02, 0.05], [0.03, 0.06]])
    # a turn with swapped rates is the same growth: the tensor R diag(r) R^T of each corner is kept
    for k in range(4):
        before = (rotation_z(np.radians(angles[0, k]))[:2, :2] @ np.diag(rates[0, k, :2])
                  @ rotation_z(np.radians(angles[0, k]))[:2, :2].T)
        after = rotation_z(np.radians(a[0, k]))[:2, :2] @ np.diag(r[0, k, :2]) @ rotation_z(np.radians(a[0, k]))[:2, :2].T
        np.testing.assert_allclose(after, before, atol=1e-15)


def test_quarter_turns_change_the_interpolated_orientation():
    """Midway between corners at 10° (rates 0.04, 0.01) and 70° (rates 0.05, 0.02): the plain rule
    averages the axes to 40°; TissueFolding's turns 70° to -20° (rates swapped) first: -5°."""
    rates = np.zeros((2, 2, 3))
    rates[0, :] = [0.04, 0.01, 0.0]
    rates[1, :] = [0.05, 0.02, 0.0]
    angles = np.array([[10.0, 10.0], [70.0, 70.0]])
    gm = GrowthMap(rates_per_h=rates, angles_deg=angles)
    rel = np.array([[0.5, 0.5]])
    _, plain = interpolate_growth_map(gm, rel)
    r, turned = interpolate_growth_map(gm, rel, corner_quarter_turns=True)
    assert plain[0] == pytest.approx(40.0) and turned[0] == pytest.approx(-5.0)
    np.testing.assert_allclose(r[0, :2], [0.5 * (0.04 + 0.02), 0.5 * (0.01 + 0.05)])


def test_isotropic_corner_rule_on_one_cell():
    """TissueFolding's near-isotropic corners (grid_isotropic_corners = 'zero_angle_in_sum'), by
    hand: oriented corners (i,j), (i,j+1) grow 0.04/0.02 1/h at -30 deg, isotropic corners
    (i+1,j), (i+1,j+1) 0.03/0.03 1/h (stored angle 50 deg, ignored); read at fx = 0.25, so the
    oriented corners weigh 0.75. Angles in [0, 180): -30 is 150, the isotropic corners' 0 turns
    twice to 180 (within 45 of 150, rates not swapped); the angle is the sum over all corners
    of weight x angle over the oriented weight only: (0.75 x 150 + 0.25 x 180) / 0.75 = 210,
    the axis 30 deg. The README's rule (weight dropped) gives -30 deg; the rates are the same."""
    rates = np.zeros((2, 2, 3))
    rates[0, :] = [0.04, 0.02, 0.0]
    rates[1, :] = [0.03, 0.03, 0.0]
    angles = np.array([[-30.0, -30.0], [50.0, 50.0]])
    gm = GrowthMap(rates_per_h=rates, angles_deg=angles)
    rel = np.array([[0.25, 0.6]])
    r_tf, a_tf = interpolate_growth_map(gm, rel, corner_quarter_turns=True, isotropic_corners="zero_angle_in_sum")
    r_readme, a_readme = interpolate_growth_map(gm, rel, corner_quarter_turns=True)
    assert a_tf[0] == pytest.approx(210.0, abs=1e-12) and a_readme[0] == pytest.approx(-30.0, abs=1e-12)
    np.testing.assert_allclose(r_tf[0], [0.75 * 0.04 + 0.25 * 0.03, 0.75 * 0.02 + 0.25 * 0.03, 0.0], atol=1e-15)
    np.testing.assert_allclose(r_readme, r_tf, atol=1e-15)


def test_isotropic_corners_are_turned_only_after_the_reference():
    """Corners (i,j) and (i+1,j+1) near-isotropic (0.031/0.030 1/h, aspect 1.03 < 1.1), the two
    others oriented at 100 deg: the reference is the first oriented corner, (i+1,j). The
    isotropic corner before it keeps angle 0 and its rates; the one after it is turned from 0
    to 90 (within 45 of 100) with its rates swapped, as TissueFolding's Fg of case C require."""
    iso, oriented = [0.031, 0.030, 0.0], [0.05, 0.01, 0.0]
    rates = np.array([[iso, oriented, oriented, iso]])
    angles = np.array([[70.0, 100.0, 100.0, 70.0]])
    r, a = quarter_turn_corners(rates, angles, isotropic_corners="zero_angle_in_sum")
    np.testing.assert_allclose(a, [[0.0, 100.0, 100.0, 90.0]])
    np.testing.assert_allclose(r[0, :, :2], [[0.031, 0.030], [0.05, 0.01], [0.05, 0.01], [0.030, 0.031]])
    # the README's rule leaves both isotropic corners as stored
    r, a = quarter_turn_corners(rates, angles)
    np.testing.assert_allclose(a, angles)
    np.testing.assert_allclose(r, rates)


def test_isotropic_corner_rule_needs_the_quarter_turns():
    with pytest.raises(Exception, match="grid_corner_quarter_turns"):
        scenario_from_dict({"scenario": {"name": "t"}, "mesh": {"outline": "circle", "length_x_um": 20.0},
                            "tissuefolding_compat": {"grid_isotropic_corners": "zero_angle_in_sum"}},
                           check_files=False)
    gm = GrowthMap.constant([0.03, 0.03, 0.0])
    with pytest.raises(ValueError, match="corner_quarter_turns"):
        interpolate_growth_map(gm, np.array([[0.5, 0.5]]), isotropic_corners="zero_angle_in_sum")


def _rotated_slab_model(angle_deg, rules):
    mesh = slab_mesh(2, 2, 1, lx=4.0, ly=4.0, lz=1.0)
    source = UniformGrowth((0.1, 0.0, 0.0), 0.0, 0.0, np.inf, np.ones(mesh.num_elements, bool))
    model = BespokeEngine(mesh, youngs_modulus_pa=100.0, poisson_ratio=0.3, growth_sources=[source], growth_rules=rules)
    R = rotation_z(np.radians(angle_deg))
    return model, mesh.positions_um @ R.T


@pytest.mark.parametrize(("angle_deg", "corrected"), [(0.5, False), (2.0, True)])
def test_rotation_correction_threshold(angle_deg, corrected):
    """A slab turned rigidly about z: growth along world x needs the correction (eq. 16-19).
    With the threshold it is applied only to elements turned by more than 0.974°."""
    model, x = _rotated_slab_model(angle_deg, GrowthRules(rotation_correction_min_deg=0.974))
    fg = model.grown(x, np.broadcast_to(np.eye(3), (model.mesh.num_elements, 3, 3)).copy(), 0.0, H)
    theta = 0.0 if not corrected else np.radians(angle_deg)
    R = rotation_z(-theta)  # growth along the material direction that is world x now
    expected = R @ np.diag([np.exp(0.1), 1.0, 1.0]) @ R.T
    np.testing.assert_allclose(fg, np.broadcast_to(expected, fg.shape), atol=1e-12)
    # without the threshold the correction is always applied
    model, x = _rotated_slab_model(angle_deg, GrowthRules())
    fg = model.grown(x, np.broadcast_to(np.eye(3), (model.mesh.num_elements, 3, 3)).copy(), 0.0, H)
    R = rotation_z(-np.radians(angle_deg))
    np.testing.assert_allclose(fg, np.broadcast_to(R @ np.diag([np.exp(0.1), 1.0, 1.0]) @ R.T, fg.shape), atol=1e-12)


def test_tissue_frame_removes_a_whole_tissue_rotation():
    """In the frame that turns the basal axis onto +x, a rigid turn of the whole tissue is no
    element rotation: growth stays along the tissue's own x (TissueFolding turns the tissue back)."""
    model, x = _rotated_slab_model(5.0, GrowthRules())
    X0 = model.mesh.positions_um
    basal = np.flatnonzero(X0[:, 2] == 0.0)
    i, j = basal[np.argmin(X0[basal, 0])], basal[np.argmax(X0[basal, 0] - 1e-9 * X0[basal, 1])]
    model.growth_rules = GrowthRules(frame_axis_nodes=(int(i), int(j)))
    fg = model.grown(x, np.broadcast_to(np.eye(3), (model.mesh.num_elements, 3, 3)).copy(), 0.0, H)
    np.testing.assert_allclose(fg, np.broadcast_to(np.diag([np.exp(0.1), 1.0, 1.0]), fg.shape), atol=1e-12)


def test_mirrored_box_reads_the_upper_half_of_the_map():
    mesh = slab_mesh(2, 2, 1, lx=4.0, ly=2.0, lz=1.0)  # the half y >= 0 of a 4 x 4 tissue
    plain = BespokeEngine(mesh, youngs_modulus_pa=100.0, poisson_ratio=0.3)
    mirrored = BespokeEngine(mesh, youngs_modulus_pa=100.0, poisson_ratio=0.3,
                           growth_rules=GrowthRules(map_box_mirrored_y=True))
    centres = mesh.positions_um[mesh.elements].mean(axis=1)
    rel_plain = plain.element_centres_relative(mesh.positions_um)
    rel_mirrored = mirrored.element_centres_relative(mesh.positions_um)
    np.testing.assert_allclose(rel_plain[:, 1], centres[:, 1] / 2.0)
    np.testing.assert_allclose(rel_mirrored[:, 1], (centres[:, 1] + 2.0) / 4.0)
    np.testing.assert_allclose(rel_mirrored[:, 0], rel_plain[:, 0])


def test_no_z_growth_elements():
    mesh = slab_mesh(1, 1, 2, lx=1.0, ly=1.0, lz=1.0)
    source = UniformGrowth((0.1, 0.1, 0.2), 0.0, 0.0, np.inf, np.ones(mesh.num_elements, bool))
    top = mesh.positions_um[mesh.elements].mean(axis=1)[:, 2] > 0.5
    model = BespokeEngine(mesh, youngs_modulus_pa=100.0, poisson_ratio=0.3, growth_sources=[source],
                        growth_rules=GrowthRules(no_z_growth=top))
    fg = model.grown(mesh.positions_um, np.broadcast_to(np.eye(3), (mesh.num_elements, 3, 3)).copy(), 0.0, H)
    np.testing.assert_allclose(fg[top, 2, 2], 1.0)
    np.testing.assert_allclose(fg[~top, 2, 2], np.exp(0.2))
    np.testing.assert_allclose(fg[:, 0, 0], np.exp(0.1))


def test_corner_angle_of_180_degrees_is_kept():
    """TissueFolding takes corner angles in [0, 180]: a map angle of 180 stays 180 (case F, one
    column of elements off by 5.7e-4 on Fg with [0, 180)). By hand: corners (i,j), (i,j+1)
    near-isotropic, (i+1,j) oriented at 180 (the reference), (i+1,j+1) at -170 (10, turned by two
    quarter turns to 190, rates not swapped); the isotropic one after the reference turns from 0
    to 180. At fx = 0.8, fy = 0.6 the weights are 0.08, 0.32, 0.12, 0.48, the oriented ones 0.8:
    (0.32 x 180 + 0.12 x 180 + 0.48 x 190) / 0.8 = 213, the axis 33 deg. With 180 read as 0
    it would be 0.48 x 10 / 0.8 = 6 deg."""
    iso, oriented = [0.030, 0.031, 0.0], [0.05, 0.03, 0.0]
    rates = np.zeros((2, 2, 3))
    rates[0, 0], rates[1, 0], rates[0, 1], rates[1, 1] = iso, oriented, iso, oriented
    angles = np.array([[0.0, 0.0], [180.0, -170.0]])  # angles[i, j]
    gm = GrowthMap(rates_per_h=rates, angles_deg=angles)
    r, a = interpolate_growth_map(gm, np.array([[0.8, 0.6]]), corner_quarter_turns=True,
                                  isotropic_corners="zero_angle_in_sum")
    assert a[0] == pytest.approx(213.0, abs=1e-12)
    w = np.array([0.08, 0.32, 0.12, 0.48])
    expected = w @ np.array([iso, oriented, iso, oriented])  # no corner swapped: even turns only
    np.testing.assert_allclose(r[0], expected, atol=1e-15)


@pytest.mark.parametrize(("rows", "expected"), [
    # rows from basal to apical: ECM, then the cell rows by the mesh's placement / in the cell layer
    (2, (["basal", "apical"], ["basal", "middle"])),
    (3, (["basal", "middle", "apical"], ["basal", "basal", "apical"])),
    (5, (["basal", "middle", "middle", "middle", "apical"], ["basal", "basal", "middle", "middle", "apical"])),
])
def test_placement_in_the_cell_layer_on_the_ecm(rows, expected):
    """placement_above_ecm: the ECM's top nodes are the cell layer's basal surface, so the row on
    the ECM is basal and one cell row alone (two-row mesh) spans the cell layer: middle. The
    layers themselves come from the mesh's own placement (the actin row is the apical row)."""
    from morphofold.mesh.explicit_layers import assign_explicit_layers
    from morphofold.mesh.prism_mesh import ElementPlacement

    names = {ElementPlacement.BASAL: "basal", ElementPlacement.MIDDLE: "middle", ElementPlacement.APICAL: "apical"}
    mesh = slab_mesh(1, 1, rows, lz=float(rows))
    row = np.repeat(np.arange(rows), 2)
    for on, placements in zip((False, True), expected):
        out = assign_explicit_layers(mesh, basal_ecm=True, apical_actin=True, placement_above_ecm=on)
        assert [names[ElementPlacement(p)] for p in out.element_placement[::2]] == placements
        assert [out.layer_names[k] for k in out.element_layer[row == 0]] == ["basal_ecm"] * 2
        assert [out.layer_names[k] for k in out.element_layer[row == rows - 1]] == ["apical_actin"] * 2
    # without the ECM nothing changes
    out = assign_explicit_layers(mesh, basal_ecm=False, apical_actin=True, placement_above_ecm=True)
    np.testing.assert_array_equal(out.element_placement, mesh.element_placement)


def test_remodelling_strain_at_the_first_gauss_point():
    """A membrane stretched in x by 1 + a + b (z/h - 1/2) (1 + a at the centre, linear through the
    thickness): remodelling_strain_point 'first_gauss_point' relaxes the stretch at zeta = -1/sqrt(3),
    s = 1 + a - b / (2 sqrt(3)), so Fr_xx = s / (1 + (s - 1) f) (eq. 20-22), where 'centre' uses 1 + a."""
    from morphofold.simulation.remodelling import ECMRemodelling

    a, b, half_life, dt = 0.02, 0.01, 8 * H, 900.0
    mesh = slab_mesh(2, 1, 1, lx=4.0, ly=2.0, lz=1.0)
    X = mesh.positions_um
    x = X.copy()
    x[:, 0] *= 1.0 + a + b * (X[:, 2] - 0.5)
    model = BespokeEngine(mesh, youngs_modulus_pa=100.0, poisson_ratio=0.0)
    from morphofold.state import TissueState

    state = TissueState(0.0, 0, x, np.tile(np.eye(3), (mesh.num_elements, 1, 1)))
    f = 0.5 ** (dt / half_life)
    for point, s in (("centre", 1.0 + a), ("first_gauss_point", 1.0 + a - b / (2.0 * np.sqrt(3.0)))):
        updater = ECMRemodelling(np.ones(mesh.num_elements, bool), half_life, strain_point=point)
        fg = updater.before_step(model, state, dt).growth_gradients
        expected = np.diag([s / (1.0 + (s - 1.0) * f), 1.0, 1.0])
        np.testing.assert_allclose(fg, np.broadcast_to(expected, fg.shape), atol=1e-14)
    with pytest.raises(ValueError, match="strain_point"):
        ECMRemodelling(np.ones(mesh.num_elements, bool), half_life, strain_point="last")


def test_realignment_turns_the_basal_axis_onto_x():
    from morphofold.simulation.realignment import TissueRealignment, rotation_onto_x
    from morphofold.state import TissueState

    mesh = slab_mesh(3, 2, 2, lx=6.0, ly=4.0, lz=2.0)
    tilt = np.array([[np.cos(0.01), 0.0, np.sin(0.01)], [0.0, 1.0, 0.0], [-np.sin(0.01), 0.0, np.cos(0.01)]])
    x = mesh.positions_um @ tilt.T + [1.0, 0.0, 0.5]
    state = TissueState(0.0, 0, x, np.tile(np.eye(3), (mesh.num_elements, 1, 1)))
    i, j = 0, 3  # basal nodes (0, 0, 0) and (6, 0, 0)
    turned = TissueRealignment((i, j), pivot_node=0).before_step(None, state, 900.0).positions_um
    axis = turned[j] - turned[i]
    np.testing.assert_allclose(axis / np.linalg.norm(axis), [1.0, 0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(turned[0], x[0], atol=1e-15)
    np.testing.assert_allclose(turned, (mesh.positions_um + [1.0, 0.0, 0.5]), atol=1e-13)  # the tilt undone
    np.testing.assert_allclose(rotation_onto_x([2.0, 0.0, 0.0]), np.eye(3))
    with pytest.raises(ValueError, match="-x"):
        rotation_onto_x([-1.0, 0.0, 0.0])


def test_circumference_binding_acts_on_increments(engine_class):
    """A tissue turned rigidly (stress free, at rest) with its circumference columns bound in x, y
    to their basal nodes: a step does not move it, on both engines. The columns are tilted by the
    turn; a binding of positions (x_slave = x_master) would set them upright and strain the rim."""
    from slab import SuperLUSolver

    from morphofold.constraints import standard_constraints
    from morphofold.simulation.stepper import advance
    from morphofold.state import TissueState

    mesh = slab_mesh(3, 2, 2, lx=6.0, ly=4.0, lz=2.0)
    model = engine_class(mesh, youngs_modulus_pa=100.0, poisson_ratio=0.29, apical_viscosity_pa_s_per_um=1e3,
                         basal_viscosity_pa_s_per_um=10.0,
                         constraints=standard_constraints(mesh, symmetry_y_fixed=False, circumference_no_bending=True))
    tilt = np.array([[np.cos(0.02), 0.0, np.sin(0.02)], [0.0, 1.0, 0.0], [-np.sin(0.02), 0.0, np.cos(0.02)]])
    x = mesh.positions_um @ tilt.T
    state = TissueState(0.0, 0, x, np.tile(np.eye(3), (mesh.num_elements, 1, 1)))
    new, _ = advance(model, state, 900.0, linear_solver=SuperLUSolver())
    assert np.abs(new.positions_um - x).max() < 1e-9
