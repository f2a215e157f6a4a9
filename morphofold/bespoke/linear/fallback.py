"""Base of the optional backends: input checks, generations, and the SuperLU fallback when the
backend fails."""

from __future__ import annotations

import logging

import scipy.sparse as sp

from morphofold.bespoke.linear.base import DEFAULT_RESIDUAL_TOL, _as_csr, _BackendFailure, _Generation
from morphofold.bespoke.linear.checked import CheckedFactorization
from morphofold.bespoke.linear.superlu import SuperLUSolver

logger = logging.getLogger(__name__)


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
