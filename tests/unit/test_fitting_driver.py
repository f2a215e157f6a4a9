"""The fit driver and ``morphofold fit`` with an injected, analytic gradient provider (a test of
the optimiser loop, its bounds, resume and outputs; not of the gradients of a run)."""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tiny_scenario import tiny_scenario_toml  # noqa: E402

from morphofold.cli.main import app  # noqa: E402
from morphofold.config import load_scenario, scenario_hash  # noqa: E402
from morphofold.fitting.driver import EVALUATIONS_NAME, read_evaluations, run_fit  # noqa: E402
from morphofold.fitting.outputs import CONVERGENCE_CSV, CONVERGENCE_PNG, FIT_JSON, FITTED_TOML, GROWTH_MAP_PNG  # noqa: E402
from morphofold.io.atomic import OutputDirError  # noqa: E402
from morphofold.sensitivity import parameter_value  # noqa: E402

KEYS = ("growth[0].rates_per_h[0]", "growth[0].rates_per_h[1]")
TRUTH = np.array([0.031, 0.018])
#: J = (v - t)^T A (v - t) in (1/h)^-2: coupled, anisotropic (condition number ~ 40)
A = np.array([[400.0, 150.0], [150.0, 70.0]])


class Quadratic:
    """J(v) and dJ/dv of the quadratic above; counts its calls, can raise Ctrl-C at a call."""

    def __init__(self, truth=TRUTH, interrupt_at: int | None = None):
        self.truth = np.asarray(truth, float)
        self.calls = 0
        self.interrupt_at = interrupt_at

    def __call__(self, values):
        self.calls += 1
        if self.interrupt_at is not None and self.calls == self.interrupt_at:
            raise KeyboardInterrupt
        d = np.array([values[k] for k in KEYS]) - self.truth
        g = 2 * A @ d
        return float(d @ A @ d), {k: float(x) for k, x in zip(KEYS, g)}


def fit_toml(*, lower=(0.0, 0.0), upper=(0.06, 0.06), truth=True, objective="folds:0.5", extra="") -> str:
    params = ""
    for i, key in enumerate(KEYS):
        params += f'\n[[fit.parameters]]\nkey = "{key}"\nlower = {lower[i]!r}\nupper = {upper[i]!r}\n'
        if truth:
            params += f"truth = {TRUTH[i]!r}\n"
    return (tiny_scenario_toml(end_s=1800.0, interval_s=900.0, checkpoint_every=2)
            + f'\n[fit]\nobjective = "{objective}"\n{extra}\n[fit.optimizer]\nmaxiter = 40\n' + params)


def scene_file(tmp_path, **kw) -> Path:
    path = tmp_path / "scene.toml"
    path.write_text(fit_toml(**kw))
    return path


def test_fit_toml_loads_and_fit_stays_out_of_the_hash(tmp_path):
    with_fit = load_scenario(scene_file(tmp_path))
    assert with_fit.fit is not None and with_fit.fit.keys == list(KEYS)
    plain = tmp_path / "plain.toml"
    plain.write_text(tiny_scenario_toml(end_s=1800.0, interval_s=900.0, checkpoint_every=2))
    assert scenario_hash(load_scenario(plain)) == scenario_hash(with_fit)


@pytest.mark.parametrize("toml_extra, says", [
    ("smoothness_weight = -1.0", "fit.smoothness_weight"),
    ('[[fit.control_grids]]\nparameters = ["growth[0].rates_per_h[0]"]\nshape = [1, 2]', "needs 2 keys"),
    ('[[fit.control_grids]]\nparameters = ["a", "b"]\nshape = [1, 2]', "'a' is not one of fit.parameters"),
])
def test_bad_fit_sections_are_one_line_errors(tmp_path, toml_extra, says):
    path = tmp_path / "scene.toml"
    text = fit_toml()
    head, _, tail = text.partition("[fit.optimizer]")
    path.write_text(head + toml_extra + "\n[fit.optimizer]" + tail if "control" not in toml_extra
                    else text + "\n" + toml_extra + "\n")
    result = CliRunner().invoke(app, ["fit", str(path), "--out", str(tmp_path / "o")])
    assert result.exit_code == 2, result.output
    assert says in result.stderr and len(result.stderr.strip().splitlines()) == 1


def test_driver_finds_the_minimum_inside_the_bounds(tmp_path):
    scene = load_scenario(scene_file(tmp_path))
    provider = Quadratic()
    result = run_fit(scene.fit, provider, tmp_path / "fit", initial={KEYS[0]: 0.05, KEYS[1]: 0.05})
    assert result.converged, result.message
    np.testing.assert_allclose([result.values[k] for k in KEYS], TRUTH, rtol=1e-6)
    assert result.objective < 1e-12
    assert result.evaluations == provider.calls == len(read_evaluations(tmp_path / "fit" / EVALUATIONS_NAME))
    rows = result.rows
    assert rows[0].iteration == 0 and rows[0].values == {KEYS[0]: 0.05, KEYS[1]: 0.05}
    assert all(b.objective <= a.objective for a, b in zip(rows, rows[1:]))  # L-BFGS-B descends


def test_driver_stops_at_an_active_bound(tmp_path):
    """The truth's first rate lies above the upper bound 0.025: the fit ends on the bound, the
    second rate at the minimum of J along the bound, v1 = t1 - A01 (0.025 - t0) / A11."""
    scene = load_scenario(scene_file(tmp_path, upper=(0.025, 0.06)))
    result = run_fit(scene.fit, Quadratic(), tmp_path / "fit", initial={KEYS[0]: 0.01, KEYS[1]: 0.01})
    assert result.values[KEYS[0]] == 0.025
    assert result.values[KEYS[1]] == pytest.approx(TRUTH[1] - A[0, 1] * (0.025 - TRUTH[0]) / A[1, 1], rel=1e-6)
    for row in result.rows:
        assert 0.0 <= row.values[KEYS[0]] <= 0.025 and 0.0 <= row.values[KEYS[1]] <= 0.06


def test_resume_after_ctrl_c_replays_the_runs_and_ends_as_the_uninterrupted_fit(tmp_path):
    scene = load_scenario(scene_file(tmp_path))
    start = {KEYS[0]: 0.05, KEYS[1]: 0.002}
    whole = run_fit(scene.fit, Quadratic(), tmp_path / "whole", initial=start)
    assert whole.evaluations > 5
    with pytest.raises(KeyboardInterrupt):
        run_fit(scene.fit, Quadratic(interrupt_at=5), tmp_path / "part", initial=start)
    assert len(read_evaluations(tmp_path / "part" / EVALUATIONS_NAME)) == 4
    # a kill while writing the next line: a half line at the end is dropped
    with open(tmp_path / "part" / EVALUATIONS_NAME, "a") as f:
        f.write('{"u": [0.1, ')
    again = Quadratic()
    resumed = run_fit(scene.fit, again, tmp_path / "part", initial=start)
    assert resumed.replayed == 4 and again.calls == whole.evaluations - 4
    assert resumed.values == whole.values and resumed.objective == whole.objective  # bit for bit
    assert [r.objective for r in resumed.rows] == [r.objective for r in whole.rows]
    assert [r.replayed for r in resumed.rows][:1] == [True]
    # another starting point asks for other points than those stored: refused, not mixed
    with pytest.raises(OutputDirError, match="another point"):
        run_fit(scene.fit, Quadratic(), tmp_path / "part", initial={KEYS[0]: 0.04, KEYS[1]: 0.002})


def _injected(monkeypatch, provider):
    import morphofold.fitting.session as session

    monkeypatch.setattr(session, "gradient_provider", lambda scene, objective: provider)


def test_cli_fit_prints_iterations_writes_outputs_and_resumes_after_ctrl_c(tmp_path, monkeypatch):
    path = scene_file(tmp_path)
    out = tmp_path / "fit"
    _injected(monkeypatch, Quadratic(interrupt_at=4))
    first = CliRunner().invoke(app, ["fit", str(path), "--out", str(out)])
    assert first.exit_code == 130, first.output
    assert f"morphofold fit {path} --out {out}" in first.stderr
    assert json.loads((out / FIT_JSON).read_text())["status"] == "interrupted"
    provider = Quadratic()
    _injected(monkeypatch, provider)
    second = CliRunner().invoke(app, ["fit", str(path), "--out", str(out)])
    assert second.exit_code == 0, second.output
    assert "resuming: 3 stored runs are replayed" in second.stderr
    assert "iteration   0  J = " in second.stderr and "replayed" in second.stderr
    assert "Fit converged" in second.stdout
    record = json.loads((out / FIT_JSON).read_text())
    assert record["status"] == "converged" and record["result"]["replayed"] == 3
    assert record["result"]["evaluations"] == provider.calls + 3
    # outputs: the table (one row per iteration), the plot, the growth map, the fitted scene
    with open(out / CONVERGENCE_CSV) as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == record["result"]["iterations"] + 1
    assert float(rows[-1][KEYS[0]]) == pytest.approx(TRUTH[0], rel=1e-6)
    assert (out / CONVERGENCE_PNG).stat().st_size > 1000 and (out / GROWTH_MAP_PNG).stat().st_size > 1000
    fitted = load_scenario(out / FITTED_TOML)
    for key, t in zip(KEYS, TRUTH):
        assert parameter_value(fitted, key) == pytest.approx(t, rel=1e-6)
    # a different [fit] section in the same folder is refused; --overwrite starts again
    other = scene_file(tmp_path, upper=(0.05, 0.06))
    refused = CliRunner().invoke(app, ["fit", str(other), "--out", str(out)])
    assert refused.exit_code == 2 and "holds a fit of another scene" in refused.stderr
    _injected(monkeypatch, Quadratic())
    again = CliRunner().invoke(app, ["fit", str(other), "--out", str(out), "--overwrite", "--quiet"])
    assert again.exit_code == 0 and again.stdout == ""
    assert json.loads((out / FIT_JSON).read_text())["result"]["replayed"] == 0


def test_growth_map_of_truth_and_fit(tmp_path):
    """The map is the mean r_x + r_y over the run: for the tiny scene's one uniform source,
    the sum of its two rates in every element."""
    from morphofold.fitting.outputs import mean_planar_growth_per_h
    from morphofold.sensitivity import with_parameters
    from morphofold.simulation.setup import build_mesh

    scene = load_scenario(scene_file(tmp_path))
    mesh = build_mesh(scene)
    truth = with_parameters(scene, dict(zip(KEYS, TRUTH)))
    np.testing.assert_allclose(mean_planar_growth_per_h(truth, mesh), TRUTH.sum(), rtol=1e-12)


def test_cli_bad_objective_is_one_line_naming_the_key(tmp_path):
    path = scene_file(tmp_path, objective="folds:0.5,nope")
    result = CliRunner().invoke(app, ["fit", str(path), "--out", str(tmp_path / "o")])
    assert result.exit_code == 2
    line = result.stderr.strip()
    assert "\n" not in line and "key 'fit.objective'" in line and "objective 'folds:0.5,nope'" in line
    assert str(path) in line


@pytest.mark.parametrize("key, says", [("growth[7].rates_per_h[0]", "fit.parameters[1].key"),
                                       ("time.end_s", "not a differentiable parameter")])
def test_cli_bad_parameter_keys_are_one_line_before_any_run(tmp_path, key, says):
    path = scene_file(tmp_path)
    path.write_text(path.read_text().replace(f'key = "{KEYS[1]}"', f'key = "{key}"'))
    result = CliRunner().invoke(app, ["fit", str(path), "--out", str(tmp_path / "o")])
    assert result.exit_code == 2, result.output
    assert says in result.stderr and len(result.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_fit_of_a_control_grid_with_smoothness_and_its_growth_map(tmp_path, data_dir):
    """[fit] over the 2 x 3 control grid of a grid map (keys growth[0].control[a,b]) with a
    smoothness term: the keys reach the driver and the fitted scene; the growth map of the
    picture is the map's mean rates times the interpolated control values."""
    from morphofold.fitting.outputs import mean_planar_growth_per_h
    from morphofold.fitting.session import fit_objective
    from morphofold.sensitivity import with_parameters
    from morphofold.simulation.setup import build_mesh

    keys = [f"growth[0].control[{a},{b}]" for a in range(2) for b in range(3)]
    truth = [1.0, 1.5, 0.5, 0.8, 1.2, 2.0]
    grid = tiny_scenario_toml(end_s=1800.0, interval_s=900.0, checkpoint_every=2).replace(
        'type = "uniform"\nrates_per_h = [0.05, 0.05, 0.0]',
        'type = "grid"\nfile = "tissuefolding/growth_maps/Growth48-64hr"\ncontrol = [[1.0, 1.0, 1.0], [1.0, 1.0, 1.0]]')
    grid += '\n[fit]\nobjective = "folds:0.5"\nsmoothness_weight = 0.01\n'
    grid += f"[[fit.control_grids]]\nparameters = {keys!r}\nshape = [2, 3]\n".replace("'", '"')
    for key, t in zip(keys, truth):
        grid += f'[[fit.parameters]]\nkey = "{key}"\nlower = 0.0\nupper = 3.0\ntruth = {t!r}\n'
    path = tmp_path / "grid.toml"
    path.write_text(grid)
    scene = load_scenario(path, data_dir=data_dir)
    objective = fit_objective(scene, str(path), data_dir=data_dir)
    # the smoothness term of the control grid is part of the objective: rows [1 1.5 0.5] and
    # [0.8 1.2 2]; along the rows 0.5² + 1² + 0.4² + 0.8², across them 0.2² + 0.3² + 1.5²
    j, _ = objective.parameter_term(dict(zip(keys, truth)))
    assert j == pytest.approx(0.01 * (0.25 + 1 + 0.16 + 0.64 + 0.04 + 0.09 + 2.25), rel=1e-12)

    def provider(values):  # the truth's quadratic well plus the smoothness term, as gradient_of_run adds it
        d = np.array([values[k] for k in keys]) - np.array(truth)
        s, gs = objective.parameter_term(values)
        return float(d @ d) + s, {k: 2 * x + gs[k] for k, x in zip(keys, d)}

    from morphofold.fitting.session import fit_scene

    result, written = fit_scene(scene, tmp_path / "fit", source=str(path), provider=provider, data_dir=data_dir)
    assert result.converged
    # the minimum of |v - t|^2 + w S(v): (I + w L) v = t with L the grid Laplacian, near t
    v = np.array([result.values[k] for k in keys])
    assert 0 < np.linalg.norm(v - truth) / np.linalg.norm(truth) < 0.05
    assert load_scenario(tmp_path / "fit" / FITTED_TOML, data_dir=data_dir).growth[0].control == (
        tuple(v[:3]), tuple(v[3:]))
    mesh = build_mesh(scene, data_dir=data_dir)
    flat = mean_planar_growth_per_h(scene, mesh)
    doubled = mean_planar_growth_per_h(with_parameters(scene, {k: 2.0 for k in keys}), mesh)
    np.testing.assert_allclose(doubled, 2 * flat, rtol=1e-12)
    # under the truth's grid each element's rate is the flat one times the bilinear interpolation
    # of the control values at its relative centre (rows along x, columns along y)
    ratio = mean_planar_growth_per_h(with_parameters(scene, dict(zip(keys, truth))), mesh) / flat
    centres = mesh.positions_um[mesh.elements].mean(axis=1)[:, :2]
    lo, hi = mesh.positions_um[:, :2].min(axis=0), mesh.positions_um[:, :2].max(axis=0)
    rx, ry = ((centres - lo) / (hi - lo)).T
    c = np.array(truth).reshape(2, 3)
    j = np.minimum((ry * 2).astype(int), 1)  # the column interval of each centre
    ty = ry * 2 - j
    along_y = lambda row: row[j] * (1 - ty) + row[j + 1] * ty  # noqa: E731
    np.testing.assert_allclose(ratio, along_y(c[0]) * (1 - rx) + along_y(c[1]) * rx, rtol=1e-9)
    assert (tmp_path / "fit" / GROWTH_MAP_PNG) in written
