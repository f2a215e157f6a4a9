"""Newton-Raphson for one backward-Euler step (spec eq. 6 and the loop of section 2.8).

Converged when the error of the iterate, measured by the Newton update, is below
``update_tolerance_um`` (spec: norm(dx) < 1e-8) *and* the reduced residual is small:
|g| <= max(residual_atol, residual_rtol * max(|g_0|, F)), with F the size of the forces that
balance (``Evaluation.force_scale``: the largest elastic nodal force of an element at the start).
F matters for tiny sub-steps, whose |g_0| is so small that round-off in the balance of
forces of size F could never get below residual_rtol * |g_0|. The residual check after the last update uses
a residual-only evaluation, so a converged step costs one cheap extra kernel call, not one extra
tangent. A failure is returned, never raised: the caller decides whether to retry.

``update_criterion``: "last_update" is the spec's literal test, the last |dx| below the
tolerance. "estimated_error" (default) also accepts the iterate when the error left after the
last update, estimated from the contraction theta = |dx_k| / |dx_k-1| as theta / (1 - theta) |dx_k|
(Deuflhard's a-posteriori estimate; an over-estimate once convergence is quadratic), is below
the tolerance. Both guarantee the same accuracy; the estimate saves the last iteration of a
quadratically converging step, whose update (~1e-14 µm) only confirms what was already known.

``inversion_backtracks``: a Newton update that inverts an element (det Fe <= 0 somewhere: the
linearisation overshoots, typically at a closing fold or a new contact) is halved, at most this
many times, until every element keeps det Fe > 0, before the sub-step is given up (and the time
step halved by the caller). The trial points are checked with residual-only evaluations; a
damped iterate is never accepted as converged by the error estimate (its update is not a Newton
step), so convergence is still decided on full Newton updates, and stays quadratic near the
solution, where no update is damped.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from morphofold.constraints import ReducedDofs

__all__ = ["NewtonOptions", "NewtonResult", "Evaluation", "NonlinearProblem", "newton_solve", "update_converged"]


@dataclass(frozen=True, kw_only=True)
class NewtonOptions:
    update_tolerance_um: float = 1e-8
    residual_rtol: float = 1e-8
    residual_atol: float = 1e-10  # Pa µm^2 (pN): forces below this are round-off
    max_iterations: int = 25
    update_criterion: str = "estimated_error"  # or "last_update" (spec's literal norm(dx) < tol)
    inversion_backtracks: int = 6  # halvings of an update that inverts an element (0: none)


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


@dataclass(frozen=True)
class NewtonResult:
    converged: bool
    iterations: int  # linear solves performed
    positions_flat: np.ndarray  # (n_full,) last iterate (the solution when converged)
    residual_norms: list[float]  # max-norm of the reduced residual before each solve (+ final)
    update_norms: list[float]  # max-norm of each update, µm
    reason: str = ""
    bad_elements: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    timings_s: dict = field(default_factory=dict)  # assembly / factorization / solve
    damped_updates: int = 0  # updates shortened because the full one inverted an element


def _bad(ev: Evaluation) -> np.ndarray:
    return np.flatnonzero(~(ev.min_det_fe > 0))  # catches NaN too


def update_converged(update_norms: list[float], options: NewtonOptions, last_damped: bool = False) -> bool:
    """Whether the Newton updates (max-norms, µm, one per iteration) say the iterate has converged:
    the last update is below ``options.update_tolerance_um`` (spec: norm(dx) < tol), or, with
    ``update_criterion = "estimated_error"``, the contraction theta = |dx_k| / |dx_k-1| < 1/2
    bounds the remaining error theta / (1 - theta) |dx_k| below the tolerance. A damped (halved)
    update never counts. Both engines stop on this test, so they stop at the same iterate."""
    last = update_norms[-1]
    if last < options.update_tolerance_um and not last_damped:
        return True
    if (options.update_criterion != "estimated_error" or last_damped or len(update_norms) < 2
            or update_norms[-2] <= 0):
        return False
    theta = last / update_norms[-2]
    return theta < 0.5 and theta / (1.0 - theta) * last < options.update_tolerance_um


def newton_solve(
    problem: NonlinearProblem, x0_flat: np.ndarray, *, linear_solver, options: NewtonOptions
) -> NewtonResult:
    red = problem.reduced
    x = red.with_fixed_values(x0_flat)  # slaves keep their offsets: the binding acts on increments
    residual_norms: list[float] = []
    update_norms: list[float] = []
    timing = {"assembly": 0.0, "factorization": 0.0, "solve": 0.0}
    r0 = None
    damped = 0
    last_damped = False
    previous_x = None
    step = None

    def fail(reason, bad=None):
        return NewtonResult(False, len(update_norms), x, residual_norms, update_norms, reason,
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
            alpha, t = 1.0, time.perf_counter()
            for _ in range(options.inversion_backtracks):
                alpha *= 0.5
                trial = previous_x + alpha * step
                if _bad(problem.evaluate(trial, with_matrix=False)).size == 0:
                    x = trial
                    ev = problem.evaluate(x, with_matrix=need_matrix)
                    bad = _bad(ev)
                    break
            timing["assembly"] += time.perf_counter() - t
            if bad.size == 0:
                damped += 1
                last_damped = True
                update_norms[-1] *= alpha
        if bad.size:
            return fail(f"inverted element(s) (det Fe <= 0) after {k} Newton iteration(s)"
                        + (f", the update halved {options.inversion_backtracks} times" if previous_x is not None
                           and options.inversion_backtracks > 0 else ""), bad)
        rnorm = float(np.max(np.abs(ev.residual))) if ev.residual.size else 0.0
        if not np.isfinite(rnorm):
            return fail("non-finite residual (NaN/inf)")
        residual_norms.append(rnorm)
        if r0 is None:
            r0 = max(rnorm, ev.force_scale)
        small_residual = rnorm <= max(options.residual_atol, options.residual_rtol * r0)
        if not small_residual and k >= 2 and not last_damped:
            # the residual's floor: the last update is a thousand times below the tolerance and
            # the residual no longer falls, so the iterate is as converged as float64 allows
            # (at tiny sub-steps the drag stiffness c/dt times the round-off of the positions
            # exceeds residual_rtol * max(|g_0|, F); seen at 3e-5 s sub-steps of a folding disc)
            small_residual = (update_norms[-1] <= 1e-3 * options.update_tolerance_um
                              and rnorm > 0.5 * residual_norms[-2])
        if (k == 0 and rnorm <= options.residual_atol) or (
            k > 0 and small_residual and update_converged(update_norms, options, last_damped)
        ):
            return NewtonResult(True, len(update_norms), x, residual_norms, update_norms, "", _bad(ev), timing, damped)
        if not need_matrix:
            break
        t = time.perf_counter()
        try:
            factor = linear_solver.factorize(ev.matrix)
        except Exception as exc:  # singular matrix or backend failure: a failed step
            return fail(f"linear solver failed: {exc}")
        timing["factorization"] += time.perf_counter() - t
        t = time.perf_counter()
        delta = -factor.solve(ev.residual)
        timing["solve"] += time.perf_counter() - t
        if not np.all(np.isfinite(delta)):
            return fail("non-finite Newton update")
        previous_x, step = x, red.expand_increment(delta)
        x = previous_x + step
        last_damped = False
        update_norms.append(float(np.max(np.abs(delta))) if delta.size else 0.0)
    return fail(
        f"no convergence in {options.max_iterations} Newton iterations "
        f"(last |dx| = {update_norms[-1]:.3g} µm, |g| = {residual_norms[-1]:.3g} pN)"
    )
