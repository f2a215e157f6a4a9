"""The state of a tissue at one time (immutable, replaced after each step), and the protocol of
what changes it between steps. Depends on nothing else in morphofold, so every layer (growth,
contact, both engines, the time loop) can import it without a circle."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

__all__ = ["TissueState", "StateUpdater"]


@dataclass(frozen=True, eq=False)
class TissueState:
    time_s: float
    step_index: int  # number of completed (nominal) steps
    positions_um: np.ndarray  # (N, 3) current node positions
    growth_gradients: np.ndarray  # (E, 3, 3) total growth deformation gradient Fg per element
    # Named arrays that other parts of the model carry from step to step and that a checkpoint
    # must keep (pinned growth-map positions, adhesion bindings, ...). Keys are "owner.name"
    # (letters, digits, _ . -: they become checkpoint member names); values are NumPy arrays.
    # Treat as immutable: replace the dict, never mutate it.
    extras: dict[str, np.ndarray] = field(default_factory=dict)

    def with_extras(self, **updates: np.ndarray) -> "TissueState":
        """A copy whose extras have the given keys replaced (pass keys with dots as **{"owner.name": array})."""
        return TissueState(self.time_s, self.step_index, self.positions_um, self.growth_gradients, {**self.extras, **updates})

    @classmethod
    def initial(cls, reference_positions_um: np.ndarray, num_elements: int, time_s: float = 0.0):
        return cls(
            time_s=float(time_s),
            step_index=0,
            positions_um=np.array(reference_positions_um, dtype=float),
            growth_gradients=np.tile(np.eye(3), (num_elements, 1, 1)),
        )


class StateUpdater(Protocol):
    """Something that changes the state between nominal steps (not inside the Newton solve).

    ``before_step`` gets the state at the start of a step of length dt_s and returns the state the
    step starts from (e.g. with pinned positions recorded in ``extras``, or Fg relaxed at an event
    time); ``after_step`` gets the states before and after the step and returns the state to keep
    (e.g. with remodelled Fg). Return the given state unchanged when there is nothing to do.
    """

    def before_step(self, model: Any, state: "TissueState", dt_s: float) -> "TissueState": ...

    def after_step(self, model: Any, previous: "TissueState", state: "TissueState") -> "TissueState": ...
