"""``[contact]``: self-contact of the tissue surfaces (packing, adhesion, node collapse)."""

from __future__ import annotations

from pydantic import Field

from morphofold.config.schema.base import _Model


class ContactSection(_Model):
    """``[contact]``: self-contact of the tissue surfaces (specification section 2.6)."""

    packing: bool = Field(
        default=True,
        description="Packing hard-wall potential between apical (and between basal) nodes that share no element (eq. 24-26).",
    )
    packing_threshold_fraction: float = Field(
        default=0.4, gt=0, le=2,
        description="Δpack as a fraction of the local average element side length (10 × 5 grid over the xy bounding box).",
    )
    saturation: float = Field(default=5.0, gt=0, description="Sigmoid saturation s_sat of eq. (25) (dimensionless).")
    midpoint_fraction: float = Field(
        default=0.6, gt=0, lt=1, description="Sigmoid mid-point d0 as a fraction of Δpack (spec: about 60 %)."
    )
    force_per_volume_pa_per_um: float = Field(
        default=1.0, gt=0,
        description="Packing force amplitude per µm³ of the pair's mean nodal volume (pN/µm³ = Pa/µm): the spec's ⟨mass⟩ ∝ volume.",
    )
    adhesion: bool = Field(
        default=True,
        description="Surface nodes that come within the adhesion threshold bind at their mid-point (eq. 27-30).",
    )
    adhesion_threshold_fraction: float = Field(
        default=0.4, gt=0, le=2,
        description="Adhesion distance as a fraction of the local average element side length (as Δpack).",
    )
    collapse: bool = Field(
        default=True,
        description="Collapse the two nodes of an element edge that shrank below collapse_fraction of its reference length.",
    )
    collapse_fraction: float = Field(
        default=0.1, gt=0, lt=1, description="Edge collapse threshold as a fraction of the reference edge length."
    )
