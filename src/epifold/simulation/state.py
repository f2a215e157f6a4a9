"""The state of a tissue at one time: immutable, replaced after each step."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["TissueState"]


@dataclass(frozen=True, eq=False)
class TissueState:
    time_s: float
    step_index: int  # number of completed (nominal) steps
    positions_um: np.ndarray  # (N, 3) current node positions
    growth_gradients: np.ndarray  # (E, 3, 3) total growth deformation gradient Fg per element
    # Named arrays that other parts of the model carry from step to step and that a checkpoint
    # must keep (pinned growth-map positions, adhesion bindings, ...). Keys are "owner.name" (letters, digits, _ . -: they become checkpoint member names);
    # values are NumPy arrays. Treat as immutable: replace the dict, never mutate it.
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
