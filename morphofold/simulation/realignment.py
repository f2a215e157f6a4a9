"""Rigid realignment of the whole tissue at the start of every step (TissueFolding's rule).

TissueFolding turns the whole tissue at the start of every step so that the basal vector from
its basal node of least x to the one of greatest x lies along +x, about node 0 (reference README:
its positions after step k carry that step's tilt, undone at the start of step k + 1). The
elastic energy (eq. 8-10) and the drag (eq. 14, the previous positions turned with the rest) do
not see a rigid turn; the circumference binding (x and y of a column bound to its basal node,
spec 2.6.2) does: it acts on the increments of x and y in the turned frame, so a column keeps the
tilt of every earlier turn. Switched on by ``[tissuefolding_compat] tissue_realignment``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from morphofold.engine import Engine
from morphofold.state import TissueState

__all__ = ["TissueRealignment", "rotation_onto_x"]


def rotation_onto_x(vector: np.ndarray) -> np.ndarray:
    """(3, 3) the least rotation that turns ``vector`` (3,) onto +x (Rodrigues' formula about
    vector × x)."""
    a = np.asarray(vector, float) / np.linalg.norm(vector)
    axis = np.cross(a, [1.0, 0.0, 0.0])  # sin(angle) * unit axis
    sin2 = float(axis @ axis)
    cos = float(a[0])
    if sin2 < 1e-30:
        if cos > 0.0:
            return np.eye(3)
        raise ValueError("the basal axis points along -x: the half turn that realigns it is not unique")
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return np.eye(3) + k + k @ k * ((1.0 - cos) / sin2)


@dataclass(frozen=True, eq=False)
class TissueRealignment:
    """Turn the positions about node ``pivot_node`` so that x[axis_nodes[1]] - x[axis_nodes[0]]
    lies along +x, before each step (a StateUpdater; Fg is a reference-frame quantity and
    stays as it is)."""

    axis_nodes: tuple[int, int]
    pivot_node: int = 0
    name: str = "tissue_realignment"

    def before_step(self, model: Engine, state: TissueState, dt_s: float) -> TissueState:
        x = state.positions_um
        i, j = self.axis_nodes
        rotation = rotation_onto_x(x[j] - x[i])
        pivot = x[self.pivot_node]
        turned = (x - pivot) @ rotation.T + pivot
        return TissueState(state.time_s, state.step_index, turned, state.growth_gradients, state.extras)

    def after_step(self, model: Engine, previous: TissueState, state: TissueState) -> TissueState:
        return state
