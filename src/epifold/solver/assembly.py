"""Sparse assembly of the reduced residual and tangent through precomputed scatter indices.

The CSR pattern of the reduced system depends only on the connectivity and the constraints, so
it is computed once (``ReducedAssembler``) and every Newton iteration only scatters values:
``np.bincount`` over a precomputed index array into the CSR data vector. No COO -> CSR
conversion, no duplicate summation by SciPy, no allocation of index arrays in the hot path.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from epifold.solver.constraints import ReducedDofs

__all__ = ["ReducedAssembler", "element_dofs"]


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
        values = np.asarray(element_matrices).reshape(-1)
        data = np.bincount(self._entry_position, weights=values, minlength=self.nnz + 1)[: self.nnz]
        if nodal_diagonal_full is not None:
            data[self._diag_position] += self.reduced.reduce_vector(nodal_diagonal_full)
        return sp.csr_matrix((data, self._indices, self._indptr), shape=self._shape)

    def vector(self, element_vectors: np.ndarray, nodal_full: np.ndarray | None = None) -> np.ndarray:
        """Reduced residual N_r^T (sum_e g_e + g_nodal) from (E, 18) and an optional (n_full,)."""
        r = self._element_dof_reduced.reshape(-1)
        g = np.asarray(element_vectors).reshape(-1)
        keep = r >= 0
        out = np.bincount(r[keep], weights=g[keep], minlength=self.reduced.num_reduced)
        if nodal_full is not None:
            out += self.reduced.reduce_vector(nodal_full)
        return out
