"""Growth fields (spec section 2.4): sources give planar growth rates per element per step."""

from epifold.growth.base import GrowthContext, GrowthSource, PlanarGrowth, window_overlap_s
from epifold.growth.uniform import UniformGrowth

__all__ = ["GrowthContext", "GrowthSource", "PlanarGrowth", "UniformGrowth", "window_overlap_s"]
