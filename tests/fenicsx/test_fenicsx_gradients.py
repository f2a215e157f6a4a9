"""Gradients of runs on the FEniCSx engine (morphofold.fenicsx.sensitivity, the discrete adjoint):
equal to the bespoke engine's (JAX) within 1e-8 relative on the small scene and on a grid-map
scene with the ECM, its remodelling and the barrier; equal to central differences of whole
FEniCSx runs; and the UFL pullback of the elastic residual to x, Fg, E and ν equal to central
differences of the FEniCSx residual."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from morphofold.physics.elastic_constants import lame_parameters
from morphofold.sensitivity import TargetPositions, gradient_of_run, parameter_value
from morphofold.simulation.setup import build_mesh
from morphofold.simulation.simulation import Simulation

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))
from gradient_scene import small_scene  # noqa: E402
from gradient_scenes_fenicsx import grid_ecm_barrier_scene  # noqa: E402

SMALL_KEYS = ["growth[0].rates_per_h[0]", "growth[1].rates_per_h[0]", "growth[1].rates_per_h[2]", "growth[1].angle_deg",
              "materials[0].youngs_modulus_pa", "materials[1].poisson_ratio", "drag.apical_pa_s_per_um",
              "drag.basal_pa_s_per_um", "drag.compartments[0].apical_pa_s_per_um"]


def small_objective(scene):
    mesh = build_mesh(scene)
    target = mesh.positions_um + np.random.default_rng(1).normal(size=mesh.positions_um.shape)
    return TargetPositions(target, weights=np.linspace(0.5, 1.5, mesh.num_nodes))


@pytest.fixture(scope="module")
def small_fenicsx():
    scene = small_scene()
    assert scene.solver.engine == "bespoke"
    objective = small_objective(scene)
    return scene, objective, gradient_of_run(scene, SMALL_KEYS, objective, engine="fenicsx")


def assert_engines_agree(bespoke, fenicsx, keys):
    assert fenicsx.objective == pytest.approx(bespoke.objective, rel=1e-10)
    for key in keys:
        assert abs(bespoke.gradient[key]) > 0, key
        assert fenicsx.gradient[key] == pytest.approx(bespoke.gradient[key], rel=1e-8), key


def test_the_small_scene_s_gradient_on_fenicsx_equals_the_bespoke_engine_s(small_fenicsx):
    scene, objective, fenicsx = small_fenicsx
    bespoke = gradient_of_run(scene, SMALL_KEYS, objective)  # engine=None: the scene's own, bespoke
    assert_engines_agree(bespoke, fenicsx, SMALL_KEYS)


def test_the_fenicsx_gradient_matches_central_differences_of_fenicsx_runs(small_fenicsx):
    scene, objective, fenicsx = small_fenicsx
    for key in ("growth[1].rates_per_h[0]", "materials[1].poisson_ratio"):
        v = parameter_value(scene, key)
        h = 1e-4 * abs(v)
        up, down = (gradient_of_run(scene, [], objective, engine="fenicsx", values={key: v + s * h}).objective
                    for s in (1, -1))
        assert fenicsx.gradient[key] == pytest.approx((up - down) / (2 * h), rel=1e-5), key


def test_grid_map_ecm_remodelling_and_barrier_gradients_on_fenicsx_equal_the_bespoke_engine_s(data_dir):
    scene = grid_ecm_barrier_scene(data_dir)
    mesh = build_mesh(scene)
    assert {"basal_ecm", "lateral_ecm"} <= set(mesh.layer_names)
    objective = TargetPositions(mesh.positions_um + np.random.default_rng(5).normal(size=mesh.positions_um.shape))
    keys = ["growth[0].control[0,1]", "growth[0].control[1][2]", "growth[0].scale", "ecm.remodelling_half_life_s",
            "ecm.youngs_modulus_pa"]
    sim = Simulation(scene.model_copy(update={"solver": scene.solver.model_copy(update={"engine": "fenicsx"})}))
    sim.run()
    assert min(r.counts["barrier_pairs"] for r in sim.reports) > 100  # the barrier acts at every step
    assert_engines_agree(gradient_of_run(scene, keys, objective, engine="bespoke"),
                         gradient_of_run(scene, keys, objective, engine="fenicsx"), keys)


def test_the_ufl_pullback_equals_central_differences_of_the_fenicsx_residual():
    from morphofold.fenicsx.sensitivity import FenicsxSensitivity

    scene = small_scene()
    engine = Simulation(scene.model_copy(update={"solver": scene.solver.model_copy(update={"engine": "fenicsx"})})).model
    problem, mesh = engine.problem, engine.mesh
    rng = np.random.default_rng(7)
    E, nu = problem.youngs_modulus_pa, problem.poisson_ratio
    x = mesh.positions_um + 0.2 * rng.normal(size=mesh.positions_um.shape)
    fg = np.eye(3) + 0.05 * rng.normal(size=(mesh.num_elements, 3, 3))
    w = rng.normal(size=mesh.num_dofs)
    no_drag = np.zeros(mesh.num_elements)  # η = 0: the elastic part alone
    xn_bar, xp_bar, fg_bar, e_bar, nu_bar, *_ = FenicsxSensitivity(engine).residual_pullback(
        x, mesh.positions_um, fg, E, nu, no_drag, no_drag, 900.0, w)
    assert not np.any(xp_bar)

    def w_dot_residual(x_, fg_, E_=E, nu_=nu) -> float:
        mu, lam = lame_parameters(E_, nu_)
        engine.shear_modulus_fn.x.array[engine._scalar_dofs] = mu[engine.local_cells]
        engine.lame_lambda_fn.x.array[engine._scalar_dofs] = lam[engine.local_cells]
        engine.set_growth_gradients(fg_)
        return float(w @ engine.evaluate_full(np.asarray(x_).reshape(-1)))

    def check(cotangent, fd):
        h = 1e-5
        assert abs(cotangent) > 0
        assert cotangent == pytest.approx((fd(h) - fd(-h)) / (2 * h), rel=1e-6)

    dx, dfg = rng.normal(size=x.shape), rng.normal(size=fg.shape)
    dE, dnu = E * rng.uniform(0.5, 1.5, E.shape), 0.1 * rng.uniform(0.5, 1.5, nu.shape)
    check(np.sum(xn_bar * dx), lambda h: w_dot_residual(x + h * dx, fg))
    check(np.sum(fg_bar * dfg), lambda h: w_dot_residual(x, fg + h * dfg))
    check(e_bar @ dE, lambda h: w_dot_residual(x, fg, E + h * dE))
    check(nu_bar @ dnu, lambda h: w_dot_residual(x, fg, E, nu + h * dnu))


def test_morphofold_gradient_and_fit_take_the_engine(tmp_path):
    import json

    from gradient_scene import SMALL
    from typer.testing import CliRunner

    from morphofold.cli.main import app
    from morphofold.config.loader import load_scenario
    from morphofold.fitting import objective_from_spec

    runner = CliRunner()
    scene = tmp_path / "scene.toml"
    scene.write_text(SMALL.replace("end_s = 1800.0", "end_s = 900.0"))
    target = tmp_path / "target.toml"
    target.write_text(scene.read_text().replace("rates_per_h = [0.05, 0.02, 0.0]", "rates_per_h = [0.08, 0.02, 0.0]"))
    assert runner.invoke(app, ["run", str(target), "--out", str(tmp_path / "target"), "--quiet"]).exit_code == 0
    key, spec = "growth[0].rates_per_h[0]", f"positions:{tmp_path / 'target'}"
    result = runner.invoke(app, ["gradient", str(scene), "--objective", spec, "--param", key, "--engine", "fenicsx",
                                 "--json"])
    assert result.exit_code == 0, result.output
    scenario = load_scenario(scene)
    expected = gradient_of_run(scenario, [key], objective_from_spec(spec, scenario), engine="fenicsx")
    assert json.loads(result.stdout)["gradient"][key] == pytest.approx(expected.gradient[key], rel=1e-12)
    assert expected.gradient[key] < 0  # a faster rate moves towards the target
    for command in (["gradient", str(scene), "--objective", spec], ["fit", str(scene), "--out", str(tmp_path / "fit")]):
        bad = runner.invoke(app, command + ["--engine", "jax"])
        assert bad.exit_code == 2
        assert bad.stderr.strip().splitlines() == ["error: --engine jax: not an engine (bespoke or fenicsx)"]


def test_morphofold_fit_runs_on_the_engine_it_is_given(tmp_path):
    import json

    from tiny_scenario import tiny_scenario_toml
    from typer.testing import CliRunner

    from morphofold.cli.main import app

    scene = tmp_path / "scene.toml"
    scene.write_text(tiny_scenario_toml(end_s=900.0, interval_s=900.0, checkpoint_every=0)
                     + '\n[solver]\nengine = "bespoke"\n[fit]\nobjective = "folds:0.5"\nengine = "bespoke"\n'
                     + '[fit.optimizer]\nmaxiter = 1\n[[fit.parameters]]\nkey = "growth[0].rates_per_h[0]"\n'
                     + 'lower = 0.0\nupper = 0.06\n')
    result = CliRunner().invoke(app, ["fit", str(scene), "--out", str(tmp_path / "fit"), "--engine", "fenicsx", "--quiet"])
    assert result.exit_code == 0, result.output
    assert json.loads((tmp_path / "fit" / "fit.json").read_text())["fit"]["engine"] == "fenicsx"



def test_the_factorized_tangent_solves_k_r_of_each_binding_set_in_turn():
    """tangent_factor's solve against NumPy's with the sub-step's K_r, for binding sets (adhesion)
    of other sizes one after the other: each new layout's K_r is factorized afresh."""
    from mpi_contact_scene import binding_scene

    from morphofold.contact.model import ADHESION_KEY
    from morphofold.fenicsx.engine import FenicsxEngine
    from morphofold.fenicsx.sensitivity import FenicsxSensitivity

    engine = binding_scene(FenicsxEngine, steps=0)[3]
    mesh = engine.mesh
    backend = FenicsxSensitivity(engine)
    free = np.flatnonzero(mesh.node_surface != 0)
    rng = np.random.default_rng(3)
    fg = np.tile(np.eye(3), (mesh.num_elements, 1, 1))
    none = np.zeros((0, 2), np.int64)
    sizes = []
    for bindings in (none, np.array([[free[0], free[4]]]), np.array([[free[1], free[5]], [free[2], free[6]]]), none):
        extras = {ADHESION_KEY: bindings}
        reduced = engine.problem.reduced_for(bindings)
        x = reduced.enforce(mesh.positions_um.reshape(-1) + 0.01 * rng.normal(size=mesh.num_dofs))
        system, factor = backend.tangent_factor(mesh.positions_um, fg, 360.0, extras, x)
        assert system.reduced is reduced
        order = system.substep.rl.petsc_index  # K_r's rows in PETSc's order
        K = system.substep.reduced_jacobian(x).toarray()[np.ix_(order, order)]
        b = rng.normal(size=reduced.num_reduced)
        expected = np.linalg.solve(K, b)
        np.testing.assert_allclose(factor.solve(b), expected, rtol=0, atol=1e-10 * np.abs(expected).max())
        sizes.append(reduced.num_reduced)
    assert len(set(sizes)) == 3
