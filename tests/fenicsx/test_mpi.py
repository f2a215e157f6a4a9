"""Two MPI ranks give the same final positions as one (relative 1e-10 of the displacement)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("dolfinx", reason="the FEniCSx stack is installed by `make test`")

from mpi_scene import run_scene  # noqa: E402

HERE = Path(__file__).resolve().parent


@pytest.mark.skipif(shutil.which("mpirun") is None, reason="needs mpirun (Debian's openmpi-bin)")
def test_two_ranks_give_the_serial_positions(tmp_path):
    out = tmp_path / "positions.npz"
    env = {**os.environ, "OMPI_ALLOW_RUN_AS_ROOT": "1", "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1",
           "PYTHONPATH": os.pathsep.join([str(HERE.parents[1]), os.environ.get("PYTHONPATH", "")])}
    subprocess.run(["mpirun", "-n", "2", "--oversubscribe", sys.executable, str(HERE / "mpi_scene.py"), str(out)],
                   check=True, env=env, timeout=300, capture_output=True)
    saved = np.load(out)
    parallel = saved["positions_um"]
    assert len(saved["owned_nodes"]) == 2 and min(saved["owned_nodes"]) > 0  # the mesh is split
    serial, reference, _ = run_scene()
    displacement = np.abs(serial - reference).max()
    assert displacement > 1e-2
    assert np.abs(parallel - serial).max() <= 1e-10 * displacement


@pytest.mark.skipif(shutil.which("mpirun") is None, reason="needs mpirun (Debian's openmpi-bin)")
def test_mpirun_morphofold_run_writes_the_serial_outputs_once(tmp_path):
    """`mpirun -n 2 morphofold run`: rank 0 writes --out (the others a scratch folder), and the
    final state equals a serial run's."""
    from tiny_scenario import tiny_scenario_toml

    from morphofold.io.vtk import read_vtu

    scene = tmp_path / "tiny.toml"
    scene.write_text(tiny_scenario_toml(end_s=1800.0, interval_s=1800.0, checkpoint_every=0)
                     + '\n[solver]\nengine = "fenicsx"\n')  # no contact: not named
    env = {**os.environ, "OMPI_ALLOW_RUN_AS_ROOT": "1", "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1",
           "PYTHONPATH": os.pathsep.join([str(HERE.parents[1]), os.environ.get("PYTHONPATH", "")])}
    cli = [sys.executable, "-c", "from morphofold.cli.main import app; app()", "run", str(scene), "-q"]
    subprocess.run(["mpirun", "-n", "2", "--oversubscribe", *cli, "--out", str(tmp_path / "mpi")],
                   check=True, env=env, timeout=300, capture_output=True)
    subprocess.run([*cli, "--out", str(tmp_path / "serial")], check=True, env=env, timeout=300, capture_output=True)
    parallel, serial = (read_vtu(tmp_path / name / "final.vtu")[0] for name in ("mpi", "serial"))
    assert np.abs(np.asarray(parallel) - np.asarray(serial)).max() <= 1e-12
    assert sorted(p.name for p in (tmp_path / "mpi").iterdir()) == sorted(p.name for p in (tmp_path / "serial").iterdir())
