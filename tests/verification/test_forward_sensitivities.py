"""Forward sensitivities (morphofold.sensitivity.forward: the tangent-linear sweep over the run's
tape) against the discrete adjoint (morphofold.sensitivity.adjoint) on the scenes of the gradient
checks: the two are each other's transpose at the recorded states, so they agree to round-off
(1e-9 relative here) however tightly Newton converged (the scenes keep the default tolerances:
fewer iterations), and a forward derivative with one term dropped does not."""

from __future__ import annotations

import json
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

import morphofold.bespoke.sensitivity_forward as bespoke_forward
from morphofold.config.loader import scenario_from_dict
from morphofold.sensitivity import TargetPositions, gradient_of_run
from morphofold.sensitivity.forward import forward_gradient_of_run
from morphofold.simulation.setup import build_mesh

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from gradient_scene import SMALL, grid_control_growth, with_growth  # noqa: E402

#: nine keys: more than one call of the batched element derivative (bespoke_forward.DIRECTIONS_PER_CALL)
SMALL_KEYS = ["growth[0].rates_per_h[0]", "growth[1].rates_per_h[0]", "growth[1].rates_per_h[2]", "growth[1].angle_deg",
              "materials[0].youngs_modulus_pa", "materials[1].poisson_ratio", "drag.apical_pa_s_per_um",
              "drag.compartments[0].apical_pa_s_per_um", "growth[0].rates_per_h[1]"]


def default_tolerances(text: str) -> str:
    """The scene's TOML without its tight Newton tolerances."""
    return text.replace("update_tolerance_um = 1e-11\n", "").replace("residual_tolerance = 1e-13\n", "")


def objective_of(scene, seed):
    mesh = build_mesh(scene)
    target = mesh.positions_um + np.random.default_rng(seed).normal(size=mesh.positions_um.shape)
    return TargetPositions(target, weights=np.linspace(0.5, 1.5, mesh.num_nodes))


def largest_relative_difference(scene, keys, objective):
    """max over the keys of |forward − adjoint| / |adjoint| (the adjoint's gradients nonzero)."""
    adjoint = gradient_of_run(scene, keys, objective, mode="adjoint")
    forward = forward_gradient_of_run(scene, keys, objective)
    assert forward.objective == pytest.approx(adjoint.objective, rel=1e-12)  # the barrier's sums are threaded
    for key in keys:
        assert abs(adjoint.gradient[key]) > 0, key
    return max(abs(forward.gradient[k] - adjoint.gradient[k]) / abs(adjoint.gradient[k]) for k in keys)


def test_forward_equals_adjoint_for_rates_angle_moduli_and_drag():
    """Two steps of the small half ellipse: growth in one compartment, apical constriction along a
    turned axis (the rotation correction acts), fixed and slave DOFs, per-compartment drag."""
    assert len(SMALL_KEYS) > bespoke_forward.DIRECTIONS_PER_CALL
    scene = scenario_from_dict(tomllib.loads(default_tolerances(SMALL)))
    assert largest_relative_difference(scene, SMALL_KEYS, objective_of(scene, 1)) < 1e-9


def test_forward_equals_adjoint_through_ecm_remodelling():
    text = default_tolerances(SMALL).replace("end_s = 1800.0", "end_s = 2700.0") + """
[ecm]
youngs_modulus_pa = 400.0
remodelling_half_life_h = 0.5
lateral = true
"""
    scene = scenario_from_dict(tomllib.loads(text))
    keys = ["ecm.remodelling_half_life_s", "ecm.youngs_modulus_pa", "growth[0].rates_per_h[0]"]
    assert largest_relative_difference(scene, keys, objective_of(scene, 3)) < 1e-9


def test_forward_equals_adjoint_through_the_barrier():
    """The IPC barrier active from the start (d̂ 2 µm on 3 µm sides: 462 pairs): its exact Hessian
    in the tangent (without it the two differ by 0.1). One step of 450 s: Newton on the
    PSD-projected Hessian converges linearly, so longer runs cost minutes; the steps' chaining is
    checked above."""
    text = default_tolerances(SMALL).replace("end_s = 1800.0", "end_s = 450.0").replace(
        "step_s = 900.0", "step_s = 450.0").replace("[solver]", "[solver]\nmax_newton_iterations = 80")
    scene = scenario_from_dict(tomllib.loads(text + "\n[contact.barrier]\nactivation_distance_um = 2.0\nstiffness = 10.0\n"))
    keys = ["growth[1].rates_per_h[0]", "drag.apical_pa_s_per_um"]
    assert largest_relative_difference(scene, keys, objective_of(scene, 0)) < 1e-9


def test_forward_equals_adjoint_over_a_grid_map_control_grid(data_dir):
    """The 48-64 h experimental map at pinned positions under a 3 × 4 control grid."""
    text = with_growth(grid_control_growth(), default_tolerances(SMALL))
    scene = scenario_from_dict(tomllib.loads(text), data_dir=data_dir)
    keys = ["growth[0].control[0,1]", "growth[0].control[1][2]", "growth[0].control[2,3]", "growth[0].scale"]
    assert largest_relative_difference(scene, keys, objective_of(scene, 5)) < 1e-9


def test_dropping_the_drag_s_dependence_on_the_previous_positions_breaks_the_agreement(monkeypatch):
    """The drag's coefficients are areas at x_{n-1} (eq. 14); without their derivative the forward
    gradient of the drag-dominated run is off by far more than the tolerance above."""
    exact = bespoke_forward.area_directional_derivatives

    def without_area_change(p, p_dot):
        area, d_area = exact(p, p_dot)
        return area, np.zeros_like(d_area)

    monkeypatch.setattr(bespoke_forward, "area_directional_derivatives", without_area_change)
    scene = scenario_from_dict(tomllib.loads(default_tolerances(SMALL)))
    assert largest_relative_difference(scene, SMALL_KEYS[:2], objective_of(scene, 1)) > 1e-6


def test_auto_takes_forward_sensitivities_up_to_four_parameters(monkeypatch):
    import morphofold.sensitivity.forward as forward

    swept, exact = [], forward.forward_sweep
    monkeypatch.setattr(forward, "forward_sweep", lambda *args: swept.append(len(args[2])) or exact(*args))
    scene = scenario_from_dict(tomllib.loads(default_tolerances(SMALL).replace("end_s = 1800.0", "end_s = 900.0")))
    objective = objective_of(scene, 1)
    few, more = (gradient_of_run(scene, SMALL_KEYS[:n], objective) for n in (4, 5))  # mode="auto"
    assert swept == [4]
    assert few.gradient == pytest.approx({k: more.gradient[k] for k in few.gradient}, rel=1e-9)


def test_an_unknown_mode_is_refused():
    scene = scenario_from_dict(tomllib.loads(default_tolerances(SMALL)))
    with pytest.raises(ValueError, match="mode 'backward'"):
        gradient_of_run(scene, SMALL_KEYS[:1], objective_of(scene, 1), mode="backward")


def test_the_gradient_command_s_forward_mode_prints_the_adjoint_s_gradient(tmp_path):
    """``morphofold gradient ... --mode forward`` against ``--mode adjoint`` on one step, with a
    run directory as the target; a bad mode is one line, exit 2."""
    from typer.testing import CliRunner

    from morphofold.cli.main import app

    runner = CliRunner()
    text = default_tolerances(SMALL).replace("end_s = 1800.0", "end_s = 900.0")
    (tmp_path / "scene.toml").write_text(text)
    (tmp_path / "target.toml").write_text(text.replace("rates_per_h = [0.05, 0.02, 0.0]", "rates_per_h = [0.08, 0.02, 0.0]"))
    run = runner.invoke(app, ["run", str(tmp_path / "target.toml"), "--out", str(tmp_path / "target"), "--quiet"])
    assert run.exit_code == 0, run.output
    args = ["gradient", str(tmp_path / "scene.toml"), "--objective", f"positions:{tmp_path / 'target'}", "--json",
            "--param", "growth[0].rates_per_h[0]", "--param", "drag.apical_pa_s_per_um"]
    adjoint, forward = (runner.invoke(app, args + ["--mode", mode]) for mode in ("adjoint", "forward"))
    assert adjoint.exit_code == 0 and forward.exit_code == 0, adjoint.output + forward.output
    adjoint, forward = json.loads(adjoint.stdout), json.loads(forward.stdout)
    assert all(abs(v) > 0 for v in adjoint["gradient"].values())
    assert forward["gradient"] == pytest.approx(adjoint["gradient"], rel=1e-9)
    bad = runner.invoke(app, args + ["--mode", "backward"])
    assert bad.exit_code == 2
    assert bad.stderr.strip().splitlines() == ["error: --mode backward: one of auto, adjoint, forward"]
