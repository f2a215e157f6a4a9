"""What the FEniCSx engine carries from one Newton iteration or sub-step to the next: the last
factorization of K_r as the preconditioner of a Krylov solve (``FactorizationReuse``; the
extrapolated first iterate of a sub-step is engine-neutral: ``morphofold.first_iterate``).

Neither changes the equations or the convergence test (``morphofold.convergence``): with
``factorization_reuse = "lagged"`` the operator of every linear solve is still the current K_r
(assembled at every iterate) and GMRES solves K_r δx_r = -g_r to a relative residual of 1e-10,
so the Newton updates are those of the exact Newton method to that accuracy; only the
factorization that preconditions it is refreshed less often (PETSc's
``PCSetReusePreconditioner``). The first iterate is only where Newton starts; the sub-step's
solution, to the Newton tolerance, does not depend on it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["FACTORIZATION_REUSE", "LAGGED_KSP_OPTIONS", "LAGGED_SNES_OPTIONS", "FactorizationReuse"]

#: the values of ``[solver] factorization_reuse``
FACTORIZATION_REUSE = ("off", "lagged")

#: the Krylov solve of "lagged" when the linear solver is a direct one (ksp_type preonly): GMRES
#: preconditioned on the right by the last factorization, so its residual test is on the true
#: residual of K_r δx_r = -g_r; 1e-10 keeps the Newton updates those of exact Newton
LAGGED_KSP_OPTIONS = {"ksp_type": "gmres", "ksp_pc_side": "right", "ksp_rtol": "1e-10", "ksp_atol": "0",
                      "ksp_max_it": "60", "ksp_gmres_restart": "60", "ksp_norm_type": "unpreconditioned"}

#: SNES's own lag: build the preconditioner once, then never again (``FenicsxSubstep.jacobian`` decides), across solves
LAGGED_SNES_OPTIONS = {"snes_lag_preconditioner": "-2", "snes_lag_preconditioner_persists": "true"}

#: refactorize when the last Krylov solve took more iterations than this (the old factorization
#: no longer approximates K_r well: each GMRES iteration costs a triangular solve, ~1/8 of a
#: factorization at 10k unknowns, so a refactorization pays once a solve needs more than ~8)
LAGGED_MAX_KRYLOV_ITERATIONS = 8


@dataclass
class FactorizationReuse:
    """When the factorization of K_r is refreshed. "off": at every Newton iteration (as PETSc
    does by default); "lagged": at the first solve of a layout's SNES, when the sub-step's dt
    changed since the last factorization (the drag c/dt of eq. 14 is on K_r's diagonal), after a
    Krylov solve that took more than ``max_krylov_iterations`` or did not converge."""

    mode: str = "off"
    max_krylov_iterations: int = LAGGED_MAX_KRYLOV_ITERATIONS
    factored_dt_s: float | None = None  # dt of the last factorization; None: none yet on this SNES
    stale: bool = False  # the last Krylov solve said so

    def __post_init__(self):
        if self.mode not in FACTORIZATION_REUSE:
            raise ValueError(f"factorization_reuse must be one of {', '.join(FACTORIZATION_REUSE)}, not {self.mode!r}")

    @property
    def lagged(self) -> bool:
        return self.mode == "lagged"

    def forget(self) -> None:
        """A new SNES (a new layout): no factorization to reuse."""
        self.factored_dt_s, self.stale = None, False

    def after_krylov_solve(self, iterations: int, converged: bool) -> None:
        if not converged or iterations > self.max_krylov_iterations:
            self.stale = True

    def refactorize(self, dt_s: float) -> bool:
        """Whether the next linear solve needs a new factorization."""
        return (not self.lagged or self.stale or self.factored_dt_s is None
                or not np.isclose(self.factored_dt_s, dt_s, rtol=1e-12, atol=0.0))

    def factorized(self, dt_s: float) -> None:
        self.factored_dt_s, self.stale = float(dt_s), False
