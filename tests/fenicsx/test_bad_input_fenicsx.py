"""Bad input and failed steps on the FEniCSx engine through the CLI: a contour gmsh cannot mesh,
a zero-thickness layer, an inverted element in a .mesh file exit 2 with one line naming the file
and key or line; a diverging SNES exits 1 with one line, the last good state kept (checkpoint,
final.vtu, summary 'failed'), never a NaN written."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
from typer.testing import CliRunner  # noqa: E402

from morphofold.cli.main import app  # noqa: E402

# DOLFINx through the compat module first: a plain `import dolfinx` makes VTK abort later
from morphofold.fenicsx import dolfinx_compat  # noqa: F401,E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tiny_scenario import tiny_scenario_toml  # noqa: E402

runner = CliRunner()
FENICSX = '\n[solver]\nengine = "fenicsx"\n\n[contact]\npacking = false\nadhesion = false\ncollapse = false\n'


def one_error_line(result, exit_code: int) -> str:
    assert result.exception is None or isinstance(result.exception, SystemExit), result.exception
    assert result.exit_code == exit_code, (result.exit_code, result.output)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert "Traceback" not in result.stderr and lines[0].startswith("error: ")
    return lines[0]


def gmsh_scene(tmp_path: Path, **replace: str) -> Path:
    text = tiny_scenario_toml(end_s=1800.0, interval_s=900.0, checkpoint_every=1) + FENICSX
    for old, new in replace.items():
        assert old in text
        text = text.replace(old, new)
    path = tmp_path / "scene.toml"
    path.write_text(text)
    return path


def run(scene: Path, out: Path):
    return runner.invoke(app, ["run", str(scene), "--out", str(out), "--quiet"])


def test_a_contour_gmsh_cannot_mesh_exits_2_naming_the_outline(tmp_path):
    outline = tmp_path / "figure_eight"
    outline.write_text("4\n1\t0\t0\n2\t20\t20\n3\t20\t0\n4\t0\t20\n")  # edges 1-2 and 3-4 cross
    scene = gmsh_scene(tmp_path, **{'outline = "circle"': f'outline = "{outline}"'})
    line = one_error_line(run(scene, tmp_path / "out"), 2)
    assert str(outline) in line and "self-intersecting" in line
    assert not (tmp_path / "out").exists()


def test_a_target_side_too_coarse_for_the_contour_exits_2(tmp_path):
    scene = gmsh_scene(tmp_path, **{"target_side_um = 5.0": "target_side_um = 40.0"})
    line = one_error_line(run(scene, tmp_path / "out"), 2)
    assert "target_side_um" in line and str(scene) in line
    assert not (tmp_path / "out").exists()


def test_a_zero_thickness_layer_exits_2_naming_the_key(tmp_path):
    scene = gmsh_scene(tmp_path, **{"thickness_um = 4.0": "thickness_um = 0.0"})
    line = one_error_line(run(scene, tmp_path / "out"), 2)
    assert "mesh.layers[0].thickness_um" in line and "must be > 0" in line and str(scene) in line


def test_an_inverted_element_in_a_mesh_file_exits_2_naming_the_line(tmp_path, tf_data):
    lines = (tf_data / "meshes" / "Exp48hr-noPeri_04.mesh").read_text().splitlines()
    first_element = int(lines[0]) + 2
    tok = lines[first_element + 4].split()  # element 4: swap nodes 1<->2 and 4<->5 (inside out)
    order = [0, 2, 1, 3, 5, 4]
    nodes, coords = tok[1:7], [tok[7 + 3 * k: 10 + 3 * k] for k in range(6)]
    lines[first_element + 4] = "\t".join([tok[0], *[nodes[k] for k in order], *[c for k in order for c in coords[k]]])
    mesh = tmp_path / "inverted.mesh"
    mesh.write_text("\n".join(lines) + "\n")
    scene = tmp_path / "m.toml"
    scene.write_text(f'[scenario]\nname = "m"\n\n[mesh]\nfile = "{mesh}"\n\n[time]\nend_s = 1800.0\n\n'
                     f'[output]\npictures = false\n' + FENICSX)
    line = one_error_line(run(scene, tmp_path / "out"), 2)
    assert "inverted" in line and f"{mesh}:{first_element + 5}" in line


def test_a_diverging_snes_exits_1_and_keeps_the_last_good_state(tmp_path):
    """Two quiet steps, then growth far too fast for one step with no halving allowed: SNES does
    not converge (its iterates invert elements, or it runs out of iterations: which one depends
    on round-off, e.g. the BLAS), the run fails at step 3 with the state of step 2 kept."""
    from morphofold.io.checkpoint import CheckpointStore
    from morphofold.io.vtk import read_vtu

    growth = "[[growth]]\ntype = \"uniform\"\nrates_per_h = [0.05, 0.05, 0.0]"
    scene = gmsh_scene(tmp_path, **{
        growth: '[[growth]]\ntype = "uniform"\nrates_per_h = [40.0, 40.0, -40.0]\nstart_s = 1800.0',
        "end_s = 1800.0": "end_s = 3600.0",
        "[solver]\n": "[solver]\nmax_step_halvings = 0\n",
    })
    out = tmp_path / "out"
    line = one_error_line(run(scene, out), 1)
    assert "step 3 failed" in line and "summary.json status 'failed'" in line
    assert "inverted element" in line or "no convergence in" in line
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed" and summary["totals"]["steps"] == 2
    _, arrays, meta = CheckpointStore(out / "checkpoints").load_latest()
    assert meta["step_index"] == 2
    final = np.asarray(read_vtu(out / "final.vtu")[0])
    assert np.all(np.isfinite(final))
    assert np.array_equal(final, arrays["positions_um"])  # the last good state, not the failed iterate
