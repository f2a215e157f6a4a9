"""``[[growth]]``: the growth sources (uniform, grid map, ring, clone), one discriminated union
on ``type``."""

from __future__ import annotations

import math
from typing import Annotated, Any, ClassVar, Literal, Union

from pydantic import BeforeValidator, Discriminator, Field, Tag, model_validator

from morphofold.config.schema.base import (
    DataPathMarker,
    _as_tuple,
    _check_window,
    _Model,
    _Selector,
    _times_h_to_s,
    scenario_error,
)

# ---------------------------------------------------------------------------------------------
# [[growth]]


def _as_rows(value: Any) -> Any:
    """A TOML array of arrays as a tuple of tuples."""
    if isinstance(value, (list, tuple)):
        return tuple(tuple(row) if isinstance(row, list) else row for row in value)
    return value


class _WindowedGrowth(_Model):
    """Keys every growth source shares: its time window and the layer/compartment selectors."""

    time_keys: ClassVar[tuple[str, ...]] = ("start", "end")

    # Declared here so that it comes first in every subclass (each narrows it to its Literal).
    type: str = Field(description="Growth source kind.")
    start_s: float = Field(default=0.0, description="Start of the growth window (s); or start_h (h).")
    end_s: float | None = Field(
        default=None, description="End of the growth window (s); or end_h (h). Omitted: no end."
    )
    layers: _Selector = Field(
        default=(),
        description="Layer names it applies to, e.g. columnar, basal_ecm, lateral_ecm, apical_actin (empty: all).",
    )
    compartments: _Selector = Field(default=(), description="Compartment names (empty: all).")

    @model_validator(mode="before")
    @classmethod
    def _check_window_raw(cls, data: Any) -> Any:
        _check_window(data, "start", "end", start_default=0.0)
        return data

    @property
    def end_or_inf_s(self) -> float:
        """End of the window (s), +inf when open-ended."""
        return math.inf if self.end_s is None else self.end_s


class UniformGrowth(_WindowedGrowth):
    """``[[growth]]`` with ``type = "uniform"``: the same rates for every selected element.

    Rates are in the local axes of the growth orientation (angle_deg about z), applied as
    F_g ← R diag(exp(r Δt)) Rᵀ F_g every step (specification eq. 15) while the step lies in
    [start_s, end_s).
    """

    kind_tag: ClassVar[str] = "uniform"

    type: Literal["uniform"] = Field(description="Growth source kind.")
    rates_per_h: Annotated[tuple[float, float, float], BeforeValidator(_as_tuple)] = Field(
        description="Growth rates [r_x, r_y, r_z] along the local x, y, z (fraction per hour, 1/h)."
    )
    angle_deg: float = Field(
        default=0.0, description="Growth orientation: angle of the local x axis about z (degrees)."
    )


class GridGrowth(_WindowedGrowth):
    """``[[growth]]`` with ``type = "grid"``: one growth phase from a TissueFolding growth map.

    Each step every selected element reads [r_x, r_y, r_z] (1/h) and θg at the relative position
    of its centre in the tissue's xy bounding box (spec section 2.4), bilinearly ('linear') or
    from the nearest grid corner ('step'); the angle is averaged only over corners of planar
    aspect ratio >= 1.1. Several phases are several [[growth]] entries with their windows.
    """

    kind_tag: ClassVar[str] = "grid"

    type: Literal["grid"] = Field(description="Growth source kind.")
    file: Annotated[str | None, Field(min_length=1), DataPathMarker()] = Field(
        default=None,
        description=(
            "Data-relative path of the growth map (e.g. tissuefolding/growth_maps/Growth48-64hr); "
            "or omitted, with rates_per_h: a constant map (a pattern then comes from control)."
        ),
    )
    rates_per_h: Annotated[tuple[float, float, float] | None, BeforeValidator(_as_tuple)] = Field(
        default=None,
        description="Without file: the rates [r_x, r_y, r_z] (1/h) of a constant map, in the axes of angle_deg.",
    )
    angle_deg: float | None = Field(
        default=None, description="Without file: the constant map's growth orientation about z (degrees); omitted: 0."
    )
    interpolation: Literal["linear", "step"] = Field(
        default="linear", description="'linear' (bilinear in the 4 surrounding grid points) or 'step' (nearest corner)."
    )
    positions: Literal["current", "pinned"] = Field(
        default="current",
        description=(
            "'current': relative positions in the current bounding box, every step; 'pinned': taken "
            "at the first step and at pin_times, kept in between (they follow the material)."
        ),
    )
    pin_times_s: Annotated[tuple[float, ...], BeforeValidator(_as_tuple)] = Field(
        default=(),
        description="Times (s) at which pinned positions are taken again; or pin_times_h (h). Same for every pinned map.",
    )
    z_range: Annotated[tuple[float, float], BeforeValidator(_as_tuple)] = Field(
        default=(0.0, 1.0),
        description="Only elements whose centre's relative z in the tissue height (0 basal, 1 apical) is in [z0, z1] grow.",
    )
    scale: float = Field(default=1.0, ge=0.0, description="All rates of the map times this factor.")
    isotropic: bool = Field(
        default=False, description="Replace r_x and r_y by their mean (no orientation; same area growth)."
    )
    volume_map: Annotated[str | None, DataPathMarker()] = Field(
        default=None,
        description=(
            "Data-relative path of a cell volume map (line 1 'gridX gridY', then one value per grid "
            "point in the growth-map order): rates times volume / mean volume of the map (Fig. S5F)."
        ),
    )

    control: Annotated[tuple[tuple[float, ...], ...] | None, BeforeValidator(_as_rows)] = Field(
        default=None,
        description=(
            "A coarse k × m grid of rate multipliers (k ≥ 2 rows along the relative x of the bounding "
            "box, m ≥ 2 columns along y, corners at 0 and 1), interpolated bilinearly at the positions "
            "the map is read at and multiplying its rates: the control grid a fit adjusts "
            "(keys growth[i].control[a][b], docs/fitting.md). Omitted: 1 everywhere."
        ),
    )

    @model_validator(mode="before")
    @classmethod
    def _pin_hours(cls, data: Any) -> Any:
        return _times_h_to_s(data, "pin_times")

    @model_validator(mode="after")
    def _check_map(self) -> "GridGrowth":
        if (self.file is None) == (self.rates_per_h is None):
            raise scenario_error("file", "give either file (a growth map) or rates_per_h (a constant map), not "
                                 + ("both" if self.file is not None else "neither"))
        if self.file is not None and self.angle_deg is not None:
            raise scenario_error("angle_deg", "only with rates_per_h: a map file has its own orientations")
        return self

    @model_validator(mode="after")
    def _check(self) -> "GridGrowth":
        z0, z1 = self.z_range
        if not (0.0 <= z0 <= z1 <= 1.0):
            raise scenario_error("z_range", f"must be [z0, z1] with 0 <= z0 <= z1 <= 1 (got [{z0:g}, {z1:g}])")
        if self.pin_times_s and self.positions != "pinned":
            raise scenario_error("pin_times_s", "only with positions = 'pinned'")
        if self.volume_map is not None and not self.volume_map:
            raise scenario_error("volume_map", "must not be empty")
        if self.control is not None:
            widths = {len(row) for row in self.control}
            if len(self.control) < 2 or len(widths) != 1 or min(widths) < 2:
                raise scenario_error("control", "must be k ≥ 2 rows of the same m ≥ 2 numbers")
        return self


class RingGrowth(_WindowedGrowth):
    """``[[growth]]`` with ``type = "ring"``: rates fading with the distance d from a centre.

    r(d) = rates at d <= inner radius, falling linearly to 0 at the outer radius, 0 beyond; d is
    measured in xy from the element's current centre (morphofold's definition: the specification
    gives no profile).
    """

    kind_tag: ClassVar[str] = "ring"

    type: Literal["ring"] = Field(description="Growth source kind.")
    centre_um: Annotated[tuple[float, float], BeforeValidator(_as_tuple)] = Field(description="Centre [x, y] (µm).")
    inner_radius_um: float = Field(ge=0.0, description="Full rate within this distance (µm).")
    outer_radius_um: float = Field(gt=0.0, description="No growth beyond this distance (µm); > inner radius.")
    rates_per_h: Annotated[tuple[float, float, float], BeforeValidator(_as_tuple)] = Field(
        description="Rates [r_x, r_y, r_z] at full strength (1/h)."
    )
    angle_deg: float = Field(default=0.0, description="Growth orientation about z (degrees).")

    @model_validator(mode="after")
    def _check(self) -> "RingGrowth":
        if self.outer_radius_um <= self.inner_radius_um:
            raise scenario_error(
                "outer_radius_um",
                f"must be > inner_radius_um ({self.outer_radius_um:g} <= {self.inner_radius_um:g})",
            )
        return self


class CloneGrowth(_WindowedGrowth):
    """``[[growth]]`` with ``type = "clone"``: a mutant clone growing ``multiplier`` times faster.

    The clone is the set of selected elements whose reference centre lies within radius_um of
    the centre (chosen once at the start, like TissueFolding's "induce mutant clones"). During
    its window every other growth source's rates in those elements are multiplied.
    """

    kind_tag: ClassVar[str] = "clone"

    type: Literal["clone"] = Field(description="Growth source kind.")
    centre_um: Annotated[tuple[float, float] | None, BeforeValidator(_as_tuple)] = Field(
        default=None, description="Clone centre [x, y] on the reference mesh (µm); or centre_rel."
    )
    centre_rel: Annotated[tuple[float, float] | None, BeforeValidator(_as_tuple)] = Field(
        default=None, description="Clone centre relative to the reference xy bounding box ([0, 1] each)."
    )
    radius_um: float = Field(gt=0.0, description="Clone radius (µm); Fig. S6C: about 2 (4 µm across).")
    multiplier: float = Field(ge=0.0, description="Growth-rate factor in the clone (3.0 = 300 %).")

    @model_validator(mode="after")
    def _check(self) -> "CloneGrowth":
        if (self.centre_um is None) == (self.centre_rel is None):
            raise scenario_error("centre_um", "give exactly one of centre_um and centre_rel")
        return self


def _growth_kind(value: Any) -> str | None:
    if isinstance(value, dict):
        kind = value.get("type")
        return kind if isinstance(kind, str) else None
    return getattr(value, "kind_tag", None)


# A discriminated union on ``type`` so grid maps and clones join as further members.
GrowthSource = Annotated[
    Union[
        Annotated[UniformGrowth, Tag("uniform")],
        Annotated[GridGrowth, Tag("grid")],
        Annotated[RingGrowth, Tag("ring")],
        Annotated[CloneGrowth, Tag("clone")],
    ],
    Discriminator(_growth_kind, custom_error_type="growth_type", custom_error_message="unknown growth type"),
]
GROWTH_TYPES: tuple[str, ...] = ("uniform", "grid", "ring", "clone")
