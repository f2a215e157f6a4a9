"""Ring growth (TissueFolding GrowthFunctionType 2): rates that depend on the distance from a centre.

Neither the specification nor the data README gives the profile, so morphofold defines it: with d
the in-plane distance (µm) of an element's current centre from ``centre_um``,

    r(d) = r_max                                   for d <= r_in
    r(d) = r_max * (r_out - d) / (r_out - r_in)    for r_in < d < r_out
    r(d) = 0                                       for d >= r_out

a disc at full rate that fades linearly to zero across the ring between the inner and the outer
radius (continuous in d, so no jump in growth between neighbouring elements).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from morphofold.growth.base import GrowthContext, PlanarGrowth

__all__ = ["RingGrowth", "ring_profile"]

SECONDS_PER_HOUR = 3600.0


def ring_profile(distance_um: np.ndarray, inner_radius_um: float, outer_radius_um: float) -> np.ndarray:
    """(E,) factor in [0, 1] of the maximum rate at the given distances (see module docstring)."""
    d = np.asarray(distance_um, float)
    width = outer_radius_um - inner_radius_um
    return np.clip((outer_radius_um - d) / width, 0.0, 1.0)


@dataclass(frozen=True, eq=False)
class RingGrowth:
    centre_um: tuple[float, float]
    inner_radius_um: float
    outer_radius_um: float
    rates_per_h: tuple[float, float, float]  # at d <= inner radius, along the axes of angle_deg
    angle_deg: float
    start_s: float
    end_s: float
    element_mask: np.ndarray
    name: str = "ring"

    def __post_init__(self) -> None:
        if not (0.0 <= self.inner_radius_um < self.outer_radius_um):
            raise ValueError(f"need 0 <= inner radius < outer radius, got {self.inner_radius_um} and {self.outer_radius_um} µm")

    def growth(self, context: GrowthContext) -> PlanarGrowth | None:
        overlap = context.active_s(self.start_s, self.end_s)
        if overlap <= 0.0 or not np.any(self.element_mask):
            return None
        if context.element_centres_um is None:
            raise ValueError(f"{self.name}: ring growth needs the element centres (GrowthContext.element_centres_um)")
        d = np.linalg.norm(context.element_centres_um[:, :2] - np.asarray(self.centre_um, float), axis=1)
        factor = ring_profile(d, self.inner_radius_um, self.outer_radius_um)  # (E,)
        rates = factor[:, None] * np.asarray(self.rates_per_h, float) / SECONDS_PER_HOUR
        return PlanarGrowth(
            rates_per_s=rates,
            orientation_rad=np.full(context.num_elements, np.deg2rad(self.angle_deg)),
            duration_s=np.where(self.element_mask, overlap, 0.0),
        )
