"""Growth fields (spec section 2.4): sources give planar growth rates per element per step."""

from morphofold.growth.base import GrowthContext, GrowthSource, PlanarGrowth, window_overlap_s
from morphofold.growth.clone import ScaledGrowth, clone_mask
from morphofold.growth.grid import GridGrowth, normalised_volume_field, relative_z_mask
from morphofold.growth.gridmap import GrowthMap, GrowthMapError, interpolate_growth_map, read_growth_map, write_growth_map
from morphofold.growth.pinning import GrowthPinning
from morphofold.growth.ring import RingGrowth
from morphofold.growth.uniform import UniformGrowth

__all__ = [
    "GrowthContext", "GrowthSource", "PlanarGrowth", "UniformGrowth", "window_overlap_s",
    "GridGrowth", "GrowthMap", "GrowthMapError", "GrowthPinning", "RingGrowth", "ScaledGrowth",
    "clone_mask", "interpolate_growth_map", "normalised_volume_field", "read_growth_map",
    "relative_z_mask", "write_growth_map",
]
