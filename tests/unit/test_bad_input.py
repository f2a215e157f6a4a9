"""Bad input of every kind through the CLI: exit code 2, ONE line on stderr naming the file and
the key or line, no traceback; an existing output folder is never touched."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from typer.testing import CliRunner

from morphofold.cli.main import app

runner = CliRunner()

BASE = """
[scenario]
name = "bad"

[mesh]
outline = "circle"
length_x_um = 20.0
target_side_um = 5.0

[[mesh.layers]]
name = "columnar"
thickness_um = 4.0
rows = 2

[[materials]]
youngs_modulus_pa = 25.0
poisson_ratio = 0.29

[time]
end_s = 1800.0
step_s = 900.0

[output]
pictures = false
"""


def write(tmp_path: Path, text: str, name: str = "s.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def fails_cleanly(*args: str) -> str:
    """Invoke the CLI; assert exit 2 and one error line without traceback; return the line."""
    result = runner.invoke(app, list(args))
    assert result.exception is None or isinstance(result.exception, SystemExit), result.exception
    assert result.exit_code == 2, (result.exit_code, result.output)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert "Traceback" not in result.stderr and lines[0].startswith("error: ")
    return lines[0]


@pytest.mark.parametrize(
    ("old", "new", "expected"),
    [
        ("length_x_um = 20.0", "lenght_x_um = 20.0", r"unknown key 'mesh\.lenght_x_um' \(did you mean 'length_x_um'\?\)"),
        ("length_x_um = 20.0", 'length_x_um = "20"', r"key 'mesh\.length_x_um': must be a number \(got '20'\)"),
        ("youngs_modulus_pa = 25.0", "youngs_modulus_pa = 0.0", r"key 'materials\[0\]\.youngs_modulus_pa': must be > 0"),
        ("youngs_modulus_pa = 25.0", "youngs_modulus_pa = -3.0", r"key 'materials\[0\]\.youngs_modulus_pa': must be > 0"),
        ("poisson_ratio = 0.29", "poisson_ratio = 0.5", r"key 'materials\[0\]\.poisson_ratio': must be < 0\.5"),
        ("poisson_ratio = 0.29", "poisson_ratio = -1.0", r"key 'materials\[0\]\.poisson_ratio': must be > -1"),
        ("step_s = 900.0", "step_s = 0.0", r"key 'time\.step_s': must be > 0"),
        ("step_s = 900.0", "step_s = -900.0", r"key 'time\.step_s': must be > 0"),
        ("end_s = 1800.0", "start_s = 3600.0\nend_s = 1800.0", r"key 'time\.end_s': must be later than the start"),
        ("[time]", "[time\n", r"TOML syntax error at line \d+"),
        # mesh.generator went with Triangle (issue 12): gmsh meshes every outline
        ("target_side_um = 5.0", 'target_side_um = 5.0\ngenerator = "triangle"',
         (r"key 'mesh\.generator': 'triangle' is no longer available "
          r"\(Triangle was removed; gmsh meshes every outline\): delete the key$")),
        ("target_side_um = 5.0", 'target_side_um = 5.0\ngenerator = "gmsh"',
         r"key 'mesh\.generator': the key was removed \(gmsh meshes every outline\): delete it \(got 'gmsh'\)$"),
    ],
    ids=["unknown-key", "wrong-type", "E-zero", "E-negative", "nu-half", "nu-minus-one", "step-zero",
         "step-negative", "end-before-start", "toml-syntax", "generator-triangle", "generator-gmsh"],
)
@pytest.mark.parametrize("command", ["validate", "run"])
def test_scenario_errors(tmp_path, command, old, new, expected):
    assert old in BASE
    file = write(tmp_path, BASE.replace(old, new, 1))
    args = [command, str(file)] + (["--out", str(tmp_path / "out")] if command == "run" else [])
    line = fails_cleanly(*args)
    assert str(file) in line and re.search(expected, line), line
    assert not (tmp_path / "out").exists()  # nothing created for a scenario that does not load


def test_missing_scenario_file(tmp_path):
    line = fails_cleanly("validate", str(tmp_path / "nope.toml"))
    assert "nope.toml" in line and "not found" in line


def test_absurdly_fine_mesh_is_refused_before_meshing(tmp_path):
    file = write(tmp_path, BASE.replace("target_side_um = 5.0", "target_side_um = 1e-6"))
    line = fails_cleanly("validate", str(file))
    assert "mesh.target_side_um" in line and "prisms" in line and str(file) in line


# --- mesh files ----------------------------------------------------------------------------

def file_scenario(tmp_path: Path, mesh: Path) -> Path:
    return write(
        tmp_path,
        f'[scenario]\nname = "m"\n\n[mesh]\nfile = "{mesh}"\n\n[time]\nend_s = 1800.0\n\n[output]\npictures = false\n',
    )


@pytest.fixture()
def mesh_lines(tf_data) -> list[str]:
    return (tf_data / "meshes" / "Exp48hr-noPeri_04.mesh").read_text().splitlines()


def test_missing_mesh_file(tmp_path):
    file = file_scenario(tmp_path, tmp_path / "absent.mesh")
    line = fails_cleanly("validate", str(file))
    assert "mesh.file" in line and "absent.mesh" in line and str(file) in line


def test_malformed_mesh_file_names_the_line(tmp_path, mesh_lines):
    lines = list(mesh_lines)
    lines[10] = lines[10].replace(lines[10].split()[1], "seven", 1)  # node 9's y is not a number
    mesh = tmp_path / "broken.mesh"
    mesh.write_text("\n".join(lines) + "\n")
    line = fails_cleanly("validate", str(file_scenario(tmp_path, mesh)))
    assert f"{mesh}:11:" in line and "'seven' is not a number" in line


def test_truncated_mesh_file(tmp_path, mesh_lines):
    mesh = tmp_path / "short.mesh"
    mesh.write_text("\n".join(mesh_lines[:150]) + "\n")
    line = fails_cleanly("validate", str(file_scenario(tmp_path, mesh)))
    assert f"{mesh}:" in line and "unexpected end of file" in line


def invert(element_line: str) -> str:
    """Swap nodes 1 <-> 2 and 4 <-> 5 of a TissueFolding element line (with their reference
    coordinates): the basal triangle turns clockwise, the prism is inside out."""
    tok = element_line.split()
    nodes = tok[1:7]
    coords = [tok[7 + 3 * k: 10 + 3 * k] for k in range(6)]
    order = [0, 2, 1, 3, 5, 4]
    return "\t".join([tok[0], *[nodes[k] for k in order], *[c for k in order for c in coords[k]]])


def test_mesh_with_inverted_elements(tmp_path, mesh_lines):
    n_nodes = int(mesh_lines[0])
    first_element = n_nodes + 2  # line index: count, nodes, element count, elements
    lines = list(mesh_lines)
    lines[first_element + 4] = invert(lines[first_element + 4])
    mesh = tmp_path / "inverted.mesh"
    mesh.write_text("\n".join(lines) + "\n")
    line = fails_cleanly("validate", str(file_scenario(tmp_path, mesh)))
    assert "inverted" in line and str(mesh) in line and "elements 4" in line
    assert f":{first_element + 5}" in line  # the line of that element


# --- outline files -------------------------------------------------------------------------

def outline_scenario(tmp_path: Path, outline: Path) -> Path:
    return write(tmp_path, BASE.replace('outline = "circle"', f'outline = "{outline}"'))


@pytest.fixture()
def outline_lines(tf_data) -> list[str]:
    return (tf_data / "outlines" / "circleOutline").read_text().splitlines()


def test_missing_outline_file(tmp_path):
    line = fails_cleanly("validate", str(outline_scenario(tmp_path, tmp_path / "gone")))
    assert "mesh.outline" in line and "gone" in line


def test_malformed_outline_names_the_line(tmp_path, outline_lines):
    lines = list(outline_lines)
    lines[5] = "5\t12.0\tabc"
    outline = tmp_path / "bad_outline"
    outline.write_text("\n".join(lines) + "\n")
    line = fails_cleanly("validate", str(outline_scenario(tmp_path, outline)))
    assert f"{outline}:6:" in line and "not numbers" in line


def test_outline_that_is_not_closed(tmp_path, outline_lines):
    points = [ln for ln in outline_lines[1:] if ln.strip()]
    keep = points[: len(points) // 2]  # half of the circle: a C, not a closed curve
    outline = tmp_path / "open_outline"
    outline.write_text(f"{len(keep)}\n" + "\n".join(keep) + "\n")
    line = fails_cleanly("validate", str(outline_scenario(tmp_path, outline)))
    assert str(outline) in line and "not closed" in line


# --- output folder -------------------------------------------------------------------------

def test_existing_output_folder_is_left_untouched(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "summary.json").write_text('{"mine": true}')
    (out / "frames").mkdir()
    (out / "frames" / "frame_000000.vtu").write_bytes(b"old frame")
    before = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    line = fails_cleanly("run", str(write(tmp_path, BASE)), "--out", str(out))
    assert str(out) in line and "--overwrite" in line
    assert {p: p.read_bytes() for p in out.rglob("*") if p.is_file()} == before


def test_overwrite_refuses_a_folder_that_is_not_an_morphofold_output(tmp_path):
    out = tmp_path / "photos"
    out.mkdir()
    (out / "holiday.jpg").write_bytes(b"jpg")
    line = fails_cleanly("run", str(write(tmp_path, BASE)), "--out", str(out), "--overwrite")
    assert "does not look like a morphofold output folder" in line
    assert (out / "holiday.jpg").read_bytes() == b"jpg"


def test_resume_of_a_folder_without_a_run(tmp_path):
    line = fails_cleanly("resume", str(tmp_path))
    assert "not a morphofold output folder" in line


def test_resume_without_a_checkpoint(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "scenario.toml").write_text(BASE)
    (out / "summary.json").write_text("{}")
    line = fails_cleanly("resume", str(out))
    assert "no readable checkpoint" in line


def test_malformed_modelinput(tmp_path):
    bad = tmp_path / "x.modelinput"
    bad.write_text("TimeParameters:\n  TimeStep(sec): 900\n  SimulationLength(sec) 36000\n")
    line = fails_cleanly("import-tissuefolding", str(bad), "--out", str(tmp_path / "x.toml"))
    assert str(bad) in line
    assert not (tmp_path / "x.toml").exists()
