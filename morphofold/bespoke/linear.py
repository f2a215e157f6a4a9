"""Pluggable sparse direct solvers for the Newton iterations.

The Newton tangent ``K`` (elastic Hessian plus the diagonal viscous drag ``eta A / dt``,
3 DOF per node, CSR float64) is symmetric, usually positive definite, and indefinite near
buckling. Its sparsity pattern is fixed for a whole run, so every backend keeps what it can
of the analysis (ordering, symbolic factorisation) for as long as the pattern stays the same
and redoes only the numeric factorisation.

Backends
--------
``"superlu"``
    ``scipy.sparse.linalg.splu``: always installed, the portable default and the fallback of
    the others. Minimum degree on ``A + A^T`` with SuperLU's symmetric mode (measured on
    prism-sheet tangents: 11 % less fill, 1.2-1.4x faster than scipy's default COLAMD at 25k
    DOF and 1.7-2.6x at 100k) and a small diagonal pivot threshold, so SPD matrices keep
    diagonal pivots but an indefinite one may still pivot off the diagonal.
``"qdldl"``
    ``qdldl.Solver``: LDL^T without pivoting, AMD ordering; wheels on all platforms, but 2-3x
    slower than SuperLU at 100k DOF.
``"cholespy"``
    ``cholespy.CholeskySolverD`` (CHOLMOD): SPD only, optional; no refactorisation API.
``"pardiso"``
    Intel MKL PARDISO through ``pypardiso``'s MKL library (``pip install morphofold[pardiso]``,
    x86-64 only): real symmetric indefinite (``mtype=-2``, Bunch-Kaufman pivoting, METIS).
    The fastest by far: 6-9x SuperLU's speed at 100k DOF.

Every factorisation checks ``||A x - b|| / ||b||`` after each solve (one SpMV). If it is not
below ``residual_tol`` (default 1e-8) or not finite it does one step of iterative refinement,
and if that does not help it falls back to SuperLU with a logged warning; SuperLU's own last
resort is full partial pivoting. A matrix none of this can solve raises
:class:`LinearSolverError`: a solve never returns garbage silently.

A solver object owns one factorisation at a time: ``factorize`` reuses (overwrites) the
native storage of the previous one for the same pattern, so an earlier :class:`Factorization`
of the same solver object raises :class:`LinearSolverError` if it is used afterwards. Keep one
solver object per matrix you need to hold factorised at once.

Examples
--------
>>> solver = make_solver("auto")
>>> x = solver.factorize(K).solve(-g)  # doctest: +SKIP
"""

from __future__ import annotations

import ctypes
import importlib.util
import logging
import os
import warnings
import weakref
from functools import cache
from typing import Protocol, runtime_checkable

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

__all__ = [
    "Factorization",
    "LinearSolver",
    "LinearSolverError",
    "CheckedFactorization",
    "PREFERENCE_ORDER",
    "available_solvers",
    "make_solver",
    "SuperLUSolver",
    "QDLDLSolver",
    "CholespySolver",
    "PardisoSolver",
]

logger = logging.getLogger(__name__)

#: Relative residual ``||A x - b|| / ||b||`` above which a solve is refined, then redone.
DEFAULT_RESIDUAL_TOL = 1e-8

#: Installed backends are listed fastest first in this static order, measured with
#: bench/bench_linear_solvers.py on the prism-sheet tangents (docs/linear_solvers.md; shared
#: 2-core Xeon, median of 3). Numeric refactorisation on a fixed pattern, which every Newton
#: iteration after the first pays, at 100k DOF SPD / indefinite: pardiso 2.1 / 2.0 s,
#: superlu 14 / 16 s, cholespy 18 s / fails (SuperLU redoes it: 27 s), qdldl 39 / 42 s;
#: at 400k DOF SPD pardiso 6.4 s. "auto" takes the first installed one that also handles
#: indefinite matrices (so never cholespy): near buckling an SPD-only backend fails on every
#: tangent and each failure costs a SuperLU factorisation on top. The exception is cholmod
#: (cvxopt), measured on morphofold's own tangent (Exp48hr-noPeri_08, 9 878 DOF): 0.10 s against
#: superlu 0.43 s; CHOLMOD stops at the first non-positive pivot, so its failures are cheap.
PREFERENCE_ORDER: tuple[str, ...] = ("pardiso", "cholmod", "superlu", "cholespy", "qdldl")



class LinearSolverError(RuntimeError):
    """A factorisation or solve failed: singular matrix, non-finite input, stale factorisation."""


@runtime_checkable
class Factorization(Protocol):
    """A factorised matrix: solve ``A x = rhs`` for ``rhs`` of shape ``(n,)`` or ``(n, k)``."""

    def solve(self, rhs: np.ndarray) -> np.ndarray: ...


@runtime_checkable
class LinearSolver(Protocol):
    """A sparse direct solver backend for symmetric CSR matrices."""

    name: str

    def factorize(self, matrix) -> Factorization: ...


# --------------------------------------------------------------------------------------------
# Input checks and the sparsity-pattern cache shared by the backends.


def _as_csr(matrix) -> sp.csr_array:
    """The matrix as a canonical float64 CSR array, without touching the caller's object.

    The values are copied: callers assemble into the same arrays in place at the next Newton
    iteration, and the residual check must see the matrix that was factorised.
    """
    if not sp.issparse(matrix):
        raise TypeError(f"expected a scipy.sparse matrix (CSR), got {type(matrix).__name__}")
    if matrix.ndim != 2 or matrix.shape[0] != matrix.shape[1]:
        raise LinearSolverError(f"matrix must be square, got shape {matrix.shape}")
    if matrix.format != "csr":
        matrix = matrix.tocsr()
    a = sp.csr_array(
        (np.array(matrix.data, dtype=np.float64), matrix.indices, matrix.indptr),
        shape=matrix.shape,
        copy=False,
    )
    if not a.has_canonical_format:
        a = a.copy()  # sorting and summing must not reorder the caller's index arrays
        a.sum_duplicates()
    if not np.all(np.isfinite(a.data)):
        bad = int(np.count_nonzero(~np.isfinite(a.data)))
        raise LinearSolverError(f"matrix has {bad} non-finite entries (NaN or inf)")
    empty = np.flatnonzero(np.diff(a.indptr) == 0)
    if empty.size:
        raise LinearSolverError(
            f"matrix is singular: {empty.size} empty row(s), first DOF {int(empty[0])}"
        )
    return a


class _Pattern:
    """A CSR sparsity pattern, kept (copied) to recognise the next matrix with the same one."""

    def __init__(self, a: sp.csr_array):
        self.shape = a.shape
        self.indptr = a.indptr.copy()
        self.indices = a.indices.copy()

    def matches(self, a: sp.csr_array) -> bool:
        # O(nnz) comparison, tens of ms at 400k DOF: noise next to a factorisation.
        return (
            a.shape == self.shape
            and a.indices.size == self.indices.size
            and np.array_equal(a.indptr, self.indptr)
            and np.array_equal(a.indices, self.indices)
        )


def _positions(a: sp.csr_array) -> sp.csr_array:
    """``a``'s pattern holding 1-based positions into ``a.data`` (no stored zero to drop)."""
    return sp.csr_array(
        (np.arange(1, a.nnz + 1, dtype=np.int64), a.indices, a.indptr), shape=a.shape
    )


def _upper_with_diagonal(a: sp.csr_array, fmt: str):
    """Upper triangle of ``a`` with every diagonal entry stored, as index arrays and a map.

    Returns ``(indptr, indices, source)`` of the upper triangle in ``fmt`` ("csr" or "csc"),
    sorted, where ``data = np.append(a.data, 0.0)[source]``: diagonal entries missing from the
    pattern point at the appended zero (PARDISO and QDLDL need the diagonal in the pattern).
    """
    n = a.shape[0]
    pos = _positions(a)
    rows = np.repeat(np.arange(n), np.diff(a.indptr))
    missing = np.setdiff1d(np.arange(n), rows[a.indices == rows], assume_unique=True)
    if missing.size:
        pos = pos + sp.csr_array(
            (np.full(missing.size, a.nnz + 1, dtype=np.int64), (missing, missing)), shape=a.shape
        )
    upper = sp.triu(pos, format=fmt)
    upper.sort_indices()
    return upper.indptr, upper.indices, upper.data - 1


# --------------------------------------------------------------------------------------------
# The residual-checked factorisation that every backend returns.


class _Native(Protocol):
    """What a backend's raw factorisation offers: a solve without any checks."""

    def solve(self, rhs: np.ndarray) -> np.ndarray: ...


class _Generation:
    """Marks a backend's native storage; a factorisation is stale once it was overwritten."""

    __slots__ = ("alive",)

    def __init__(self):
        self.alive = True


class CheckedFactorization:
    """A factorisation whose every solve is checked by its residual (see module docstring).

    Attributes
    ----------
    backend : str
        The backend whose factors answer the solves: the one asked for, or ``"superlu"`` once
        the residual check made it fall back.
    num_negative_eigenvalues : int or None
        Inertia from the factorisation where the backend reports it (PARDISO ``mtype=-2``,
        0 for a successful Cholesky), else None. Positive means the tangent is indefinite.
    last_residual : float
        Relative residual of the last solve (max over right-hand sides).
    """

    def __init__(
        self,
        matrix: sp.csr_array,
        native: _Native,
        *,
        backend: str,
        residual_tol: float,
        fallback,
        fallback_label: str = "falling back to superlu",
        generation: _Generation | None = None,
        num_negative_eigenvalues: int | None = None,
    ):
        self._matrix = matrix
        self._native = native
        self._fallback = fallback  # () -> CheckedFactorization, or None: no further fallback
        self._fallback_label = fallback_label
        self._generation = generation
        self._tol = residual_tol
        self.backend = backend
        self.num_negative_eigenvalues = num_negative_eigenvalues
        self.last_residual = float("nan")

    @property
    def shape(self) -> tuple[int, int]:
        return self._matrix.shape

    def _relative_residual(self, x: np.ndarray, b: np.ndarray, bnorm: np.ndarray):
        r = b - self._matrix @ x  # (n,) or (n, k)
        with np.errstate(invalid="ignore", over="ignore"):
            rel = np.linalg.norm(r, axis=0) / bnorm
        worst = float(np.max(rel)) if np.all(np.isfinite(rel)) else float("inf")
        return r, worst

    def _native_solve(self, b: np.ndarray) -> np.ndarray:
        """The backend's answer, NaN where the backend itself failed (the check catches it)."""
        try:
            return np.asarray(self._native.solve(b), dtype=np.float64).reshape(b.shape)
        except _BackendFailure as err:
            logger.debug("%s: solve failed (%s)", self.backend, err)
            return np.full(b.shape, np.nan)

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        """Solve ``A x = rhs``.

        Parameters
        ----------
        rhs : numpy.ndarray
            ``(n,)`` or ``(n, k)``.

        Returns
        -------
        numpy.ndarray
            ``x`` with the shape of ``rhs``, ``||A x - rhs|| <= residual_tol * ||rhs||`` for
            every column.

        Raises
        ------
        LinearSolverError
            If the factorisation was superseded by a later ``factorize`` of the same solver,
            ``rhs`` is not finite, or the matrix is singular to working precision.
        """
        if self._generation is not None and not self._generation.alive:
            raise LinearSolverError(
                f"stale {self.backend} factorisation: the solver object has factorised another "
                "matrix since (use one solver object per matrix kept factorised)"
            )
        b = np.asarray(rhs, dtype=np.float64)
        n = self._matrix.shape[0]
        if b.ndim not in (1, 2) or b.shape[0] != n:
            raise ValueError(f"rhs must have shape ({n},) or ({n}, k), got {b.shape}")
        if not np.all(np.isfinite(b)):
            raise LinearSolverError("right-hand side has non-finite entries (NaN or inf)")
        bnorm = np.linalg.norm(b, axis=0)  # () or (k,)
        if not np.any(bnorm):
            self.last_residual = 0.0
            return np.zeros_like(b)
        bnorm = np.where(bnorm > 0, bnorm, 1.0)  # zero columns: absolute residual instead

        x = self._native_solve(b)
        r, rel = self._relative_residual(x, b, bnorm)
        if rel <= self._tol:
            self.last_residual = rel
            return x
        if np.isfinite(rel):
            # One refinement step fixes the tiny-pivot losses of an unpivoted LDL^T.
            x = x + self._native_solve(r)
            r, rel_refined = self._relative_residual(x, b, bnorm)
            logger.debug(
                "%s: relative residual %.2e, %.2e after one refinement step",
                self.backend, rel, rel_refined,
            )
            rel = rel_refined
            if rel <= self._tol:
                self.last_residual = rel
                return x
        if self._fallback is None:
            raise LinearSolverError(
                f"matrix ({n}x{n}) is singular to working precision: {self.backend} leaves a "
                f"relative residual {rel:.2e} > {self._tol:.0e} after iterative refinement"
            )
        logger.warning(
            "%s: relative residual %.2e > %.0e after refinement; %s",
            self.backend, rel, self._tol, self._fallback_label,
        )
        replacement = self._fallback()
        # Later solves of this factorisation go straight to the replacement.
        self._native, self._fallback = replacement._native, replacement._fallback
        self._fallback_label = replacement._fallback_label
        self._generation, self.backend = None, replacement.backend
        self.num_negative_eigenvalues = None
        x = self.solve(b)
        return x


# --------------------------------------------------------------------------------------------
# SuperLU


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
        FE matrices; scipy's default ``"COLAMD"`` was 1.2-2.6x slower (docs/linear_solvers.md).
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


# --------------------------------------------------------------------------------------------
# Base of the other backends: falls back to SuperLU when the backend fails.


class _FallbackBackend:
    """Common part: input checks, generations, and the SuperLU fallback on failure."""

    name = "?"
    supports_indefinite = True

    def __init__(self, *, residual_tol: float = DEFAULT_RESIDUAL_TOL):
        self.residual_tol = residual_tol
        self.analyses = 0  # symbolic analyses (orderings) done: ideally one per pattern
        self._superlu: SuperLUSolver | None = None
        self._generation = _Generation()

    def _fallback_solver(self) -> SuperLUSolver:
        if self._superlu is None:
            # Kept: if this backend fails on one tangent it likely fails on the next few, and
            # SuperLU then reuses its ordering.
            self._superlu = SuperLUSolver(residual_tol=self.residual_tol)
        return self._superlu

    def _new_generation(self) -> _Generation:
        self._generation.alive = False
        self._generation = _Generation()
        return self._generation

    def _factorize_native(self, a: sp.csr_array):
        """Return ``(native, num_negative_eigenvalues)``; raise ``_BackendFailure``."""
        raise NotImplementedError

    def factorize(self, matrix) -> CheckedFactorization:
        """Factorise a symmetric CSR matrix (only one triangle may be read).

        Raises
        ------
        LinearSolverError
            Singular matrix (also from the SuperLU fallback), non-finite entries.
        """
        a = _as_csr(matrix)
        generation = self._new_generation()
        superlu = self._fallback_solver()
        try:
            native, negative = self._factorize_native(a)
        except _BackendFailure as err:
            log = logger.debug if err.quiet else logger.warning
            log("%s failed (%s); falling back to superlu", self.name, err)
            generation.alive = False
            return superlu.factorize(a)
        return CheckedFactorization(
            a, native, backend=self.name, residual_tol=self.residual_tol,
            fallback=lambda: superlu.factorize(a), generation=generation,
            num_negative_eigenvalues=negative,
        )


class _BackendFailure(Exception):
    """A backend could not factorise (not SPD, zero pivot without pivoting, ...).

    ``quiet``: already reported once, log at debug level only.
    """

    def __init__(self, message: str, *, quiet: bool = False):
        super().__init__(message)
        self.quiet = quiet


# --------------------------------------------------------------------------------------------
# QDLDL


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
    iteration only redoes the numeric factorisation. The portable fast backend: on the
    Exp48hr-noPeri_08 tangent (9 878 DOF) it refactorises in 0.10 s against SuperLU's 0.43 s
    (PARDISO 0.045 s; docs/performance.md). A matrix that is not positive definite (past a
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


# --------------------------------------------------------------------------------------------
# MKL PARDISO through ctypes (the library that pypardiso installs and finds)

_PARDISO_ERRORS = {
    -1: "input inconsistent",
    -2: "not enough memory",
    -3: "reordering problem",
    -4: "zero pivot, numerical factorization or iterative refinement problem",
    -5: "unclassified (internal) error",
    -6: "reordering failed",
    -7: "diagonal matrix is singular",
    -8: "32-bit integer overflow problem",
    -9: "not enough memory for out-of-core solver",
    -10: "error opening out-of-core files",
    -11: "read/write error with out-of-core files",
}


@cache
def _mkl_library() -> ctypes.CDLL:
    """MKL's runtime library as located by pypardiso (its env var, find_library, sys.prefix)."""
    import pypardiso

    lib = pypardiso.PyPardisoSolver().libmkl
    lib.pardiso.restype = None
    int_p = ctypes.POINTER(ctypes.c_int32)
    # pt, maxfct, mnum, mtype, phase, n, a, ia, ja, perm, nrhs, iparm, msglvl, b, x, error
    lib.pardiso.argtypes = [
        ctypes.POINTER(ctypes.c_int64), int_p, int_p, int_p, int_p, int_p, ctypes.c_void_p,
        int_p, int_p, int_p, int_p, int_p, int_p, ctypes.c_void_p, ctypes.c_void_p, int_p,
    ]
    lib.MKL_Set_Num_Threads_Local.restype = ctypes.c_int
    lib.MKL_Set_Num_Threads_Local.argtypes = [ctypes.c_int]
    return lib


def _ptr(array: np.ndarray, ctype=ctypes.c_int32):
    return array.ctypes.data_as(ctypes.POINTER(ctype))


def _default_threads() -> int:
    """Cores this process may use, capped at 8; 0 (MKL decides) if the user set MKL/OMP."""
    if os.environ.get("MKL_NUM_THREADS") or os.environ.get("OMP_NUM_THREADS"):
        return 0
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cores = os.cpu_count() or 1
    # The cap is a guess (scaling measured only up to 2 cores: 1.1-1.4x at 100k DOF): parameter
    # sweeps run several simulations side by side and must not oversubscribe the machine.
    return max(1, min(cores, 8))


class _PardisoHandle:
    """One PARDISO instance (``pt``): analysis once per pattern, numeric phases after."""

    def __init__(self, lib: ctypes.CDLL, mtype: int, threads: int):
        self._lib = lib
        self.mtype = mtype
        self.threads = threads
        self.pt = np.zeros(64, dtype=np.int64)  # opaque handle, must start zeroed
        self.iparm = np.zeros(64, dtype=np.int32)
        ip = self.iparm  # 0-based here: iparm[k] is the manual's iparm(k + 1)
        ip[0] = 1  # use the values below, not the defaults
        ip[1] = 2  # nested dissection ordering (METIS)
        ip[7] = 0  # iterative refinement steps: 0 = up to two when pivots were perturbed
        ip[9] = 13 if mtype == 11 else 8  # pivot perturbation 1e-13 (unsym) / 1e-8 (sym)
        ip[10] = 1 if mtype == 11 else 0  # scaling: MKL's default per matrix type
        ip[12] = 1 if mtype == 11 else 0  # weighted matching: MKL's default per type
        ip[17] = -1  # report nnz of the factors
        ip[20] = 1  # Bunch-Kaufman 1x1 and 2x2 pivots for symmetric indefinite
        ip[34] = 1  # zero-based indices: the CSR arrays go in without a copy
        self.n = 0
        self._arrays: tuple[np.ndarray, np.ndarray] | None = None
        self._finalizer = weakref.finalize(self, _PardisoHandle._release, lib, self.pt, mtype)

    @staticmethod
    def _release(lib, pt, mtype):
        if np.any(pt):
            error = ctypes.c_int32(0)
            one, phase, n = ctypes.c_int32(1), ctypes.c_int32(-1), ctypes.c_int32(0)
            mt = ctypes.c_int32(mtype)
            dummy = np.zeros(1)
            ia, iparm = np.zeros(1, np.int32), np.zeros(64, np.int32)
            lib.pardiso(
                _ptr(pt, ctypes.c_int64), ctypes.byref(one), ctypes.byref(one), ctypes.byref(mt),
                ctypes.byref(phase), ctypes.byref(n), dummy.ctypes.data, _ptr(ia), _ptr(ia),
                None, ctypes.byref(one), _ptr(iparm), ctypes.byref(ctypes.c_int32(0)),
                dummy.ctypes.data, dummy.ctypes.data, ctypes.byref(error),
            )
            pt[:] = 0

    def release(self) -> None:
        _PardisoHandle._release(self._lib, self.pt, self.mtype)
        self._arrays = None

    def call(self, phase: int, data: np.ndarray, b: np.ndarray | None = None) -> np.ndarray:
        indptr, indices = self._arrays
        if b is None:
            b = x = np.zeros(1)
            nrhs = 1
        else:
            b = np.asfortranarray(b, dtype=np.float64)  # PARDISO wants column-major rhs
            x = np.zeros_like(b, order="F")
            nrhs = 1 if b.ndim == 1 else b.shape[1]
        error = ctypes.c_int32(0)
        one = ctypes.c_int32(1)
        previous = self._lib.MKL_Set_Num_Threads_Local(self.threads) if self.threads else None
        try:
            self._lib.pardiso(
                _ptr(self.pt, ctypes.c_int64), ctypes.byref(one), ctypes.byref(one),
                ctypes.byref(ctypes.c_int32(self.mtype)), ctypes.byref(ctypes.c_int32(phase)),
                ctypes.byref(ctypes.c_int32(self.n)), data.ctypes.data, _ptr(indptr),
                _ptr(indices), None, ctypes.byref(ctypes.c_int32(nrhs)), _ptr(self.iparm),
                ctypes.byref(ctypes.c_int32(0)), b.ctypes.data, x.ctypes.data,
                ctypes.byref(error),
            )
        finally:
            if previous is not None:
                self._lib.MKL_Set_Num_Threads_Local(previous)
        if error.value != 0:
            raise _BackendFailure(
                f"PARDISO phase {phase} error {error.value}: "
                f"{_PARDISO_ERRORS.get(error.value, 'unknown')}"
            )
        return np.ascontiguousarray(x)

    def analyse(self, indptr: np.ndarray, indices: np.ndarray, data: np.ndarray) -> None:
        self.release()
        self.n = indptr.size - 1
        self._arrays = (indptr, indices)
        self.call(11, data)


class _PardisoNative:
    def __init__(self, handle: _PardisoHandle, data: np.ndarray):
        self._handle = handle
        self._data = data  # PARDISO may read the matrix values again in the solve phase

    def solve(self, b: np.ndarray) -> np.ndarray:
        return self._handle.call(33, self._data, b)


class PardisoSolver(_FallbackBackend):
    """Intel MKL PARDISO (``pip install morphofold[pardiso]``, x86-64).

    Parameters
    ----------
    mtype : int
        ``-2`` real symmetric indefinite (default: upper triangle, Bunch-Kaufman pivoting,
        reports the inertia), ``2`` real SPD, ``1`` real structurally symmetric, ``11`` real
        unsymmetric (full matrix). ``-2`` measured fastest on the prism-sheet tangents
        (docs/linear_solvers.md).
    threads : int or None
        OpenMP threads for PARDISO's calls only (set and restored around each call). None:
        the cores this process may use, capped at 8, unless ``MKL_NUM_THREADS`` or
        ``OMP_NUM_THREADS`` is set, which then rules.
    residual_tol : float
        See the module docstring.
    """

    name = "pardiso"

    def __init__(
        self,
        *,
        mtype: int = -2,
        threads: int | None = None,
        residual_tol: float = DEFAULT_RESIDUAL_TOL,
    ):
        super().__init__(residual_tol=residual_tol)
        if mtype not in (-2, 1, 2, 11):
            raise ValueError(f"unsupported PARDISO mtype {mtype}: use -2, 1, 2 or 11")
        self.mtype = mtype
        self.threads = _default_threads() if threads is None else int(threads)
        self._handle = _PardisoHandle(_mkl_library(), mtype, self.threads)
        self._pattern: _Pattern | None = None
        self._source: np.ndarray | None = None  # None: the full CSR data as is
        self.supports_indefinite = mtype != 2

    @property
    def _symmetric_storage(self) -> bool:
        return self.mtype in (-2, 2)

    def _factorize_native(self, a: sp.csr_array):
        h = self._handle
        if self._pattern is None or not self._pattern.matches(a):
            self._pattern = None
            if self._symmetric_storage:
                indptr, indices, self._source = _upper_with_diagonal(a, "csr")
            else:
                indptr, indices, self._source = a.indptr, a.indices, None
            indptr = np.ascontiguousarray(indptr, dtype=np.int32)
            indices = np.ascontiguousarray(indices, dtype=np.int32)
            data = self._values(a)
            self.analyses += 1
            h.analyse(indptr, indices, data)
            self._pattern = _Pattern(a)
        else:
            data = self._values(a)
        h.call(22, data)
        negative = None
        if self.mtype == -2:
            negative = int(h.iparm[22])  # iparm(23): number of negative eigenvalues
        elif self.mtype == 2:
            negative = 0
        if h.iparm[13]:
            logger.debug("pardiso: %d perturbed pivots", int(h.iparm[13]))
        return _PardisoNative(h, data), negative

    def _values(self, a: sp.csr_array) -> np.ndarray:
        if self._source is None:
            return np.ascontiguousarray(a.data)
        return np.append(a.data, 0.0)[self._source]

    def release(self) -> None:
        """Free PARDISO's memory now (it is also freed when the solver is garbage-collected)."""
        self._new_generation()
        self._pattern = None
        self._handle.release()


# --------------------------------------------------------------------------------------------
# Registry

_CLASSES = {
    "superlu": SuperLUSolver,
    "qdldl": QDLDLSolver,
    "cholespy": CholespySolver,
    "cholmod": CholmodSolver,
    "pardiso": PardisoSolver,
}


@cache
def _installed(name: str) -> bool:
    if name == "superlu":
        return True
    if name == "pardiso":
        if importlib.util.find_spec("pypardiso") is None:
            return False
        try:
            _mkl_library()
        except (ImportError, OSError, AttributeError):
            return False
        return True
    if name == "cholmod":
        return importlib.util.find_spec("cvxopt") is not None
    return importlib.util.find_spec(name) is not None


def available_solvers() -> list[str]:
    """Installed backends, fastest first (``PREFERENCE_ORDER``)."""
    return [n for n in PREFERENCE_ORDER if _installed(n)]


def make_solver(name: str = "auto", **options) -> LinearSolver:
    """Create a sparse direct solver.

    Parameters
    ----------
    name : str
        ``"auto"`` (the first installed backend of ``PREFERENCE_ORDER`` that handles
        indefinite matrices), ``"superlu"``, ``"qdldl"``,
        ``"cholespy"`` or ``"pardiso"``.
    **options
        Keyword options of the backend class (e.g. ``residual_tol``, ``threads`` and
        ``mtype`` for PARDISO). With ``"auto"`` only ``residual_tol`` is accepted.

    Returns
    -------
    LinearSolver

    Raises
    ------
    ValueError
        Unknown name.
    ImportError
        The backend's package is not installed.
    """
    key = name.lower()
    if key == "auto":
        unknown = set(options) - {"residual_tol"}
        if unknown:
            raise ValueError(f"'auto' accepts only residual_tol, got {sorted(unknown)}")
        key = next(
            n for n in PREFERENCE_ORDER
            if _installed(n) and (_CLASSES[n].supports_indefinite or getattr(_CLASSES[n], "cheap_failure", False))
        )
    if key not in _CLASSES:
        raise ValueError(f"unknown linear solver {name!r}: choose from 'auto', {list(_CLASSES)}")
    if not _installed(key):
        extra = {"pardiso": "morphofold[pardiso]", "cholespy": "morphofold[cholespy]", "cholmod": "cvxopt"}.get(key, key)
        raise ImportError(f"linear solver {key!r} is not installed (pip install {extra})")
    return _CLASSES[key](**options)
