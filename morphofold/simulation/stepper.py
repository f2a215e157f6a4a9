"""Advance a state by one nominal time step, halving the step on failure.

A nominal step [t, t + dt] is covered by one or more sub-steps. A sub-step that fails (no Newton
convergence, an element with det Fe <= 0, NaN, a singular matrix) is retried from the last good
state with half the sub-step, at most ``max_halvings`` times in a row; after each success the
sub-step doubles again, up to the nominal step. If the limit is reached the step fails
with ``StepFailedError`` naming the time, the step and the elements; the caller keeps the last
good state.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from morphofold.convergence import NewtonOptions
from morphofold.engine import Engine
from morphofold.state import TissueState

__all__ = ["StepReport", "StepFailedError", "advance"]


@dataclass(frozen=True)
class StepReport:
    """What happened in one nominal step."""

    step_index: int  # index of the completed step (1-based)
    time_s: float  # time at the end of the step
    dt_s: float  # nominal step
    substeps: int
    halvings: int  # total halvings in this step
    newton_iterations: int  # summed over sub-steps
    newton_iterations_per_substep: tuple[int, ...]
    final_residual: float  # max-norm of the reduced residual at convergence, pN
    wall_s: float
    timings_s: dict = field(default_factory=dict)
    counts: dict = field(default_factory=dict)  # event counts of the last sub-step (contact: packing_pairs, ...)
    halving_reasons: tuple[str, ...] = ()  # why each halved sub-step failed (Newton's reason), in order
    damped_updates: int = 0  # Newton updates halved because the full one inverted an element


class StepFailedError(RuntimeError):
    """A step could not be completed even with the smallest allowed sub-step."""

    def __init__(self, *, time_s: float, step_index: int, dt_s: float, reason: str, elements: np.ndarray):
        self.time_s, self.step_index, self.dt_s = time_s, step_index, dt_s
        self.reason, self.elements = reason, np.asarray(elements)
        el = ""
        if self.elements.size:
            shown = ", ".join(str(int(e)) for e in self.elements[:10])
            more = f" (+{self.elements.size - 10} more)" if self.elements.size > 10 else ""
            el = f"; elements involved: {shown}{more}"
        super().__init__(
            f"step {step_index} failed at t = {time_s:.6g} s ({time_s / 3600:.4g} h) with "
            f"sub-step {dt_s:.4g} s: {reason}{el}"
        )


def _substep(model: Engine, state: TissueState, dt: float, linear_solver, options: NewtonOptions):
    x_prev = state.positions_um
    fg = model.grown(x_prev, state.growth_gradients, state.time_s, state.time_s + dt, extras=state.extras)
    result, counts = model.solve_substep(x_prev, fg, dt, state.extras, linear_solver=linear_solver, options=options)
    return fg, result, counts


def advance(
    model: Engine,
    state: TissueState,
    dt_s: float,
    *,
    linear_solver,
    options: NewtonOptions = NewtonOptions(),
    max_halvings: int = 6,
) -> tuple[TissueState, StepReport]:
    """One nominal step of length dt_s from ``state``; returns (new state, report)."""
    t_wall = time.perf_counter()
    t_end = state.time_s + dt_s
    for updater in model.state_updaters:
        state = updater.before_step(model, state, dt_s)
    current = state
    sub_dt = dt_s
    halvings_in_row = 0
    total_halvings = 0
    iterations: list[int] = []
    timings = {"assembly": 0.0, "factorization": 0.0, "solve": 0.0}
    last_residual = 0.0
    counts: dict = {}
    halving_reasons: list[str] = []
    damped = 0
    # relative slack so that round-off in t + dt never creates a sliver sub-step
    while t_end - current.time_s > 1e-9 * max(1.0, dt_s):
        dt = min(sub_dt, t_end - current.time_s)
        fg, result, counts = _substep(model, current, dt, linear_solver, options)
        for k, v in result.timings_s.items():
            timings[k] = timings.get(k, 0.0) + v
        damped += result.damped_updates
        if result.converged:
            current = TissueState(
                time_s=current.time_s + dt if t_end - (current.time_s + dt) > 1e-9 * dt_s else t_end,
                step_index=current.step_index,
                positions_um=result.positions_flat.reshape(-1, 3),
                growth_gradients=fg,
                extras=current.extras,
            )
            iterations.append(result.iterations)
            last_residual = result.residual_norms[-1]
            halvings_in_row = 0
            # grow the sub-step again after a success (at most back to the nominal step): without
            # this, every fail-succeed cycle of a difficult stretch would leave it halved for good
            sub_dt = min(2.0 * sub_dt, dt_s)
            continue
        if halvings_in_row >= max_halvings:
            raise StepFailedError(
                time_s=current.time_s, step_index=state.step_index + 1, dt_s=dt,
                reason=result.reason + f" (after {halvings_in_row} halvings of the step)",
                elements=result.bad_elements,
            )
        halving_reasons.append(f"{result.reason} (sub-step {dt:.4g} s)")
        sub_dt = dt / 2.0
        halvings_in_row += 1
        total_halvings += 1
    new_state = TissueState(t_end, state.step_index + 1, current.positions_um, current.growth_gradients, current.extras)
    for updater in model.state_updaters:
        new_state = updater.after_step(model, state, new_state)
    report = StepReport(
        step_index=new_state.step_index, time_s=t_end, dt_s=dt_s, substeps=len(iterations),
        halvings=total_halvings, newton_iterations=int(sum(iterations)),
        newton_iterations_per_substep=tuple(iterations), final_residual=float(last_residual),
        wall_s=time.perf_counter() - t_wall, timings_s=timings, counts=dict(counts),
        halving_reasons=tuple(halving_reasons), damped_updates=damped,
    )
    return new_state, report
