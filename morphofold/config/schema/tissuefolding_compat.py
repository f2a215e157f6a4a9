"""``[tissuefolding_compat]``: TissueFolding's own choices that are not the specification's.

TissueFolding (the paper's C++ program) makes a few decisions the specification (Method S1)
does not state. Each is a named option here, off in a scene written from scratch (morphofold
then does what the specification says), and switched on by the modelinput importer
(:mod:`morphofold.io.tissuefolding`), so that an imported scene reproduces TissueFolding's
outputs node by node (tests/verification/test_tissuefolding_reference.py; docs/verification.md).

The section is this module of the schema package and one field of ``Scenario`` (schema/scenario.py).
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from morphofold.config.schema.base import _Model, scenario_error

__all__ = ["TissueFoldingCompat", "TISSUEFOLDING_COMPATIBLE"]


class TissueFoldingCompat(_Model):
    """``[tissuefolding_compat]``: reproduce TissueFolding's own rules (all off by default)."""

    growth_window: Literal["overlap", "step_start"] = Field(
        default="overlap",
        description=(
            "How a growth window [start, end) acts on a step: 'overlap' grows for the part of the "
            "step inside the window (specification); 'step_start' grows for the whole step when the "
            "step's start time lies in [start, end), else not at all (TissueFolding)."
        ),
    )
    rotation_correction_min_deg: float = Field(
        default=0.0,
        ge=0.0,
        lt=180.0,
        description=(
            "The rigid-rotation correction of growth (eq. 16-19) applies only to elements whose "
            "rotation about z, |theta_z|, exceeds this angle (degrees); 0: always (specification). "
            "TissueFolding: 0.974 (0.017 rad; its Fg outputs place the cut between 0.9725 and 0.9858)."
        ),
    )
    rotation_frame_basal_axis: bool = Field(
        default=False,
        description=(
            "Measure element rotations (and the bounding box of grid maps) in the frame that turns "
            "the basal vector from the basal node of least x to the one of greatest x (of the "
            "mesh as read) onto +x: TissueFolding rigidly rotates the whole tissue so at the start "
            "of every step. false: the world frame (specification)."
        ),
    )
    grid_corner_quarter_turns: bool = Field(
        default=False,
        description=(
            "Before interpolating a grid map, turn each corner's orientation by 90 degrees (and "
            "swap its x and y rates, the same growth) until it lies within ±45 degrees of the "
            "cell's first oriented corner (TissueFolding); near-isotropic corners (aspect < 1.1): "
            "see grid_isotropic_corners. false: corners are only shifted by 180 degrees."
        ),
    )
    grid_isotropic_corners: Literal["dropped", "zero_angle_in_sum"] = Field(
        default="dropped",
        description=(
            "How near-isotropic corners of a grid cell (aspect < 1.1) enter the interpolated "
            "orientation: 'dropped', their weight is left out of the angle mean (the data README); "
            "'zero_angle_in_sum' (TissueFolding, needs grid_corner_quarter_turns), their angle is 0, "
            "all angles are taken in [0, 180] (180 stays 180), the corners after the cell's first oriented one are "
            "quarter-turned to it (rates swapped), isotropic ones too, and an isotropic corner's "
            "turned angle (0, 90 or 180) is in the weighted angle sum while its weight is not in "
            "the normalising sum."
        ),
    )
    growth_map_box_mirrored_y: bool = Field(
        default=False,
        description=(
            "On a half mesh (y >= 0), grid maps span the bounding box mirrored to y in "
            "[-y_max, y_max], so the half reads the upper half of the map (TissueFolding's "
            "symmetricInY). false: the map spans the half mesh's own box."
        ),
    )
    actin_z_growth: bool = Field(
        default=True,
        description=(
            "Growth of the columnar layer also grows the explicit apical actin row along z. "
            "TissueFolding: false (the actin row grows in plane only)."
        ),
    )

    placement_above_ecm: bool = Field(
        default=False,
        description=(
            "With the explicit basal ECM, material rules that select apical / middle / basal "
            "elements place them within the cell layer on the ECM: the ECM's top (middle) nodes "
            "count as basal, so one cell row on the ECM spans the cell layer and is middle, and "
            "the row on the ECM under thicker cell layers is basal (TissueFolding). false: the "
            "mesh's own placement (the row on the ECM is middle, or apical on a two-row mesh)."
        ),
    )

    remodelling_strain_point: Literal["centre", "first_gauss_point"] = Field(
        default="centre",
        description=(
            "Where ECM remodelling (eq. 20-22) measures an element's elastic strain: 'centre', "
            "the element's centre; 'first_gauss_point', the first point of the 6-point rule "
            "(Table 2: xi = eta = 1/6, zeta = -1/sqrt(3), the basal half; TissueFolding)."
        ),
    )

    tissue_realignment: bool = Field(
        default=False,
        description=(
            "At the start of every step turn the whole tissue about node 0 so that the basal "
            "vector from the basal node of least x to the one of greatest x (of the mesh as read) "
            "lies along +x (TissueFolding). Only the circumference binding sees the turn: it binds "
            "x and y increments in the turned frame, so its columns keep the tilt of earlier turns. "
            "Output positions are in the turned frame. false: the tissue is not turned (specification)."
        ),
    )

    @model_validator(mode="after")
    def _isotropic_corner_rule_needs_quarter_turns(self) -> TissueFoldingCompat:
        if self.grid_isotropic_corners != "dropped" and not self.grid_corner_quarter_turns:
            raise scenario_error(
                "grid_isotropic_corners",
                f"'{self.grid_isotropic_corners}' is part of TissueFolding's quarter-turn rule: "
                "set grid_corner_quarter_turns = true as well",
            )
        return self


#: The options as the modelinput importer sets them.
TISSUEFOLDING_COMPATIBLE: dict[str, object] = {
    "growth_window": "step_start",
    "rotation_correction_min_deg": 0.974,
    "rotation_frame_basal_axis": True,
    "grid_corner_quarter_turns": True,
    "grid_isotropic_corners": "zero_angle_in_sum",
    "growth_map_box_mirrored_y": True,
    "actin_z_growth": False,
    "placement_above_ecm": True,
    "remodelling_strain_point": "first_gauss_point",
    "tissue_realignment": True,
}
