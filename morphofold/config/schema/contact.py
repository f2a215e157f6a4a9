"""``[contact]``: self-contact of the tissue surfaces, four effects each switched on by its own
table: ``[contact.packing]`` (eq. 24-26), ``[contact.adhesion]`` and ``[contact.collapse]``
(eq. 27-30), and ``[contact.barrier]`` (intersection-free contact, IPC). A table that is
absent is an effect that is off: a run then never searches for contact pairs nor builds a
contact model. ``packing = true`` is short for an empty
``[contact.packing]`` table (the paper's parameters), ``packing = false`` for none."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BeforeValidator, Field, model_validator

from morphofold.config.schema.base import _Model, scenario_error


def _switch(value: Any) -> Any:
    # `packing = true` -> a table of defaults; `packing = false` -> off (None)
    if value is True:
        return {}
    if value is False:
        return None
    return value


class PackingSettings(_Model):
    """``[contact.packing]``: hard-wall potential between apical (and between basal) surface
    nodes that share no element (spec section 2.6.1, eq. 24-26)."""

    threshold_fraction: float = Field(
        default=0.4, gt=0, le=2,
        description="Δpack as a fraction of the local average element side length (10 × 5 grid over the xy bounding box).",
    )
    saturation: float = Field(default=5.0, gt=0, description="Sigmoid saturation s_sat of eq. (25) (dimensionless).")
    midpoint_fraction: float = Field(
        default=0.6, gt=0, lt=1, description="Sigmoid mid-point d0 as a fraction of Δpack (spec: about 60 %)."
    )
    force_per_volume_pa_per_um: float = Field(
        default=1.0, gt=0,
        description=(
            "Packing force amplitude per µm³ of the pair's mean nodal volume (pN/µm³ = Pa/µm): "
            "the spec's ⟨mass⟩ ∝ volume."
        ),
    )


class AdhesionSettings(_Model):
    """``[contact.adhesion]``: surface nodes that come within the adhesion distance bind at their
    mid-point for good (spec section 2.6.2, eq. 27-30)."""

    threshold_fraction: float = Field(
        default=0.4, gt=0, le=2,
        description="Adhesion distance as a fraction of the local average element side length (as Δpack).",
    )


class CollapseSettings(_Model):
    """``[contact.collapse]``: the two nodes of an element edge that shrank below ``edge_fraction``
    of its reference length merge (spec section 2.6.3)."""

    edge_fraction: float = Field(
        default=0.1, gt=0, lt=1, description="Edge collapse threshold as a fraction of the reference edge length."
    )


class BarrierSettings(_Model):
    """``[contact.barrier]``: intersection-free contact of the whole boundary surface (apical,
    basal and lateral faces) by the Incremental Potential Contact barrier (Li et al. 2020, the
    IPC Toolkit): a barrier energy between surface primitives closer than the activation
    distance, and every Newton update cut to the collision-free step (continuous collision
    detection). On a half mesh the mirror half counts as tissue. Unlike packing, folds never
    pass through themselves (docs/contact.md)."""

    activation_distance_um: float | None = Field(
        default=None, gt=0,
        description=(
            "Activation distance d̂ (µm): surface primitives closer than this repel. "
            "Omitted: 0.1 × the mean edge length of the boundary surface at the reference."
        ),
    )
    stiffness: float | Literal["auto"] = Field(
        default="auto",
        description=(
            "Barrier stiffness κ (pN/µm³), or \"auto\": IPC's adaptive stiffness, starting at the nodal "
            "elastic stiffness E·h̄ / d̂² and doubled (up to 100×) while the surfaces keep closing below IPC's ε."
        ),
    )

    @model_validator(mode="after")
    def _positive_stiffness(self) -> "BarrierSettings":
        if self.stiffness != "auto" and not self.stiffness > 0:
            raise scenario_error("stiffness", f"stiffness must be \"auto\" or a number > 0 (got {self.stiffness!r})")
        return self


_MOVED_KEYS = {
    "packing_threshold_fraction": ("packing", "threshold_fraction"),
    "saturation": ("packing", "saturation"),
    "midpoint_fraction": ("packing", "midpoint_fraction"),
    "force_per_volume_pa_per_um": ("packing", "force_per_volume_pa_per_um"),
    "adhesion_threshold_fraction": ("adhesion", "threshold_fraction"),
    "collapse_fraction": ("collapse", "edge_fraction"),
}


class ContactSection(_Model):
    """``[contact]``: self-contact of the tissue surfaces (specification section 2.6). Each effect
    is on when its table is given (or its key is true), off otherwise."""

    packing: Annotated[PackingSettings | None, BeforeValidator(_switch)] = Field(
        default=None, description="Packing (eq. 24-26): the table [contact.packing], or true for its defaults. Omitted: off.",
    )
    adhesion: Annotated[AdhesionSettings | None, BeforeValidator(_switch)] = Field(
        default=None, description="Adhesion (eq. 27-30): the table [contact.adhesion], or true for its defaults. Omitted: off.",
    )
    collapse: Annotated[CollapseSettings | None, BeforeValidator(_switch)] = Field(
        default=None, description="Node collapse: the table [contact.collapse], or true for its defaults. Omitted: off.",
    )
    barrier: Annotated[BarrierSettings | None, BeforeValidator(_switch)] = Field(
        default=None,
        description=(
            "Intersection-free contact (IPC barrier): the table [contact.barrier], or true for its defaults. "
            "Omitted: off."
        ),
    )

    @model_validator(mode="before")
    @classmethod
    def _moved_keys(cls, data: Any) -> Any:
        # the flat keys of morphofold-scenario/8 moved into the effect tables: say where to
        if isinstance(data, dict):
            for old, (table, new) in _MOVED_KEYS.items():
                if old in data:
                    raise scenario_error(old, f"moved: write it as {new} in [contact.{table}] (the table switches {table} on)")
        return data

    # An effect is on when its table is there. (A copy made with model_copy(update=...) skips
    # validation and may hold False: that is off too.)
    @property
    def packing_on(self) -> bool:
        return isinstance(self.packing, PackingSettings)

    @property
    def adhesion_on(self) -> bool:
        return isinstance(self.adhesion, AdhesionSettings)

    @property
    def collapse_on(self) -> bool:
        return isinstance(self.collapse, CollapseSettings)

    @property
    def barrier_on(self) -> bool:
        return isinstance(self.barrier, BarrierSettings)

    @property
    def any(self) -> bool:
        return self.packing_on or self.adhesion_on or self.collapse_on or self.barrier_on
