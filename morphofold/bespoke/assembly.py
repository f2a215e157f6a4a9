"""Sparse assembly of the reduced residual and tangent through precomputed scatter indices.

The CSR pattern of the reduced system depends only on the connectivity and the constraints, so
it is computed once (``ReducedAssembler``) and every Newton iteration only scatters values:
``np.bincount`` over a precomputed index array into the CSR data vector. No COO -> CSR
conversion, no duplicate summation by SciPy, no allocation of index arrays in the hot path.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from morphofold.constraints import ReducedDofs

__all__ = ["ReducedAssembler", "PairScatter", "element_dofs"]


def element_dofs(elements: np.ndarray) -> np.ndarray:
    """(E, 6) node indices -> (E, 18) DOF indices ordered (node a, component i) -> 3 a + i."""
    return (3 * np.asarray(elements, np.int64)[:, :, None] + np.arange(3)).reshape(len(elements), 18)


class ReducedAssembler:
    """Scatter element matrices (E, 18, 18) and nodal diagonals into N_r^T K N_r (CSR)."""

    def __init__(self, elements: np.ndarray, reduced: ReducedDofs):
        self.reduced = reduced
        n = reduced.num_reduced
        r = reduced.dof_map[element_dofs(elements)]  # (E, 18) reduced index or -1
        rows = np.broadcast_to(r[:, :, None], r.shape + (18,))  # (E, 18, 18)
        cols = np.broadcast_to(r[:, None, :], r.shape + (18,))
        valid = ((rows >= 0) & (cols >= 0)).reshape(-1)
        keys = rows.reshape(-1)[valid] * n + cols.reshape(-1)[valid]
        diag = np.arange(n, dtype=np.int64)
        all_keys = np.concatenate([keys, diag * n + diag])
        unique_keys, inverse = np.unique(all_keys, return_inverse=True)  # row-major = CSR order
        self.nnz = int(unique_keys.size)
        index_dtype = np.int32 if self.nnz < 2**31 - 1 else np.int64
        # every entry of K_elem.ravel() gets a destination; entries of fixed DOFs go to a dummy
        # slot past the end, so the hot path needs no gather of the valid entries
        entry_position = np.full(valid.size, self.nnz, dtype=index_dtype)
        entry_position[valid] = inverse[: keys.size]
        self._entry_position = entry_position
        self._diag_position = inverse[keys.size :].astype(index_dtype)
        row_of = unique_keys // n
        self._indices = (unique_keys % n).astype(index_dtype)
        self._indptr = np.searchsorted(row_of, np.arange(n + 1)).astype(index_dtype)
        self._element_dof_reduced = r
        self._shape = (n, n)

    def matrix(self, element_matrices: np.ndarray, nodal_diagonal_full: np.ndarray | None = None):
        """CSR of sum_e K_e (reduced) + diag(N_r^T d) for a full-DOF diagonal d (drag c_i/dt)."""
        data = self.matrix_data(element_matrices, nodal_diagonal_full)
        return sp.csr_matrix((data, self._indices, self._indptr), shape=self._shape)

    def matrix_data(self, element_matrices: np.ndarray, nodal_diagonal_full: np.ndarray | None = None) -> np.ndarray:
        """The (nnz,) CSR data vector of ``matrix`` (for ``PairScatter``, which extends the pattern)."""
        values = np.asarray(element_matrices).reshape(-1)
        data = np.bincount(self._entry_position, weights=values, minlength=self.nnz + 1)[: self.nnz]
        if nodal_diagonal_full is not None:
            data[self._diag_position] += self.reduced.reduce_vector(nodal_diagonal_full)
        return data

    def coarsened(self, reduced: ReducedDofs) -> "ReducedAssembler":
        """The assembler for ``reduced``, a coarsening of this one's reduced DOFs (the same
        constraints plus more bindings/fixed DOFs: every old group lies in one new group), built
        from this pattern (1 key per non-zero) instead of from the elements (324 per prism):
        what a new adhesion or collapse needs, several times faster than ``ReducedAssembler(...)``."""
        old_n, n = self._shape[0], reduced.num_reduced
        new_index = reduced.dof_map[self.reduced.free_dofs]  # (old_n,) new reduced index or -1
        old_keys = self.pattern_keys()
        rows, cols = new_index[old_keys // old_n], new_index[old_keys % old_n]
        valid = (rows >= 0) & (cols >= 0)
        unique_keys, inverse = np.unique(rows[valid] * n + cols[valid], return_inverse=True)
        out = ReducedAssembler.__new__(ReducedAssembler)
        out.reduced = reduced
        out.nnz = int(unique_keys.size)
        index_dtype = np.int32 if out.nnz < 2**31 - 1 else np.int64
        old_to_new = np.full(self.nnz + 1, out.nnz, dtype=index_dtype)  # the old dummy slot too
        old_to_new[np.flatnonzero(valid)] = inverse
        out._entry_position = old_to_new[self._entry_position]
        diag = np.arange(n, dtype=np.int64)
        out._diag_position = np.searchsorted(unique_keys, diag * n + diag).astype(index_dtype)
        out._indices = (unique_keys % n).astype(index_dtype)
        out._indptr = np.searchsorted(unique_keys // n, np.arange(n + 1)).astype(index_dtype)
        r = self._element_dof_reduced
        out._element_dof_reduced = np.where(r >= 0, new_index[np.maximum(r, 0)], -1)
        out._shape = (n, n)
        out._pattern_keys = unique_keys
        return out

    def pattern_keys(self) -> np.ndarray:
        """(nnz,) sorted keys row * n + col of the CSR pattern."""
        if getattr(self, "_pattern_keys", None) is None:  # computed on first use, then kept
            n = self._shape[0]
            rows = np.repeat(np.arange(n, dtype=np.int64), np.diff(self._indptr))
            self._pattern_keys = rows * n + self._indices
        return self._pattern_keys

    def vector(self, element_vectors: np.ndarray, nodal_full: np.ndarray | None = None) -> np.ndarray:
        """Reduced residual N_r^T (sum_e g_e + g_nodal) from (E, 18) and an optional (n_full,)."""
        r = self._element_dof_reduced.reshape(-1)
        g = np.asarray(element_vectors).reshape(-1)
        keep = r >= 0
        out = np.bincount(r[keep], weights=g[keep], minlength=self.reduced.num_reduced)
        if nodal_full is not None:
            out += self.reduced.reduce_vector(nodal_full)
        return out


class PairScatter:
    """The element pattern extended by node-pair blocks (packing, spec eq. 26), for one pair set.

    Pair terms couple nodes that share no element, so they need entries outside the element
    pattern, and the pair set changes from step to step. Built once per pair set (before the
    Newton loop): the union of the element keys and the pair keys, where each element entry
    lands in it (one gather per iteration) and a scatter index for the (P, 6, 6) pair blocks.
    The element assembler itself is untouched.
    """

    def __init__(self, assembler: ReducedAssembler, pairs: np.ndarray):
        self.assembler = assembler
        red = assembler.reduced
        n = red.num_reduced
        pairs = np.asarray(pairs, np.int64).reshape(-1, 2)
        dofs = (3 * pairs[:, :, None] + np.arange(3)).reshape(-1, 6)  # (P, 6) full DOFs (i x, y, z, j x, y, z)
        r = red.dof_map[dofs]  # (P, 6)
        rows = np.broadcast_to(r[:, :, None], r.shape + (6,)).reshape(-1)  # (P * 36,)
        cols = np.broadcast_to(r[:, None, :], r.shape + (6,)).reshape(-1)
        valid = (rows >= 0) & (cols >= 0)
        pair_keys = rows[valid] * n + cols[valid]
        element_keys = assembler.pattern_keys()  # sorted, unique
        # keys outside the element pattern (few): found by binary search, not by a union of the
        # whole pattern (np.union1d / np.unique of ~1e6 keys is what made this slow)
        at = np.minimum(np.searchsorted(element_keys, pair_keys), element_keys.size - 1)
        new_keys = np.unique(pair_keys[element_keys[at] != pair_keys])
        self._same_pattern = new_keys.size == 0
        merged, indices, indptr = element_keys, assembler._indices, assembler._indptr
        self._insert_at = None
        if not self._same_pattern:
            # the new entries go in at these positions of the element data (np.insert: one copy)
            self._insert_at = np.searchsorted(element_keys, new_keys)  # (m,)
            merged = np.insert(element_keys, self._insert_at, new_keys)
            indices = np.insert(indices, self._insert_at, (new_keys % n).astype(indices.dtype))
            per_row = np.bincount(new_keys // n, minlength=n)
            indptr = indptr + np.concatenate([[0], np.cumsum(per_row)]).astype(indptr.dtype)
        self.nnz = int(merged.size)
        self._pair_valid = valid
        self._pair_position = np.searchsorted(merged, pair_keys)  # (valid entries,)
        self._indices, self._indptr = indices, indptr
        self._shape = (n, n)
        self.num_pairs = int(pairs.shape[0])

    def matrix(self, element_matrices: np.ndarray, nodal_diagonal_full: np.ndarray | None,
               pair_blocks: np.ndarray):
        """CSR of the element + drag tangent (as ``ReducedAssembler.matrix``) + (P, 6, 6) pair blocks."""
        data = self.assembler.matrix_data(element_matrices, nodal_diagonal_full)
        if self._insert_at is not None:
            data = np.insert(data, self._insert_at, 0.0)
        # few entries (36 per pair): np.add.at sums the repeated positions
        np.add.at(data, self._pair_position, np.asarray(pair_blocks).reshape(-1)[self._pair_valid])
        return sp.csr_matrix((data, self._indices, self._indptr), shape=self._shape)
