"""How mpirun is started (morphofold.mpi_launch): the command, the root permission, the path."""

import os
from pathlib import Path

import pytest

from morphofold import mpi_launch


def test_command_asks_for_the_ranks_and_oversubscription():
    cmd = mpi_launch.mpirun_command(3)
    assert Path(cmd[0]).name in ("mpirun", "mpiexec") and cmd[1:] == ["-n", "3", "--oversubscribe"]


def test_without_mpirun_the_error_names_the_package(monkeypatch):
    monkeypatch.setattr(mpi_launch.shutil, "which", lambda name: None)
    with pytest.raises(RuntimeError, match="openmpi-bin"):
        mpi_launch.mpirun_command(2)


def test_environment_allows_root_and_puts_the_checkout_first(monkeypatch, tmp_path):
    monkeypatch.setenv("PYTHONPATH", "/elsewhere")
    env = mpi_launch.mpirun_environment(python_path=[tmp_path])
    assert env["OMPI_ALLOW_RUN_AS_ROOT"] == "1" and env["OMPI_ALLOW_RUN_AS_ROOT_CONFIRM"] == "1"
    root = str(Path(mpi_launch.__file__).resolve().parents[1])
    assert env["PYTHONPATH"].split(os.pathsep) == [str(tmp_path), root, "/elsewhere"]
