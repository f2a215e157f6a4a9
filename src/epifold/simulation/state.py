"""The state of a tissue at one time: immutable, replaced after each step."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["TissueState"]


@dataclass(frozen=True, eq=False)
class TissueState:
    time_s: float
    step_index: int  # number of completed (nominal) steps
    positions_um: np.ndarray  # (N, 3) current node positions
    growth_gradients: np.ndarray  # (E, 3, 3) total growth deformation gradient Fg per element

    @classmethod
    def initial(cls, reference_positions_um: np.ndarray, num_elements: int, time_s: float = 0.0):
        return cls(
            time_s=float(time_s),
            step_index=0,
            positions_um=np.array(reference_positions_um, dtype=float),
            growth_gradients=np.tile(np.eye(3), (num_elements, 1, 1)),
        )
