"""The morphofold command line: run, resume, validate, import-tissuefolding, data directory."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

from morphofold.cli.main import app
from morphofold.datadir import ENV_VAR

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from ctrl_c import ctrl_c_after_step  # noqa: E402
from tiny_scenario import tiny_scenario_toml  # noqa: E402

TINY = tiny_scenario_toml(end_s=1800.0, interval_s=900.0, checkpoint_every=1, pictures=True).replace(
    "pictures = true", "pictures = PICTURES")

runner = CliRunner()


def tiny_file(folder: Path, *, pictures: bool = False, extra: str = "") -> Path:
    path = folder / "tiny.toml"
    path.write_text(TINY.replace("PICTURES", "true" if pictures else "false") + extra)
    return path


def invoke(*args: str, env: dict | None = None):
    return runner.invoke(app, list(args), env=env)


def one_error_line(result) -> str:
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert "Traceback" not in result.stderr and lines[0].startswith("error: ")
    return lines[0]


def test_help_lists_the_commands_and_loads_no_jax():
    code = (
        "import sys; from morphofold.cli.main import app; import morphofold; "
        "assert 'jax' not in sys.modules and 'matplotlib' not in sys.modules, 'heavy import'"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
    start = time.perf_counter()
    out = subprocess.run([sys.executable, "-m", "morphofold.cli.main", "--help"], capture_output=True, text=True, check=True)
    assert time.perf_counter() - start < 10
    for command in ("run", "resume", "validate", "import-tissuefolding", "sweep"):
        assert command in out.stdout
    assert invoke("--version").stdout.startswith("morphofold ")


def test_run_prints_where_the_outputs_and_pictures_are(tmp_path):
    result = invoke("run", str(tiny_file(tmp_path, pictures=True)), "--out", str(tmp_path / "out"))
    assert result.exit_code == 0, result.output
    assert "Completed 2 steps to t = 0.50 h" in result.stdout
    assert f"Outputs in {tmp_path / 'out'}" in result.stdout
    assert "tissue_final.png" in result.stdout and "tissue_timeline.png" in result.stdout
    assert (tmp_path / "out" / "pictures" / "tissue_final.png").is_file()
    assert "step 2/2" in result.stderr  # the progress bar (on stderr)


def test_quiet_prints_nothing(tmp_path):
    result = invoke("run", str(tiny_file(tmp_path)), "--out", str(tmp_path / "out"), "--quiet")
    assert result.exit_code == 0 and result.stdout == "" and result.stderr == ""
    assert json.loads((tmp_path / "out" / "summary.json").read_text())["status"] == "completed"


def test_validate_prints_a_summary(tmp_path):
    result = invoke("validate", str(tiny_file(tmp_path)))
    assert result.exit_code == 0, result.output
    text = result.stdout
    assert "OK, scenario 'tiny'" in text and "nodes" in text and "prisms" in text and "DOFs" in text
    assert "2 steps of 900 s" in text and "3 frames" in text


def test_validate_of_an_adaptive_scene_prints_the_step_range_not_a_count(tmp_path):
    text = tiny_file(tmp_path).read_text().replace("[time]\n", "[time]\nadaptive = true\n", 1)
    (tmp_path / "tiny.toml").write_text(text)
    result = invoke("validate", str(tmp_path / "tiny.toml"))
    assert result.exit_code == 0, result.output
    # the defaults of [time.adaptive]: from step_s = 900 s, in [900/64, 4 × 900] s
    assert "adaptive steps from 900 s (in [14.0625, 3600] s, 5 Newton iterations aimed at)" in result.stdout
    assert "2 steps" not in result.stdout


def test_a_failed_step_exits_1_with_one_line(tmp_path):
    extra = "\n[solver]\nmax_newton_iterations = 1\nmax_step_halvings = 0\n"
    result = invoke("run", str(tiny_file(tmp_path, extra=extra)), "--out", str(tmp_path / "out"), "--quiet")
    assert result.exit_code == 1
    line = one_error_line(result)
    assert "step 1 failed" in line and "summary.json status 'failed'" in line
    assert json.loads((tmp_path / "out" / "summary.json").read_text())["status"] == "failed"


def test_interrupt_exits_130_and_resume_finishes(tmp_path, monkeypatch):
    from morphofold.simulation.simulation import Simulation

    original = Simulation.step
    ctrl_c_after_step(monkeypatch)
    out = tmp_path / "out"
    result = invoke("run", str(tiny_file(tmp_path)), "--out", str(out), "--quiet")
    assert result.exit_code == 130
    assert f"morphofold resume {out}" in result.stderr and "t = 0.25 h" in result.stderr
    assert json.loads((out / "summary.json").read_text())["status"] == "interrupted"
    monkeypatch.setattr(Simulation, "step", original)
    result = invoke("resume", str(out))
    assert result.exit_code == 0, result.output
    assert "Completed 2 steps" in result.stdout
    assert json.loads((out / "summary.json").read_text())["status"] == "completed"


def test_sigterm_stops_like_ctrl_c(tmp_path):
    # 1000 steps (~10 s): the signal comes at step 3, long before the end, however loaded the machine
    text = TINY.replace("PICTURES", "false").replace("end_s = 1800.0", "end_s = 900000.0")
    file = tmp_path / "long.toml"
    file.write_text(text)
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "morphofold.cli.main", "run", str(file), "--out", str(out), "--quiet"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    deadline = time.monotonic() + 120
    while not (out / "checkpoints" / "step_00000003.npz").exists():
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.005)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "morphofold resume" in err and len(err.strip().splitlines()) == 1
    doc = json.loads((out / "summary.json").read_text())
    assert doc["status"] == "interrupted" and doc["totals"]["steps"] >= 3


def test_import_tissuefolding(tmp_path, tf_data):
    target = tmp_path / "m36.toml"
    args = ("import-tissuefolding", str(tf_data / "modelinputs" / "morphogenesis_36h.modelinput"),
            "--out", str(target), "--mesh", "tissuefolding/meshes/Exp48hr-noPeri_04.mesh")
    result = invoke(*args)
    assert result.exit_code == 0, result.output
    assert f"wrote {target}" in result.stdout
    warnings = result.stderr.strip().splitlines()
    assert sum("not mapped" in w for w in warnings) == 1 and all(w.startswith("warning: ") for w in warnings)
    # everything physical is mapped (grid growth, ECM, actin, contact) but the z-only maps of the
    # lateral ECM, which act on nothing as in TissueFolding (no element is lateral ECM there)
    assert "Growth48-64hr " not in result.stderr and "Growth48-64hr;" not in result.stderr
    assert "Growth48-64hr-zOnly" in result.stderr and "ImagesSaveDirectory" in result.stderr
    assert "tissuefolding/growth_maps/Growth48-64hr" in target.read_text()
    assert invoke("validate", str(target)).exit_code == 0
    again = invoke(*args)
    assert again.exit_code == 2 and "--overwrite" in one_error_line(again)
    assert invoke(*args, "--overwrite").exit_code == 0


FILE_MESH = """
[scenario]
name = "tf"
data_dir = "{key}"

[mesh]
file = "tissuefolding/meshes/Exp48hr-noPeri_04.mesh"
"""


def test_data_dir_precedence(tmp_path, data_dir):
    """The scenario key, overridden by MORPHOFOLD_DATA_DIR, overridden by --data-dir."""
    empty = tmp_path / "empty_data"
    empty.mkdir()
    file = tmp_path / "tf.toml"
    file.write_text(FILE_MESH.format(key=empty))
    env_off = {ENV_VAR: ""}
    missing = invoke("validate", str(file), env=env_off)
    assert missing.exit_code == 2 and "data file not found" in one_error_line(missing)
    assert "mesh.file" in missing.stderr and str(file) in missing.stderr
    assert invoke("validate", str(file), env={ENV_VAR: str(data_dir)}).exit_code == 0
    assert invoke("validate", str(file), "--data-dir", str(data_dir), env={ENV_VAR: str(empty)}).exit_code == 0
    wrong_env = invoke("validate", str(file), env={ENV_VAR: str(tmp_path / "nowhere")})
    assert wrong_env.exit_code == 2 and ENV_VAR in one_error_line(wrong_env)
    wrong_option = invoke("validate", str(file), "--data-dir", str(tmp_path / "nowhere"))
    assert wrong_option.exit_code == 2 and "--data-dir" in one_error_line(wrong_option)


def test_debug_shows_the_traceback(tmp_path):
    file = tmp_path / "bad.toml"
    file.write_text("[scenario]\nname = 'x'\n[mesh]\noutline = 'ellipse'\nlenght_x_um = 3.0\n")
    plain = invoke("validate", str(file))
    assert plain.exit_code == 2 and "did you mean 'length_x_um'" in one_error_line(plain)
    debug = invoke("validate", str(file), "--debug")
    assert debug.exit_code == 2 and "Traceback" in debug.stderr


@pytest.mark.skipif(os.name != "posix", reason="console script path")
def test_console_script_is_installed():
    script = Path(sys.executable).parent / "morphofold"
    assert script.is_file(), "reinstall: pip install -e ."
    out = subprocess.run([str(script), "--help"], capture_output=True, text=True)
    assert out.returncode == 0 and "validate" in out.stdout
