"""What the FEniCSx engine carries from one Newton iteration or sub-step to the next: the last
factorization of K_r as the preconditioner of a Krylov solve (``FactorizationReuse``, whose rule
is engine-neutral: ``morphofold.linear_reuse``; the extrapolated first iterate of a sub-step is
engine-neutral too: ``morphofold.first_iterate``).

Neither changes the equations or the convergence test (``morphofold.convergence``): with
``factorization_reuse = "lagged"`` the operator of every linear solve is still the current K_r
(assembled at every iterate) and GMRES solves K_r δx_r = -g_r to a relative residual of 1e-10,
so the Newton updates are those of the exact Newton method to that accuracy; only the
factorization that preconditions it is refreshed less often (PETSc's
``PCSetReusePreconditioner``). The first iterate is only where Newton starts; the sub-step's
solution, to the Newton tolerance, does not depend on it.
"""

from __future__ import annotations

from morphofold.linear_reuse import FACTORIZATION_REUSE, LAGGED_MAX_KRYLOV_ITERATIONS, FactorizationReuse

__all__ = ["FACTORIZATION_REUSE", "LAGGED_KSP_OPTIONS", "LAGGED_MAX_KRYLOV_ITERATIONS", "LAGGED_SNES_OPTIONS",
           "FactorizationReuse"]

#: the Krylov solve of "lagged" when the linear solver is a direct one (ksp_type preonly): GMRES
#: preconditioned on the right by the last factorization, so its residual test is on the true
#: residual of K_r δx_r = -g_r; 1e-10 keeps the Newton updates those of exact Newton
LAGGED_KSP_OPTIONS = {"ksp_type": "gmres", "ksp_pc_side": "right", "ksp_rtol": "1e-10", "ksp_atol": "0",
                      "ksp_max_it": "60", "ksp_gmres_restart": "60", "ksp_norm_type": "unpreconditioned"}

#: SNES's own lag: build the preconditioner once, then never again (``FenicsxSubstep.jacobian`` decides), across solves
LAGGED_SNES_OPTIONS = {"snes_lag_preconditioner": "-2", "snes_lag_preconditioner_persists": "true"}
