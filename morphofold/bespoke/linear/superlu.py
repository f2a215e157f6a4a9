"""SuperLU (``scipy.sparse.linalg.splu``): always installed, the default and the fallback."""

from __future__ import annotations

import warnings

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from morphofold.bespoke.linear.base import DEFAULT_RESIDUAL_TOL, LinearSolverError, _as_csr, _Pattern
from morphofold.bespoke.linear.checked import CheckedFactorization


class _SuperLUNative:
    """``splu`` of ``B = Q A^T Q^T`` (``Q`` selects rows ``q``), solving ``A x = b``.

    The CSR arrays of ``A`` read as CSC are ``A^T`` at no cost; ``trans="T"`` then solves with
    ``A`` itself, so an unsymmetric matrix (the fallback's input) is still solved exactly.
    """

    def __init__(self, lu, q: np.ndarray | None):
        self._lu = lu
        self._q = q

    def solve(self, b: np.ndarray) -> np.ndarray:
        if self._q is None:
            return self._lu.solve(b, trans="T")
        y = self._lu.solve(b[self._q], trans="T")
        x = np.empty_like(y)
        x[self._q] = y
        return x


class SuperLUSolver:
    """SuperLU (``scipy.sparse.linalg.splu``): the portable default and the universal fallback.

    Parameters
    ----------
    permc_spec : str
        Column ordering. ``"MMD_AT_PLUS_A"`` (minimum degree on ``A + A^T``) suits symmetric
        FE matrices; scipy's default ``"COLAMD"`` is slower on them (docs/performance.md).
    diag_pivot_thresh : float
        Threshold partial pivoting: the diagonal pivot is kept while it is at least this
        fraction of the largest entry in its column. Small keeps SPD matrices on the diagonal
        (no extra fill) yet lets an indefinite one pivot.
    symmetric_mode : bool
        SuperLU's symmetric mode (diagonal pivots preferred, ordering of ``A + A^T`` kept).
    reuse_ordering : bool
        Keep the column ordering of the first matrix of a pattern and factorise later ones
        pre-permuted with the natural order. Off by default: it skips only the minimum-degree
        step, measured 5-8 % of a factorisation (within noise), for ~6 % more memory
        (docs/linear_solvers.md).
    residual_tol : float
        See the module docstring.
    """

    name = "superlu"
    supports_indefinite = True

    def __init__(
        self,
        *,
        permc_spec: str = "MMD_AT_PLUS_A",
        diag_pivot_thresh: float = 0.01,
        symmetric_mode: bool = True,
        reuse_ordering: bool = False,
        residual_tol: float = DEFAULT_RESIDUAL_TOL,
    ):
        self.permc_spec = permc_spec
        self.diag_pivot_thresh = diag_pivot_thresh
        self.symmetric_mode = symmetric_mode
        self.reuse_ordering = reuse_ordering
        self.residual_tol = residual_tol
        self.analyses = 0  # orderings computed: once per pattern with reuse_ordering
        self._pattern: _Pattern | None = None
        self._q: np.ndarray | None = None  # new -> old DOF of the kept ordering
        self._permuted: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def _splu(self, csc: sp.csc_array, permc_spec: str, thresh: float, symmetric: bool):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", sp.SparseEfficiencyWarning)
            try:
                return spla.splu(
                    csc,
                    permc_spec=permc_spec,
                    diag_pivot_thresh=thresh,
                    options={"SymmetricMode": symmetric},
                )
            except RuntimeError as err:  # "Factor is exactly singular"
                n = csc.shape[0]
                raise LinearSolverError(
                    f"matrix ({n}x{n}) is singular: SuperLU found no nonzero pivot ({err})"
                ) from err

    def _native(self, a: sp.csr_array, *, strict: bool = False) -> _SuperLUNative:
        transposed = sp.csc_array((a.data, a.indices, a.indptr), shape=a.shape)  # = A^T
        if strict:
            # Last resort: plain partial pivoting, no ordering reuse.
            self.analyses += 1
            lu = self._splu(transposed, self.permc_spec, 1.0, False)
            return _SuperLUNative(lu, None)
        thresh, symmetric = self.diag_pivot_thresh, self.symmetric_mode
        if not self.reuse_ordering:
            self.analyses += 1
            lu = self._splu(transposed, self.permc_spec, thresh, symmetric)
            return _SuperLUNative(lu, None)
        if self._pattern is not None and self._pattern.matches(a) and self._permuted is not None:
            indptr, indices, source = self._permuted
            b = sp.csc_array((a.data[source], indices, indptr), shape=a.shape)
            lu = self._splu(b, "NATURAL", thresh, symmetric)
            return _SuperLUNative(lu, self._q)
        self.analyses += 1
        lu = self._splu(transposed, self.permc_spec, thresh, symmetric)
        # perm_c[i] is the new position of column i, so q = inverse(perm_c) lists old DOFs in
        # the new order, and Q A^T Q^T = transposed[q][:, q].
        q = np.empty_like(lu.perm_c)
        q[lu.perm_c] = np.arange(q.size)
        pos = sp.csc_array(
            (np.arange(1, a.nnz + 1, dtype=np.int64), a.indices, a.indptr), shape=a.shape
        )
        permuted = sp.csc_array(pos[q][:, q])
        permuted.sort_indices()
        self._pattern = _Pattern(a)
        self._q = q
        self._permuted = (permuted.indptr, permuted.indices, permuted.data - 1)
        return _SuperLUNative(lu, None)

    def factorize(self, matrix) -> CheckedFactorization:
        """Factorise a square CSR matrix (symmetric or not).

        Raises
        ------
        LinearSolverError
            Singular matrix (empty row, zero pivot), non-finite entries.
        """
        a = _as_csr(matrix)
        return self._checked(a, self._native(a))

    def _checked(self, a: sp.csr_array, native: _SuperLUNative) -> CheckedFactorization:
        def last_resort() -> CheckedFactorization:
            return CheckedFactorization(
                a, self._native(a, strict=True), backend=self.name,
                residual_tol=self.residual_tol, fallback=None,
            )

        return CheckedFactorization(
            a, native, backend=self.name, residual_tol=self.residual_tol, fallback=last_resort,
            fallback_label="refactorising with full partial pivoting",
        )
