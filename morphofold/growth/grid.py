"""Growth from a grid growth map (spec section 2.4): one growth phase = one map in a time window.

Each step, every selected element reads its rates [r_x, r_y, r_z] and orientation θg from the
map at the relative position of its centre in the tissue's xy bounding box - the current one,
or the positions pinned by :class:`morphofold.growth.pinning.GrowthPinning`.

Options beyond the plain map, each for a figure of the paper:

- ``scale``: all rates times a constant (Fig. S6A iii: 50 % of the measured rates);
- ``isotropic``: the planar rates replaced by their mean (r_x + r_y)/2 on both axes, which keeps
  the area growth rate and drops the orientation (Fig. S6A ii, "without any orientation");
- ``volume_field``: rates times the normalised cell volume field (Fig. S5F), see
  :func:`normalised_volume_field`.

Which elements grow (layers, compartments, the z-range within the tissue height) is decided
once from the reference mesh by the caller and passed as ``element_mask``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from morphofold.growth.base import GrowthContext, PlanarGrowth
from morphofold.growth.gridmap import GrowthMap, interpolate_growth_map, interpolate_scalar_grid

__all__ = ["GridGrowth", "normalised_volume_field", "relative_z_mask"]

SECONDS_PER_HOUR = 3600.0


def normalised_volume_field(volumes: np.ndarray) -> np.ndarray:
    """The normalised cell volume field of Fig. S5F: cell volume over its mean on the grid.

    Rates scaled by it keep the tissue-average rate of the map (for a uniform grid of points)
    and make cells larger than average grow proportionally faster. Non-positive volumes or a
    non-positive mean are rejected: a volume field must be positive.
    """
    volumes = np.asarray(volumes, float)
    if not np.all(volumes > 0.0):
        raise ValueError("cell volumes must all be > 0")
    return volumes / volumes.mean()


def relative_z_mask(positions_um: np.ndarray, elements: np.ndarray, z_range: tuple[float, float]) -> np.ndarray:
    """(E,) elements whose centre's relative z in the tissue height lies in [z0, z1].

    Relative z = (z_centre - z_min) / (z_max - z_min) over the nodes of the given (reference)
    configuration: 0 at the basal-most, 1 at the apical-most surface (TissueFolding's zRange).
    """
    z0, z1 = z_range
    if z0 <= 0.0 and z1 >= 1.0:
        return np.ones(len(elements), dtype=bool)
    z = positions_um[:, 2]
    lo, hi = z.min(), z.max()
    rel = (positions_um[elements, 2].mean(axis=1) - lo) / max(hi - lo, 1e-300)
    eps = 1e-12
    return (rel >= z0 - eps) & (rel <= z1 + eps)


@dataclass(frozen=True, eq=False)
class GridGrowth:
    """One growth phase from a map: rates interpolated at element positions during [start_s, end_s)."""

    growth_map: GrowthMap
    start_s: float
    end_s: float
    element_mask: np.ndarray  # (E,) bool
    interpolation: str = "linear"  # or "step" (nearest of the four corners)
    pinned: bool = False  # read at pinned positions (needs the GrowthPinning state updater)
    scale: float = 1.0
    isotropic: bool = False
    volume_field: np.ndarray | None = None  # (gx, gy) normalised cell volume, see normalised_volume_field
    name: str = "grid"
    corner_quarter_turns: bool = False  # TissueFolding's ±45° corner rule (gridmap.quarter_turn_corners)
    isotropic_corners: str = "dropped"  # gridmap.ISOTROPIC_CORNER_RULES (TissueFolding: "zero_angle_in_sum")
    control: np.ndarray | None = None  # (k, m) rate multipliers over the relative box, bilinear (a fit's control grid)

    def __post_init__(self) -> None:
        if self.interpolation not in ("linear", "step"):
            raise ValueError(f"interpolation must be 'linear' or 'step', got {self.interpolation!r}")

    def positions(self, context: GrowthContext) -> np.ndarray:
        """(E, 2) relative positions the map is read at in this step."""
        if not self.pinned:
            return context.element_centres_rel
        if context.pinned_centres_rel is None:
            raise ValueError(
                f"{self.name}: pinned grid growth needs pinned positions (add the "
                "morphofold.growth.pinning.GrowthPinning state updater to the model)"
            )
        return context.pinned_centres_rel

    def rates_and_angles(self, rel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rates (E, 3) in 1/h and angles (E,) in degrees at relative positions, options applied."""
        rates, angles = interpolate_growth_map(self.growth_map, rel, method=self.interpolation,
                                               corner_quarter_turns=self.corner_quarter_turns,
                                               isotropic_corners=self.isotropic_corners)
        if self.isotropic:
            planar = 0.5 * (rates[:, 0] + rates[:, 1])
            rates = np.column_stack([planar, planar, rates[:, 2]])
            angles = np.zeros_like(angles)
        factor = np.full(len(rel), float(self.scale))
        if self.volume_field is not None:
            factor = factor * interpolate_scalar_grid(self.volume_field, rel)
        if self.control is not None:
            factor = factor * interpolate_scalar_grid(self.control, rel)
        return rates * factor[:, None], angles

    def growth(self, context: GrowthContext) -> PlanarGrowth | None:
        overlap = context.active_s(self.start_s, self.end_s)
        if overlap <= 0.0 or not np.any(self.element_mask):
            return None
        rates_h, angles_deg = self.rates_and_angles(self.positions(context))
        return PlanarGrowth(
            rates_per_s=rates_h / SECONDS_PER_HOUR,
            orientation_rad=np.deg2rad(angles_deg),
            duration_s=np.where(self.element_mask, overlap, 0.0),
        )
