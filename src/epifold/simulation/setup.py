"""Scenario -> mesh and tissue model: the one place that reads the scenario schema.

Data flows one way: the scenario names what to build; the mesh, physics and solver modules
never see the scenario. Unknown layer or compartment names in selectors are caught here with
a one-line ScenarioError naming the key.
"""

from __future__ import annotations

import dataclasses
import os

import numpy as np

from epifold.config.errors import ScenarioError
from epifold.config.schema import FILE_MESH_LAYER, FileMesh, OutlineMesh, Scenario
from epifold.growth import UniformGrowth
from epifold.mesh import build_outline_mesh
from epifold.mesh.prism_mesh import ElementPlacement, NodeSurface, PrismMesh
from epifold.mesh.tissuefolding import read_tissuefolding_mesh
from epifold.simulation.model import TissueModel, standard_constraints

__all__ = ["build_mesh", "build_model", "element_materials", "element_drag", "growth_sources", "contact_settings"]

_PLACEMENT_NAMES = {ElementPlacement.APICAL: "apical", ElementPlacement.BASAL: "basal", ElementPlacement.MIDDLE: "middle"}


def build_mesh(scenario: Scenario, *, data_dir: str | os.PathLike | None = None) -> PrismMesh:
    """The mesh the scenario describes (generated from an outline, or read from a file)."""
    spec = scenario.mesh
    data_dir = data_dir or scenario.scenario.data_dir
    compartments = [(c.name, c.x_rel_max) for c in spec.compartments]
    if isinstance(spec, OutlineMesh):
        return build_outline_mesh(
            spec.outline,
            length_x_um=spec.length_x_um,
            width_y_um=spec.width_y_um,
            target_side_um=spec.target_side_um,
            layers=[(layer.name, layer.thickness_um, layer.rows) for layer in spec.layers],
            half_domain=spec.half_domain,
            compartments=compartments,
            data_dir=data_dir,
        )
    assert isinstance(spec, FileMesh)
    mesh = read_tissuefolding_mesh(
        spec.file, symmetric_y=spec.symmetric_y, compartments=compartments, data_dir=data_dir,
        on_reference_mismatch=spec.on_reference_mismatch,
    )
    # A .mesh file has no layers: its elements form one layer; TissueFolding's apical / basal /
    # mid properties are selected by element placement instead.
    return dataclasses.replace(
        mesh, element_layer=np.zeros(mesh.num_elements, dtype=np.int64), layer_names=(FILE_MESH_LAYER,)
    )


def _selector_mask(mesh: PrismMesh, source: str, key: str, layers=(), compartments=(), placements=()) -> np.ndarray:
    mask = np.ones(mesh.num_elements, dtype=bool)
    try:
        if layers:
            mask &= mesh.layer_mask(*layers)
        if compartments:
            mask &= mesh.compartment_mask(*compartments)
    except KeyError as exc:
        raise ScenarioError(source, str(exc.args[0]), key=key) from None
    if placements:
        codes = [code for code, name in _PLACEMENT_NAMES.items() if name in placements]
        mask &= np.isin(mesh.element_placement, codes)
    return mask


def element_materials(scenario: Scenario, mesh: PrismMesh, source: str = "scenario") -> tuple[np.ndarray, np.ndarray]:
    """(E,) Young's modulus (Pa) and Poisson ratio from the ordered material rules."""
    E = np.full(mesh.num_elements, np.nan)
    nu = np.full(mesh.num_elements, np.nan)
    for i, rule in enumerate(scenario.materials):
        m = _selector_mask(mesh, source, f"materials[{i}]", rule.layers, rule.compartments, rule.placements)
        E[m] = rule.youngs_modulus_pa
        nu[m] = rule.poisson_ratio
    missing = np.isnan(E)
    if np.any(missing):
        layers = sorted({mesh.layer_names[k] for k in mesh.element_layer[missing]})
        raise ScenarioError(
            source,
            f"{int(missing.sum())} element(s) match no material rule (layers: "
            f"{', '.join(layers)}); add a rule without selectors first as the default",
            key="materials",
        )
    return E, nu


def element_drag(scenario: Scenario, mesh: PrismMesh, source: str = "scenario") -> tuple[np.ndarray, np.ndarray]:
    """(E,) apical and basal drag coefficients (Pa s/µm) with per-compartment overrides."""
    apical = np.full(mesh.num_elements, scenario.drag.apical_pa_s_per_um)
    basal = np.full(mesh.num_elements, scenario.drag.basal_pa_s_per_um)
    for i, o in enumerate(scenario.drag.compartments):
        m = _selector_mask(mesh, source, f"drag.compartments[{i}].name", compartments=(o.name,))
        if o.apical_pa_s_per_um is not None:
            apical[m] = o.apical_pa_s_per_um
        if o.basal_pa_s_per_um is not None:
            basal[m] = o.basal_pa_s_per_um
    return apical, basal


def growth_sources(scenario: Scenario, mesh: PrismMesh, source: str = "scenario") -> list:
    out = []
    for i, g in enumerate(scenario.growth):
        mask = _selector_mask(mesh, source, f"growth[{i}]", g.layers, g.compartments)
        if g.type == "uniform":
            out.append(UniformGrowth(tuple(g.rates_per_h), g.angle_deg, g.start_s, g.end_or_inf_s, mask, name=f"growth[{i}]"))
        else:  # pragma: no cover - the schema admits only known types
            raise ScenarioError(source, f"unsupported growth type {g.type!r}", key=f"growth[{i}].type")
    return out


_REGIONS = {
    "apical": lambda m: m.node_surface == NodeSurface.APICAL,
    "basal": lambda m: m.node_surface == NodeSurface.BASAL,
    "circumference": lambda m: m.node_on_circumference,
    "apical_circumference": lambda m: m.node_on_circumference & (m.node_surface == NodeSurface.APICAL),
    "basal_circumference": lambda m: m.node_on_circumference & (m.node_surface == NodeSurface.BASAL),
    "symmetry_line": lambda m: m.node_on_symmetry_line,
}


def build_model(scenario: Scenario, mesh: PrismMesh, source: str = "scenario") -> TissueModel:
    """The tissue model of a scenario on its mesh; ``source`` names the scenario in errors."""
    E, nu = element_materials(scenario, mesh, source)
    apical, basal = element_drag(scenario, mesh, source)
    b = scenario.boundary
    constraints = standard_constraints(
        mesh,
        symmetry_y_fixed=b.symmetry_y_fixed and scenario.mesh.is_half,
        circumference_no_bending=b.circumference_no_bending,
    )
    for fixed in b.fixed_nodes:
        nodes = np.flatnonzero(_REGIONS[fixed.region](mesh))
        for axis in fixed.axes:
            k = "xyz".index(axis)
            constraints = constraints.fix(3 * nodes + k, mesh.positions_um[nodes, k])
    return TissueModel(
        mesh,
        youngs_modulus_pa=E,
        poisson_ratio=nu,
        apical_viscosity_pa_s_per_um=apical,
        basal_viscosity_pa_s_per_um=basal,
        constraints=constraints,
        growth_sources=growth_sources(scenario, mesh, source),
        contact=contact_settings(scenario),
    )


def contact_settings(scenario: Scenario):
    """ContactSettings of the scenario's [contact] section (spec section 2.6)."""
    from epifold.contact.model import ContactSettings

    c = scenario.contact
    return ContactSettings(
        packing=c.packing, packing_threshold_fraction=c.packing_threshold_fraction, saturation=c.saturation,
        midpoint_fraction=c.midpoint_fraction, force_per_volume_pa_per_um=c.force_per_volume_pa_per_um,
        adhesion=c.adhesion, adhesion_threshold_fraction=c.adhesion_threshold_fraction,
        collapse=c.collapse, collapse_fraction=c.collapse_fraction,
    )
