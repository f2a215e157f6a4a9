"""Random scenes (hypothesis) within the documented ranges: no crash; a failure is a clean
StepFailedError naming the time and the elements.

Ranges (docs/accuracy.md, "Stability"): a disc of 16-30 µm diameter, target side 4-8 µm, one or
two layers of 1-8 µm with 1-2 rows, Young's modulus 10-5000 Pa and Poisson ratio 0-0.45 per
layer, in-plane growth rates -0.05 to 0.25 per hour and 0-0.1 along z per layer, drag 1-16000
Pa·s/µm apical and basal, three steps of 300-3600 s, half or whole domain. Every scene must
either complete (finite positions, no inverted element) or stop with StepFailedError whose time
lies in the run and whose message says where; any other exception fails the test.
"""

from __future__ import annotations

import numpy as np
import pytest
from healthy import assert_healthy
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from morphofold.config.loader import scenario_from_dict
from morphofold.simulation.simulation import Simulation
from morphofold.simulation.stepper import StepFailedError

layer = st.fixed_dictionaries({
    "thickness_um": st.floats(1.0, 8.0), "rows": st.integers(1, 2),
    "youngs_modulus_pa": st.floats(10.0, 5000.0), "poisson_ratio": st.floats(0.0, 0.45),
    "rx": st.floats(-0.05, 0.25), "ry": st.floats(-0.05, 0.25), "rz": st.floats(0.0, 0.1),
})
scene = st.fixed_dictionaries({
    "diameter_um": st.floats(16.0, 30.0), "side_um": st.floats(4.0, 8.0),
    "layers": st.lists(layer, min_size=1, max_size=2), "apical_drag": st.floats(1.0, 16000.0),
    "basal_drag": st.floats(1.0, 16000.0), "step_s": st.floats(300.0, 3600.0), "half": st.booleans(),
})


def _scenario(p: dict, engine: str):
    names = [f"layer{i}" for i in range(len(p["layers"]))]
    return scenario_from_dict({
        "scenario": {"name": "random"},
        "mesh": {"outline": "circle", "length_x_um": p["diameter_um"], "target_side_um": p["side_um"],
                 "half_domain": p["half"],
                 "layers": [{"name": n, "thickness_um": L["thickness_um"], "rows": L["rows"]}
                            for n, L in zip(names, p["layers"])]},
        "materials": [{"layers": [n], "youngs_modulus_pa": L["youngs_modulus_pa"], "poisson_ratio": L["poisson_ratio"]}
                      for n, L in zip(names, p["layers"])],
        "drag": {"apical_pa_s_per_um": p["apical_drag"], "basal_pa_s_per_um": p["basal_drag"]},
        "growth": [{"type": "uniform", "rates_per_h": [L["rx"], L["ry"], L["rz"]], "layers": [n]}
                   for n, L in zip(names, p["layers"])],
        "contact": {"packing": False, "adhesion": False, "collapse": False},
        "solver": {"engine": engine},
        "time": {"end_s": 3 * p["step_s"], "step_s": p["step_s"]},
        "output": {"pictures": False},
    }, "random scene")


def _run(p: dict, engine: str):
    """Run a random scene: (simulation, the StepFailedError or None)."""
    sim = Simulation(_scenario(p, engine))
    try:
        sim.run()
    except StepFailedError as exc:
        return sim, exc
    return sim, None


def _expected_det_fg(p: dict, sim) -> np.ndarray:
    """(E,) det Fg = exp((r_x + r_y + r_z) t) of each element's layer (eq. 15: the rotations of
    R_er and R_gr leave the determinant alone), t the time the state reached."""
    hours = (sim.state.time_s - sim.scenario.time.start_s) / 3600.0
    rate_sum = np.array([L["rx"] + L["ry"] + L["rz"] for L in p["layers"]])
    return np.exp(rate_sum[sim.mesh.element_layer] * hours)


def _assert_clean_outcome(p: dict, sim, failure) -> None:
    """A completed run reaches its end with a valid state whose growth is the analytic one; a
    failed one names its time within the run and keeps the last good state (also valid)."""
    if failure is not None:
        assert sim.scenario.time.start_s <= failure.time_s <= sim.scenario.time.end_s
        assert f"failed at t = {failure.time_s:.6g} s" in str(failure)
        assert failure.elements.size == 0 or "elements involved" in str(failure)
        assert sim.state.time_s <= failure.time_s  # the kept state is the last good one
    else:
        assert sim.finished and sim.state.time_s == pytest.approx(sim.scenario.time.end_s)
    assert_healthy(sim.model, sim.state)
    np.testing.assert_allclose(np.linalg.det(sim.state.growth_gradients), _expected_det_fg(p, sim), rtol=1e-10)


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True)
@given(scene)
def test_random_scenes_bespoke(p):
    sim, failure = _run(p, "bespoke")
    _assert_clean_outcome(p, sim, failure)


@settings(max_examples=4, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True)
@given(scene)
def test_random_scenes_fenicsx(p):
    sim, failure = _run(p, "fenicsx")
    _assert_clean_outcome(p, sim, failure)
    assert type(sim.model).__name__ == "FenicsxEngine"


@pytest.mark.parametrize("engine", ["bespoke", "fenicsx"])
def test_the_failure_branch_a_scene_whose_solver_may_not_converge_fails_cleanly(engine):
    """No scene inside the ranges failed (measured: 8 + 4 here, 20 + 20 in bench/bench_stability.py),
    so the failure branch is checked on one outside them: one Newton iteration allowed, no halving."""
    p = {"diameter_um": 20.0, "side_um": 5.0, "half": True, "apical_drag": 100.0, "basal_drag": 10.0, "step_s": 1800.0,
         "layers": [{"thickness_um": 4.0, "rows": 2, "youngs_modulus_pa": 100.0, "poisson_ratio": 0.3,
                     "rx": 0.25, "ry": 0.0, "rz": 0.0}]}
    scenario = _scenario(p, engine)
    scenario = scenario.model_copy(update={"solver": scenario.solver.model_copy(
        update={"max_newton_iterations": 1, "max_step_halvings": 0})})
    sim = Simulation(scenario)
    with pytest.raises(StepFailedError) as info:
        sim.run()
    assert info.value.time_s == 0.0 and info.value.step_index == 1
    assert str(info.value).startswith("step 1 failed at t = 0 s (0 h) with sub-step 1800 s: no convergence in 1 Newton iteration")
    assert sim.state.time_s == 0.0 and np.array_equal(sim.state.positions_um, sim.mesh.positions_um)  # state kept
