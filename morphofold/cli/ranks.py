"""``morphofold run`` and ``resume`` under ``mpirun -n N``: every rank runs the same time loop
(the FEniCSx engine distributes the solve and keeps the whole state, in input order, on every
rank); rank 0 writes the output folder and prints, the other ranks write scratch copies."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path

__all__ = ["mpi_rank", "rank_output", "rank_resume_dir"]

#: the launchers' variables holding a process's rank (Open MPI, MPICH/Hydra, PMIx)
RANK_VARIABLES = ("OMPI_COMM_WORLD_RANK", "PMI_RANK", "PMIX_RANK")


def mpi_rank() -> int:
    """This process's rank under mpirun (0 without MPI), read from the launcher's environment so
    that a serial run never loads MPI."""
    for var in RANK_VARIABLES:
        if var in os.environ:
            return int(os.environ[var])
    return 0


@contextlib.contextmanager
def rank_output(out: Path) -> Iterator[Path]:
    """Under ``mpirun -n N morphofold run`` every rank runs the same time loop (the FEniCSx engine
    distributes the solve and keeps the whole state, in input order, on every rank): rank 0 writes
    --out and prints; the other ranks write into a scratch folder that is removed afterwards."""
    rank = mpi_rank()
    if rank == 0:
        yield out
        return
    import shutil
    import tempfile

    scratch = Path(tempfile.mkdtemp(prefix=f"morphofold-rank{rank}-"))
    try:
        yield scratch / "out"
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


@contextlib.contextmanager
def rank_resume_dir(directory: Path) -> Iterator[Path]:
    """Under ``mpirun -n N morphofold resume DIR``: rank 0 continues DIR; every other rank
    continues a scratch copy of it (removed afterwards), so that DIR is written once. The
    checkpoints hold the whole state in input order, so they resume on any number of ranks."""
    rank = mpi_rank()
    if not any(var in os.environ for var in RANK_VARIABLES):
        yield directory  # not under mpirun: no MPI loaded
        return
    import shutil
    import tempfile

    from mpi4py import MPI

    scratch = None
    try:
        if rank != 0 and directory.is_dir():
            scratch = Path(tempfile.mkdtemp(prefix=f"morphofold-rank{rank}-"))
            # pictures and the XDMF export are rewritten at the end; the rest is what resume reads
            shutil.copytree(directory, scratch / "out", ignore=shutil.ignore_patterns("*.png", "*.h5", "*.xdmf"))
        MPI.COMM_WORLD.barrier()  # every copy is taken before rank 0 touches DIR
        yield directory if scratch is None else scratch / "out"
    finally:
        if scratch is not None:
            shutil.rmtree(scratch, ignore_errors=True)
