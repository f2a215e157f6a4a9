"""The bespoke engine against TissueFolding's own outputs (reference data, read in place).

Each case folder holds the exact modelinput TissueFolding ran and the node positions it wrote
after every step (reference/README.md of the data). The modelinput is imported as a user would
(which switches on the [tissuefolding_compat] options), rerun, and compared node by node after a
rigid (Kabsch) alignment; the scale is TissueFolding's own shape change at each step. The
per-step tables are in docs/verification.md (bench/bench_tissuefolding_reference.py prints them).
"""

from __future__ import annotations

import numpy as np
import pytest

from morphofold.analysis import tissuefolding_cases
from morphofold.analysis.tissuefolding_cases import impose_growth_rates, reference_growth_rates
from morphofold.analysis.tissuefolding_compare import compare_positions, read_reference_positions
from morphofold.config.loader import scenario_from_dict
from morphofold.growth.gridmap import ANISOTROPY_THRESHOLD, interpolate_growth_map
from morphofold.simulation.simulation import Simulation

pytestmark = pytest.mark.data


# This file verifies the bespoke engine: every case is imported with [solver] engine = "bespoke"
# (FEniCSx, the default engine, has tests/fenicsx/test_tissuefolding_reference_fenicsx.py).
def _on_bespoke(scenario: dict) -> None:
    scenario["solver"] = {**scenario.get("solver", {}), "engine": "bespoke"}


def import_reference_case(case_dir, **kwargs):
    scenario, warnings = tissuefolding_cases.import_reference_case(case_dir, **kwargs)
    _on_bespoke(scenario)
    return scenario, warnings


def run_reference_case(case_dir, *, edit=None, **kwargs):
    def on_bespoke(scenario):
        _on_bespoke(scenario)
        if edit is not None:
            edit(scenario)

    return tissuefolding_cases.run_reference_case(case_dir, edit=on_bespoke, **kwargs)


@pytest.fixture(scope="module")
def reference_dir(tf_data):
    return tf_data / "reference"


def _compare(case_dir, steps=None):
    times, positions = run_reference_case(case_dir, steps=steps)
    return times, compare_positions(times, positions, read_reference_positions(case_dir))


def _tf_growth_gradients(case_dir):
    """{step: (E, 3, 3)} from TissueFolding's Fg.csv."""
    table = np.loadtxt(case_dir / "Fg.csv", delimiter=",", skiprows=1)
    out = {}
    for frame in np.unique(table[:, 0]).astype(int):
        rows = table[table[:, 0] == frame]
        out[frame] = rows[np.argsort(rows[:, 2]), 3:].reshape(-1, 3, 3)
    return out


def test_case_a_single_prism_to_round_off(reference_dir):
    times, cmp = _compare(reference_dir / "caseA_prism_uniform")
    # TissueFolding steps while t <= SimulationLength: 7200 s at 1800 s is 5 steps
    assert len(times) == 6 and [r.step for r in cmp.rows] == [0, 1, 2, 3, 4, 5]
    # floor: Newton stops at |du| < 1e-4 um and TF stores rates as float (6e-10 relative on Fg)
    assert max(r.max_error_um for r in cmp.rows) < 5e-8
    assert cmp.rows[-1].shape_change_um == pytest.approx(1.667, abs=1e-3)


def test_case_b_wing_disc_uniform_growth(reference_dir):
    case = reference_dir / "caseB_wing04_uniform"
    _, cmp = _compare(case)
    assert len(cmp.rows) == 6
    # 1.4e-7 um after five steps against a shape change of 11.15 um (1.2e-8 relative); without
    # TissueFolding's rotation rules (threshold, tissue frame) it is 1.1e-2 um (1e-3)
    assert all(r.ratio(cmp.floor_um) < 5e-8 for r in cmp.rows)
    assert cmp.rows[-1].max_error_um < 3e-7


def test_case_b_growth_tensors_follow_the_rotation_rules(reference_dir):
    """Fg after each step equals TF's to its float storage: the rigid-rotation correction acts only
    above 0.974 deg of rotation about z, measured in TF's tissue frame (basal axis onto +x)."""
    _assert_growth_gradients_follow_tf(reference_dir / "caseB_wing04_uniform", atol=1e-8)


def _assert_growth_gradients_follow_tf(case, *, atol: float) -> None:
    """Import ``case``, step it as TissueFolding did and check Fg against its Fg.csv after every step."""
    d, _ = import_reference_case(case)
    sim = Simulation(scenario_from_dict(d, str(case / "modelinput")))
    tf = _tf_growth_gradients(case)
    for step in sorted(tf):
        sim.step()
        np.testing.assert_allclose(sim.state.growth_gradients, tf[step], rtol=0, atol=atol)


def _case_c_oriented_corners(sim):
    """(E, 4) whether each corner of the grid cell an element of case C reads (at its pinned
    position) is oriented, i.e. has a planar aspect ratio of at least 1.1."""
    gm = sim.model.growth_sources[0].growth_map
    rel = sim.model.element_centres_relative(sim.mesh.positions_um)
    size = np.array(gm.shape) - 1
    i0 = np.minimum(np.floor(np.clip(rel, 0, 1) * size).astype(int), size - 1)
    rates = np.stack([gm.rates_per_h[i0[:, 0] + a, i0[:, 1] + b] for a, b in ((0, 0), (1, 0), (0, 1), (1, 1))], 1)
    big = np.maximum(abs(rates[..., 0]), abs(rates[..., 1]))
    small = np.minimum(abs(rates[..., 0]), abs(rates[..., 1]))
    return big >= ANISOTROPY_THRESHOLD * small


def _planar_growth_gradient(rates_per_h, angles_deg, dt_h):
    """(E, 3, 3) R(θ) diag(exp(r dt)) R(θ)^T: one step of eq. 15 from Fg = I without rotation."""
    t = np.radians(angles_deg)
    R = np.zeros((len(t), 3, 3))
    R[:, 0, 0], R[:, 0, 1], R[:, 1, 0], R[:, 1, 1], R[:, 2, 2] = np.cos(t), -np.sin(t), np.sin(t), np.cos(t), 1.0
    D = np.einsum("ek,kl->ekl", np.exp(np.asarray(rates_per_h) * dt_h), np.eye(3))
    return R @ D @ R.transpose(0, 2, 1)


def test_case_c_isotropic_corner_rule_on_the_first_step(reference_dir):
    """The rule for near-isotropic grid corners, from TissueFolding's Fg after one step (where
    Fg = R(θ) diag(exp(r dt)) R(θ)^T exactly): with it (grid_isotropic_corners
    'zero_angle_in_sum') every element grows as in TissueFolding to its float storage; with the
    README's rule (their weight dropped) 18 elements of cells with such a corner get other
    orientations (up to 1e-2 on Fg), and those of four-oriented-corner cells are the same."""
    case = reference_dir / "caseC_wing04_grid"
    d, _ = import_reference_case(case)
    sim = Simulation(scenario_from_dict(d, str(case / "modelinput")))
    tf = _tf_growth_gradients(case)[1]
    oriented = _case_c_oriented_corners(sim)
    four_oriented = oriented.all(axis=1)
    assert four_oriented.sum() == 168 and (~oriented).any(axis=1).sum() == 36
    gm = sim.model.growth_sources[0].growth_map
    rel = sim.model.element_centres_relative(sim.mesh.positions_um)
    dt_h = 0.5
    diffs = {}
    for rule in ("zero_angle_in_sum", "dropped"):
        rates, angles = interpolate_growth_map(gm, rel, corner_quarter_turns=True, isotropic_corners=rule)
        fg = _planar_growth_gradient(rates, angles, dt_h)
        diffs[rule] = np.abs(fg - tf).reshape(len(tf), -1).max(axis=1)  # (E,)
    tf_rule, readme_rule = diffs["zero_angle_in_sum"], diffs["dropped"]
    # element 42: oriented corners at -2.0 deg (177.995 in [0, 180)), weight 0.93545; isotropic
    # corners (map angle 59.5 deg, aspect 1.005) at 0, turned to 180: (0.93545 x 177.995 +
    # 0.06455 x 180) / 0.93545 = 190.416, the axis 10.416 deg TissueFolding's Fg has (10.4153)
    _, angles = interpolate_growth_map(gm, rel, corner_quarter_turns=True, isotropic_corners="zero_angle_in_sum")
    eigenvalues, eigenvectors = np.linalg.eigh(tf[42][:2, :2])
    major = eigenvectors[:, np.argmax(eigenvalues)]
    assert np.degrees(np.arctan2(major[1], major[0])) % 180 == pytest.approx(10.4153, abs=1e-3)
    assert angles[42] % 180 == pytest.approx(10.4153, abs=1e-3)
    # measured: 1.04e-9 at most (TF stores rates as float: 6e-10 relative on Fg)
    assert tf_rule.max() < 2e-9
    # the README's rule: 18 elements (9 columns of 2), all in cells with a near-isotropic corner
    assert (readme_rule > 1e-4).sum() == 18 and not (readme_rule[four_oriented] > 1e-8).any()
    assert 1e-2 < readme_rule.max() < 1.1e-2
    # the simulation with the imported scene grows the same
    sim.step()
    np.testing.assert_allclose(sim.state.growth_gradients, tf, rtol=0, atol=2e-9)


def test_case_c_grid_map(reference_dir):
    """Grid map on the columnar layer, pinned, linear: Fg equals TissueFolding's at every step to
    its float storage, the node positions to 7e-9 of its shape change (measured, steps 1-5)."""
    case = reference_dir / "caseC_wing04_grid"
    # Fg measured 1.0e-9 (step 1) to 5.9e-9 (step 5) off: TF's float rates, one rounding per step
    _assert_growth_gradients_follow_tf(case, atol=1e-8)
    _, cmp = _compare(case)
    assert len(cmp.rows) == 6
    # measured max / change 7.9e-9, 7.4e-9, 7.1e-9, 6.9e-9, 6.8e-9 (shape change 0.73-4.74 um);
    # with the README's isotropic-corner rule 2.3e-2 to 1.9e-2 (bench --off grid_isotropic_corners)
    assert all(r.ratio(cmp.floor_um) < 2e-8 for r in cmp.rows)
    assert cmp.rows[-1].max_error_um < 6e-8 and cmp.rows[-1].shape_change_um == pytest.approx(4.74, abs=0.01)


CASE_D = "caseD_morphogenesis_full_04"


def _compare_d(reference_dir, *, rates=None, edit=None, steps=None):
    case = reference_dir / CASE_D
    prepare = None if rates is None else (lambda sim: impose_growth_rates(sim, rates))
    times, positions = run_reference_case(case, steps=steps, edit=edit, prepare=prepare)
    return times, positions, compare_positions(times, positions, read_reference_positions(case))


def test_case_d_first_growth_step_fixes_the_layer_materials(reference_dir):
    """Step 2, the first growth step (contact and remodelling act only on a deformed tissue): the
    importer's layer materials (ECM Poisson ratio 0; the actin row, the whole cell layer on this
    two-row mesh, is middle in the cell layer and takes YoungsModulusMid = 25 Pa) reproduce it to
    TissueFolding's float rates; the specification-like materials (ECM with PoissonsRatio 0.29,
    actin with YoungsModulusApical 100 Pa) do not. Grown instead with the rates TissueFolding's
    case C wrote for the same map, mesh and pinning, it is exact."""
    ref = read_reference_positions(reference_dir / CASE_D)
    # TissueFolding's ECM row (the basal row, 6.25 um) keeps its thickness while stretched in plane
    z0 = ref.positions_um[0, :, 2]
    basal, mid = (np.flatnonzero(np.isclose(z0, z)) for z in (0.0, 6.25))
    above = [mid[np.argmin(np.linalg.norm(ref.positions_um[0, mid, :2] - ref.positions_um[0, i, :2], axis=1))] for i in basal]

    def ecm_thickening_um(p):
        return (p[above, 2] - p[basal, 2]).mean() - 6.25

    assert abs(ecm_thickening_um(ref.positions_um[2])) < 1e-6
    _, positions, cmp = _compare_d(reference_dir, steps=2)
    assert cmp.rows[2].shape_change_um == pytest.approx(0.0325, abs=1e-4)
    assert cmp.rows[2].ratio(cmp.floor_um) < 1e-7  # measured 2.0e-8 (TF's float rates)
    assert abs(ecm_thickening_um(positions[2])) < 1e-6
    _, _, exact = _compare_d(reference_dir, rates=reference_growth_rates(reference_dir / "caseC_wing04_grid"), steps=2)
    assert exact.rows[2].ratio(exact.floor_um) < 1e-10  # measured 3.5e-12

    def ecm_nu(d):
        d["ecm"]["poisson_ratio"] = d["materials"][0]["poisson_ratio"]

    def actin_apical(d):
        d["actin"]["youngs_modulus_pa"] = d["materials"][2]["youngs_modulus_pa"]

    for edit, measured in ((ecm_nu, 0.0529), (actin_apical, 0.632)):
        _, _, cmp = _compare_d(reference_dir, edit=edit, steps=2)
        assert cmp.rows[2].ratio(cmp.floor_um) == pytest.approx(measured, rel=0.02)


def test_case_d_full_morphogenesis_example(reference_dir):
    """All 41 steps of the full example (explicit ECM with remodelling, actin, adhesion, node
    collapse, circumference binding, 5 grid maps) within the issue's 1 % at every step: measured
    6.2e-8 of the shape change at most (TissueFolding's float rates), with the remodelling strain
    at the first Gauss point and the tissue turned back every step (without them 0.54 %,
    docs/verification.md). Remodelling matters (off: 10 %); contact does not act in these 10 h."""
    times, _, cmp = _compare_d(reference_dir)
    assert len(times) == 42 and cmp.rows[-1].step == 41  # 36000 s at 900 s: 41 steps
    # step 1: no growth (the first window opens at 10 s, after the step's start)
    assert cmp.rows[1].max_error_um < 1e-12 and cmp.rows[1].shape_change_um < 1e-12
    ratios = np.array([r.ratio(cmp.floor_um) for r in cmp.rows[1:]])
    assert ratios.max() < 0.01  # the target
    assert ratios.max() < 9e-8  # what was measured (6.2e-8 at step 41)
    assert cmp.rows[-1].shape_change_um == pytest.approx(2.0, abs=0.05)
    _, _, without = _compare_d(reference_dir, edit=lambda d: d["ecm"].pop("remodelling_half_life_s"))
    assert without.worst_ratio == pytest.approx(0.104, rel=0.02)


CASE_F = "caseF_full_06"


@pytest.fixture(scope="module")
def case_f_run(reference_dir):
    """Case F imported and run as TissueFolding ran it: (times, positions, {step: Fg}, mesh)."""
    case = reference_dir / CASE_F
    d, _ = import_reference_case(case)
    sim = Simulation(scenario_from_dict(d, str(case / "modelinput")))
    times, positions, fg = [sim.time_s], [sim.positions_um.copy()], {}
    while not sim.finished:
        sim.step()
        times.append(sim.time_s)
        positions.append(sim.positions_um.copy())
        fg[len(times) - 1] = sim.state.growth_gradients.copy()
    return np.array(times), np.stack(positions), fg, sim.mesh


def test_case_f_three_rows_at_every_step(reference_dir, case_f_run):
    """Case D's modelinput on the 3-row mesh _06 (ECM row, one columnar row, actin row), 12 steps:
    Fg equals TissueFolding's after every step (measured 6.6e-9 at most: its float rates) and the
    positions within 3.3e-8 of its shape change at every step (the issue's target is 1 %).
    Before this case's rules it was 35 % at step 2 rising to 46 % at step 12."""
    case = reference_dir / CASE_F
    times, positions, fg, mesh = case_f_run
    assert mesh.layer_names == ("basal_ecm", "columnar", "apical_actin")
    assert np.bincount(mesh.element_layer).tolist() == [270, 270, 270]
    tf = _tf_growth_gradients(case)
    assert sorted(tf) == sorted(fg) == list(range(1, 13))
    worst_fg = max(np.abs(fg[step] - tf[step]).max() for step in tf)
    assert worst_fg < 1e-8  # the issue asks 1e-6; measured 6.6e-9
    cmp = compare_positions(times, positions, read_reference_positions(case))
    assert len(cmp.rows) == 13 and cmp.rows[1].shape_change_um < 1e-12  # step 1: no growth yet
    ratios = np.array([r.ratio(cmp.floor_um) for r in cmp.rows[1:]])
    assert ratios.max() < 0.01  # the target
    assert ratios.max() < 4.6e-8  # measured 3.3e-8
    assert cmp.rows[-1].shape_change_um == pytest.approx(0.717, abs=1e-3)


def test_case_f_first_growth_step_fixes_the_actin_modulus(reference_dir):
    """On a mesh with a columnar row TissueFolding's actin row takes YoungsModulusApical (100 Pa),
    the columnar row 25 Pa: step 2 (the first growth step) is at its float-rate floor (3.3e-8 of
    the shape change; 1.6e-13 grown with its own rates); the actin row at YoungsModulusMid, the
    rule case D alone suggested, is 35 % off, and the ECM with PoissonsRatio 0.29 instead of 0
    12 %. With the placement rule off (the mesh's own placement) nothing changes here: the actin
    row is apical either way."""
    case = reference_dir / CASE_F
    ref = read_reference_positions(case)

    def step2(edit=None):
        times, positions = run_reference_case(case, steps=2, edit=edit)
        return compare_positions(times, positions, ref).rows[2].ratio(1e-12)

    def actin_mid(d):
        d["actin"]["youngs_modulus_pa"] = d["materials"][0]["youngs_modulus_pa"]

    def ecm_nu(d):
        d["ecm"]["poisson_ratio"] = d["materials"][0]["poisson_ratio"]

    def placement_off(d):
        d["tissuefolding_compat"]["placement_above_ecm"] = False

    assert step2() < 5e-8  # measured 3.3e-8
    times, positions = run_reference_case(case, steps=2, prepare=lambda sim: impose_growth_rates(
        sim, reference_growth_rates(case)))  # TissueFolding's own rates, read back from its step 2
    assert compare_positions(times, positions, ref).rows[2].ratio(1e-12) < 1e-12  # measured 1.6e-13
    assert step2(placement_off) < 5e-8
    assert step2(actin_mid) == pytest.approx(0.350, rel=0.02)
    assert step2(ecm_nu) == pytest.approx(0.120, rel=0.02)


def test_case_f_remodelling_strain_at_the_first_gauss_point(reference_dir):
    """TissueFolding's ECM Fg after step 3 is the remodelling increment of the strain after step 2
    (eq. 20-22; the ECM does not grow): from its own positions after step 2, the strain at the
    first Gauss point (xi = eta = 1/6, zeta = -1/sqrt(3)) reproduces it to 5.6e-12, the element
    centre's is 2.8e-6 off (21 % of the increment), the upper Gauss points' 5.6e-6."""
    from morphofold.physics.prism import reference_quadrature
    from morphofold.physics.remodelling import relaxation_factor, remodelling_increment

    case = reference_dir / CASE_F
    d, _ = import_reference_case(case)
    sim = Simulation(scenario_from_dict(d, str(case / "modelinput")))
    ecm = np.flatnonzero(sim.mesh.element_layer == sim.mesh.layer_names.index("basal_ecm"))
    x2 = read_reference_positions(case).positions_um[2]
    tf = _tf_growth_gradients(case)
    np.testing.assert_allclose(tf[2][ecm], np.broadcast_to(np.eye(3), (ecm.size, 3, 3)), atol=1e-15)
    elements = sim.mesh.elements[ecm]
    _, dN_dX = reference_quadrature(sim.mesh.positions_um[elements])  # (M, 6, 6, 3)
    factor = relaxation_factor(900.0, 8 * 3600.0)
    normals = np.tile([0.0, 0.0, 1.0], (ecm.size, 1))

    def error(F):
        return np.abs(remodelling_increment(F, normals, factor) - tf[3][ecm]).max()

    at_gauss = [error(np.einsum("mai,maj->mij", x2[elements], dN_dX[:, q])) for q in range(6)]
    centre = error(sim.model.deformation_gradient_at_centres(x2)[ecm])
    assert at_gauss[0] < 2e-11  # measured 5.6e-12
    assert 2.5e-6 < centre < 3.1e-6 and min(at_gauss[3:]) > 5e-6
    # the imported scene's own run gives the same after step 3
    for _ in range(3):
        sim.step()
    assert np.abs(sim.state.growth_gradients[ecm] - tf[3][ecm]).max() < 2e-11


def test_case_f_tissue_realignment_and_incremental_binding(reference_dir, case_f_run):
    """TissueFolding's positions after each step carry that step's tilt about y (its basal axis at
    -1.6e-4 rad after every step), so it turns the tissue back at each step start; its
    circumference columns then keep the tilt, their x-y binding acting on increments in the turned
    frame. Without the turn F is 3.4e-3 off at step 12 (at the circumference), with it 3.3e-8."""
    case = reference_dir / CASE_F
    ref = read_reference_positions(case).positions_um
    basal = np.flatnonzero(np.isclose(ref[0, :, 2], 0.0))
    i, j = basal[np.argmin(ref[0, basal, 0])], basal[np.argmax(ref[0, basal, 0])]
    def tilt(x):
        axis = x[j] - x[i]
        return axis[2] / np.linalg.norm(axis)

    # one step's tilt (1.59e-4 to 1.65e-4 rad), not 11 of them at step 12
    assert all(-1.7e-4 < tilt(ref[k]) < -1.5e-4 for k in range(2, 13))
    positions = case_f_run[1]  # imported: turned back at every step start, as TF
    assert all(abs(tilt(positions[k]) - tilt(ref[k])) < 1e-9 for k in range(2, 13))
    times, positions = run_reference_case(
        case, edit=lambda d: d["tissuefolding_compat"].__setitem__("tissue_realignment", False))
    assert tilt(positions[12]) < 10 * tilt(ref[12])  # never turned back: the tilts add up
    off = compare_positions(times, positions, read_reference_positions(case))
    assert off.worst_ratio == pytest.approx(3.38e-3, rel=0.03)
