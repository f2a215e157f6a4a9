"""The container's documented first command (issue 23, item 1), without Docker: the entry point
script with the environment the Dockerfile sets and no folder at MORPHOFOLD_DATA_DIR.

`docker run --rm -v "$PWD/outputs:/outputs" morphofold` runs `demo default`, which reads no
data, so it must run; a scene that reads TissueFolding's files must then stop with exit 2 and
say what to mount at the data directory."""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
ENTRY = ROOT / "install" / "docker-entrypoint.sh"


def _dockerfile_env() -> dict[str, str]:
    """Every ``ENV KEY=VALUE ...`` of the Dockerfile (continuation lines joined), PATH left out."""
    text = (ROOT / "Dockerfile").read_text().replace("\\\n", " ")
    env: dict[str, str] = {}
    for line in re.findall(r"^ENV\s+(.*)$", text, re.M):
        for word in shlex.split(line):
            key, _, value = word.partition("=")
            if key != "PATH":
                env[key] = value
    return env


def _container_env(tmp_path: Path) -> dict[str, str]:
    env = dict(os.environ)
    env.update(_dockerfile_env())
    assert env["MORPHOFOLD_DATA_DIR"] == "/data" and env["MORPHOFOLD_OUTPUT_ROOT"] == "/outputs"
    env["MORPHOFOLD_DATA_DIR"] = str(tmp_path / "data")  # the container's /data: not mounted
    env["MORPHOFOLD_OUTPUT_ROOT"] = str(tmp_path / "outputs")  # the mounted /outputs
    # the venv's console script first on PATH (the Dockerfile's PATH=/opt/morphofold/.venv/bin:...),
    # importing this checkout's package
    venv_bin = Path(sys.executable).parent
    assert (venv_bin / "morphofold").is_file(), f"no morphofold console script in {venv_bin} (pip install -e .)"
    env["PATH"] = f"{venv_bin}{os.pathsep}{env.get('PATH', '')}"
    env["PYTHONPATH"] = f"{ROOT}{os.pathsep}{env.get('PYTHONPATH', '')}"
    return env


def test_default_demo_runs_without_a_data_folder_and_a_data_scene_says_what_to_mount(tmp_path):
    env = _container_env(tmp_path)
    assert not Path(env["MORPHOFOLD_DATA_DIR"]).exists()
    # the Dockerfile's CMD is ["demo", "default"]; --small is the test suite's setting of it
    assert re.search(r'^CMD \["demo", "default"\]\s*$', (ROOT / "Dockerfile").read_text(), re.M)
    run = subprocess.run(["bash", str(ENTRY), "demo", "default", "--small"], capture_output=True, text=True,
                         env=env, cwd=tmp_path, timeout=600)
    assert run.returncode == 0, run.stderr[-2000:]
    out = tmp_path / "outputs" / "default"
    assert (out / "summary.json").is_file() and (out / "series.pvd").is_file()
    assert "data directory not found" not in run.stderr

    # a scene that reads data: exit 2, one line, naming the key and the mount
    run = subprocess.run(["bash", str(ENTRY), "demo", "wing_disc_uniform", "--small"], capture_output=True,
                         text=True, env=env, cwd=tmp_path, timeout=600)
    assert run.returncode == 2, run.stderr[-2000:]
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1, run.stderr
    assert lines[0].startswith("error: ")
    assert "key 'mesh.outline'" in lines[0] and "needs the TissueFolding data" in lines[0]
    assert f"-v /path/to/shared/data:{env['MORPHOFOLD_DATA_DIR']}:ro" in lines[0]
    assert not (tmp_path / "outputs" / "wing_disc_uniform").exists()


def test_an_explicit_data_dir_that_is_not_there_is_still_an_error(tmp_path):
    """--data-dir is the user's own request: a typo there stops even a scene without data."""
    env = _container_env(tmp_path)
    run = subprocess.run(["bash", str(ENTRY), "demo", "default", "--small", "--data-dir", str(tmp_path / "typo")],
                         capture_output=True, text=True, env=env, cwd=tmp_path, timeout=300)
    assert run.returncode == 2
    assert run.stderr.strip() == f"error: --data-dir {tmp_path / 'typo'}: data directory not found"
