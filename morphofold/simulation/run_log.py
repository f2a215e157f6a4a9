"""What a run tells as it goes: the lines of its log.txt and the progress it reports to a display.

The lines are formatted here and written by :class:`morphofold.io.summary.RunLog`; times in s
(and h), residuals in pN, wall times in s, memory in MiB.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

__all__ = [
    "RunProgress", "ProgressCallback", "started_line", "numbering_line", "step_line", "stopped_line",
    "completed_line", "resumed_line",
]


@dataclass(frozen=True)
class RunProgress:
    """What a progress display needs, sent at the start, after every step and at the end.

    ``event`` is "start", "step" or "end"; times in s; ``wall_s`` is the wall time of this
    process's part of the run (a resumed run counts from its resume).
    """

    event: str
    time_s: float
    start_s: float
    end_s: float
    step_index: int
    num_steps: int
    newton_iterations: int | None  # of the last step
    halvings: int | None  # of the last step
    wall_s: float
    segment_start_time_s: float  # simulated time at which this process started (for an ETA)


ProgressCallback = Callable[[RunProgress], None]


def started_line(scenario, *, version: str, source: str, digest: str, mesh) -> str:
    """The first line of a new run: the scenario, its hash, the mesh and the steps."""
    t = scenario.time
    return (
        f"started {scenario.scenario.name!r} (morphofold {version}, scenario {source}, "
        f"hash {digest[:12]}): {mesh.num_nodes} nodes, {mesh.num_elements} prisms, "
        + steps_phrase(t) + f" to t = {t.end_s:g} s"
    )


def steps_phrase(t) -> str:
    """How ``[time]`` steps: "N steps of Δt s", or the adaptive step's range and target."""
    if t.adaptive is None:
        return f"{t.num_steps} steps of {t.step_s:g} s"
    a = t.adaptive
    return (f"adaptive steps from {t.step_s:g} s (in [{a.min_step_s:g}, {a.max_step_s:g}] s, "
            f"{a.target_newton_iterations} Newton iterations aimed at)")


def numbering_line(mesh) -> str:
    """The codes of the frames' cell data 'layer', 'compartment' and 'placement'."""
    return ("layers (cell data 'layer'): " + ", ".join(f"{k} = {n}" for k, n in enumerate(mesh.layer_names))
            + "; compartments: " + ", ".join(f"{k} = {n}" for k, n in enumerate(mesh.compartment_names))
            + "; placement: 0 = basal, 1 = apical, 2 = middle")


def step_line(r, num_steps: int) -> str:
    """One step of a StepReport: time, step size, Newton iterations, halvings and why, residual."""
    return (
        f"step {r.step_index}/{num_steps}: t = {r.time_s:.6g} s ({r.time_s / 3600:.4g} h), "
        f"dt = {r.dt_s:g} s, {r.newton_iterations} Newton iterations in {r.substeps} sub-step(s), "
        f"{r.halvings} halving(s), residual {r.final_residual:.3g} pN, {r.wall_s:.3f} s"
        + (f", {r.damped_updates} damped update(s)" if r.damped_updates else "")
        + (f"; halved because: {'; '.join(r.halving_reasons)}" if r.halving_reasons else "")
    )


def stopped_line(status: str, state, num_steps: int, message: str) -> str:
    """The last line of an interrupted or failed run."""
    return f"{status} at step {state.step_index}/{num_steps}, t = {state.time_s:.6g} s: {message}"


def completed_line(totals: dict, time_s: float) -> str:
    """The last line of a completed run: the totals of its summary."""
    return (
        f"completed: {totals['steps']} steps to t = {time_s:.6g} s, "
        f"{totals['newton_iterations']} Newton iterations, {totals['halvings']} halvings, "
        f"wall {totals['wall_s']:.1f} s, peak memory {totals['peak_memory_mib']:.0f} MiB"
    )


def resumed_line(checkpoint: Path, state, dropped: Sequence) -> str:
    """The first line of a resumed segment: the checkpoint and the frames dropped after it."""
    return (
        f"resumed from {checkpoint.name} (step {state.step_index}, t = {state.time_s:.6g} s)"
        + (f"; dropped {len(dropped)} later frame(s)" if dropped else "")
    )
