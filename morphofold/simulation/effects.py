"""The effects a scenario switches on, and what each one costs (``morphofold validate``, the run
log and summary.json).

A scenario simulates mechanics (the grown neo-Hookean elasticity, eq. 4-13) and external drag
(eq. 14) always; every other effect runs only when its section names it, and a run builds,
assembles and calls only those (``morphofold.simulation.setup``):

=========================  ======================================  ============================
effect                     named by                                 what a run builds for it
=========================  ======================================  ============================
growth (one per source)    ``[[growth]]`` (uniform/grid/ring/clone) a growth source (eq. 15-19)
pinned growth positions    ``[[growth]] positions = "pinned"``      a state updater
explicit ECM               ``[ecm]``                                the ECM layers, their E, ν
ECM remodelling            ``[ecm] remodelling_half_life_h``        a state updater (eq. 20-23)
explicit actin             ``[actin]``                              the actin layer, its E, ν
stiffness pattern          ``[stiffness] pattern``                  material rules
stiffness noise            ``[stiffness] noise_percent > 0``        per-element moduli
force relaxation           ``[[force_relaxation]]``                 a state updater
packing                    ``[contact.packing]``                    pair search, forces (eq. 24-26)
adhesion                   ``[contact.adhesion]``                   bindings (eq. 27-30)
node collapse              ``[contact.collapse]``                   bindings (eq. 27-30)
IPC barrier                ``[contact.barrier]``                    barrier part, CCD step cut
symmetry line              a half mesh (``[boundary] symmetry_y_fixed``)  fixed DOFs
no-bending circumference   ``[boundary] circumference_no_bending``  master-slave DOFs
fixed nodes                ``[[boundary.fixed_nodes]]``             fixed DOFs
=========================  ======================================  ============================

The cost of an effect is what it touches: elements, surface nodes searched, node pairs, DOFs.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from morphofold.config.schema import Scenario
from morphofold.mesh.prism_mesh import NodeSurface, PrismMesh

__all__ = ["RunEffect", "scenario_effects", "effects_line"]


@dataclass(frozen=True)
class RunEffect:
    """One effect a run will simulate."""

    name: str  # e.g. "packing", "growth[0] grid", "ecm_remodelling"
    section: str  # where the scenario names it, e.g. "[contact.packing]"
    touches: int  # how many of ``unit`` it acts on
    unit: str  # "elements", "surface nodes searched each step", ...
    note: str = ""  # e.g. "t½ 8 h", "3 pairs within Δpack at the start"

    def describe(self) -> str:
        note = f"; {self.note}" if self.note else ""
        return f"{self.name} {self.section}: {self.touches} {self.unit}{note}"

    def as_dict(self) -> dict:
        return asdict(self)


def _layer_elements(mesh: PrismMesh, *names: str) -> int:
    codes = [k for k, n in enumerate(mesh.layer_names) if n in names]
    return int(np.isin(mesh.element_layer, codes).sum())


def scenario_effects(scenario: Scenario, mesh: PrismMesh, model=None) -> tuple[RunEffect, ...]:
    """The effects the scenario names, in the order a step meets them, with what each touches
    on ``mesh`` (the built mesh); ``model`` (the built engine) gives the constrained DOFs."""
    from morphofold.config.schema import APICAL_ACTIN_LAYER, BASAL_ECM_LAYER, LATERAL_ECM_LAYER
    from morphofold.simulation.setup import element_drag, selector_mask

    E = mesh.num_elements
    out = [RunEffect("mechanics", "(always)", E, "elements", "grown neo-Hookean, eq. 4-13")]
    apical, basal = element_drag(scenario, mesh)
    faces = int(((apical > 0) & mesh.element_has_exposed_apical_face).sum()
                + ((basal > 0) & mesh.element_has_exposed_basal_face).sum())
    out.append(RunEffect("drag", "[drag]", faces, "exposed apical/basal faces", "eq. 14"))
    for i, g in enumerate(scenario.growth):
        mask = selector_mask(mesh, "scenario", f"growth[{i}]", g.layers, g.compartments)
        out.append(RunEffect(f"growth[{i}] {g.type}", f"[[growth]] {i + 1}", int(mask.sum()), "elements selected",
                             f"{g.start_s / 3600:g}-{g.end_or_inf_s / 3600:g} h"))
    pinned = [g for g in scenario.growth if getattr(g, "positions", None) == "pinned"]
    if pinned:
        out.append(RunEffect("pinned_growth_positions", "[[growth]] positions = \"pinned\"", E, "elements",
                             "re-pinned at " + ", ".join(f"{t / 3600:g} h" for t in pinned[0].pin_times_s)
                             if pinned[0].pin_times_s else "pinned at the first step"))
    if scenario.ecm.enabled:
        layers = (BASAL_ECM_LAYER, LATERAL_ECM_LAYER) if scenario.ecm.lateral else (BASAL_ECM_LAYER,)
        n_ecm = _layer_elements(mesh, *layers)
        out.append(RunEffect("ecm", "[ecm]", n_ecm, "elements", f"E {scenario.ecm.youngs_modulus_pa:g} Pa"))
        if scenario.ecm.remodelling_half_life_s is not None:
            out.append(RunEffect("ecm_remodelling", "[ecm] remodelling_half_life", n_ecm, "elements",
                                 f"t½ {scenario.ecm.remodelling_half_life_s / 3600:g} h, eq. 20-23"))
    if scenario.actin.enabled:
        out.append(RunEffect("actin", "[actin]", _layer_elements(mesh, APICAL_ACTIN_LAYER), "elements"))
    st = scenario.stiffness
    if st.pattern is not None:
        out.append(RunEffect("stiffness_pattern", "[stiffness] pattern", E, "elements", f"'{st.pattern}', ratio {st.ratio:g}"))
    if st.noise_percent > 0:
        from morphofold.mesh.explicit_layers import ECM_LAYERS

        out.append(RunEffect("stiffness_noise", "[stiffness] noise_percent", E - _layer_elements(mesh, *ECM_LAYERS),
                             "elements", f"±{st.noise_percent:g} %, seed {st.noise_seed}"))
    if scenario.force_relaxation:
        out.append(RunEffect("force_relaxation", "[[force_relaxation]]", E, "elements",
                             "at " + ", ".join(f"{r.time_s / 3600:g} h" for r in scenario.force_relaxation)))
    c = scenario.contact
    surface = int(np.isin(mesh.node_surface, [NodeSurface.APICAL, NodeSurface.BASAL]).sum())
    if c.packing_on:
        out.append(RunEffect("packing", "[contact.packing]", surface, "surface nodes searched each sub-step",
                             _pairs_at_start(scenario, mesh, model)))
    if c.adhesion_on:
        out.append(RunEffect("adhesion", "[contact.adhesion]", surface, "surface nodes searched each step"))
    if c.collapse_on:
        from morphofold.contact.binding import element_edges

        out.append(RunEffect("collapse", "[contact.collapse]", int(element_edges(mesh.elements).shape[0]),
                             "element edges checked each step"))
    if c.barrier_on:
        from morphofold.contact.surface import boundary_triangles

        out.append(RunEffect("barrier", "[contact.barrier]", int(boundary_triangles(mesh.elements).shape[0]),
                             "boundary triangles (each iterate: active set, CCD)"))
    b = scenario.boundary
    if b.symmetry_y_fixed and scenario.mesh.is_half:
        out.append(RunEffect("symmetry_line", "[boundary] symmetry_y_fixed (half mesh)",
                             int(mesh.node_on_symmetry_line.sum()), "nodes with y fixed"))
    if b.circumference_no_bending:
        bound = 0
        if model is not None:
            bound = int(model.reduced.slave_dofs.size)
        out.append(RunEffect("circumference_no_bending", "[boundary] circumference_no_bending",
                             int(mesh.node_on_circumference.sum()), "circumference nodes",
                             f"{bound} DOFs bound to their column's basal node" if model is not None else ""))
    for i, f in enumerate(b.fixed_nodes):
        from morphofold.simulation.setup import region_mask

        out.append(RunEffect(f"fixed_nodes[{i}]", "[[boundary.fixed_nodes]]", int(region_mask(mesh, f.region).sum()),
                             "nodes", f"{f.region}: {''.join(f.axes)} fixed"))
    return tuple(out)


def _pairs_at_start(scenario: Scenario, mesh: PrismMesh, model) -> str:
    """How many packing pairs lie within Δpack on the undeformed mesh (usually none)."""
    contact = getattr(model, "contact", None)
    if contact is None:
        return ""
    terms = contact.packing_terms(mesh.positions_um, np.tile(np.eye(3), (mesh.num_elements, 1, 1)),
                                  np.zeros((0, 2), np.int64))
    return f"{0 if terms is None else terms.num_pairs} node pairs within Δpack at the start, eq. 24-26"


def effects_line(effects: tuple[RunEffect, ...]) -> str:
    """One log line: 'effects: mechanics (5440 elements), drag (...), ...'."""
    return "effects: " + ", ".join(f"{e.name} ({e.touches} {e.unit.split(' ')[0] if e.unit else ''})".replace(" )", ")")
                                   for e in effects)
