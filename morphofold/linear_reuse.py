"""When a lagged factorization of the reduced tangent K_r is refreshed (``[solver]
factorization_reuse``), the same rule on both engines (the FEniCSx engine's MUMPS factors in
``morphofold.fenicsx.reuse``, the bespoke engine's direct solvers in ``morphofold.bespoke.lagged``).

With "lagged" the operator of every linear solve is still the current K_r (assembled at every
iterate) and a Krylov solve, preconditioned by the last factorization, solves K_r δx_r = -g_r to
a relative residual of ``LAGGED_RELATIVE_RESIDUAL``, so the Newton updates are those of the exact
Newton method to that accuracy; only the factorization is refreshed less often. The convergence
test (``morphofold.convergence``) is unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["FACTORIZATION_REUSE", "LAGGED_MAX_KRYLOV_ITERATIONS", "LAGGED_RELATIVE_RESIDUAL", "FactorizationReuse"]

#: the values of ``[solver] factorization_reuse``
FACTORIZATION_REUSE = ("off", "lagged")

#: relative residual |K_r δx_r + g_r|_2 / |g_r|_2 of a lagged Krylov solve: keeps the Newton
#: updates those of exact Newton (the Newton tolerance is ~1e-8 relative)
LAGGED_RELATIVE_RESIDUAL = 1e-10

#: refactorize when the last Krylov solve took more iterations than this (the old factorization
#: no longer approximates K_r well: each GMRES iteration costs a triangular solve, ~1/8 of a
#: factorization at 10k unknowns, so a refactorization pays once a solve needs more than ~8)
LAGGED_MAX_KRYLOV_ITERATIONS = 8


@dataclass
class FactorizationReuse:
    """When the factorization of K_r is refreshed. "off": at every Newton iteration; "lagged": at
    the first solve of a layout (binding set: the engine calls ``forget``), when the sub-step's dt
    changed since the last factorization (the drag c/dt of eq. 14 is on K_r's diagonal), after a
    Krylov solve that took more than ``max_krylov_iterations`` or did not converge."""

    mode: str = "off"
    max_krylov_iterations: int = LAGGED_MAX_KRYLOV_ITERATIONS
    factored_dt_s: float | None = None  # dt of the last factorization; None: none yet on this layout
    stale: bool = False  # the last Krylov solve said so

    def __post_init__(self):
        if self.mode not in FACTORIZATION_REUSE:
            raise ValueError(f"factorization_reuse must be one of {', '.join(FACTORIZATION_REUSE)}, not {self.mode!r}")

    @property
    def lagged(self) -> bool:
        return self.mode == "lagged"

    def forget(self) -> None:
        """A new layout: no factorization to reuse."""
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
