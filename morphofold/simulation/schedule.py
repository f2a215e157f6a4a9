"""When a run writes its frames and checkpoints: a function of the step alone, so that a resumed
run writes the same ones as an uninterrupted run (with [time.adaptive], of the step's end time:
the steps end on the output times, ``simulation.adaptive_step``)."""

from __future__ import annotations

import math

from morphofold.config.schema import Scenario
from morphofold.simulation.adaptive_step import is_output_time, output_times_s

__all__ = ["is_finished", "frame_due", "frame_count", "checkpoint_due"]


def is_finished(scenario: Scenario, time_s: float) -> bool:
    """Whether a state at ``time_s`` (s) is the run's last (the tolerance of Simulation.finished)."""
    return time_s >= scenario.time.end_s - 1e-9 * scenario.time.step_s


def frame_due(scenario: Scenario, step_index: int, time_s: float) -> bool:
    """Frames at the start, at the first step end in each output interval, and at the end.

    A function of the step alone (the step before it ended at time_s - step_s: only the last
    step can be shorter, and it always gets a frame), so a resumed run writes the same frames.
    With [time.adaptive] steps end exactly at the output times, and the frames are there.
    """
    t = scenario.time
    if step_index == 0 or is_finished(scenario, time_s):
        return True
    if t.adaptive is not None:
        return is_output_time(scenario, time_s)

    def slot(x: float) -> int:
        return math.floor((x - t.start_s) / scenario.output.interval_s + 1e-9)

    return slot(time_s) > slot(max(t.start_s, time_s - t.step_s))


def frame_count(scenario: Scenario) -> int:
    """Frames a run of the scenario writes (estimated for more than a million steps)."""
    t = scenario.time
    if t.adaptive is not None:
        return output_times_s(scenario).size + 2
    n = t.num_steps
    if n > 1_000_000:
        return min(n, math.floor((t.end_s - t.start_s) / scenario.output.interval_s)) + 2
    times = [min(t.start_s + k * t.step_s, t.end_s) for k in range(n + 1)]
    return sum(frame_due(scenario, k, time) for k, time in enumerate(times))


def checkpoint_due(scenario: Scenario, step_index: int, finished: bool) -> bool:
    """Every output.checkpoint_interval_steps steps and at the end (never with an interval of 0)."""
    n = scenario.output.checkpoint_interval_steps
    return n > 0 and (step_index % n == 0 or finished)
