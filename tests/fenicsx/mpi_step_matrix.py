"""Run by tests/fenicsx/test_step_matrix_mpi.py under ``mpirun -n 2``: K_step = K_r + blocks whose
new nonzeros lie on one rank's rows only, first rank 0's, then rank 1's; rank 0 saves the dense
K_step of each (rows gathered) and the expected K_r + C."""

from __future__ import annotations

import sys

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

from morphofold.fenicsx.step_matrix import BlockEntries, StepMatrix

N = 8
comm = MPI.COMM_WORLD
K_r = PETSc.Mat().createAIJ([N, N], nnz=3, comm=comm)
lo, hi = K_r.getOwnershipRange()
for i in range(lo, hi):  # a tridiagonal K_r
    for j in (i - 1, i, i + 1):
        if 0 <= j < N:
            K_r.setValue(i, j, 10.0 * (i == j) - 1.0 * (i != j))
K_r.assemble()
dense_K = np.diag(np.full(N, 10.0)) - np.eye(N, k=1) - np.eye(N, k=-1)
step = StepMatrix(K_r)


def dense(mat):
    rows = comm.allgather((lo, mat.getValues(range(lo, hi), range(N))))
    out = np.zeros((N, N))
    for start, values in rows:
        out[start:start + values.shape[0]] = values
    return out


saved = {}
for name, (rows, cols) in {"rank0_rows": ([0, 1, 1], [6, 7, 6]), "rank1_rows": ([6, 7], [0, 1])}.items():
    rows, cols = np.array(rows), np.array(cols)
    values = np.arange(1.0, rows.size + 1)
    block = BlockEntries(rows, cols, (lo, hi), N)  # each rank keeps the entries on its rows
    step.assemble(K_r, block, values)  # the new nonzeros are on one rank only
    expected = dense_K.copy()
    np.add.at(expected, (rows, cols), values)
    saved[name] = dense(step.mat)
    saved[name + "_expected"] = expected
step.assemble(K_r)  # K_r alone, the grown pattern kept
saved["plain"] = dense(step.mat)
saved["plain_expected"] = dense_K
saved["versions"] = np.array(comm.allgather(step.version))
if comm.rank == 0:
    np.savez(sys.argv[1], **saved)
