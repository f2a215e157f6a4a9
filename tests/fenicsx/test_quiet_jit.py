"""A first run's JIT compilation (issue 23, item 2): one console line, the compiler's commands
only in the run's log and, with --debug, on the console.

Each run is a subprocess with an empty DOLFINx JIT cache of its own: DOLFINx 0.5 takes the cache
folder from $XDG_CACHE_HOME (``$XDG_CACHE_HOME/fenics``) when dolfinx.jit is imported."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from tests.tiny_scenario import tiny_scenario_toml

ROOT = Path(__file__).resolve().parents[2]
COMPILER_MARKS = ("build_ext", "gcc", "INFO:root", "-fPIC", "libffcx_")


def _first_run(tmp_path: Path, name: str, *extra: str) -> tuple[subprocess.CompletedProcess, Path, Path]:
    scene = tmp_path / "tiny.toml"
    scene.write_text(tiny_scenario_toml(end_s=900.0, interval_s=900.0, checkpoint_every=1))
    cache = tmp_path / f"cache_{name}"
    env = dict(os.environ, XDG_CACHE_HOME=str(cache), PYTHONPATH=f"{ROOT}{os.pathsep}{os.environ.get('PYTHONPATH', '')}")
    out = tmp_path / f"out_{name}"
    run = subprocess.run([sys.executable, "-m", "morphofold.cli.main", "run", str(scene), "--out", str(out), *extra],
                         capture_output=True, text=True, env=env, cwd=tmp_path, timeout=600)
    assert run.returncode == 0, run.stderr[-3000:]
    assert list((cache / "fenics").glob("libffcx_forms_*.so")), "the run did not compile into its own cache"
    return run, out, cache


def test_first_run_prints_one_compile_line_and_logs_the_compiler_commands(tmp_path):
    run, out, _ = _first_run(tmp_path, "plain")
    console = run.stdout + run.stderr
    for mark in COMPILER_MARKS:
        assert mark not in console, f"{mark!r} reached the console:\n{console}"
    assert console.count("compiling the FEniCSx forms, once: ~5 s") == 1
    log = (out / "log.txt").read_text()
    debug_lines = [ln for ln in log.splitlines() if " DEBUG " in ln]
    assert any("running build_ext" in ln for ln in debug_lines)
    assert any("gcc" in ln and "libffcx_forms_" in ln for ln in debug_lines)
    assert any("compiled the FEniCSx forms in" in ln for ln in debug_lines)


def test_debug_shows_the_compiler_commands(tmp_path):
    run, _, _ = _first_run(tmp_path, "debug", "--debug")
    assert "running build_ext" in run.stderr and "libffcx_forms_" in run.stderr
