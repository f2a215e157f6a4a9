"""The residual-checked factorisation that every backend returns (see the package docstring)."""

from __future__ import annotations

import logging

import numpy as np
import scipy.sparse as sp

from morphofold.bespoke.linear.base import LinearSolverError, _BackendFailure, _Generation, _Native

logger = logging.getLogger(__name__)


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

    def solve_unchecked(self, rhs: np.ndarray) -> np.ndarray:
        """The backend's answer to ``A x = rhs`` (n,) without the residual check, NaN where the
        backend failed: for a preconditioner, whose caller checks its own residual (GMRES in
        ``morphofold.bespoke.lagged``). Raises ``LinearSolverError`` when stale, as ``solve``."""
        if self._generation is not None and not self._generation.alive:
            raise LinearSolverError(f"stale {self.backend} factorisation")
        return self._native_solve(np.asarray(rhs, dtype=np.float64))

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
