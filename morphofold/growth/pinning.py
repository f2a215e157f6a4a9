"""Grid-map positions pinned on the mesh (TissueFolding's GridGrowthsPinnedOnInitialMesh).

By default a grid map is read at each element's relative position in the CURRENT xy bounding
box, recomputed every step (spec section 2.8: "Update bounding box and relative element
positions"). Pinned, the relative positions are computed at the first step and again at each
pin time, and kept in between: the growth pattern then follows material points while the tissue
moves and deforms. The pins live in ``TissueState.extras`` so that a checkpoint keeps them and a
resumed run continues with the same pins instead of re-pinning at its restart time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["GrowthPinning", "PINNED_REL_POSITIONS_KEY", "PINNED_AT_KEY"]

#: (E, 2) pinned relative positions of the element centres in the xy bounding box.
PINNED_REL_POSITIONS_KEY = "growth.pinned_rel_positions"
#: (1,) time (s) at which the pins in PINNED_REL_POSITIONS_KEY were taken.
PINNED_AT_KEY = "growth.pinned_at_s"


@dataclass(frozen=True)
class GrowthPinning:
    """A StateUpdater that pins relative element positions at the first step and at ``times_s``.

    A pin time t_p is due at the first step that starts at or after t_p (to 1e-9 s); pins taken
    at time t are what every step starting at or after t, until the next pin, reads its maps at.
    """

    times_s: tuple[float, ...] = ()

    def _due(self, time_s: float, pinned_at_s: float) -> bool:
        return any(pinned_at_s < t <= time_s + 1e-9 for t in self.times_s)

    def before_step(self, model, state, dt_s: float):
        pinned_at = state.extras.get(PINNED_AT_KEY)
        if pinned_at is not None and PINNED_REL_POSITIONS_KEY in state.extras:
            if not self._due(state.time_s, float(pinned_at[0])):
                return state
        rel = model.element_centres_relative(state.positions_um)  # (E, 2)
        return state.with_extras(**{
            PINNED_REL_POSITIONS_KEY: np.array(rel, dtype=float),
            PINNED_AT_KEY: np.array([state.time_s], dtype=float),
        })

    def after_step(self, model, previous, state):
        return state
