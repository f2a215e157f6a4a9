"""``morphofold gradient``: J and dJ/d(KEY) of one run as JSON, against a run directory's final
positions; bad keys and specs are one line and exit code 2."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from morphofold.cli.main import app
from morphofold.config.loader import load_scenario
from morphofold.fitting import objective_from_spec
from morphofold.sensitivity import gradient_of_run

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from gradient_scene import SMALL  # noqa: E402

runner = CliRunner()


def one_error_line(result) -> str:
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert "Traceback" not in result.stderr and lines[0].startswith("error: ")
    return lines[0]


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    """(the scene file, a run directory of the scene with a faster rate: the target)."""
    folder = tmp_path_factory.mktemp("gradient")
    scene = folder / "scene.toml"
    scene.write_text(SMALL.replace("end_s = 1800.0", "end_s = 900.0"))
    target_scene = folder / "target.toml"
    target_scene.write_text(scene.read_text().replace("rates_per_h = [0.05, 0.02, 0.0]", "rates_per_h = [0.08, 0.02, 0.0]"))
    result = runner.invoke(app, ["run", str(target_scene), "--out", str(folder / "target"), "--quiet"])
    assert result.exit_code == 0, result.output
    return scene, folder / "target"


def test_gradient_prints_the_objective_gradient_and_values_as_json(scenes):
    scene, target = scenes
    keys = ["growth[0].rates_per_h[0]", "drag.apical_pa_s_per_um"]
    args = ["gradient", str(scene), "--objective", f"positions:{target}", "--json"]
    result = runner.invoke(app, args + [a for k in keys for a in ("--param", k)])
    assert result.exit_code == 0, result.output
    out = json.loads(result.stdout)
    scenario = load_scenario(scene)
    # The CLI parses SPEC with the fitting objectives: positions:RUN_DIR is the rigidly aligned one.
    expected = gradient_of_run(scenario, keys, objective_from_spec(f"positions:{target}", scenario))
    assert out["objective"] == pytest.approx(expected.objective, rel=1e-12) and out["objective"] > 0
    assert out["gradient"] == pytest.approx(expected.gradient, rel=1e-9)
    assert out["gradient"]["growth[0].rates_per_h[0]"] < 0  # a faster rate moves towards the target
    assert out["parameters"] == {"growth[0].rates_per_h[0]": 0.05, "drag.apical_pa_s_per_um": 2000.0}
    only = json.loads(runner.invoke(app, args).stdout)
    assert only == {"objective": pytest.approx(out["objective"], rel=1e-12)}


@pytest.mark.parametrize("args, named", [
    (["--param", "growth[7].rates_per_h[0]"], "growth[7]"),
    (["--param", "time.step_s"], "not a differentiable parameter"),
    (["--param", "drag.apical"], "drag.apical"),
])
def test_a_bad_key_is_one_line_naming_it_and_exit_2(scenes, args, named):
    scene, target = scenes
    result = runner.invoke(app, ["gradient", str(scene), "--objective", f"positions:{target}"] + args)
    assert result.exit_code == 2
    assert named in one_error_line(result)


@pytest.mark.parametrize("spec", ["nothing:1", "positions:/no/such/run"])
def test_a_bad_objective_spec_is_one_line_and_exit_2(scenes, spec):
    scene, _ = scenes
    result = runner.invoke(app, ["gradient", str(scene), "--objective", spec])
    assert result.exit_code == 2
    assert spec in one_error_line(result)
