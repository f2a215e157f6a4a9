"""Tissue structure and mechanics: ``[[materials]]``, ``[ecm]``, ``[actin]``, ``[stiffness]``
and ``[[force_relaxation]]``."""

from __future__ import annotations

from typing import ClassVar, Literal, get_args

from pydantic import Field, model_validator

from morphofold.config.schema.base import _Model, _PlacementSelector, _Selector, scenario_error

# ---------------------------------------------------------------------------------------------
# [[materials]]


class MaterialRule(_Model):
    """``[[materials]]``: a material for the elements matching all its selectors.

    Rules apply in order; a later matching rule overrides an earlier one. An empty selector
    matches everything.
    """

    layers: _Selector = Field(default=(), description="Layer names the rule applies to (empty: all).")
    compartments: _Selector = Field(default=(), description="Compartment names (empty: all).")
    placements: _PlacementSelector = Field(
        default=(), description="Element placements 'apical', 'basal', 'middle' (empty: all)."
    )
    youngs_modulus_pa: float = Field(gt=0, description="Young's modulus E (Pa).")
    poisson_ratio: float = Field(gt=-1, lt=0.5, description="Poisson ratio ν (dimensionless).")

    def matches(self, *, layer: str, compartment: str, placement: str) -> bool:
        """Whether an element with these attributes is selected by this rule."""
        return (
            (not self.layers or layer in self.layers)
            and (not self.compartments or compartment in self.compartments)
            and (not self.placements or placement in self.placements)
        )


_DEFAULT_MATERIALS = (
    MaterialRule(youngs_modulus_pa=25.0, poisson_ratio=0.29),
    MaterialRule(placements=("apical",), youngs_modulus_pa=100.0, poisson_ratio=0.29),
)


# ---------------------------------------------------------------------------------------------
# [ecm], [actin], [stiffness], [[force_relaxation]]: tissue structure and mechanics

# Layer names of the explicit layers (contract between branches; see morphofold.mesh.explicit_layers).
BASAL_ECM_LAYER, LATERAL_ECM_LAYER, APICAL_ACTIN_LAYER = "basal_ecm", "lateral_ecm", "apical_actin"
StiffnessPattern = Literal["uniform", "apical", "midline", "apical_basal"]
STIFFNESS_PATTERNS: tuple[str, ...] = get_args(StiffnessPattern)


class ECMSettings(_Model):
    """``[ecm]``: an explicit basement membrane (TissueFolding's ThereIsExplicitECM).

    The section switches it on. The basal-most element row becomes layer 'basal_ecm' and, with
    ``lateral``, the other elements with a node on the circumference become 'lateral_ecm'
    (geometry unchanged: the rows of the mesh are used as they are). Both get this material,
    after every ``[[materials]]`` rule, and remodel with the half-life when one is given
    (specification eq. 20-23).
    """

    time_keys: ClassVar[tuple[str, ...]] = ("remodelling_half_life",)

    enabled: bool = Field(
        default=True,
        description="Explicit ECM on (true when the section is given; a scenario without [ecm] has false).",
    )
    youngs_modulus_pa: float = Field(default=1600.0, gt=0, description="Young's modulus of the ECM (Pa).")
    poisson_ratio: float = Field(default=0.29, gt=-1, lt=0.5, description="Poisson ratio of the ECM.")
    lateral: bool = Field(
        default=True, description="Also wrap the circumference in ECM (layer 'lateral_ecm', TissueFolding's AddLateralECM)."
    )
    remodelling_half_life_s: float | None = Field(
        default=None,
        gt=0,
        description="Remodelling half-life t½ (s); or remodelling_half_life_h (h). Omitted: no remodelling.",
    )

    @model_validator(mode="after")
    def _check_effects(self) -> "ECMSettings":
        if not self.enabled and self.remodelling_half_life_s is not None:
            raise scenario_error("remodelling_half_life_s", "remodelling needs the ECM layer: enabled = false contradicts it")
        return self


class ActinSettings(_Model):
    """``[actin]``: an explicit apical actomyosin layer (TissueFolding's ThereIsExplicitActin).

    The section switches it on: the apical-most element row (outside the ECM) becomes layer
    'apical_actin'. Without ``youngs_modulus_pa`` it keeps what the material rules give its
    apical elements. (An imported TissueFolding modelinput leaves it out: its rows take the
    moduli by placement within the cell layer on the ECM, [tissuefolding_compat]
    placement_above_ecm; docs/verification.md, cases D and F.)
    """

    enabled: bool = Field(
        default=True,
        description="Explicit actin layer on (true when the section is given; a scenario without [actin] has false).",
    )
    youngs_modulus_pa: float | None = Field(
        default=None, gt=0, description="Young's modulus of the actin layer (Pa); omitted: from the material rules."
    )
    poisson_ratio: float = Field(
        default=0.29, gt=-1, lt=0.5, description="Poisson ratio of the actin layer (used with youngs_modulus_pa)."
    )

    @model_validator(mode="after")
    def _check_effects(self) -> "ActinSettings":
        if not self.enabled and self.youngs_modulus_pa is not None:
            raise scenario_error("youngs_modulus_pa", "an actin modulus needs the actin layer: enabled = false contradicts it")
        return self


class StiffnessSettings(_Model):
    """``[stiffness]``: stiffness heterogeneity through the thickness (Fig. S2, S4) and noise.

    ``pattern`` makes material rules by element placement (apical / middle / basal row, the
    data README's node rule), placed before the ``[[materials]]`` rules: 'uniform' gives every
    element ``youngs_modulus_pa``; 'apical' (apical surface stiffer than the cell body, Fig. S4A)
    gives the apical elements ``ratio`` × it; 'midline' (Fig. S2B, S4B) the middle elements;
    'apical_basal' (Fig. S2A, S4C) the apical and the basal elements. The explicit ECM and actin
    materials still come last.

    ``noise_percent`` p multiplies the Young's modulus of every element outside the ECM layers by
    1 + p/100 · u, with u uniform on [-1, 1] drawn per element by NumPy's default generator
    seeded with ``noise_seed`` (so the relative spread has standard deviation p/100/√3; the same
    seed gives the same moduli).
    """

    pattern: StiffnessPattern | None = Field(
        default=None, description="Heterogeneity pattern; omitted: the [[materials]] rules alone."
    )
    youngs_modulus_pa: float | None = Field(
        default=None, gt=0, description="Young's modulus of the rest of the tissue (Pa); needed with pattern.",
        json_schema_extra={"rule": "given with pattern"},
    )
    ratio: float = Field(default=1.0, gt=0, description="Modulus of the stiffer part over the rest (dimensionless).")
    poisson_ratio: float = Field(default=0.29, gt=-1, lt=0.5, description="Poisson ratio of the pattern's rules.")
    noise_percent: float = Field(
        default=0.0, ge=0, lt=100, description="Noise amplitude on Young's moduli (% of the value, uniform ±)."
    )
    noise_seed: int = Field(default=0, ge=0, description="Seed of the noise (same seed, same moduli).")

    @model_validator(mode="after")
    def _check_pattern(self) -> StiffnessSettings:
        if self.pattern is not None and self.youngs_modulus_pa is None:
            raise scenario_error("youngs_modulus_pa", f"needed with pattern = '{self.pattern}'")
        if self.pattern is None and self.youngs_modulus_pa is not None:
            raise scenario_error("pattern", "give a pattern with youngs_modulus_pa")
        return self

    def material_rules(self) -> tuple[MaterialRule, ...]:
        """The pattern's material rules (empty without a pattern)."""
        if self.pattern is None:
            return ()
        assert self.youngs_modulus_pa is not None
        stiff = {"uniform": (), "apical": ("apical",), "midline": ("middle",), "apical_basal": ("apical", "basal")}
        rules = [MaterialRule(youngs_modulus_pa=self.youngs_modulus_pa, poisson_ratio=self.poisson_ratio)]
        if stiff[self.pattern]:
            rules.append(
                MaterialRule(
                    placements=stiff[self.pattern],
                    youngs_modulus_pa=self.ratio * self.youngs_modulus_pa,
                    poisson_ratio=self.poisson_ratio,
                )
            )
        return tuple(rules)


class ForceRelaxation(_Model):
    """``[[force_relaxation]]``: at this time all accumulated elastic strain is absorbed into the
    reference (Fg ← Fe·Fg), leaving the tissue stress-free in its current shape (Fig. S6B)."""

    time_keys: ClassVar[tuple[str, ...]] = ("time",)

    time_s: float = Field(
        description="Time of the relaxation (s); or time_h (h). Applied at the first step starting at or after it."
    )
