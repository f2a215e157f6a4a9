"""Gradients of a run (morphofold.sensitivity, the discrete adjoint on the bespoke engine) against
central finite differences of whole runs, and the growth kinematics' derivatives (JAX) against
central differences of the NumPy kinematics the runs use."""

from __future__ import annotations

import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from morphofold.config.loader import load_scenario, scenario_from_dict
from morphofold.physics.growth_kinematics import rigid_rotation_angle_z
from morphofold.physics.tissue_growth import TissueGrowth
from morphofold.sensitivity import (
    ParameterError,
    TargetPositions,
    gradient_of_run,
    parameter_value,
    with_parameters,
)
from morphofold.sensitivity.growth_adjoint import growth_vjp, rotation_angle_z_jax
from morphofold.simulation.setup import build_mesh, growth_sources

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from gradient_scene import SMALL, grid_control_growth, small_scene, with_growth  # noqa: E402
from gradient_scene import central_difference_of_runs as central_difference  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]

def tight(scene):
    """The scene with Newton converged to round-off (finite differences of runs need it)."""
    solver = scene.solver.model_copy(update={"update_tolerance_um": 1e-11, "residual_tolerance": 1e-13})
    return scene.model_copy(update={"solver": solver})



def assert_gradient_matches_differences(scene, keys, objective, rtol=1e-5):
    # the adjoint itself (mode="auto" would take forward sensitivities for a few keys: those are
    # checked against the adjoint in test_forward_sensitivities.py)
    result = gradient_of_run(scene, keys, objective, mode="adjoint")
    for key in keys:
        fd = central_difference(scene, key, objective)
        assert abs(fd) > 0, key
        assert result.gradient[key] == pytest.approx(fd, rel=rtol), key
    return result


def test_the_adjoint_gradient_of_a_small_run_matches_central_differences():
    scene = small_scene()
    mesh = build_mesh(scene)
    assert 200 <= mesh.num_elements <= 600
    target = mesh.positions_um + np.random.default_rng(1).normal(size=mesh.positions_um.shape)
    objective = TargetPositions(target, weights=np.linspace(0.5, 1.5, mesh.num_nodes))
    keys = ["growth[0].rates_per_h[0]", "growth[1].rates_per_h[0]", "growth[1].rates_per_h[2]", "growth[1].angle_deg",
            "materials[0].youngs_modulus_pa", "materials[1].poisson_ratio", "drag.apical_pa_s_per_um",
            "drag.compartments[0].apical_pa_s_per_um"]
    result = assert_gradient_matches_differences(scene, keys, objective)
    assert result.parameters["growth[1].angle_deg"] == 20.0
    assert result.objective == pytest.approx(objective.value_and_gradient(result.final_positions_um)[0])


def test_the_default_demo_cut_short_matches_central_differences():
    scene = tight(load_scenario(ROOT / "demos" / "default.toml"))
    scene = scene.model_copy(update={"time": scene.time.model_copy(update={"end_s": 1800.0})})
    mesh = build_mesh(scene)
    hinge = mesh.compartment_mask("hinge")
    nodes = np.unique(mesh.elements[hinge])
    # the hinge's nodes pulled 2 µm down: the fold's direction
    target = mesh.positions_um.copy()
    target[nodes, 2] -= 2.0
    objective = TargetPositions(target)
    keys = ["growth[1].rates_per_h[0]", "growth[0].rates_per_h[1]", "materials[3].youngs_modulus_pa",
            "drag.compartments[0].apical_pa_s_per_um"]
    assert_gradient_matches_differences(scene, keys, objective)


#: the small scene with the explicit ECM (basal and lateral) remodelling with a half-life of 0.5 h
ECM = SMALL.replace("end_s = 1800.0", "end_s = 2700.0") + """
[ecm]
youngs_modulus_pa = 400.0
remodelling_half_life_h = 0.5
lateral = true
"""


def test_gradients_through_ecm_remodelling_match_central_differences():
    scene = scenario_from_dict(tomllib.loads(ECM))
    mesh = build_mesh(scene)
    assert {"basal_ecm", "lateral_ecm"} <= set(mesh.layer_names)
    objective = TargetPositions(mesh.positions_um + np.random.default_rng(3).normal(size=mesh.positions_um.shape))
    keys = ["ecm.remodelling_half_life_s", "ecm.youngs_modulus_pa", "growth[0].rates_per_h[0]"]
    assert_gradient_matches_differences(scene, keys, objective)


def test_the_jax_remodelling_equals_the_numpy_updater():
    from morphofold.sensitivity.remodelling_adjoint import RemodellingAdjoint
    from morphofold.simulation.remodelling import ECMRemodelling
    from morphofold.state import TissueState

    scene = scenario_from_dict(tomllib.loads(ECM))
    mesh = build_mesh(scene)
    growth = TissueGrowth(mesh)
    ecm = np.isin(mesh.element_layer, [mesh.layer_names.index(n) for n in ("basal_ecm", "lateral_ecm")])
    updater = ECMRemodelling(ecm, 1800.0)
    x = _turned_configuration(mesh)
    rng = np.random.default_rng(4)
    fg = np.eye(3) + 0.03 * rng.normal(size=(mesh.num_elements, 3, 3))

    class Model:  # what the updater reads of an engine
        def deformation_gradient_at_centres(self, positions):
            return growth.deformation_gradient_at_centres(positions)

    Model.mesh = mesh
    state = TissueState(0.0, 0, x, fg)
    expected = updater.before_step(Model(), state, 900.0).growth_gradients
    assert not np.allclose(expected[ecm], fg[ecm])  # it remodels
    got = RemodellingAdjoint(updater, mesh, growth._centre_grad).value(x, fg, 900.0)
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-13)


def grid_scene(data_dir):
    """The small scene grown by the experimental 48-64 h map read at pinned positions, under a 3 × 4
    control grid (not flat, so every control value matters differently)."""
    text = with_growth(grid_control_growth())
    return scenario_from_dict(tomllib.loads(text), data_dir=data_dir)


def test_gradients_over_a_grid_map_control_grid_match_central_differences(data_dir):
    scene = grid_scene(data_dir)
    mesh = build_mesh(scene)
    objective = TargetPositions(mesh.positions_um + np.random.default_rng(5).normal(size=mesh.positions_um.shape))
    keys = ["growth[0].control[0,1]", "growth[0].control[1][2]", "growth[0].control[2,3]", "growth[0].scale"]
    result = assert_gradient_matches_differences(scene, keys, objective)
    assert result.parameters["growth[0].control[1][2]"] == 2.0
    # the control grid multiplies the map's rates: with all of it at c, the run is that of scale c
    flat = with_parameters(scene, {f"growth[0].control[{a},{b}]": 1.0 for a in range(3) for b in range(4)})
    scaled = with_parameters(flat, {"growth[0].scale": 1.3})
    flat = with_parameters(flat, {f"growth[0].control[{a},{b}]": 1.3 for a in range(3) for b in range(4)})
    np.testing.assert_allclose(gradient_of_run(flat, [], objective).final_positions_um,
                               gradient_of_run(scaled, [], objective).final_positions_um, atol=1e-9)


def test_gradients_through_the_barrier_match_central_differences():
    """The IPC barrier active between the boundary's primitives (d̂ 2 µm on 3 µm sides: hundreds of
    pairs from the start); the run's Hessian is PSD-projected, the adjoint's is exact. Newton is
    converged less tightly than elsewhere (the projected Hessian converges linearly)."""
    text = SMALL.replace("end_s = 1800.0", "end_s = 900.0").replace(
        "update_tolerance_um = 1e-11", "update_tolerance_um = 1e-9\nmax_newton_iterations = 80").replace(
        "residual_tolerance = 1e-13", "residual_tolerance = 1e-11")
    scene = scenario_from_dict(tomllib.loads(text + "\n[contact.barrier]\nactivation_distance_um = 2.0\nstiffness = 10.0\n"))
    mesh = build_mesh(scene)
    objective = TargetPositions(mesh.positions_um + np.random.default_rng(0).normal(size=mesh.positions_um.shape))
    from morphofold.simulation.simulation import Simulation

    sim = Simulation(scene.model_copy(update={"solver": scene.solver.model_copy(update={"engine": "bespoke"})}))
    sim.run()
    assert sim.reports[-1].counts["barrier_pairs"] > 100
    assert_gradient_matches_differences(scene, ["growth[1].rates_per_h[0]"], objective)


def test_without_parameters_only_the_objective_is_computed():
    scene = small_scene()
    mesh = build_mesh(scene)
    result = gradient_of_run(scene, [], TargetPositions(mesh.positions_um))
    assert result.gradient == {} and result.parameters == {} and result.objective > 0


def test_an_objective_s_parameter_term_adds_to_the_objective_and_the_gradient():
    scene = small_scene()
    mesh = build_mesh(scene)
    target = mesh.positions_um + 0.3
    key = "growth[0].rates_per_h[0]"

    class Regularised(TargetPositions):
        def parameter_term(self, values):  # ½ 100 (r − 0.04)², (1/h)⁻²
            r = values[key]
            return 50.0 * (r - 0.04) ** 2, {key: 100.0 * (r - 0.04)}

    plain = gradient_of_run(scene, [key], TargetPositions(target))
    regularised = gradient_of_run(scene, [key], Regularised(target))
    assert regularised.objective == pytest.approx(plain.objective + 50.0 * 0.01**2, rel=1e-12)
    assert regularised.gradient[key] == pytest.approx(plain.gradient[key] + 1.0, rel=1e-12)


def test_parameter_keys_read_and_write_the_scene_values():
    scene = small_scene()
    assert parameter_value(scene, "growth[1].rates_per_h[0]") == -0.1
    assert parameter_value(scene, "drag.compartments[0].apical_pa_s_per_um") == 500.0
    moved = with_parameters(scene, {"growth[1].rates_per_h[0]": -0.2, "materials[0].youngs_modulus_pa": 60.0})
    assert parameter_value(moved, "growth[1].rates_per_h[0]") == -0.2
    assert parameter_value(moved, "materials[0].youngs_modulus_pa") == 60.0
    assert parameter_value(moved, "growth[0].rates_per_h[0]") == 0.05  # the rest as it was
    for bad in ("growth[5].rates_per_h[0]", "drag.nothing", "growth[0]", "growth[0].compartments[0]", "3x"):
        with pytest.raises(ParameterError, match="parameter"):
            parameter_value(scene, bad)
    with pytest.raises(ParameterError, match="materials"):
        with_parameters(scene, {"materials[0].youngs_modulus_pa": -1.0})  # the schema refuses E <= 0
    with pytest.raises(ParameterError, match="not a differentiable"):
        gradient_of_run(scene, ["time.step_s"], TargetPositions(np.zeros((1, 3))))


def _turned_configuration(mesh, angle_rad=0.4, shear=0.15):
    """The reference turned about z and sheared: every element has a rigid rotation about z."""
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    X = mesh.positions_um
    x = X @ rot.T
    x[:, 0] += shear * X[:, 1] + 0.002 * X[:, 0] ** 2
    return x


def test_the_jax_growth_kinematics_equal_the_numpy_ones_and_differentiate_like_them():
    scene = small_scene()
    mesh = build_mesh(scene)
    growth = TissueGrowth(mesh, growth_sources(scene, mesh))
    x = _turned_configuration(mesh)
    F = growth.deformation_gradient_at_centres(x)
    from morphofold.bespoke._jax import enable_x64

    with enable_x64(True):
        theta_jax = np.asarray(rotation_angle_z_jax(F))
    np.testing.assert_allclose(theta_jax, rigid_rotation_angle_z(F), atol=1e-13)

    E = mesh.num_elements
    rng = np.random.default_rng(2)
    fg_prev = np.eye(3) + 0.05 * rng.normal(size=(E, 3, 3))
    rates = rng.normal(scale=1e-5, size=(2, E, 3))
    angles = rng.uniform(0, np.pi, size=(2, E))
    durations = np.full((2, E), 900.0)
    weights = rng.normal(size=(E, 3, 3))

    def numpy_objective(x_):
        theta = rigid_rotation_angle_z(growth.deformation_gradient_at_centres(x_))
        from morphofold.physics.growth_kinematics import growth_increment

        fg = fg_prev
        for s in range(2):
            fg = growth_increment(rates[s], angles[s], durations[s], theta) @ fg
        return float(np.sum(weights * fg)), fg

    value, fg_numpy = numpy_objective(x)
    x_bar, fg_bar, rates_bar, angles_bar = growth_vjp(x, fg_prev, rates, angles, durations, mesh.elements,
                                                      growth._centre_grad, np.ones(E), weights)
    # the positions' cotangent against central differences of the NumPy kinematics (SVD polar)
    h = 1e-4  # µm: truncation ~h² below the round-off of the summed objective at smaller steps
    largest = np.argsort(np.abs(x_bar).reshape(-1))[-4:]  # the DOFs θ_z depends on most, and random ones
    dofs = np.concatenate([largest, rng.integers(0, 3 * mesh.num_nodes, 4)])
    for node, axis in [divmod(int(d), 3) for d in dofs]:
        up, down = x.copy(), x.copy()
        up[node, axis] += h
        down[node, axis] -= h
        fd = (numpy_objective(up)[0] - numpy_objective(down)[0]) / (2 * h)
        assert x_bar[node, axis] == pytest.approx(fd, rel=1e-6, abs=1e-6 * np.abs(x_bar).max())
    # linear in Fg_{n-1}: its cotangent reproduces the value
    assert float(np.sum(fg_bar * fg_prev)) == pytest.approx(value, rel=1e-12)
    e, c = 7, 1
    up, down = rates.copy(), rates.copy()
    up[0, e, c] += 1e-9
    down[0, e, c] -= 1e-9
    rates_backup = rates.copy()
    rates[:] = up
    v_up = numpy_objective(x)[0]
    rates[:] = down
    v_down = numpy_objective(x)[0]
    rates[:] = rates_backup
    assert rates_bar[0, e, c] == pytest.approx((v_up - v_down) / 2e-9, rel=1e-6)
    assert np.isfinite(fg_numpy).all()
