"""The adaptive time step ([time.adaptive], morphofold.simulation.adaptive_step) on both engines.

The scene with an analytic answer is a confined column: a disc of prisms one row thick, basal
nodes fixed, apical nodes free only in z, growing along z for 1.3 h and then relaxing against
the apical drag. Every prism then deforms homogeneously, F = diag(1, 1, h/H), and the apical
height h obeys the scalar ODE η dh/dt = -σ_zz(s), s = h / (H g(t)), with the compressible
neo-Hookean σ_zz = (μ (s² - 1) + λ ln s) / s (the Cauchy stress of morphofold.physics:
the finite elements are exact for a homogeneous F, so only the time discretisation is left).
Backward Euler of that ODE with the run's own step lengths is what the run must reproduce, to
the Newton tolerance, with fixed and with adaptive steps; the exact solution is what both
approach, to a tolerance set by the steps (relaxation time τ = η H / (λ + 2μ) ≈ 2 h).
"""

from __future__ import annotations

import json
import math
import tomllib

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq
from typer.testing import CliRunner

from morphofold.cli.main import app
from morphofold.config.loader import load_scenario, scenario_from_dict, scenario_hash
from morphofold.io.series import read_pvd
from morphofold.simulation.adaptive_step import PROPOSAL_KEY, AdaptiveStepper, event_times_s
from morphofold.simulation.runner import resume_directory, run_to_directory
from morphofold.simulation.simulation import Simulation

ENGINES = ["bespoke", "fenicsx"]
E_PA, NU, ETA_PA_S_PER_UM, H_UM = 100.0, 0.29, 236000.0, 4.0
LAMBDA_PA = E_PA * NU / ((1 + NU) * (1 - 2 * NU))
MU_PA = E_PA / (2 * (1 + NU))
GROWTH_END_S = 1.3 * 3600.0  # not on the output grid: a step must end there all the same
OUTPUT_S = 1800.0


def column_toml(*, rate_per_h: float = 0.1, growth_end_h: float | None = 1.3, end_h: float = 8.0,
                step_s: float = 900.0, eta: float = ETA_PA_S_PER_UM, adaptive: str | None = None,
                interval_s: float = OUTPUT_S, checkpoint_every: int = 0) -> str:
    end = f"end_h = {growth_end_h}" if growth_end_h is not None else ""
    text = f"""
[scenario]
name = "column"
[mesh]
outline = "circle"
length_x_um = 20.0
target_side_um = 5.0
[[mesh.layers]]
name = "columnar"
thickness_um = {H_UM}
rows = 1
[[materials]]
youngs_modulus_pa = {E_PA}
poisson_ratio = {NU}
[drag]
apical_pa_s_per_um = {eta}
basal_pa_s_per_um = 0.0
[[growth]]
type = "uniform"
rates_per_h = [0.0, 0.0, {rate_per_h}]
{end}
[[boundary.fixed_nodes]]
region = "basal"
axes = ["x", "y", "z"]
[[boundary.fixed_nodes]]
region = "apical"
axes = ["x", "y"]
[time]
end_h = {end_h}
step_s = {step_s}
[output]
interval_s = {interval_s}
checkpoint_interval_steps = {checkpoint_every}
pictures = false
"""
    return text + (f"[time.adaptive]\n{adaptive}\n" if adaptive is not None else "")


def column(engine: str, max_newton_iterations: int = 25, **kw):
    d = tomllib.loads(column_toml(**kw))
    d["solver"] = {"engine": engine, "max_newton_iterations": max_newton_iterations}
    return scenario_from_dict(d)


def _sigma_zz(h: float, g: float) -> float:
    s = h / (H_UM * g)
    return (MU_PA * (s * s - 1.0) + LAMBDA_PA * math.log(s)) / s


def _g(t_s: float, rate_per_s: float = 0.1 / 3600) -> float:
    return math.exp(rate_per_s * min(t_s, GROWTH_END_S))


def backward_euler(times_s: np.ndarray) -> np.ndarray:
    """Apical heights (µm) of backward Euler of the column's ODE at times_s[1:]."""
    h, out = H_UM, []
    for t0, t1 in zip(times_s[:-1], times_s[1:]):
        dt, h0 = t1 - t0, h
        h = brentq(lambda x: ETA_PA_S_PER_UM * (x - h0) / dt + _sigma_zz(x, _g(t1)), 0.5 * h0, 2.0 * h0, xtol=1e-14)
        out.append(h)
    return np.array(out)


def exact_height(t_s: float) -> float:
    sol = solve_ivp(lambda t, y: [-_sigma_zz(y[0], _g(t)) / ETA_PA_S_PER_UM], [0.0, t_s], [H_UM], rtol=1e-11,
                    atol=1e-13, max_step=60.0)
    return float(sol.y[0, -1])


def run_column(engine: str, **kw) -> tuple[Simulation, np.ndarray]:
    sim = Simulation(column(engine, **kw))
    heights = []
    sim.run(callback=lambda s, r: heights.append(s.positions_um[:, 2].max()))
    z = sim.positions_um[:, 2]
    apical = z > 0.5 * H_UM
    assert np.ptp(z[apical]) < 1e-9  # the deformation is homogeneous
    return sim, np.array(heights)


@pytest.mark.parametrize("engine", ENGINES)
def test_relaxing_column_matches_backward_euler_and_the_exact_relaxation(engine):
    fixed, h_fixed = run_column(engine)
    adaptive, h_adaptive = run_column(engine, adaptive="target_newton_iterations = 3")
    for sim, heights in ((fixed, h_fixed), (adaptive, h_adaptive)):
        times = np.array([0.0] + [r.time_s for r in sim.reports])
        # the run is backward Euler with its own steps: growth over each step's overlap with the
        # window, drag c/dt of each step's length (to the Newton tolerance, 1e-8 µm)
        np.testing.assert_allclose(heights, backward_euler(times), rtol=0, atol=1e-7)
    assert [r.dt_s for r in fixed.reports] == [900.0] * 32
    # the adaptive steps grew on this easy problem (2-3 Newton iterations) up to the output interval,
    # cut to end at 1.3 h, where the growth stops
    assert len(adaptive.reports) == 18 and max(r.dt_s for r in adaptive.reports) == OUTPUT_S
    assert any(r.time_s == GROWTH_END_S for r in adaptive.reports)
    assert sum(r.halvings for r in adaptive.reports) == 0
    # both near the exact relaxation: backward Euler's error is first order in dt / τ (τ ≈ 2 h);
    # measured 2.7e-3 µm (fixed 900 s) and 5.5e-3 µm (adaptive, steps to 1800 s) of a 0.535 µm rise
    exact = exact_height(8 * 3600.0)
    rise = exact - H_UM
    assert abs(h_fixed[-1] - exact) < 0.007 * rise
    assert abs(h_adaptive[-1] - exact) < 0.014 * rise
    assert abs(h_adaptive[-1] - h_fixed[-1]) < 0.01 * rise


@pytest.mark.parametrize("engine", ENGINES)
def test_adaptive_frames_land_on_the_output_times_and_resume_reproduces_the_run(tmp_path, engine):
    scenario = column(engine, adaptive="target_newton_iterations = 3", checkpoint_every=4)
    whole = run_to_directory(scenario, tmp_path / "whole")
    frames = [f.time_s for f in read_pvd(whole.out_dir / "series.pvd")]
    assert frames == [k * OUTPUT_S for k in range(17)]  # exactly, at 0, 0.5 h, ..., 8 h

    out = tmp_path / "interrupted"

    def progress(p):
        if p.event == "step" and p.step_index == 5:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_to_directory(scenario, out, progress=progress)
    resumed = resume_directory(out)
    # the step proposal at step 5 came back from the checkpoint: the resumed run takes the same
    # steps (without it, it would restart from step_s), to the bit
    steps = [(s["time_s"], s["dt_s"]) for s in json.loads((out / "summary.json").read_text())["steps"]]
    assert steps == [(s["time_s"], s["dt_s"]) for s in json.loads((whole.out_dir / "summary.json").read_text())["steps"]]
    np.testing.assert_array_equal(resumed.positions_um, whole.positions_um)
    assert [f.time_s for f in read_pvd(out / "series.pvd")] == frames


@pytest.mark.parametrize("engine", ENGINES)
def test_the_step_shrinks_before_newton_fails(engine):
    """Fast z growth (2 per hour) against little drag: the Newton iterations a step takes rise
    with its length (8 at 3600 s, 14 at the next), and 8 are allowed. Fixed steps of 3600 s fail
    and are halved in every step after the first; the adaptive step, aiming at 5 iterations,
    shortens before any step fails."""
    kw = dict(rate_per_h=2.0, growth_end_h=None, end_h=3.0, step_s=3600.0, eta=10.0, interval_s=3600.0,
              max_newton_iterations=8)
    fixed = Simulation(column(engine, **kw))
    fixed.run()
    assert [r.halvings for r in fixed.reports] == [0, 1, 1]
    adaptive = Simulation(column(engine, adaptive="target_newton_iterations = 5", **kw))
    adaptive.run()
    assert sum(r.halvings for r in adaptive.reports) == 0  # no step failed
    dts = [r.dt_s for r in adaptive.reports]
    assert dts[:4] == [3600.0, 1800.0, 900.0, 450.0] and set(dts[4:]) == {450.0}  # shrank, then held
    assert all(r.newton_iterations <= 5 for r in adaptive.reports[3:])
    assert len(adaptive.reports) == 13 and len(fixed.reports) == 3


def test_event_times_and_step_lengths():
    d = tomllib.loads(column_toml(adaptive=""))
    d["growth"][0]["start_h"] = 0.25
    d["force_relaxation"] = [{"time_h": 2.2}]
    scenario = scenario_from_dict(d)
    events = event_times_s(scenario)
    assert 900.0 in events and GROWTH_END_S in events and 2.2 * 3600 in events
    assert events[-1] == 8 * 3600.0 and np.all(np.diff(events) > 0)
    stepper = AdaptiveStepper.of(scenario)
    # 900 s to the growth start, then 1800 - 900 = 900 s to the output time; a proposal of 400 s
    # over 900 s gives three equal steps of 300 s, the last ending exactly on the event
    assert stepper.step_length_s(0.0, 3600.0) == (900.0, 900.0)
    length, end = stepper.step_length_s(900.0, 400.0)
    assert length == pytest.approx(300.0) and end == pytest.approx(1200.0)
    assert stepper.step_length_s(1500.0, 400.0) == (300.0, 1800.0)
    # the proposal: grows after an easy step that used it, is kept after one cut short by an event,
    # shrinks from the step taken after a hard one, within [min_step_s, max_step_s]
    a = scenario.time.adaptive
    assert stepper.next_proposal_s(900.0, 900.0, a.target_newton_iterations - 1) == 1350.0
    assert stepper.next_proposal_s(900.0, 300.0, 1) == 900.0
    assert stepper.next_proposal_s(900.0, 600.0, a.target_newton_iterations + 1) == 300.0
    assert stepper.next_proposal_s(3600.0, 3600.0, 1) == a.max_step_s == 3600.0
    assert stepper.next_proposal_s(20.0, 20.0, 99) == a.min_step_s == 900.0 / 64
    assert PROPOSAL_KEY.startswith("time.")


def test_defaults_written_out_hash_the_same_and_bad_values_fail_cleanly(tmp_path):
    plain = tmp_path / "plain.toml"
    plain.write_text(column_toml(adaptive=""))
    explicit = tmp_path / "explicit.toml"
    explicit.write_text(column_toml(adaptive="target_newton_iterations = 5\ngrowth_factor = 1.5\nshrink_factor = 0.5\n"
                                             "min_step_s = 14.0625\nmax_step_h = 1.0"))
    fixed = tmp_path / "fixed.toml"
    fixed.write_text(column_toml())
    assert scenario_hash(load_scenario(plain)) == scenario_hash(load_scenario(explicit))
    assert scenario_hash(load_scenario(plain)) != scenario_hash(load_scenario(fixed))
    runner = CliRunner()
    for bad, expected in [
        ("shrink_factor = 1.5", "key 'time.adaptive.shrink_factor': must be < 1 (got 1.5)"),
        ("growth_factor = 1.0", "key 'time.adaptive.growth_factor': must be > 1"),
        ("target_newton_iterations = 0", "key 'time.adaptive.target_newton_iterations': must be >= 1"),
        ("min_step_s = 1000.0", "key 'time.adaptive.min_step_s': must be <= step_s = 900 s (got 1000)"),
        ("max_step_s = 600.0", "key 'time.adaptive.max_step_s': must be >= step_s = 900 s (got 600)"),
        ("target = 5", "unknown key 'time.adaptive.target'"),
    ]:
        path = tmp_path / "bad.toml"
        path.write_text(column_toml(adaptive=bad))
        result = runner.invoke(app, ["validate", str(path)])
        lines = result.stderr.strip().splitlines()
        assert result.exit_code == 2 and len(lines) == 1 and expected in lines[0] and str(path) in lines[0], result.stderr


def test_ecm_remodelling_over_a_variable_step_composes_like_one_step():
    """Remodelling (eq. 21) takes each step's own length: on a frozen deformation two steps of
    Δt/2 relax the in-plane stretches exactly as one step of Δt, 1 + (F_kk - 1)(1/2)^(Δt/t½)."""
    from types import SimpleNamespace

    from morphofold.simulation.remodelling import ECMRemodelling
    from morphofold.state import TissueState

    X = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [0, 1, 1]], float)  # one prism, µm
    F = np.diag([1.2, 0.9, 1.0])
    model = SimpleNamespace(mesh=SimpleNamespace(positions_um=X, elements=np.array([[0, 1, 2, 3, 4, 5]])),
                            deformation_gradient_at_centres=lambda x: F[None])
    remodelling = ECMRemodelling(np.array([True]), half_life_s=8 * 3600.0)
    start = TissueState(0.0, 0, X @ F.T, np.eye(3)[None], {})
    dt = 5400.0
    one = remodelling.before_step(model, start, dt).growth_gradients
    half = remodelling.before_step(model, start, dt / 2)
    two = remodelling.before_step(model, half, dt / 2).growth_gradients
    np.testing.assert_allclose(two, one, rtol=0, atol=1e-14)
    fe = F @ np.linalg.inv(one[0])
    factor = 0.5 ** (dt / (8 * 3600.0))
    np.testing.assert_allclose(np.diag(fe), [1 + 0.2 * factor, 1 - 0.1 * factor, 1.0], rtol=0, atol=1e-14)


def test_a_step_that_fails_at_min_step_stops_the_run_with_its_reason():
    """Two Newton iterations allowed, never enough for the fast-growing column: 3600 s fails, the
    retry at 1800 s = min_step_s fails too, and the run stops there, the state unchanged."""
    from morphofold.simulation.stepper import StepFailedError

    scenario = column("bespoke", rate_per_h=2.0, growth_end_h=None, end_h=3.0, step_s=3600.0, eta=10.0,
                      interval_s=3600.0, max_newton_iterations=2, adaptive="min_step_s = 1800.0")
    sim = Simulation(scenario)
    with pytest.raises(StepFailedError, match=r"no convergence in 2 Newton iterations.*not shortened below "
                                              r"min_step_s = 1800 s \(after 1 shorter retries\)") as err:
        sim.step()
    assert err.value.step_index == 1 and err.value.dt_s == 1800.0
    assert sim.state.time_s == 0.0 and not sim.reports
