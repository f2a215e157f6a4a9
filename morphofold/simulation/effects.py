"""The effects a scenario switches on, and what each one costs (``morphofold validate``, the run
log and summary.json).

A scenario simulates mechanics (the grown neo-Hookean elasticity, eq. 4-13) and external drag
(eq. 14) always; every other effect runs only when its section names it, and a run builds,
assembles and calls only those (``morphofold.simulation.setup``):

=========================  ======================================  ============================
effect                     named by                                 what a run builds for it
=========================  ======================================  ============================
tissue realignment         ``[tissuefolding_compat]``               a state updater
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
symmetry line              a half mesh (``[boundary] symmetry_y_fixed``)  fixed DOFs
no-bending circumference   ``[boundary] circumference_no_bending``  master-slave DOFs
fixed nodes                ``[[boundary.fixed_nodes]]``             fixed DOFs
=========================  ======================================  ============================

The cost of an effect is what it touches: elements, surface nodes searched, node pairs, DOFs.

The table is ``effects_registry()``: one ``Effect`` per line, whether a scenario names it, what
it touches and, for the effects that act between steps, the state updaters a run builds for it
(``morphofold.simulation.setup.state_updaters`` reads them from here, in this order). The
contact effects that are parts of the problem (packing, ...) come from
``morphofold.contact.terms.CONTACT_PARTS``, the registry the problem builds its contact parts
from, so a new part is one line there and shows up here by itself.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from morphofold.config.schema import Scenario
from morphofold.mesh.prism_mesh import NodeSurface, PrismMesh

__all__ = ["RunEffect", "Effect", "effects_registry", "scenario_effects", "effects_line"]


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


def _mechanics(scenario: Scenario, mesh: PrismMesh, model) -> list[RunEffect]:
    return [RunEffect("mechanics", "(always)", mesh.num_elements, "elements", "grown neo-Hookean, eq. 4-13")]


def _drag(scenario: Scenario, mesh: PrismMesh, model) -> list[RunEffect]:
    from morphofold.simulation.setup import element_drag

    apical, basal = element_drag(scenario, mesh)
    faces = int(((apical > 0) & mesh.element_has_exposed_apical_face).sum()
                + ((basal > 0) & mesh.element_has_exposed_basal_face).sum())
    return [RunEffect("drag", "[drag]", faces, "exposed apical/basal faces", "eq. 14")]


def _growth(scenario: Scenario, mesh: PrismMesh, model) -> list[RunEffect]:
    from morphofold.simulation.setup import selector_mask

    out = []
    for i, g in enumerate(scenario.growth):
        mask = selector_mask(mesh, "scenario", f"growth[{i}]", g.layers, g.compartments)
        out.append(RunEffect(f"growth[{i}] {g.type}", f"[[growth]] {i + 1}", int(mask.sum()), "elements selected",
                             f"{g.start_s / 3600:g}-{g.end_or_inf_s / 3600:g} h"))
    return out


def _pinned_growth(scenario: Scenario) -> list:
    return [g for g in scenario.growth if getattr(g, "positions", None) == "pinned"]


def _pinned_growth_positions(scenario: Scenario, mesh: PrismMesh, model) -> list[RunEffect]:
    pinned = _pinned_growth(scenario)
    return [RunEffect("pinned_growth_positions", "[[growth]] positions = \"pinned\"", mesh.num_elements, "elements",
                      "re-pinned at " + ", ".join(f"{t / 3600:g} h" for t in pinned[0].pin_times_s)
                      if pinned[0].pin_times_s else "pinned at the first step")]


def _ecm(scenario: Scenario, mesh: PrismMesh, model) -> list[RunEffect]:
    from morphofold.config.schema import BASAL_ECM_LAYER, LATERAL_ECM_LAYER

    layers = (BASAL_ECM_LAYER, LATERAL_ECM_LAYER) if scenario.ecm.lateral else (BASAL_ECM_LAYER,)
    n_ecm = _layer_elements(mesh, *layers)
    return [RunEffect("ecm", "[ecm]", n_ecm, "elements", f"E {scenario.ecm.youngs_modulus_pa:g} Pa")]


def _ecm_remodelling(scenario: Scenario, mesh: PrismMesh, model) -> list[RunEffect]:
    from morphofold.mesh.explicit_layers import ECM_LAYERS

    return [RunEffect("ecm_remodelling", "[ecm] remodelling_half_life", _layer_elements(mesh, *ECM_LAYERS), "elements",
                      f"t½ {scenario.ecm.remodelling_half_life_s / 3600:g} h, eq. 20-23")]


def _tissue_realignment(scenario: Scenario, mesh: PrismMesh, model) -> list[RunEffect]:
    return [RunEffect("tissue_realignment", "[tissuefolding_compat] tissue_realignment", mesh.num_nodes, "nodes",
                      "the tissue turned back onto +x before each step")]


def _actin(scenario: Scenario, mesh: PrismMesh, model) -> list[RunEffect]:
    from morphofold.config.schema import APICAL_ACTIN_LAYER

    return [RunEffect("actin", "[actin]", _layer_elements(mesh, APICAL_ACTIN_LAYER), "elements")]


def _stiffness_pattern(scenario: Scenario, mesh: PrismMesh, model) -> list[RunEffect]:
    st = scenario.stiffness
    return [RunEffect("stiffness_pattern", "[stiffness] pattern", mesh.num_elements, "elements",
                      f"'{st.pattern}', ratio {st.ratio:g}")]


def _stiffness_noise(scenario: Scenario, mesh: PrismMesh, model) -> list[RunEffect]:
    from morphofold.mesh.explicit_layers import ECM_LAYERS

    st = scenario.stiffness
    return [RunEffect("stiffness_noise", "[stiffness] noise_percent", mesh.num_elements - _layer_elements(mesh, *ECM_LAYERS),
                      "elements", f"±{st.noise_percent:g} %, seed {st.noise_seed}")]


def _force_relaxation(scenario: Scenario, mesh: PrismMesh, model) -> list[RunEffect]:
    return [RunEffect("force_relaxation", "[[force_relaxation]]", mesh.num_elements, "elements",
                      "at " + ", ".join(f"{r.time_s / 3600:g} h" for r in scenario.force_relaxation))]


def _contact_part(part) -> "Effect":
    """The registry line of a contact part (``morphofold.contact.terms.CONTACT_PARTS``)."""

    def describe(scenario: Scenario, mesh: PrismMesh, model) -> list[RunEffect]:
        contact = getattr(model, "contact", None)
        note = part.note(contact) if contact is not None else ""
        return [RunEffect(part.table, f"[contact.{part.table}]", part.touches(mesh), part.unit, note)]

    return Effect(part.table, lambda scenario: part.is_on(scenario.contact), describe)


def _surface_nodes(mesh: PrismMesh) -> int:
    return int(np.isin(mesh.node_surface, [NodeSurface.APICAL, NodeSurface.BASAL]).sum())


def _adhesion(scenario: Scenario, mesh: PrismMesh, model) -> list[RunEffect]:
    return [RunEffect("adhesion", "[contact.adhesion]", _surface_nodes(mesh), "surface nodes searched each step")]


def _collapse(scenario: Scenario, mesh: PrismMesh, model) -> list[RunEffect]:
    from morphofold.contact.binding import element_edges

    return [RunEffect("collapse", "[contact.collapse]", int(element_edges(mesh.elements).shape[0]),
                      "element edges checked each step")]


def _symmetry_line(scenario: Scenario, mesh: PrismMesh, model) -> list[RunEffect]:
    return [RunEffect("symmetry_line", "[boundary] symmetry_y_fixed (half mesh)",
                      int(mesh.node_on_symmetry_line.sum()), "nodes with y fixed")]


def _no_bending(scenario: Scenario, mesh: PrismMesh, model) -> list[RunEffect]:
    bound = int(model.reduced.slave_dofs.size) if model is not None else 0
    return [RunEffect("circumference_no_bending", "[boundary] circumference_no_bending",
                      int(mesh.node_on_circumference.sum()), "circumference nodes",
                      f"{bound} DOFs bound to their column's basal node" if model is not None else "")]


def _fixed_nodes(scenario: Scenario, mesh: PrismMesh, model) -> list[RunEffect]:
    from morphofold.simulation.setup import region_mask

    return [RunEffect(f"fixed_nodes[{i}]", "[[boundary.fixed_nodes]]", int(region_mask(mesh, f.region).sum()),
                      "nodes", f"{f.region}: {''.join(f.axes)} fixed")
            for i, f in enumerate(scenario.boundary.fixed_nodes)]


@dataclass(frozen=True)
class Effect:
    """One line of the registry: an effect, whether a scenario names it, and what it touches."""

    name: str
    named: Callable[[Scenario], bool]  # whether the scenario switches it on
    describe: Callable[[Scenario, PrismMesh, Any], list[RunEffect]]  # (scenario, built mesh, engine or None)
    #: the state updaters a run builds for it, (scenario, mesh) -> list; a run calls them around
    #: every nominal step in registry order (``morphofold.simulation.setup.state_updaters``)
    updaters: Callable[[Scenario, PrismMesh], list] | None = None


def _always(scenario: Scenario) -> bool:
    return True


def _registry() -> tuple[Effect, ...]:
    from morphofold.contact.terms import CONTACT_PARTS
    from morphofold.simulation import setup

    return (
        Effect("mechanics", _always, _mechanics),
        Effect("drag", _always, _drag),
        Effect("tissue_realignment", lambda s: s.tissuefolding_compat.tissue_realignment, _tissue_realignment,
               setup.realignment_updaters),
        Effect("growth", lambda s: bool(s.growth), _growth),
        Effect("pinned_growth_positions", lambda s: bool(_pinned_growth(s)), _pinned_growth_positions,
               setup.pinning_updaters),
        Effect("ecm", lambda s: s.ecm.enabled, _ecm),
        Effect("actin", lambda s: s.actin.enabled, _actin),
        Effect("stiffness_pattern", lambda s: s.stiffness.pattern is not None, _stiffness_pattern),
        Effect("stiffness_noise", lambda s: s.stiffness.noise_percent > 0, _stiffness_noise),
        Effect("force_relaxation", lambda s: bool(s.force_relaxation), _force_relaxation,
               setup.force_relaxation_updaters),
        Effect("ecm_remodelling", lambda s: s.ecm.enabled and s.ecm.remodelling_half_life_s is not None,
               _ecm_remodelling, setup.remodelling_updaters),
        *(_contact_part(part) for part in CONTACT_PARTS),  # packing, ...: the problem's contact parts
        Effect("adhesion", lambda s: s.contact.adhesion_on, _adhesion),
        Effect("collapse", lambda s: s.contact.collapse_on, _collapse),
        Effect("symmetry_line", lambda s: s.boundary.symmetry_y_fixed and s.mesh.is_half, _symmetry_line),
        Effect("circumference_no_bending", lambda s: s.boundary.circumference_no_bending, _no_bending),
        Effect("fixed_nodes", lambda s: bool(s.boundary.fixed_nodes), _fixed_nodes),
    )


def effects_registry() -> tuple[Effect, ...]:
    """The registry, in the order a step meets the effects."""
    return _registry()


def scenario_effects(scenario: Scenario, mesh: PrismMesh, model=None) -> tuple[RunEffect, ...]:
    """The effects the scenario names, in the order a step meets them, with what each touches
    on ``mesh`` (the built mesh); ``model`` (the built engine) gives the constrained DOFs."""
    return tuple(e for effect in effects_registry() if effect.named(scenario)
                 for e in effect.describe(scenario, mesh, model))


def effects_line(effects: tuple[RunEffect, ...]) -> str:
    """One log line: 'effects: mechanics (5440 elements), drag (...), ...'."""
    return "effects: " + ", ".join(f"{e.name} ({e.touches} {e.unit.split(' ')[0] if e.unit else ''})".replace(" )", ")")
                                   for e in effects)
