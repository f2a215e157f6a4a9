"""The bespoke engine's ``[solver] factorization_reuse``: how Newton solves K_r δx_r = -g_r.

"off": one factorization per Newton iteration (``newton_solve``'s own path). "lagged": the last
factorization made by the engine's direct solver (PARDISO, CHOLMOD, LDLᵀ or SuperLU: any
``morphofold.bespoke.linear`` backend) is kept across Newton iterations and sub-steps and
preconditions, on the right, a GMRES solve on the current K_r (SciPy's ``gmres``) to a relative
residual |K_r δ + g_r|_2 / |g_r|_2 of 1e-10, so every Newton update is that of exact Newton to
that accuracy and the convergence test is unchanged. When it is refreshed is the rule of the
FEniCSx engine (``morphofold.linear_reuse.FactorizationReuse``): at a new binding set (new
reduced DOFs, so another size of K_r and other unknowns), at a new dt (c/dt of eq. 14 is on K_r's
diagonal), after a GMRES solve of more than 8 iterations, and after a failed one, which is then
redone by the fresh factorization directly (what "off" does at that iteration). An IPC barrier's
blocks change K_r's pattern between iterates but not its unknowns, so the old factorization stays
a valid preconditioner, as on the FEniCSx engine.
"""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse.linalg as spla

from morphofold.bespoke.linear.base import LinearSolverError
from morphofold.linear_reuse import LAGGED_RELATIVE_RESIDUAL, FactorizationReuse

__all__ = ["GMRES_MAX_ITERATIONS", "LaggedFactorization"]

#: GMRES iterations (one restart cycle) before a lagged solve counts as failed, as the FEniCSx
#: engine's ksp_max_it / ksp_gmres_restart
GMRES_MAX_ITERATIONS = 60


class _RightPreconditioned(spla.LinearOperator):
    """y -> K M⁻¹ y, M⁻¹ the kept factorization's solve; keeps the last M⁻¹ y, which is the
    update δ = M⁻¹ y once GMRES has checked its final y (its last product), so a converged solve
    costs one triangular solve per GMRES iteration plus one."""

    def __init__(self, matrix, factor):
        super().__init__(np.float64, matrix.shape)
        self._matrix, self._factor = matrix, factor
        # the backend's solve without the residual check of every direct solve (one SpMV with
        # the old matrix, ~1/3 of a PARDISO solve at 10k unknowns): GMRES checks the residual
        # of the current K_r itself, and NaN from a failed backend solve fails GMRES
        self._solve = getattr(factor, "solve_unchecked", factor.solve)
        self.last_in: np.ndarray | None = None
        self.last_out: np.ndarray | None = None

    def _matvec(self, y):
        y = np.asarray(y, np.float64).reshape(-1)
        z = self._solve(y)
        self.last_in, self.last_out = y.copy(), z
        return self._matrix @ z

    def preconditioned(self, y: np.ndarray) -> np.ndarray:
        """M⁻¹ y (the kept product when y is the last one GMRES applied)."""
        if self.last_in is not None and np.array_equal(self.last_in, y):
            return self.last_out
        return self._solve(y)


class LaggedFactorization:
    """The engine's kept factorization of K_r and its refactorization rule, across sub-steps."""

    def __init__(self, mode: str = "off"):
        self.rule = FactorizationReuse(mode)
        self._factor = None
        self._layout = None  # the ReducedDofs (binding set) the factor was made for

    @property
    def lagged(self) -> bool:
        return self.rule.lagged

    @property
    def mode(self) -> str:
        return self.rule.mode

    def solve(self, linear_solver, matrix, rhs: np.ndarray, *, layout, dt_s: float, timing: dict) -> np.ndarray:
        """x with K_r x = rhs (rhs = g_r: Newton's update is -x). ``layout``: the sub-step's
        reduced DOFs (identity: the binding set); ``timing`` gains the seconds ("factorization",
        "solve") and counts ("factorizations", "linear_iterations", "krylov_failures")."""
        if layout is not self._layout or self._factor is None or self._factor.shape != matrix.shape:
            self.rule.forget()  # a new binding set: nothing to reuse
            self._factor, self._layout = None, layout
        if not self.rule.refactorize(dt_s):
            t = time.perf_counter()
            x, iterations = self._gmres(matrix, rhs)
            timing["solve"] += time.perf_counter() - t
            timing["linear_iterations"] = timing.get("linear_iterations", 0) + iterations
            self.rule.after_krylov_solve(iterations, x is not None)
            if x is not None:
                return x
            timing["krylov_failures"] = timing.get("krylov_failures", 0) + 1
        t = time.perf_counter()
        self._factor = None  # a failed factorization leaves nothing to reuse
        factor = linear_solver.factorize(matrix)
        timing["factorization"] += time.perf_counter() - t
        timing["factorizations"] = timing.get("factorizations", 0) + 1
        self._factor = factor
        self.rule.factorized(dt_s)
        t = time.perf_counter()
        x = factor.solve(rhs)
        timing["solve"] += time.perf_counter() - t
        return x

    def _gmres(self, matrix, rhs: np.ndarray) -> tuple[np.ndarray | None, int]:
        """(x, GMRES iterations), x None when GMRES did not reach the relative residual in
        ``GMRES_MAX_ITERATIONS`` or the kept factorization can no longer be used (its solver
        object factorized another matrix since, e.g. an adjoint's K_r)."""
        operator = _RightPreconditioned(matrix, self._factor)
        count = [0]

        def counted(_residual):
            count[0] += 1

        try:
            y, info = spla.gmres(operator, rhs, rtol=LAGGED_RELATIVE_RESIDUAL, atol=0.0, restart=GMRES_MAX_ITERATIONS,
                                 maxiter=1, callback=counted, callback_type="pr_norm")
            if info != 0:
                return None, count[0]
            x = operator.preconditioned(y)
        except LinearSolverError:  # a stale or failing factorization: refactorize
            return None, count[0]
        if not np.all(np.isfinite(x)):
            return None, count[0]
        return x, count[0]
