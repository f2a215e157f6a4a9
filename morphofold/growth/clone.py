"""Mutant clones (Fig. 6, S6C): a disc of elements whose growth is a multiple of the rest.

A clone is chosen once, on the reference mesh (spec section 2.8, "Induce mutant clones"): the
elements whose centre lies within ``radius_um`` of the clone centre in the xy plane. During the
clone's window, every other growth source's rates in those elements are multiplied by
``multiplier`` (3.0 = 300 %, TissueFolding's "growthFoldIncrease"); orientation and the other
elements are untouched. :class:`ScaledGrowth` wraps a source to do this.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from morphofold.growth.base import GrowthContext, GrowthSource, PlanarGrowth

__all__ = ["ScaledGrowth", "clone_mask"]


def clone_mask(reference_positions_um: np.ndarray, elements: np.ndarray, centre_um, radius_um: float) -> np.ndarray:
    """(E,) elements whose reference centre is within radius_um (µm) of centre_um in xy."""
    centres = reference_positions_um[elements].mean(axis=1)[:, :2]  # (E, 2)
    return np.linalg.norm(centres - np.asarray(centre_um, float), axis=1) <= radius_um


@dataclass(frozen=True, eq=False)
class ScaledGrowth:
    """``inner``'s growth with the rates of ``element_mask`` multiplied by ``multiplier`` in [start_s, end_s).

    When the window covers only part of the inner source's active time in a step, the exponent
    r·d becomes r·(d + (m - 1)·d_both) with d_both = min(d, overlap of the window and the step),
    which is exact whenever one of the two windows contains the other within the step.
    """

    inner: GrowthSource
    element_mask: np.ndarray
    multiplier: float
    start_s: float
    end_s: float
    name: str = "clone"

    def growth(self, context: GrowthContext) -> PlanarGrowth | None:
        planar = self.inner.growth(context)
        if planar is None:
            return None
        overlap = context.active_s(self.start_s, self.end_s)
        if overlap <= 0.0 or not np.any(self.element_mask):
            return planar
        d = np.asarray(planar.duration_s, float)
        both = np.where(self.element_mask, np.minimum(d, overlap), 0.0)
        factor = np.divide(d + (self.multiplier - 1.0) * both, d, out=np.ones_like(d), where=d > 0.0)
        return PlanarGrowth(
            rates_per_s=np.asarray(planar.rates_per_s) * factor[:, None],
            orientation_rad=planar.orientation_rad,
            duration_s=planar.duration_s,
        )
