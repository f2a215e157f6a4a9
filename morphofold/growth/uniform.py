"""Uniform growth: the same rates and orientation for a selected set of elements in a time window."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from morphofold.growth.base import GrowthContext, PlanarGrowth

__all__ = ["UniformGrowth"]

SECONDS_PER_HOUR = 3600.0


@dataclass(frozen=True, eq=False)
class UniformGrowth:
    """Rates (rx, ry, rz) in 1/h along the axes of orientation ``angle_deg`` about z.

    ``element_mask`` (E,) selects the elements (layers/compartments resolved by the caller);
    growth applies during [start_s, end_s).
    """

    rates_per_h: tuple[float, float, float]
    angle_deg: float
    start_s: float
    end_s: float
    element_mask: np.ndarray
    name: str = "uniform"

    def growth(self, context: GrowthContext) -> PlanarGrowth | None:
        overlap = context.active_s(self.start_s, self.end_s)
        if overlap <= 0.0 or not np.any(self.element_mask):
            return None
        E = context.num_elements
        rates = np.broadcast_to(np.asarray(self.rates_per_h, float) / SECONDS_PER_HOUR, (E, 3))
        return PlanarGrowth(
            rates_per_s=rates,
            orientation_rad=np.full(E, np.deg2rad(self.angle_deg)),
            duration_s=np.where(self.element_mask, overlap, 0.0),
        )
