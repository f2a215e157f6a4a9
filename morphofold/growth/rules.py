"""How growth is applied beyond what its sources say: the specification's rules, or TissueFolding's.

Engine-neutral: an engine reads these when it turns the sources' planar growth into Fg
increments (eq. 15-19). The scenario's ``[tissuefolding_compat]`` section
(morphofold.config.schema.tissuefolding_compat) fills them; :func:`morphofold.simulation.setup.growth_rules`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["GrowthRules"]


@dataclass(frozen=True, eq=False)
class GrowthRules:
    """How growth is applied beyond the sources: the specification's rules by default, or
    TissueFolding's ([tissuefolding_compat], morphofold.config.schema.tissuefolding_compat)."""

    window_rule: str = "overlap"  # or "step_start"
    rotation_correction_min_deg: float = 0.0  # correct only elements rotated by more (degrees)
    map_box_mirrored_y: bool = False  # bounding box y in [-y_max, y_max] (half meshes)
    no_z_growth: np.ndarray | None = None  # (E,) bool: elements whose z rate is dropped
    # (i, j) node ids: element rotations and the bounding box are measured in the frame that turns
    # x_j - x_i onto +x (TissueFolding's rigid rotation of the tissue); None: the world frame
    frame_axis_nodes: tuple[int, int] | None = None
