"""``[drag]`` and ``[boundary]``: external viscous drag on the exposed surfaces and the
boundary conditions."""

from __future__ import annotations

from typing import Annotated, Literal, get_args

from pydantic import BeforeValidator, Field, model_validator

from morphofold.config.schema.base import Name, _as_tuple, _Model, format_value, scenario_error

FixedNodeRegion = Literal[
    "apical", "basal", "circumference", "apical_circumference", "basal_circumference", "symmetry_line"
]
FIXED_NODE_REGIONS: tuple[str, ...] = get_args(FixedNodeRegion)

Axis = Literal["x", "y", "z"]


# ---------------------------------------------------------------------------------------------
# [drag]


class DragOverride(_Model):
    """``[[drag.compartments]]``: external drag coefficients for one compartment."""

    name: Name = Field(description="Compartment name.")
    apical_pa_s_per_um: float | None = Field(
        default=None, ge=0, description="Apical drag coefficient in this compartment (Pa·s/µm)."
    )
    basal_pa_s_per_um: float | None = Field(
        default=None, ge=0, description="Basal drag coefficient in this compartment (Pa·s/µm)."
    )

    @model_validator(mode="after")
    def _check_some(self) -> DragOverride:
        if self.apical_pa_s_per_um is None and self.basal_pa_s_per_um is None:
            raise scenario_error(None, "give apical_pa_s_per_um or basal_pa_s_per_um (or both)")
        return self


class Drag(_Model):
    """``[drag]``: external viscous drag η_ext on the exposed apical and basal surfaces."""

    apical_pa_s_per_um: float = Field(
        default=16000.0, ge=0, description="Drag coefficient on the apical surface (Pa·s/µm)."
    )
    basal_pa_s_per_um: float = Field(
        default=10.0, ge=0, description="Drag coefficient on the basal surface (Pa·s/µm)."
    )
    compartments: Annotated[tuple[DragOverride, ...], BeforeValidator(_as_tuple)] = Field(
        default=(), description="Per-compartment overrides."
    )

    @model_validator(mode="after")
    def _check_unique(self) -> Drag:
        seen: set[str] = set()
        for i, o in enumerate(self.compartments):
            if o.name in seen:
                raise scenario_error(f"compartments[{i}].name", f"duplicate drag override for '{o.name}'")
            seen.add(o.name)
        return self

    def coefficients(self, compartment: str) -> tuple[float, float]:
        """(apical, basal) drag coefficients (Pa·s/µm) in a compartment."""
        apical, basal = self.apical_pa_s_per_um, self.basal_pa_s_per_um
        for o in self.compartments:
            if o.name == compartment:
                apical = o.apical_pa_s_per_um if o.apical_pa_s_per_um is not None else apical
                basal = o.basal_pa_s_per_um if o.basal_pa_s_per_um is not None else basal
        return apical, basal


# ---------------------------------------------------------------------------------------------
# [boundary]


class FixedNodes(_Model):
    """``[[boundary.fixed_nodes]]``: fix some coordinates of a set of nodes (advanced)."""

    region: FixedNodeRegion = Field(
        description="Which nodes: a surface, the circumference (or its apical/basal ring), the symmetry line."
    )
    axes: Annotated[tuple[Axis, ...], BeforeValidator(_as_tuple)] = Field(
        min_length=1, description="Coordinates to fix: any of 'x', 'y', 'z'."
    )

    @model_validator(mode="after")
    def _check_axes(self) -> FixedNodes:
        if len(set(self.axes)) != len(self.axes):
            raise scenario_error("axes", f"repeated axis (got {format_value(list(self.axes))})")
        return self


class Boundary(_Model):
    """``[boundary]``: boundary conditions."""

    symmetry_y_fixed: bool = Field(
        default=True,
        description=(
            "Fix y of the nodes on the symmetry line y = 0 (AP symmetry). Omitted: true for a "
            "half mesh, false otherwise."
        ),
        json_schema_extra={"rule": "true only for a half mesh"},
    )
    circumference_no_bending: bool = Field(
        default=False,
        description=(
            "Bind x, y of every node of a circumference column to its basal node "
            "(no bending; an effect: off unless named)."
        ),
    )
    fixed_nodes: Annotated[tuple[FixedNodes, ...], BeforeValidator(_as_tuple)] = Field(
        default=(), description="Further fixed coordinates."
    )
