"""The adaptive time step of ``[time.adaptive]``: how long the next step is, and its retries.

The step follows Newton's convergence: a step proposal ``p`` (s) grows by ``growth_factor``
after a step that converged in fewer Newton iterations than ``target_newton_iterations``,
shrinks by ``shrink_factor`` after one that needed more (before the steps start to fail), and a
step that fails is retried from the same state with ``shrink_factor`` times its length, down to
``min_step_s``. Steps end exactly at every event time of the scene (:func:`event_times_s`:
output times, growth windows, pin times, force relaxations, the end): the time to the next
event is cut into the fewest equal steps no longer than ``p``, so there is no sliver step
before an event.

Everything that acts once per step takes the step's own length: growth increments integrate
the rates over the step's overlap with their windows (eq. 15), the drag is c/Δt (eq. 14), ECM
remodelling relaxes by (1/2)^(Δt/t½) (eq. 21). The proposal lives in the state's extras
(:data:`PROPOSAL_KEY`), so a checkpoint keeps it and a resumed run takes the same steps as the
uninterrupted one.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import numpy as np

from morphofold.config.schema import Scenario
from morphofold.convergence import NewtonOptions
from morphofold.engine import Engine
from morphofold.simulation.stepper import StepFailedError, StepReport, advance
from morphofold.state import TissueState

__all__ = ["PROPOSAL_KEY", "AdaptiveStepper", "event_times_s", "output_times_s", "is_output_time"]

#: (1,) the step (s) the next step starts from, in TissueState.extras
PROPOSAL_KEY = "time.adaptive_step_s"


def output_times_s(scenario: Scenario) -> np.ndarray:
    """The output times start + k · interval inside (start, end) (s)."""
    t, interval = scenario.time, scenario.output.interval_s
    k = np.arange(1, math.floor((t.end_s - t.start_s) / interval + 1e-9) + 1)
    times = t.start_s + k * interval
    return times[times < t.end_s - _tolerance(scenario)]


def is_output_time(scenario: Scenario, time_s: float) -> bool:
    """Whether ``time_s`` is one of :func:`output_times_s` (to the time tolerance)."""
    t, interval = scenario.time, scenario.output.interval_s
    k = round((time_s - t.start_s) / interval)
    return k >= 1 and abs(t.start_s + k * interval - time_s) <= _tolerance(scenario)


def event_times_s(scenario: Scenario) -> np.ndarray:
    """Sorted times in (start, end] (s) at which a step must end: the output times, the end, the
    start and end of every growth window, the pin times of pinned growth maps, the force
    relaxations."""
    t = scenario.time
    times = [*output_times_s(scenario), t.end_s]
    for g in scenario.growth:
        times += [g.start_s, g.end_or_inf_s, *getattr(g, "pin_times_s", ())]
    times += [r.time_s for r in scenario.force_relaxation]
    tol = _tolerance(scenario)
    inside = sorted(x for x in times if t.start_s + tol < x <= t.end_s + tol)
    merged: list[float] = []
    for x in inside:  # one event per time (to the tolerance), the end exactly end_s
        if merged and x - merged[-1] <= tol:
            continue
        merged.append(x)
    if merged and abs(merged[-1] - t.end_s) <= tol:
        merged[-1] = t.end_s
    return np.array(merged)


def _tolerance(scenario: Scenario) -> float:
    """Times closer than this (s) are the same time: the time loop's 1e-9 of the step."""
    return 1e-9 * scenario.time.step_s


@dataclass(frozen=True)
class AdaptiveStepper:
    """Takes one adaptive step from a state (``[time.adaptive]`` of ``scenario``)."""

    scenario: Scenario
    events_s: np.ndarray  # (k,) event times (s), sorted, the last = end

    @classmethod
    def of(cls, scenario: Scenario) -> "AdaptiveStepper":
        if scenario.time.adaptive is None:
            raise ValueError("the scenario has no [time.adaptive]")
        return cls(scenario, event_times_s(scenario))

    @property
    def settings(self):
        return self.scenario.time.adaptive

    def proposal_s(self, state: TissueState) -> float:
        """The proposed step at ``state`` (s): the last step's verdict, step_s at the start."""
        p = state.extras.get(PROPOSAL_KEY)
        return float(p[0]) if p is not None else self.scenario.time.step_s

    def next_event_s(self, time_s: float) -> float:
        """The first event time after ``time_s`` (s)."""
        later = self.events_s[self.events_s > time_s + _tolerance(self.scenario)]
        return float(later[0]) if later.size else self.scenario.time.end_s

    def step_length_s(self, time_s: float, proposal_s: float) -> tuple[float, float]:
        """(step length, time at its end) (s): the time to the next event in the fewest equal steps
        no longer than the proposal; the end is the event itself when the step reaches it."""
        event = self.next_event_s(time_s)
        remaining = event - time_s
        pieces = max(1, math.ceil(remaining / proposal_s - 1e-9))
        return (remaining, event) if pieces == 1 else (remaining / pieces, time_s + remaining / pieces)

    def next_proposal_s(self, proposal_s: float, length_s: float, newton_iterations: int) -> float:
        """The proposal after a step of ``length_s`` (s) that converged in ``newton_iterations``.

        Grows when the step was at least proposal / growth_factor long (one cut much shorter to
        meet an event says nothing about a longer one: the proposal is then kept), shrinks from
        the step taken; within [min_step_s, max_step_s].
        """
        a = self.settings
        if newton_iterations < a.target_newton_iterations:
            grows = length_s * a.growth_factor >= proposal_s * (1.0 - 1e-9)
            p = proposal_s * a.growth_factor if grows else proposal_s
        elif newton_iterations > a.target_newton_iterations:
            p = length_s * a.shrink_factor
        else:
            p = proposal_s
        return float(min(a.max_step_s, max(a.min_step_s, p)))

    def advance(self, model: Engine, state: TissueState, *, linear_solver,
                options: NewtonOptions = NewtonOptions()) -> tuple[TissueState, StepReport]:
        """One adaptive step from ``state``: retried shorter after a failure (raises
        StepFailedError when a step of min_step_s fails; the state is then unchanged)."""
        a = self.settings
        t_wall = time.perf_counter()
        proposal = self.proposal_s(state)
        reasons: list[str] = []
        while True:
            length, t_end = self.step_length_s(state.time_s, proposal)
            try:
                new_state, report = advance(model, state, length, linear_solver=linear_solver, options=options,
                                            max_halvings=0)
                break
            except StepFailedError as exc:
                why = exc.reason.split(" (after ")[0]  # Newton's reason, without the sub-step count
                if length <= a.min_step_s * (1.0 + 1e-9):
                    raise StepFailedError(
                        time_s=state.time_s, step_index=state.step_index + 1, dt_s=length,
                        reason=f"{why}; the step is not shortened below min_step_s = {a.min_step_s:g} s "
                               f"(after {len(reasons)} shorter retries)",
                        elements=exc.elements,
                    ) from None
                reasons.append(f"{why} (step {length:.4g} s)")
                proposal = max(a.min_step_s, length * a.shrink_factor)
        following = self.next_proposal_s(proposal, length, report.newton_iterations)
        # the end exactly on the event (t + (event - t) may round off it)
        new_state = TissueState(t_end, new_state.step_index, new_state.positions_um, new_state.growth_gradients,
                                {**new_state.extras, PROPOSAL_KEY: np.array([following])})
        report = replace(report, time_s=t_end, halvings=len(reasons), halving_reasons=tuple(reasons),
                         wall_s=time.perf_counter() - t_wall)
        return new_state, report
