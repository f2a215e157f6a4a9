"""The whole scenario: the sections of one TOML file and the checks that span sections
(names that selectors refer to, a material for every element, symmetry needs a half mesh)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

from pydantic import BeforeValidator, Field, model_validator

from morphofold.config.schema.base import PLACEMENTS, _as_tuple, _Model, scenario_error
from morphofold.config.schema.boundary import Boundary, Drag
from morphofold.config.schema.contact import ContactSection
from morphofold.config.schema.fit import FitSettings
from morphofold.config.schema.growth import GrowthSource
from morphofold.config.schema.materials import (
    _DEFAULT_MATERIALS,
    APICAL_ACTIN_LAYER,
    BASAL_ECM_LAYER,
    LATERAL_ECM_LAYER,
    ActinSettings,
    ECMSettings,
    ForceRelaxation,
    MaterialRule,
    StiffnessSettings,
)
from morphofold.config.schema.mesh import MeshSpec, OutlineMesh, ScenarioInfo, _MeshBase
from morphofold.config.schema.run import AnalysisSettings, OutputSettings, SolverSettings, TimeSettings
from morphofold.config.schema.tissuefolding_compat import TissueFoldingCompat
from morphofold.datadir import resolve_data_path


class Scenario(_Model):
    """A whole scenario: the sections of one TOML file, defaults filled in."""

    scenario: ScenarioInfo = Field(description="Name, description, data directory.")
    mesh: MeshSpec = Field(description="The tissue mesh: generated from an outline, or read from a file.")
    materials: Annotated[tuple[MaterialRule, ...], BeforeValidator(_as_tuple)] = Field(
        default=_DEFAULT_MATERIALS,
        description=(
            "Material rules, applied in order; later ones override earlier ones. With a "
            "[stiffness] pattern they follow its rules and default to none."
        ),
        json_schema_extra={"rule": "every layer × compartment × placement gets a material"},
    )
    drag: Drag = Field(default=Drag(), description="External viscous drag.")
    growth: Annotated[tuple[GrowthSource, ...], BeforeValidator(_as_tuple)] = Field(
        default=(), description="Growth sources (type = 'uniform', 'grid', 'ring' or 'clone')."
    )
    time: TimeSettings = Field(default=TimeSettings(), description="Time span and step.")
    boundary: Boundary = Field(default=Boundary(), description="Boundary conditions.")
    solver: SolverSettings = Field(default=SolverSettings(), description="Solver settings.")
    output: OutputSettings = Field(default=OutputSettings(), description="Outputs.")
    analysis: AnalysisSettings = Field(default=AnalysisSettings(), description="Fold detection.")
    ecm: ECMSettings = Field(default=ECMSettings(enabled=False), description="Explicit basement membrane (omitted: none).")
    actin: ActinSettings = Field(default=ActinSettings(enabled=False), description="Explicit apical actin layer (omitted: none).")
    stiffness: StiffnessSettings = Field(
        default=StiffnessSettings(), description="Stiffness heterogeneity pattern and noise."
    )
    force_relaxation: Annotated[tuple[ForceRelaxation, ...], BeforeValidator(_as_tuple)] = Field(
        default=(), description="Force-relaxation events."
    )
    contact: ContactSection = Field(
        default=ContactSection(),
        description=(
            "Self-contact: [contact.packing], [contact.adhesion], [contact.collapse], each on when given "
            "(omitted: no contact)."
        ),
    )
    fit: FitSettings | None = Field(
        default=None, description="What `morphofold fit` fits (omitted: nothing); ignored by a run."
    )
    # --- tissuefolding_compat: the one field of schema/tissuefolding_compat.py
    tissuefolding_compat: TissueFoldingCompat = Field(
        default=TissueFoldingCompat(),
        description="TissueFolding's own rules beyond the specification (all off; set by the modelinput importer).",
    )
    # --- end tissuefolding_compat

    @model_validator(mode="before")
    @classmethod
    def _default_symmetry(cls, data: Any) -> Any:
        # symmetry_y_fixed follows the mesh unless given; decided on the raw input (frozen models).
        if not isinstance(data, dict):
            return data
        boundary = data.get("boundary", {})
        mesh = data.get("mesh")
        if not isinstance(boundary, dict) or "symmetry_y_fixed" in boundary:
            return data
        if isinstance(mesh, _MeshBase):
            half: Any = mesh.is_half
        elif isinstance(mesh, dict):
            half = mesh.get("half_domain" if "outline" in mesh else "symmetric_y", True)
        else:
            return data
        if isinstance(half, bool):
            data = {**data, "boundary": {**boundary, "symmetry_y_fixed": half}}
        return data

    @property
    def layer_names(self) -> tuple[str, ...]:
        """Layer names of the built mesh: the mesh's, plus the explicit ECM / actin layers."""
        names = list(self.mesh.layer_names)
        if self.ecm.enabled and BASAL_ECM_LAYER not in names:
            names.insert(0, BASAL_ECM_LAYER)
        if self.ecm.enabled and self.ecm.lateral and LATERAL_ECM_LAYER not in names:
            names.insert(names.index(BASAL_ECM_LAYER) + 1, LATERAL_ECM_LAYER)
        if self.actin.enabled and APICAL_ACTIN_LAYER not in names:
            names.append(APICAL_ACTIN_LAYER)
        return tuple(names)

    def material_rules(self) -> tuple[MaterialRule, ...]:
        """All material rules in the order they apply: the [stiffness] pattern, the
        [[materials]] (their defaults only without a pattern), then the explicit ECM and actin."""
        rules = [*self.stiffness.material_rules(), *self.materials]
        if self.ecm.enabled:
            ecm_layers = (BASAL_ECM_LAYER, LATERAL_ECM_LAYER) if self.ecm.lateral else (BASAL_ECM_LAYER,)
            rules.append(
                MaterialRule(
                    layers=ecm_layers, youngs_modulus_pa=self.ecm.youngs_modulus_pa, poisson_ratio=self.ecm.poisson_ratio
                )
            )
        if self.actin.enabled and self.actin.youngs_modulus_pa is not None:
            rules.append(
                MaterialRule(
                    layers=(APICAL_ACTIN_LAYER,),
                    youngs_modulus_pa=self.actin.youngs_modulus_pa,
                    poisson_ratio=self.actin.poisson_ratio,
                )
            )
        return tuple(rules)

    @model_validator(mode="before")
    @classmethod
    def _pattern_replaces_default_materials(cls, data: Any) -> Any:
        # With a [stiffness] pattern the default material rules would override it: they default
        # to none instead (decided on the raw input, so a dumped scenario reloads the same).
        if not isinstance(data, dict) or "materials" in data:
            return data
        stiffness = data.get("stiffness")
        pattern = stiffness.get("pattern") if isinstance(stiffness, dict) else getattr(stiffness, "pattern", None)
        return {**data, "materials": ()} if pattern is not None else data

    @model_validator(mode="after")
    def _check_references(self) -> Scenario:
        if not self.materials and self.stiffness.pattern is None:
            raise scenario_error("materials", "give at least one material rule (or a [stiffness] pattern)")
        layers = self.layer_names
        compartments = self.mesh.compartment_names

        def check(names: tuple[str, ...], known: tuple[str, ...], key: str, what: str) -> None:
            for j, n in enumerate(names):
                if n not in known:
                    raise scenario_error(
                        f"{key}[{j}]",
                        f"unknown {what} '{n}' (defined: {', '.join(known)})",
                    )

        for i, rule in enumerate(self.materials):
            check(rule.layers, layers, f"materials[{i}].layers", "layer")
            check(rule.compartments, compartments, f"materials[{i}].compartments", "compartment")
        for i, g in enumerate(self.growth):
            check(g.layers, layers, f"growth[{i}].layers", "layer")
            check(g.compartments, compartments, f"growth[{i}].compartments", "compartment")
        pinned = [(i, g.pin_times_s) for i, g in enumerate(self.growth) if getattr(g, "positions", None) == "pinned"]
        for i, times in pinned[1:]:
            if times != pinned[0][1]:
                raise scenario_error(
                    f"growth[{i}].pin_times_s",
                    f"every pinned grid map shares one set of pins: differs from growth[{pinned[0][0]}].pin_times_s",
                )
        for i, o in enumerate(self.drag.compartments):
            if o.name not in compartments:
                raise scenario_error(
                    f"drag.compartments[{i}].name",
                    f"unknown compartment '{o.name}' (defined: {', '.join(compartments)})",
                )

        placements = {
            BASAL_ECM_LAYER: ("basal",), LATERAL_ECM_LAYER: PLACEMENTS, APICAL_ACTIN_LAYER: ("apical",),
            **self.mesh.layer_placements(),
        }
        rules = self.material_rules()
        for layer in layers:
            for compartment in compartments:
                for placement in placements[layer]:
                    if not any(
                        r.matches(layer=layer, compartment=compartment, placement=placement)
                        for r in rules
                    ):
                        raise scenario_error(
                            "materials",
                            f"no rule gives a material to the {placement} elements of layer "
                            f"'{layer}' in compartment '{compartment}' (start with a rule "
                            "without selectors)",
                        )

        seen_relaxations: dict[float, int] = {}
        for i, r in enumerate(self.force_relaxation):
            if r.time_s in seen_relaxations:
                raise scenario_error(
                    f"force_relaxation[{i}].time_s",
                    f"force relaxation at {r.time_s:g} s named twice (also force_relaxation[{seen_relaxations[r.time_s]}])",
                )
            seen_relaxations[r.time_s] = i
            if not (self.time.start_s <= r.time_s < self.time.end_s):
                raise scenario_error(
                    f"force_relaxation[{i}].time_s",
                    f"{r.time_s:g} s is outside the run ({self.time.start_s:g} to {self.time.end_s:g} s): it would never happen",
                )

        if not self.mesh.is_half:
            flag = "mesh.half_domain" if isinstance(self.mesh, OutlineMesh) else "mesh.symmetric_y"
            if self.boundary.symmetry_y_fixed:
                raise scenario_error(
                    "boundary.symmetry_y_fixed", f"needs a half mesh ({flag} = true); this mesh is whole"
                )
            for i, f in enumerate(self.boundary.fixed_nodes):
                if f.region == "symmetry_line":
                    raise scenario_error(
                        f"boundary.fixed_nodes[{i}].region",
                        f"'symmetry_line' needs a half mesh ({flag} = true)",
                    )
        return self

    def data_path(self, value: str) -> Path:
        """Absolute path of a data-relative value of this scenario (e.g. ``self.mesh.file``)."""
        return resolve_data_path(value, self.scenario.data_dir)
