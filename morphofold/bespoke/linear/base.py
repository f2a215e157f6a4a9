"""What every backend shares: the error, the solver and factorisation protocols, the input
checks, and the sparsity-pattern helpers that let a backend keep its analysis."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np
import scipy.sparse as sp

#: Relative residual ``||A x - b|| / ||b||`` above which a solve is refined, then redone.
DEFAULT_RESIDUAL_TOL = 1e-8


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


class _Native(Protocol):
    """What a backend's raw factorisation offers: a solve without any checks."""

    def solve(self, rhs: np.ndarray) -> np.ndarray: ...


class _Generation:
    """Marks a backend's native storage; a factorisation is stale once it was overwritten."""

    __slots__ = ("alive",)

    def __init__(self):
        self.alive = True


class _BackendFailure(Exception):
    """A backend could not factorise (not SPD, zero pivot without pivoting, ...).

    ``quiet``: already reported once, log at debug level only.
    """

    def __init__(self, message: str, *, quiet: bool = False):
        super().__init__(message)
        self.quiet = quiet
