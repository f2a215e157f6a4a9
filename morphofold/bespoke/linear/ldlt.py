"""QDLDL (``qdldl.Solver``): LDL^T without pivoting after an AMD ordering."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from morphofold.bespoke.linear.base import DEFAULT_RESIDUAL_TOL, _BackendFailure, _Pattern, _upper_with_diagonal
from morphofold.bespoke.linear.fallback import _FallbackBackend


class _QDLDLNative:
    def __init__(self, solver):
        self._solver = solver

    def solve(self, b: np.ndarray) -> np.ndarray:
        if b.ndim == 1:
            return self._solver.solve(b)
        return np.column_stack([self._solver.solve(np.ascontiguousarray(c)) for c in b.T])


class QDLDLSolver(_FallbackBackend):
    """QDLDL: LDL^T without pivoting after an AMD ordering (``qdldl.Solver``).

    Without pivoting, an indefinite matrix can meet a tiny pivot; the residual check then
    refines or falls back to SuperLU. The AMD ordering and symbolic factorisation are kept per
    pattern (``Solver.update`` redoes only the numeric part).
    """

    name = "qdldl"

    def __init__(self, *, residual_tol: float = DEFAULT_RESIDUAL_TOL):
        super().__init__(residual_tol=residual_tol)
        import qdldl

        self._qdldl = qdldl
        self._pattern: _Pattern | None = None
        self._upper: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._solver = None

    def _factorize_native(self, a: sp.csr_array):
        if self._pattern is None or not self._pattern.matches(a):
            self._pattern, self._solver = _Pattern(a), None
            self._upper = _upper_with_diagonal(a, "csc")
        if self._solver is None:
            self.analyses += 1
        indptr, indices, source = self._upper
        upper = sp.csc_matrix((np.append(a.data, 0.0)[source], indices, indptr), shape=a.shape)
        try:
            if self._solver is None:
                self._solver = self._qdldl.Solver(upper, upper=True)
            else:
                self._solver.update(upper, upper=True)
        except (ValueError, RuntimeError) as err:
            self._solver = None  # its factors are garbage now; start afresh next time
            raise _BackendFailure(str(err)) from err
        return _QDLDLNative(self._solver), None
