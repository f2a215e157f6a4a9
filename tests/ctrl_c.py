"""Ctrl-C in the middle of a CLI run, for tests that drive ``morphofold run`` in-process."""

from __future__ import annotations


def ctrl_c_after_step(monkeypatch, step: int = 1) -> None:
    """Make ``Simulation.step`` raise KeyboardInterrupt (what the SIGINT handler raises) right
    after completing step ``step``, so the runner writes its checkpoint and stops."""
    from morphofold.simulation.simulation import Simulation

    original = Simulation.step

    def step_then_interrupt(self):
        report = original(self)
        if self.state.step_index == step:
            raise KeyboardInterrupt
        return report

    monkeypatch.setattr(Simulation, "step", step_then_interrupt)
