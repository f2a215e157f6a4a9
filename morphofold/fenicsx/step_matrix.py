"""K_step = K_r + C_r: the matrix the FEniCSx engine factorizes when a part of the problem has
blocks (``morphofold.physics.terms.Tangent``: packing's node pairs, eq. 26; the IPC barrier's
pair stencils), in one PETSc Mat whose nonzero pattern is the union of K_r's and the blocks'.

K_step's values are written at every Newton iteration in one ``MatSetValuesCOO`` of its own
pattern (one COO entry per stored nonzero): K_r's values at their precomputed places, plus the
blocks' summed entries at theirs (``np.searchsorted`` on the sorted row-major keys of the
pattern, once per block pattern). PETSc's ``MatCopy``/``MatAXPY`` with a subset or different
pattern, which this replaces, insert row by row with a sorted search per entry and, for a new
pattern, build a new matrix. The union grows only when a block names a nonzero K_step lacks;
then the Mat is re-preallocated in place (the object SNES holds) and ``version`` counts up, so
that the engine can make the next factorization redo MUMPS's symbolic analysis, and only then
(under MPI the Mat's own nonzero state, the sum of its local blocks', may repeat an old value).

Per rank: the owned rows (PETSc's row ownership of K_r), global columns; entries of blocks on
rows of another rank are dropped by the caller (each rank assembles its own rows). ``assemble``
is collective (the ranks agree on growing the pattern).
"""

from __future__ import annotations

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

from morphofold.fenicsx import dolfinx_compat as compat

__all__ = ["BlockEntries", "StepMatrix"]


class BlockEntries:
    """The entries of one set of blocks on this rank's rows of the reduced system. ``rows``,
    ``cols``: global PETSc indices of every block entry, in the order of the blocks' values
    (-1: a fixed DOF); an entry is kept when its row is this rank's and its column is not fixed.
    ``keys``: the unique (row, col) of the kept entries as sorted row-major int64 keys
    (row x columns + col); ``summed(values)``: the kept values summed at each key."""

    def __init__(self, rows: np.ndarray, cols: np.ndarray, row_range: tuple[int, int], num_columns: int):
        lo, hi = row_range
        self.keep = (rows >= lo) & (rows < hi) & (cols >= 0)
        flat = rows[self.keep].astype(np.int64) * np.int64(num_columns) + cols[self.keep]
        self.keys, self._inverse = np.unique(flat, return_inverse=True)

    def summed(self, values: np.ndarray) -> np.ndarray:
        """(unique entries,) the sums at ``keys`` of ``values`` (one per block entry, kept or not)."""
        return np.bincount(self._inverse, weights=values[self.keep], minlength=self.keys.size)


def _csr_keys(indptr: np.ndarray, indices: np.ndarray, first_row: int, num_columns: int) -> np.ndarray:
    rows = first_row + np.repeat(np.arange(indptr.size - 1, dtype=np.int64), np.diff(indptr))
    return rows * np.int64(num_columns) + indices.astype(np.int64)


class StepMatrix:
    """K_step of one reduced layout: ``mat`` (the PETSc Mat SNES factorizes), its pattern the
    union of K_r's and the blocks' entries seen since it was built; ``assemble`` writes
    K_r + C_r into it."""

    def __init__(self, K_r: PETSc.Mat):
        self.row_range = K_r.getOwnershipRange()
        self.num_columns = K_r.getSize()[1]
        indptr, indices, _ = K_r.getValuesCSR()
        self._layout_keys = _csr_keys(indptr, indices, self.row_range[0], self.num_columns)
        self.mat = PETSc.Mat().create(comm=K_r.getComm())
        self._comm = K_r.getComm().tompi4py()
        self.mat.setSizes(K_r.getSizes(), bsize=K_r.getBlockSizes())
        self.mat.setType(K_r.getType())
        self.keys = np.zeros(0, np.int64)
        self.version = 0  # counts the patterns: a block's positions are valid for one
        self._positions: dict[int, tuple[int, np.ndarray]] = {}  # id(BlockEntries) -> (version, positions)
        self._extend(self._layout_keys)

    def _extend(self, keys: np.ndarray) -> None:
        """The pattern becomes its union with ``keys`` (re-preallocated in place, zero values)."""
        self.keys = np.union1d(self.keys, keys)
        rows = (self.keys // self.num_columns).astype(PETSc.IntType)
        cols = (self.keys % self.num_columns).astype(PETSc.IntType)
        compat.set_preallocation_coo(self.mat, rows, cols)
        self.version += 1
        self._layout_positions = np.searchsorted(self.keys, self._layout_keys)
        self.values = np.zeros(self.keys.size)
        compat.set_values_coo(self.mat, self.values)

    def _block_positions(self, block: BlockEntries | None) -> np.ndarray | None:
        """The positions of ``block``'s keys in the pattern, the pattern grown first where a block
        names a new nonzero. Collective: re-preallocation is (MatSetPreallocationCOO), and under MPI
        a new nonzero may lie on one rank's rows only, so the ranks agree on growing first (a
        rank's own decision left the other ranks in the next collective: a hang at 63.5 h of the
        Fig. 5G demo on 2 ranks)."""
        at, new = None, False
        if block is not None:
            cached = self._positions.get(id(block))
            if cached is not None and cached[0] == self.version:
                at = cached[1]
            else:
                at = np.searchsorted(self.keys, block.keys)
                new = bool(np.any(at >= self.keys.size)
                           or np.any(self.keys[np.minimum(at, self.keys.size - 1)] != block.keys))
        if self._comm.size > 1:
            new = self._comm.allreduce(new, op=MPI.LOR)
        if new:
            self._extend(np.zeros(0, np.int64) if block is None else block.keys)
            if block is not None:
                at = np.searchsorted(self.keys, block.keys)
        if block is not None:
            self._positions[id(block)] = (self.version, at)
        return at

    def forget(self, block: BlockEntries) -> None:
        """Drop the cached positions of a block set no longer used."""
        self._positions.pop(id(block), None)

    def assemble(self, K_r: PETSc.Mat, block: BlockEntries | None = None, values: np.ndarray | None = None) -> None:
        """mat = K_r + the blocks' summed entries (``values``: one per block entry, as ``block``'s rows);
        K_r alone without them. The pattern grows first if the blocks name new entries."""
        at = self._block_positions(block)  # collective: every rank calls it, with or without blocks
        _, _, data = K_r.getValuesCSR()
        if data.size != self._layout_keys.size:
            raise ValueError("K_r's pattern changed under its K_step")
        v = self.values
        v[:] = 0.0
        v[self._layout_positions] = data
        if block is not None:
            v[at] += block.summed(values)  # unique positions: K_r + C_r entry by entry
        compat.set_values_coo(self.mat, v)

    def destroy(self) -> None:
        self.mat.destroy()
