"""Newton-Raphson for one backward-Euler step (spec eq. 6 and the loop of section 2.8).

The convergence test, the damping of an update that inverts an element and the failure
messages are the engine-neutral ones of ``morphofold.convergence`` (shared with the FEniCSx
engine). The residual check after the last update uses a residual-only evaluation, so a
converged step costs one cheap extra kernel call, not one extra tangent. A failure is returned,
never raised: the caller decides whether to retry.

Every update is first shortened to the largest admissible fraction the problem's terms allow
(``max_step_fraction``, e.g. the continuous collision check of a barrier term), then, if it still
inverts an element, halved (``inversion_damping``). The trial points are checked with
residual-only evaluations.

Each linear system K_r δ = -g_r is solved by a new factorization of K_r, or, with ``lagged``
(``[solver] factorization_reuse = "lagged"``: ``morphofold.bespoke.lagged``), by GMRES
preconditioned by a kept one.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from morphofold.bespoke.lagged import LaggedFactorization
from morphofold.constraints import ReducedDofs
from morphofold.convergence import (
    NON_FINITE_RESIDUAL,
    NON_FINITE_UPDATE,
    NewtonOptions,
    inversion_damping,
    inversion_failure,
    iterate_converged,
    no_convergence_failure,
)
from morphofold.engine import SubstepResult

__all__ = ["Evaluation", "NonlinearProblem", "newton_solve"]


@dataclass(frozen=True)
class Evaluation:
    residual: np.ndarray  # (n_red,) reduced residual, pN
    matrix: object | None  # CSR reduced tangent, or None for residual-only evaluations
    min_det_fe: np.ndarray  # (E,) smallest det Fe per element
    # size of the forces that balance in the residual (pN), e.g. the largest elastic nodal force
    # of an element: the residual tolerance is relative to it as well as to |g_0|, because |g_0|
    # shrinks with the step (a tiny sub-step starts almost balanced) while round-off does not
    force_scale: float = 0.0


class NonlinearProblem(Protocol):
    reduced: ReducedDofs

    def evaluate(self, positions_flat: np.ndarray, *, with_matrix: bool) -> Evaluation: ...

    # optional: max_step_fraction(positions_flat, update_flat) -> float, the largest alpha in
    # (0, 1] with x + alpha dx admissible (the terms' step limit; absent: no limit)


def _bad(ev: Evaluation) -> np.ndarray:
    return np.flatnonzero(~(ev.min_det_fe > 0))  # catches NaN too


def newton_solve(
    problem: NonlinearProblem, x0_flat: np.ndarray, *, linear_solver, options: NewtonOptions,
    lagged: LaggedFactorization | None = None, dt_s: float | None = None,
) -> SubstepResult:
    """Newton from ``x0_flat``; ``lagged`` (with the sub-step's ``dt_s``): the engine's kept
    factorization, used when its mode is "lagged"."""
    red = problem.reduced
    lagged = lagged if lagged is not None and lagged.lagged else None
    x = red.with_fixed_values(x0_flat)  # slaves keep their offsets: the binding acts on increments
    residual_norms: list[float] = []
    update_norms: list[float] = []
    timing = {"assembly": 0.0, "factorization": 0.0, "solve": 0.0, "factorizations": 0}
    step_limit = getattr(problem, "max_step_fraction", None)
    r0 = None
    damped = 0
    last_damped = False
    previous_x = None
    step = None

    def fail(reason, bad=None):
        return SubstepResult(False, len(update_norms), x, residual_norms, update_norms, reason,
                             np.zeros(0, np.int64) if bad is None else bad, timing, damped)

    for k in range(options.max_iterations + 1):
        need_matrix = k < options.max_iterations
        t = time.perf_counter()
        ev = problem.evaluate(x, with_matrix=need_matrix)
        timing["assembly"] += time.perf_counter() - t
        bad = _bad(ev)
        if bad.size and previous_x is not None and options.inversion_backtracks > 0:
            # the full update inverted an element: halve it until every element keeps det Fe > 0
            # (residual-only trials), then evaluate the tangent there
            t = time.perf_counter()
            alpha = inversion_damping(
                lambda a: _bad(problem.evaluate(previous_x + a * step, with_matrix=False)).size == 0, options)
            if alpha is not None:
                x = previous_x + alpha * step
                ev = problem.evaluate(x, with_matrix=need_matrix)
                bad = _bad(ev)
            timing["assembly"] += time.perf_counter() - t
            if bad.size == 0:
                damped += 1
                last_damped = True
                update_norms[-1] *= alpha
        if bad.size:
            halvings = options.inversion_backtracks if previous_x is not None else 0
            return fail(inversion_failure(k, halvings), bad)
        rnorm = float(np.max(np.abs(ev.residual))) if ev.residual.size else 0.0
        if not np.isfinite(rnorm):
            return fail(NON_FINITE_RESIDUAL)
        residual_norms.append(rnorm)
        if r0 is None:
            r0 = max(rnorm, ev.force_scale)
        if iterate_converged(k, residual_norms, update_norms, r0, options, last_damped):
            return SubstepResult(True, len(update_norms), x, residual_norms, update_norms, "", _bad(ev), timing,
                                 damped)
        if not need_matrix:
            break
        if lagged is None:
            t = time.perf_counter()
            try:
                factor = linear_solver.factorize(ev.matrix)
            except Exception as exc:  # singular matrix or backend failure: a failed step
                return fail(f"linear solver failed: {exc}")
            timing["factorization"] += time.perf_counter() - t
            timing["factorizations"] += 1
            t = time.perf_counter()
            delta = -factor.solve(ev.residual)
            timing["solve"] += time.perf_counter() - t
        else:
            try:
                delta = -lagged.solve(linear_solver, ev.matrix, ev.residual, layout=red, dt_s=dt_s, timing=timing)
            except Exception as exc:  # singular matrix or backend failure: a failed step
                return fail(f"linear solver failed: {exc}")
        if not np.all(np.isfinite(delta)):
            return fail(NON_FINITE_UPDATE)
        previous_x, step = x, red.expand_increment(delta)
        last_damped = False
        update_norm = float(np.max(np.abs(delta))) if delta.size else 0.0
        # the terms' step limit (e.g. a barrier's collision check) applies to every update,
        # before the inversion back-tracking; a shortened update is damped (no Newton step)
        limit = 1.0 if step_limit is None else step_limit(previous_x, step)
        if limit < 1.0:
            step = limit * step
            update_norm *= limit
            damped += 1
            last_damped = True
        x = previous_x + step
        update_norms.append(update_norm)
    return fail(no_convergence_failure(options, update_norms[-1], residual_norms[-1]))
