"""Property test: mutated scenario TOML text and mutated .mesh files given to ``morphofold validate``
end cleanly: exit 0, or exit 2 with one error line; never a crash (exit 1 with a traceback).

Runs the CLI in-process (typer's CliRunner) for speed. Values are drawn from a list of
troublesome ones (zero, negative, huge, tiny, nan, inf, wrong types), so that a mutant either
builds a small mesh or is refused: none asks for a mesh big enough to take long to build.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from morphofold.cli.main import app

runner = CliRunner()

SCENARIO = """\
[scenario]
name = "fuzz"

[mesh]
outline = "ellipse"
length_x_um = 24.0
width_y_um = 14.0
target_side_um = 5.0
half_domain = true

[[mesh.layers]]
name = "columnar"
thickness_um = 6.0
rows = 2

[[mesh.layers]]
name = "apical_actin"
thickness_um = 0.5

[[mesh.compartments]]
name = "notum"
x_rel_max = 0.4

[[mesh.compartments]]
name = "pouch"
x_rel_max = 1.0

[[materials]]
youngs_modulus_pa = 25.0
poisson_ratio = 0.29

[[materials]]
layers = ["apical_actin"]
youngs_modulus_pa = 100.0
poisson_ratio = 0.29

[drag]
apical_pa_s_per_um = 16000.0
basal_pa_s_per_um = 10.0

[[drag.compartments]]
name = "pouch"
apical_pa_s_per_um = 100.0

[[growth]]
type = "uniform"
rates_per_h = [0.02, 0.01, 0.0]
compartments = ["pouch"]
start_h = 1.0

[boundary]
circumference_no_bending = true

[time]
start_h = 0.0
end_h = 2.0
step_s = 900.0

[solver]
max_newton_iterations = 10

[output]
interval_h = 1.0
fields = ["displacement", "von_mises"]
pictures = false
"""

VALUES = [
    "0", "-1", "0.0", "-0.0", "1e308", "-1e308", "1e-300", "nan", "inf", "-inf", "2.0", "1",
    "99999999999999999999999", '"x"', '""', "true", "false", "[]", "[1, 2]", '["pouch"]', "{}",
    '{ a = 1 }', '"ellipse"', '"circle"', '"rectangle"', '"tissuefolding/outlines/circleOutline"',
    '"tissuefolding/meshes/TwoPrisms.mesh"', "0.5", "1e6",
]
TOKENS = ["nan", "inf", "-1", "0", "1e308", "-1e308", "x", "", "3.5", "99999", "2", "1", "0.5", "-0"]


def mutate_lines(lines: list[str], data: st.DataObject, *, value_mutation) -> list[str]:
    lines = list(lines)
    for _ in range(data.draw(st.integers(1, 3), label="mutations")):
        if not lines:
            break
        i = data.draw(st.integers(0, len(lines) - 1), label="line")
        kind = data.draw(st.sampled_from(["delete", "duplicate", "value", "value", "insert", "swap", "truncate"]))
        if kind == "delete":
            del lines[i]
        elif kind == "duplicate":
            lines.insert(i, lines[i])
        elif kind == "value":
            lines[i] = value_mutation(lines[i], data)
        elif kind == "insert":
            pos = data.draw(st.integers(0, len(lines[i])))
            junk = data.draw(st.text(alphabet="=[]{}\"'#.,-+ 0123456789abcxyz_\t", min_size=1, max_size=4))
            lines[i] = lines[i][:pos] + junk + lines[i][pos:]
        elif kind == "swap":
            j = data.draw(st.integers(0, len(lines) - 1))
            lines[i], lines[j] = lines[j], lines[i]
        else:
            lines = lines[: i + 1]
    return lines


def toml_value(line: str, data: st.DataObject) -> str:
    if "=" not in line:
        return line
    key = line.split("=", 1)[0]
    return f"{key}= {data.draw(st.sampled_from(VALUES))}"


def mesh_token(line: str, data: st.DataObject) -> str:
    tokens = line.split()
    if not tokens:
        return line
    k = data.draw(st.integers(0, len(tokens) - 1))
    tokens[k] = data.draw(st.sampled_from(TOKENS))
    return "\t".join(tokens)


def assert_clean(result) -> None:
    assert result.exit_code in (0, 2), (result.exit_code, result.output, result.exception)
    if result.exit_code == 2:
        lines = result.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
        assert "Traceback" not in result.output


@pytest.fixture(scope="module")
def workdir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("fuzz")


def test_the_seed_scenario_is_valid(workdir):
    path = workdir / "seed.toml"
    path.write_text(SCENARIO)
    result = runner.invoke(app, ["validate", str(path)])
    assert result.exit_code == 0, result.output


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_mutated_scenario_text(workdir, data):
    lines = mutate_lines(SCENARIO.splitlines(), data, value_mutation=toml_value)
    path = workdir / "mutant.toml"
    path.write_text("\n".join(lines) + "\n")
    assert_clean(runner.invoke(app, ["validate", str(path)]))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_mutated_mesh_file(workdir, tf_data, data):
    source = (tf_data / "meshes" / "Exp48hr-noPeri_04.mesh").read_text().splitlines()
    mesh = workdir / "mutant.mesh"
    mesh.write_text("\n".join(mutate_lines(source, data, value_mutation=mesh_token)) + "\n")
    scenario = workdir / "mesh_scenario.toml"
    scenario.write_text(f'[scenario]\nname = "m"\n\n[mesh]\nfile = "{mesh}"\n\n[output]\npictures = false\n')
    assert_clean(runner.invoke(app, ["validate", str(scenario)]))
