"""Starting a command on N MPI ranks: the one place that knows how mpirun is called here.

Debian's OpenMPI (openmpi-bin, install/debian-packages.txt) refuses to run as root unless told
(the container and CI run as root), and on a machine with fewer cores than ranks it needs
--oversubscribe. Used by the MPI demo, the accuracy study's MPI-ranks knob, the benches and the
tests.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Sequence
from pathlib import Path

__all__ = ["mpirun_command", "mpirun_environment"]

_ROOT_OK = {"OMPI_ALLOW_RUN_AS_ROOT": "1", "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1"}


def mpirun_command(ranks: int) -> list[str]:
    """``[mpirun, -n, ranks, --oversubscribe]``; RuntimeError naming the package when there is none."""
    exe = shutil.which("mpirun") or shutil.which("mpiexec")
    if exe is None:
        raise RuntimeError("mpirun not found: install Debian's openmpi-bin (install/debian-packages.txt, `make venv`)")
    return [exe, "-n", str(int(ranks)), "--oversubscribe"]


def mpirun_environment(*, python_path: Sequence[str | os.PathLike] = ()) -> dict[str, str]:
    """This process's environment, allowed to run mpirun as root, with ``python_path`` (and this
    checkout's root) first on PYTHONPATH so every rank imports the same morphofold."""
    paths = [str(p) for p in python_path] + [str(Path(__file__).resolve().parents[1])]
    if os.environ.get("PYTHONPATH"):
        paths.append(os.environ["PYTHONPATH"])
    return {**os.environ, **_ROOT_OK, "PYTHONPATH": os.pathsep.join(paths)}
