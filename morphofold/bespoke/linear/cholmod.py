"""CHOLMOD's Cholesky factorisation, SPD matrices only: through ``cholespy`` and through
``cvxopt`` (wheels on Linux, macOS x86-64/arm64 and Windows)."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from morphofold.bespoke.linear.base import DEFAULT_RESIDUAL_TOL, _BackendFailure, _Pattern, _upper_with_diagonal
from morphofold.bespoke.linear.fallback import _FallbackBackend

# --------------------------------------------------------------------------------------------
# cholespy (CHOLMOD)


class _CholespyNative:
    def __init__(self, solver):
        self._solver = solver

    def solve(self, b: np.ndarray) -> np.ndarray:
        b = np.ascontiguousarray(b)
        x = np.zeros_like(b)
        self._solver.solve(b, x)
        return x


class CholespySolver(_FallbackBackend):
    """Cholesky factorisation by CHOLMOD through ``cholespy``: SPD matrices only.

    cholespy has no separate numeric refactorisation, so every ``factorize`` redoes the
    analysis. A matrix that is not positive definite makes CHOLMOD print a warning to stderr
    and cholespy raise; that factorisation is then done by SuperLU (logged warning). cholespy
    2.2 leaks the failed factor (about one factor's size per failure, measured), so after one
    failure every later matrix of the same pattern goes straight to SuperLU.
    """

    name = "cholespy"
    supports_indefinite = False

    def __init__(self, *, residual_tol: float = DEFAULT_RESIDUAL_TOL):
        super().__init__(residual_tol=residual_tol)
        import cholespy

        self._cholespy = cholespy
        self._pattern: _Pattern | None = None
        self._index32: tuple[np.ndarray, np.ndarray] | None = None
        self._failed_on_pattern = False

    def _factorize_native(self, a: sp.csr_array):
        if self._pattern is None or not self._pattern.matches(a):
            self._pattern = _Pattern(a)
            self._index32 = (a.indptr.astype(np.int32), a.indices.astype(np.int32))
            self._failed_on_pattern = False
        if self._failed_on_pattern:
            raise _BackendFailure("cholespy failed on this pattern before", quiet=True)
        indptr, indices = self._index32
        self.analyses += 1  # cholespy always analyses anew
        try:
            solver = self._cholespy.CholeskySolverD(
                a.shape[0], indptr, indices, a.data, self._cholespy.MatrixType.CSR
            )
        except (ValueError, RuntimeError) as err:  # "Matrix is not positive definite!"
            self._failed_on_pattern = True
            raise _BackendFailure(
                f"{err}; SuperLU takes this pattern's later matrices too"
            ) from err
        return _CholespyNative(solver), 0


# --------------------------------------------------------------------------------------------
# CHOLMOD through cvxopt (wheels on Linux, macOS x86-64/arm64 and Windows)


class _CholmodNative:
    def __init__(self, cholmod, cvxopt, factor):
        self._cholmod, self._cvxopt, self._factor = cholmod, cvxopt, factor

    def solve(self, b: np.ndarray) -> np.ndarray:
        rhs = self._cvxopt.matrix(np.asfortranarray(b, dtype=np.float64).reshape(b.shape[0], -1))
        self._cholmod.solve(self._factor, rhs)  # in place
        x = np.array(rhs)
        return x.ravel() if b.ndim == 1 else x


class CholmodSolver(_FallbackBackend):
    """Supernodal Cholesky (CHOLMOD, AMD ordering) through ``cvxopt``: SPD matrices only.

    The symbolic analysis is done once per pattern (``cholmod.symbolic``); every Newton
    iteration only redoes the numeric factorisation. The portable fast backend (about 4x
    SuperLU's speed on morphofold's tangents; docs/performance.md). A matrix that is not positive definite (past a
    buckling point) stops CHOLMOD at its first non-positive pivot, so a failure costs a fraction
    of a factorisation before SuperLU takes that matrix: "auto" may therefore pick it
    (``cheap_failure``), unlike cholespy, which leaks failed factors.
    """

    name = "cholmod"
    supports_indefinite = False
    cheap_failure = True

    def __init__(self, *, residual_tol: float = DEFAULT_RESIDUAL_TOL):
        super().__init__(residual_tol=residual_tol)
        import cvxopt
        import cvxopt.cholmod

        self._cvxopt, self._cholmod = cvxopt, cvxopt.cholmod
        self._cholmod.options["print"] = 0  # no stderr chatter on a non-SPD matrix
        self._pattern: _Pattern | None = None
        self._triplets = None  # (I, J) of the upper triangle, cvxopt int matrices
        self._source: np.ndarray | None = None
        self._factor = None

    def _factorize_native(self, a: sp.csr_array):
        cvx = self._cvxopt
        if self._pattern is None or not self._pattern.matches(a):
            indptr, indices, self._source = _upper_with_diagonal(a, "csc")
            cols = np.repeat(np.arange(a.shape[0], dtype=np.int64), np.diff(indptr))
            self._triplets = (cvx.matrix(np.asarray(indices, dtype=np.int64)), cvx.matrix(cols))
            self._pattern, self._factor = _Pattern(a), None
        rows, cols = self._triplets
        values = cvx.matrix(np.append(a.data, 0.0)[self._source])
        A = cvx.spmatrix(values, rows, cols, a.shape)
        if self._factor is None:
            self._factor = self._cholmod.symbolic(A, uplo="U")
            self.analyses += 1
        try:
            self._cholmod.numeric(A, self._factor)
        except ArithmeticError as err:  # "not positive definite"
            raise _BackendFailure(f"CHOLMOD: matrix is not positive definite ({err})") from err
        return _CholmodNative(self._cholmod, cvx, self._factor), 0
