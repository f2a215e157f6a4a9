"""Scenario -> mesh, problem and engine: the one place that reads the scenario schema.

Data flows one way: the scenario names what to build; the mesh, physics and solver modules
never see the scenario. Unknown layer or compartment names in selectors are caught here with
a one-line ScenarioError naming the key.
"""

from __future__ import annotations

import dataclasses
import os

import numpy as np

from morphofold.config.errors import ScenarioError
from morphofold.config.schema import FILE_MESH_LAYER, FileMesh, OutlineMesh, Scenario
from morphofold.config.schema.contact import ContactSection
from morphofold.constraints import standard_constraints
from morphofold.engine import Engine
from morphofold.growth import GridGrowth, GrowthPinning, RingGrowth, ScaledGrowth, UniformGrowth, clone_mask
from morphofold.growth.grid import normalised_volume_field, relative_z_mask
from morphofold.growth.gridmap import GrowthMap, GrowthMapError, read_growth_map, read_scalar_map
from morphofold.growth.rules import GrowthRules
from morphofold.mesh import build_outline_mesh
from morphofold.mesh.explicit_layers import APICAL_ACTIN, ECM_LAYERS, assign_explicit_layers
from morphofold.mesh.prism_mesh import ElementPlacement, NodeSurface, PrismMesh
from morphofold.mesh.tissuefolding import read_tissuefolding_mesh
from morphofold.problem import TissueProblem
from morphofold.simulation.realignment import TissueRealignment
from morphofold.simulation.remodelling import ECMRemodelling, ForceRelaxation

__all__ = [
    "build_mesh", "build_problem", "engine_for", "build_engine", "element_materials", "element_drag",
    "growth_sources", "growth_state_updaters", "state_updaters", "contact_settings", "growth_rules",
    "selector_mask", "region_mask",
]

_PLACEMENT_NAMES = {ElementPlacement.APICAL: "apical", ElementPlacement.BASAL: "basal", ElementPlacement.MIDDLE: "middle"}


def build_mesh(scenario: Scenario, *, data_dir: str | os.PathLike | None = None) -> PrismMesh:
    """The mesh the scenario describes (generated from an outline, or read from a file), with
    the explicit ECM / actin layers of [ecm] / [actin] (morphofold.mesh.explicit_layers)."""
    mesh = _build_plain_mesh(scenario, data_dir=data_dir)
    if not (scenario.ecm.enabled or scenario.actin.enabled):
        return mesh
    try:
        return assign_explicit_layers(
            mesh,
            basal_ecm=scenario.ecm.enabled,
            lateral_ecm=scenario.ecm.enabled and scenario.ecm.lateral,
            apical_actin=scenario.actin.enabled,
            placement_above_ecm=scenario.tissuefolding_compat.placement_above_ecm,
        )
    except ValueError as exc:
        raise ScenarioError(mesh.source, str(exc), key="ecm" if scenario.ecm.enabled else "actin") from None


def _build_plain_mesh(scenario: Scenario, *, data_dir: str | os.PathLike | None = None) -> PrismMesh:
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


def selector_mask(mesh: PrismMesh, source: str, key: str, layers=(), compartments=(), placements=()) -> np.ndarray:
    """(E,) the elements a rule selects by layer, compartment and placement names; an unknown
    name is a ScenarioError at ``key``."""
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
    # [stiffness] pattern rules, [[materials]], then the [ecm] / [actin] rules (Scenario.material_rules)
    for i, rule in enumerate(scenario.material_rules()):
        m = selector_mask(mesh, source, f"materials[{i}]", rule.layers, rule.compartments, rule.placements)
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
    noise = scenario.stiffness.noise_percent
    if noise > 0:
        # uniform ±noise % per element outside the ECM (distribution in StiffnessSettings' docstring)
        u = np.random.default_rng(scenario.stiffness.noise_seed).uniform(-1.0, 1.0, mesh.num_elements)
        noisy = ~np.isin(mesh.element_layer, [k for k, n in enumerate(mesh.layer_names) if n in ECM_LAYERS])
        E = np.where(noisy, E * (1.0 + noise / 100.0 * u), E)
    return E, nu


def element_drag(scenario: Scenario, mesh: PrismMesh, source: str = "scenario") -> tuple[np.ndarray, np.ndarray]:
    """(E,) apical and basal drag coefficients (Pa s/µm) with per-compartment overrides."""
    apical = np.full(mesh.num_elements, scenario.drag.apical_pa_s_per_um)
    basal = np.full(mesh.num_elements, scenario.drag.basal_pa_s_per_um)
    for i, o in enumerate(scenario.drag.compartments):
        m = selector_mask(mesh, source, f"drag.compartments[{i}].name", compartments=(o.name,))
        if o.apical_pa_s_per_um is not None:
            apical[m] = o.apical_pa_s_per_um
        if o.basal_pa_s_per_um is not None:
            basal[m] = o.basal_pa_s_per_um
    return apical, basal


def growth_sources(scenario: Scenario, mesh: PrismMesh, source: str = "scenario") -> list:
    """The scenario's growth sources in order; clones wrap every other source (growth.clone)."""
    out = []
    clones = []
    for i, g in enumerate(scenario.growth):
        mask = selector_mask(mesh, source, f"growth[{i}]", g.layers, g.compartments)
        name = f"growth[{i}]"
        if g.type == "uniform":
            out.append(UniformGrowth(tuple(g.rates_per_h), g.angle_deg, g.start_s, g.end_or_inf_s, mask, name=name))
        elif g.type in ("grid", "ring", "clone"):
            built = _extra_growth_source(scenario, mesh, source, i, g, mask)
            (clones if g.type == "clone" else out).append(built)
        else:  # pragma: no cover - the schema admits only known types
            raise ScenarioError(source, f"unsupported growth type {g.type!r}", key=f"growth[{i}].type")
    for clone_mask_, multiplier, start_s, end_s, name in clones:
        out = [ScaledGrowth(s, clone_mask_, multiplier, start_s, end_s, name=f"{name}({s.name})") for s in out]
    return out


_REGIONS = {  # [[boundary.fixed_nodes]] region -> node mask
    "apical": lambda m: m.node_surface == NodeSurface.APICAL,
    "basal": lambda m: m.node_surface == NodeSurface.BASAL,
    "circumference": lambda m: m.node_on_circumference,
    "apical_circumference": lambda m: m.node_on_circumference & (m.node_surface == NodeSurface.APICAL),
    "basal_circumference": lambda m: m.node_on_circumference & (m.node_surface == NodeSurface.BASAL),
    "symmetry_line": lambda m: m.node_on_symmetry_line,
}


def region_mask(mesh: PrismMesh, region: str) -> np.ndarray:
    """(N,) the nodes of a [[boundary.fixed_nodes]] region."""
    return _REGIONS[region](mesh)


def build_problem(scenario: Scenario, mesh: PrismMesh, source: str = "scenario") -> TissueProblem:
    """The engine-neutral problem of a scenario on its mesh (materials, drag, constraints, growth,
    state updaters, contact and the problem's parts); ``source`` names the scenario in errors."""
    E, nu = element_materials(scenario, mesh, source)
    apical, basal = element_drag(scenario, mesh, source)
    b = scenario.boundary
    constraints = standard_constraints(
        mesh,
        symmetry_y_fixed=b.symmetry_y_fixed and scenario.mesh.is_half,
        circumference_no_bending=b.circumference_no_bending,
    )
    for fixed in b.fixed_nodes:
        nodes = np.flatnonzero(region_mask(mesh, fixed.region))
        for axis in fixed.axes:
            k = "xyz".index(axis)
            constraints = constraints.fix(3 * nodes + k, mesh.positions_um[nodes, k])
    return TissueProblem.build(
        mesh,
        youngs_modulus_pa=E,
        poisson_ratio=nu,
        apical_viscosity_pa_s_per_um=apical,
        basal_viscosity_pa_s_per_um=basal,
        constraints=constraints,
        growth_sources=growth_sources(scenario, mesh, source),
        state_updaters=state_updaters(scenario, mesh),
        growth_rules=growth_rules(scenario, mesh),
        contact=contact_settings(scenario),
    )


def engine_for(scenario: Scenario, problem: TissueProblem) -> Engine:
    """The problem on the engine of ``[solver] engine``: ``BespokeEngine`` or ``FenicsxEngine``.
    The one place that imports an engine (each loads its libraries here only)."""
    solver = scenario.solver
    if solver.engine == "fenicsx":
        from morphofold.fenicsx.engine import FenicsxEngine  # DOLFINx, PETSc and MPI load here only

        return FenicsxEngine(problem, petsc_options=dict(solver.petsc_options),
                             linear_solver=solver.fenicsx_linear_solver, quadrature_degree=solver.quadrature_degree,
                             reduced_volumetric=solver.volumetric_integration == "reduced",
                             factorization_reuse=solver.factorization_reuse, first_iterate=solver.first_iterate)
    from morphofold.bespoke.engine import BespokeEngine  # JAX loads here only

    return BespokeEngine(problem, first_iterate=solver.first_iterate, factorization_reuse=solver.factorization_reuse)


def build_engine(scenario: Scenario, mesh: PrismMesh, source: str = "scenario") -> Engine:
    """The scenario's problem on its engine (``build_problem``, then ``engine_for``)."""
    return engine_for(scenario, build_problem(scenario, mesh, source))


def growth_rules(scenario: Scenario, mesh: PrismMesh) -> GrowthRules:
    """The growth rules of [tissuefolding_compat] (the specification's when the section is absent)."""
    compat = scenario.tissuefolding_compat
    no_z = None
    if not compat.actin_z_growth and APICAL_ACTIN in mesh.layer_names:
        no_z = mesh.element_layer == mesh.layer_names.index(APICAL_ACTIN)
    return GrowthRules(
        window_rule=compat.growth_window,
        rotation_correction_min_deg=compat.rotation_correction_min_deg,
        map_box_mirrored_y=compat.growth_map_box_mirrored_y and scenario.mesh.is_half,
        no_z_growth=no_z,
        frame_axis_nodes=_basal_axis_nodes(mesh) if compat.rotation_frame_basal_axis else None,
    )


def _basal_axis_nodes(mesh: PrismMesh) -> tuple[int, int]:
    """The basal nodes of least and greatest x of the mesh as read (TissueFolding's tissue axis)."""
    basal = np.flatnonzero(mesh.node_surface == NodeSurface.BASAL)
    x = mesh.positions_um[basal, 0]
    return int(basal[np.argmin(x)]), int(basal[np.argmax(x)])


def contact_settings(scenario: Scenario) -> ContactSection | None:
    """The scenario's [contact] section (spec section 2.6), or None when it names no contact
    effect (then no contact model is built)."""
    return scenario.contact if scenario.contact.any else None


def _extra_growth_source(scenario: Scenario, mesh: PrismMesh, source: str, i: int, g, mask: np.ndarray):
    """A grid / ring source, or a clone as (mask, multiplier, start_s, end_s, name)."""
    name = f"growth[{i}]"
    if g.type == "ring":
        return RingGrowth(tuple(g.centre_um), g.inner_radius_um, g.outer_radius_um, tuple(g.rates_per_h),
                          g.angle_deg, g.start_s, g.end_or_inf_s, mask, name=name)
    X = mesh.positions_um
    if g.type == "clone":
        centre = g.centre_um
        if centre is None:
            lo, hi = X[:, :2].min(axis=0), X[:, :2].max(axis=0)
            centre = lo + np.asarray(g.centre_rel) * (hi - lo)
        members = mask & clone_mask(X, mesh.elements, centre, g.radius_um)
        if not np.any(members):
            raise ScenarioError(source, f"the clone holds no element (no selected element centre within "
                                f"{g.radius_um:g} µm of {tuple(float(c) for c in centre)})", key=f"{name}.radius_um")
        return members, g.multiplier, g.start_s, g.end_or_inf_s, name
    try:
        if g.file is None:  # a constant map (2 x 2 grid points): the pattern is the control grid's
            growth_map = GrowthMap.constant(g.rates_per_h, g.angle_deg or 0.0, (2, 2))
        else:
            growth_map = read_growth_map(scenario.data_path(g.file))
        volume = None
        if g.volume_map is not None:
            volume = normalised_volume_field(read_scalar_map(scenario.data_path(g.volume_map)))
    except (GrowthMapError, OSError, ValueError) as exc:
        key = f"{name}.volume_map" if g.volume_map is not None and "volume" in str(exc).lower() else f"{name}.file"
        raise ScenarioError(source, str(exc), key=key) from None
    mask = mask & relative_z_mask(X, mesh.elements, g.z_range)
    return GridGrowth(growth_map, g.start_s, g.end_or_inf_s, mask, interpolation=g.interpolation,
                      pinned=g.positions == "pinned", scale=g.scale, isotropic=g.isotropic,
                      volume_field=volume, name=name,
                      control=None if g.control is None else np.asarray(g.control, float),
                      corner_quarter_turns=scenario.tissuefolding_compat.grid_corner_quarter_turns,
                      isotropic_corners=scenario.tissuefolding_compat.grid_isotropic_corners)


def growth_state_updaters(scenario: Scenario) -> list:
    """State updaters the growth sources need: the pinning of grid-map positions, if any map is pinned."""
    pinned = [g for g in scenario.growth if getattr(g, "positions", None) == "pinned"]
    return [GrowthPinning(tuple(pinned[0].pin_times_s))] if pinned else []


# The state updaters of the effects that have them; the effect registry
# (``morphofold.simulation.effects``) names each of them once, and its order is the order a
# step calls them in: the tissue's realignment, growth pinning, force relaxation events, then
# ECM remodelling (all before each step's solve).
def realignment_updaters(scenario: Scenario, mesh: PrismMesh) -> list:
    """TissueFolding's turn of the whole tissue back onto +x ([tissuefolding_compat] tissue_realignment)."""
    return [TissueRealignment(_basal_axis_nodes(mesh))]


def pinning_updaters(scenario: Scenario, mesh: PrismMesh) -> list:
    """The pinning of grid-map positions on the tissue."""
    return growth_state_updaters(scenario)


def force_relaxation_updaters(scenario: Scenario, mesh: PrismMesh) -> list:
    """The force relaxation events of [[force_relaxation]]."""
    return [ForceRelaxation(tuple(sorted(r.time_s for r in scenario.force_relaxation)))]


def remodelling_updaters(scenario: Scenario, mesh: PrismMesh) -> list:
    """The ECM's remodelling with its half-life (eq. 20-23)."""
    mask = np.isin(mesh.element_layer, [k for k, n in enumerate(mesh.layer_names) if n in ECM_LAYERS])
    return [ECMRemodelling(mask, scenario.ecm.remodelling_half_life_s,
                           strain_point=scenario.tissuefolding_compat.remodelling_strain_point)]


def state_updaters(scenario: Scenario, mesh: PrismMesh) -> list:
    """The state updaters of every effect the scenario names, in the effect registry's order."""
    from morphofold.simulation.effects import effects_registry

    return [updater for effect in effects_registry() if effect.updaters is not None and effect.named(scenario)
            for updater in effect.updaters(scenario, mesh)]
