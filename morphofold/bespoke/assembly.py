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

__all__ = ["ReducedAssembler", "BlockScatter", "PairScatter", "element_dofs", "pair_dofs"]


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
        """The (nnz,) CSR data vector of ``matrix`` (for ``BlockScatter``, which extends the pattern)."""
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


def pair_dofs(pairs: np.ndarray) -> np.ndarray:
    """(P, 2) node pairs -> (P, 6) DOFs (x_i, y_i, z_i, x_j, y_j, z_j)."""
    pairs = np.asarray(pairs, np.int64).reshape(-1, 2)
    return (3 * pairs[:, :, None] + np.arange(3)).reshape(-1, 6)


class BlockScatter:
    """The element pattern extended by dense blocks over a few DOFs each (node pairs of packing,
    eq. 26; stencils of other parts), for one set of block DOFs.

    Such blocks couple nodes that share no element, so they need entries outside the element
    pattern, and the block DOFs change from step to step (or iterate to iterate). Built once per
    set of block DOFs: the union of the element keys and the block keys, where each element
    entry lands in it (one gather per iteration) and a scatter index for the block values. The
    element assembler itself is untouched.
    """

    def __init__(self, assembler: ReducedAssembler, block_dofs: list[np.ndarray]):
        self.assembler = assembler
        red = assembler.reduced
        n = red.num_reduced
        rows_full, cols_full = [], []
        for dofs in block_dofs:  # (P, k) input DOFs per block
            dofs = np.asarray(dofs, np.int64)
            k = dofs.shape[1]
            rows_full.append(np.broadcast_to(dofs[:, :, None], dofs.shape + (k,)).reshape(-1))  # (P * k * k,)
            cols_full.append(np.broadcast_to(dofs[:, None, :], dofs.shape + (k,)).reshape(-1))
        rows = red.dof_map[np.concatenate(rows_full)]
        cols = red.dof_map[np.concatenate(cols_full)]
        valid = (rows >= 0) & (cols >= 0)
        block_keys = rows[valid] * n + cols[valid]
        element_keys = assembler.pattern_keys()  # sorted, unique
        # keys outside the element pattern (few): found by binary search, not by a union of the
        # whole pattern (np.union1d / np.unique of ~1e6 keys is what made this slow)
        at = np.minimum(np.searchsorted(element_keys, block_keys), element_keys.size - 1)
        new_keys = np.unique(block_keys[element_keys[at] != block_keys])
        merged, indices, indptr = element_keys, assembler._indices, assembler._indptr
        self._insert_at = None
        if new_keys.size:
            # the new entries go in at these positions of the element data (np.insert: one copy)
            self._insert_at = np.searchsorted(element_keys, new_keys)  # (m,)
            merged = np.insert(element_keys, self._insert_at, new_keys)
            indices = np.insert(indices, self._insert_at, (new_keys % n).astype(indices.dtype))
            per_row = np.bincount(new_keys // n, minlength=n)
            indptr = indptr + np.concatenate([[0], np.cumsum(per_row)]).astype(indptr.dtype)
        self.nnz = int(merged.size)
        self._block_valid = valid
        self._block_position = np.searchsorted(merged, block_keys)  # (valid entries,)
        self._indices, self._indptr = indices, indptr
        self._shape = (n, n)

    def matrix(self, element_matrices: np.ndarray, nodal_diagonal_full: np.ndarray | None,
               blocks: list[np.ndarray]):
        """CSR of the element + diagonal tangent (as ``ReducedAssembler.matrix``) + the blocks,
        (P, k, k) per entry of ``block_dofs``."""
        data = self.assembler.matrix_data(element_matrices, nodal_diagonal_full)
        if self._insert_at is not None:
            data = np.insert(data, self._insert_at, 0.0)
        values = np.concatenate([np.asarray(b, float).reshape(-1) for b in blocks])
        # few entries (k * k per block): np.add.at sums the repeated positions
        np.add.at(data, self._block_position, values[self._block_valid])
        return sp.csr_matrix((data, self._indices, self._indptr), shape=self._shape)


class PairScatter(BlockScatter):
    """``BlockScatter`` of node pairs (P, 2) with (P, 6, 6) blocks over (x_i, x_j)."""

    def __init__(self, assembler: ReducedAssembler, pairs: np.ndarray):
        super().__init__(assembler, [pair_dofs(pairs)])
        self.num_pairs = int(np.asarray(pairs).reshape(-1, 2).shape[0])

    def matrix(self, element_matrices, nodal_diagonal_full, pair_blocks):
        return super().matrix(element_matrices, nodal_diagonal_full, [pair_blocks])
