"""When a Newton iteration of one backward-Euler sub-step has converged, how an update is
damped, and what a failure says: the one convergence layer of both engines (spec eq. 6 and the
loop of section 2.8). The bespoke Newton (``morphofold.bespoke.newton``) and the FEniCSx
engine's SNES callbacks (``morphofold.fenicsx.substep``) call these functions with the same
max-norms of the reduced residual and update, so both engines stop at the same iterate.

Converged when the error of the iterate, measured by the Newton update, is below
``update_tolerance_um`` (spec: norm(dx) < 1e-8) *and* the reduced residual is small:
|g| <= max(residual_atol, residual_rtol * max(|g_0|, F)), with F the size of the forces that
balance (the largest elastic nodal force of an element at the start). F matters for tiny
sub-steps, whose |g_0| is so small that round-off in the balance of forces of size F could never
get below residual_rtol * |g_0|.

``update_criterion``: "last_update" is the spec's literal test, the last |dx| below the
tolerance. "estimated_error" (default) also accepts the iterate when the error left after the
last update, estimated from the contraction theta = |dx_k| / |dx_k-1| as theta / (1 - theta) |dx_k|
(Deuflhard's a-posteriori estimate; an over-estimate once convergence is quadratic), is below
the tolerance. Both guarantee the same accuracy; the estimate saves the last iteration of a
quadratically converging step, whose update (~1e-14 µm) only confirms what was already known.

``inversion_backtracks``: a Newton update that inverts an element (det Fe <= 0 somewhere: the
linearisation overshoots, typically at a closing fold or a new contact) is halved, at most this
many times, until every element keeps det Fe > 0, before the sub-step is given up (and the time
step halved by the caller). A damped iterate is never accepted as converged by the error
estimate (its update is not a Newton step), so convergence is still decided on full Newton
updates, and stays quadratic near the solution, where no update is damped.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

__all__ = [
    "NewtonOptions", "update_converged", "iterate_converged", "inversion_damping", "inversion_failure",
    "no_convergence_failure", "NON_FINITE_RESIDUAL", "NON_FINITE_UPDATE",
]

#: the failure reasons both engines report in the same words
NON_FINITE_RESIDUAL = "non-finite residual (NaN/inf)"
NON_FINITE_UPDATE = "non-finite Newton update"


@dataclass(frozen=True, kw_only=True)
class NewtonOptions:
    """The scenario's [solver] Newton settings (both engines)."""

    update_tolerance_um: float = 1e-8
    residual_rtol: float = 1e-8
    residual_atol: float = 1e-10  # Pa µm^2 (pN): forces below this are round-off
    max_iterations: int = 25
    update_criterion: str = "estimated_error"  # or "last_update" (spec's literal norm(dx) < tol)
    inversion_backtracks: int = 6  # halvings of an update that inverts an element (0: none)


def update_converged(update_norms: list[float], options: NewtonOptions, last_damped: bool = False) -> bool:
    """Whether the Newton updates (max-norms, µm, one per iteration) say the iterate has converged:
    the last update is below ``options.update_tolerance_um`` (spec: norm(dx) < tol), or, with
    ``update_criterion = "estimated_error"``, the contraction theta = |dx_k| / |dx_k-1| < 1/2
    bounds the remaining error theta / (1 - theta) |dx_k| below the tolerance. A damped (halved)
    update never counts."""
    last = update_norms[-1]
    if last < options.update_tolerance_um and not last_damped:
        return True
    if (options.update_criterion != "estimated_error" or last_damped or len(update_norms) < 2
            or update_norms[-2] <= 0):
        return False
    theta = last / update_norms[-2]
    return theta < 0.5 and theta / (1.0 - theta) * last < options.update_tolerance_um


def iterate_converged(iteration: int, residual_norms: list[float], update_norms: list[float],
                      initial_scale_pn: float, options: NewtonOptions, last_damped: bool) -> bool:
    """Whether the iterate after ``iteration`` updates has converged: its residual max-norm
    (``residual_norms[-1]``, pN) is small against max(|g_0|, F) = ``initial_scale_pn`` and the
    updates say so (``update_converged``); at iteration 0 only a residual below residual_atol."""
    rnorm = residual_norms[-1]
    if iteration == 0:
        return rnorm <= options.residual_atol
    small_residual = rnorm <= max(options.residual_atol, options.residual_rtol * initial_scale_pn)
    if not small_residual and iteration >= 2 and not last_damped:
        # the residual's floor: the last update is a thousand times below the tolerance and
        # the residual no longer falls, so the iterate is as converged as float64 allows
        # (at tiny sub-steps the drag stiffness c/dt times the round-off of the positions
        # exceeds residual_rtol * max(|g_0|, F))
        small_residual = (update_norms[-1] <= 1e-3 * options.update_tolerance_um
                          and rnorm > 0.5 * residual_norms[-2])
    return small_residual and update_converged(update_norms, options, last_damped)


def inversion_damping(admissible: Callable[[float], bool], options: NewtonOptions) -> float | None:
    """The fraction alpha = 1/2, 1/4, ... (at most ``inversion_backtracks`` halvings) of an update
    that inverted an element for which ``admissible(alpha)`` (every element keeps det Fe > 0 at
    x + alpha dx), or None when no halving is admissible."""
    alpha = 1.0
    for _ in range(options.inversion_backtracks):
        alpha *= 0.5
        if admissible(alpha):
            return alpha
    return None


def inversion_failure(iterations: int, halvings: int = 0) -> str:
    """Why a sub-step failed on an inverted element, after ``iterations`` Newton iterations and
    ``halvings`` halvings of the last update (0: none tried)."""
    return (f"inverted element(s) (det Fe <= 0) after {iterations} Newton iteration(s)"
            + (f", the update halved {halvings} times" if halvings > 0 else ""))


def no_convergence_failure(options: NewtonOptions, last_update_um: float, last_residual_pn: float) -> str:
    return (f"no convergence in {options.max_iterations} Newton iterations "
            f"(last |dx| = {last_update_um:.3g} µm, |g| = {last_residual_pn:.3g} pN)")
