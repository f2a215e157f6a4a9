"""The FEniCSx engine's gradient of a run on two MPI ranks equals the serial one (1e-9 relative):
the adjoint's reduced solve is distributed, its pullbacks are summed over the ranks' cells."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from mpi_gradient_scene import scene_gradient  # noqa: E402

from morphofold.mpi_launch import mpirun_command, mpirun_environment

HERE = Path(__file__).resolve().parent


def test_two_ranks_give_the_serial_gradient(tmp_path):
    out = tmp_path / "gradient.json"
    env = mpirun_environment(python_path=[HERE.parents[1]])
    subprocess.run([*mpirun_command(2), sys.executable, str(HERE / "mpi_gradient_scene.py"), str(out)],
                   check=True, env=env, timeout=400, capture_output=True)
    parallel = json.loads(out.read_text())
    assert len(parallel["owned_nodes"]) == 2 and min(parallel["owned_nodes"]) > 0  # the mesh is split
    J, serial, owned = scene_gradient()
    assert len(owned) == 1
    assert parallel["objective"] == pytest.approx(J, rel=1e-12)
    for key, value in serial.items():
        assert abs(value) > 0, key
        assert parallel["gradient"][key] == pytest.approx(value, rel=1e-9), key
