"""The growth-source interface: what any growth field (uniform, grid map, clone) provides.

A source is asked, once per time step before the Newton solve (spec section 2.8), for the
planar growth of every element over the step [t_start, t_end]: rates (1/s) along the local x,
y, z of the growth orientation, the orientation angle theta_g, and how long within the step the
source is active (0 for elements it does not apply to). The simulation turns that into the
increment of eq. (15) with the rigid-rotation correction, so sources never deal with rotations.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

__all__ = ["GrowthContext", "PlanarGrowth", "GrowthSource", "window_overlap_s"]


@dataclass(frozen=True)
class GrowthContext:
    """What a source may use to decide the growth of a step."""

    t_start_s: float
    t_end_s: float
    num_elements: int
    element_centres_rel: np.ndarray  # (E, 2) element centres relative to the xy bounding box, in [0, 1]
    # Optional, for sources that need them (None when the caller does not provide them):
    element_centres_um: np.ndarray | None = None  # (E, 3) current element centres (µm), e.g. ring growth
    # (E, 2) relative positions pinned on the mesh at chosen times (growth.pinning), for grid maps
    # that follow material points instead of the current bounding box.
    pinned_centres_rel: np.ndarray | None = None
    # How a window [start, end) acts on the step ([tissuefolding_compat] growth_window):
    # "overlap" (specification) or "step_start" (TissueFolding: the whole step or nothing).
    window_rule: str = "overlap"

    def active_s(self, window_start_s: float, window_end_s: float) -> float:
        """Growth time (s) within this step of a source active during [window_start, window_end)."""
        if self.window_rule == "step_start":
            inside = window_start_s <= self.t_start_s < window_end_s
            return self.t_end_s - self.t_start_s if inside else 0.0
        return window_overlap_s(self.t_start_s, self.t_end_s, window_start_s, window_end_s)


@dataclass(frozen=True)
class PlanarGrowth:
    """Growth of every element over one step."""

    rates_per_s: np.ndarray  # (E, 3) along local x, y, z of the growth orientation
    orientation_rad: np.ndarray  # (E,) theta_g about z
    duration_s: np.ndarray  # (E,) active time within the step; 0 = no growth


@runtime_checkable
class GrowthSource(Protocol):
    name: str

    def growth(self, context: GrowthContext) -> PlanarGrowth | None:
        """Growth for the step, or None if the source is inactive during it."""
        ...


def window_overlap_s(t_start_s: float, t_end_s: float, window_start_s: float, window_end_s: float) -> float:
    """Length (s) of [t_start, t_end] ∩ [window_start, window_end]."""
    return max(0.0, min(t_end_s, window_end_s) - max(t_start_s, window_start_s))
