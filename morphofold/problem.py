"""One engine-neutral description of the problem both engines solve (spec sections 2.1-2.8).

A ``TissueProblem`` holds everything that is constant during a run and is not an engine's own
discretisation: the mesh, the materials (E, ν per element), the drag viscosities, the
constraints, growth (``TissueGrowth``, eq. 15-19), the state updaters, the contact model and the
problem's parts (``morphofold.physics.terms``: drag, applied forces, packing, ...). The
simulation set-up builds it once (``morphofold.simulation.setup.build_problem``); each engine is
built from it and adds only its elasticity and its assembly:

    g(x) = g_elast(x; Fg) + sum_parts residual(x) = 0,     K = K_elast + sum_parts tangent(x)

``substep`` prepares the parts for one backward-Euler sub-step: the contact bindings of the
state become constraints (``constraints_with_bindings``), every part is prepared from the
``SubstepContext``, and the step's event counts are collected. ``ProblemEngine`` is the base of
both engines: the delegations to the problem that the time loop and the state updaters call.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from morphofold.constraints import DofConstraints, ReducedDofs, constraints_with_bindings, standard_constraints
from morphofold.growth.rules import GrowthRules
from morphofold.mesh.prism_mesh import PrismMesh
from morphofold.physics.drag import nodal_drag_coefficients
from morphofold.physics.elastic_constants import element_moduli
from morphofold.physics.prism import reference_quadrature
from morphofold.physics.terms import AppliedForcesTerm, DragTerm, PreparedTerm, SubstepContext, Term, term_limits_step
from morphofold.physics.tissue_growth import TissueGrowth

if TYPE_CHECKING:
    from morphofold.config.schema.contact import ContactSection
    from morphofold.contact.model import ContactModel
    from morphofold.state import StateUpdater

__all__ = ["TissueProblem", "PreparedSubstep", "ProblemEngine", "problem_of"]

_NO_BINDINGS = np.zeros((0, 2), np.int64)


@dataclass(frozen=True, eq=False)
class PreparedSubstep:
    """The parts of one sub-step, prepared from its context."""

    context: SubstepContext
    terms: tuple[PreparedTerm, ...]
    names: tuple[str, ...]  # the part of each prepared term
    counts: dict  # event counts of the sub-step (contact pairs, ...)

    def term(self, name: str) -> PreparedTerm | None:
        return self.terms[self.names.index(name)] if name in self.names else None

    @property
    def limits_step(self) -> bool:
        """Whether any part may shorten a Newton update (then ``max_step_fraction`` is asked)."""
        return any(term_limits_step(t) for t in self.terms)

    def max_step_fraction(self, positions_flat: np.ndarray, update_flat: np.ndarray) -> float:
        """The minimum over the parts of the admissible fraction of the update (1.0: the whole)."""
        alpha = 1.0
        for t in self.terms:
            if term_limits_step(t):
                alpha = min(alpha, float(t.max_step_fraction(positions_flat, update_flat)))
        return alpha


@dataclass(eq=False)
class TissueProblem:
    """Everything constant during a run that both engines share (``TissueProblem.build``)."""

    mesh: PrismMesh
    youngs_modulus_pa: np.ndarray  # (E,) Pa
    poisson_ratio: np.ndarray  # (E,)
    apical_viscosity: np.ndarray  # (E,) Pa s/µm on exposed apical triangles (eq. 14)
    basal_viscosity: np.ndarray  # (E,) Pa s/µm on exposed basal triangles
    constraints: DofConstraints
    growth: TissueGrowth
    state_updaters: tuple["StateUpdater", ...]
    terms: tuple[Term, ...]  # drag first, then applied forces, packing, ... (summed in this order)
    applied_forces_pn: np.ndarray | None = None  # (N, 3) pN
    contact: "ContactModel | None" = None
    reduced: ReducedDofs = field(init=False)

    def __post_init__(self):
        self.reduced = self.constraints.reduce()
        self._bound: tuple[bytes, ReducedDofs] | None = None
        self._quadrature: tuple[np.ndarray, np.ndarray] | None = None

    @classmethod
    def build(cls, mesh: PrismMesh, *, youngs_modulus_pa, poisson_ratio, apical_viscosity_pa_s_per_um=0.0,
              basal_viscosity_pa_s_per_um=0.0, constraints: DofConstraints | None = None, growth_sources=(),
              applied_forces_pn: np.ndarray | None = None, state_updaters=(),
              contact: "ContactSection | None" = None, growth_rules: GrowthRules | None = None,
              terms: tuple = ()) -> "TissueProblem":
        """The problem of a mesh.

        youngs_modulus_pa, poisson_ratio: (E,) or scalars.
        apical_viscosity_pa_s_per_um, basal_viscosity_pa_s_per_um: (E,) or scalars, drag
            coefficients on the element's exposed apical / basal triangles (eq. 14).
        constraints: DofConstraints (default ``standard_constraints(mesh)``).
        growth_sources: GrowthSource sequence, applied in order each step; growth_rules:
            TissueFolding's own rules ([tissuefolding_compat]), default the specification's.
        applied_forces_pn: optional constant nodal forces (N, 3) in pN (= Pa µm²).
        state_updaters: StateUpdater sequence, called around every nominal step.
        contact: the scenario's ``ContactSection`` (packing, adhesion, collapse, spec 2.6); None
            or all off: no contact model. With adhesion or collapse on, the contact model is the
            last state updater; the contact tables of ``CONTACT_PARTS`` (packing, ...) are parts.
        terms: further parts (``morphofold.physics.terms.Term``), added after the built-in ones.
        """
        E = mesh.num_elements
        moduli, ratios = element_moduli(youngs_modulus_pa, poisson_ratio, E)
        apical = np.broadcast_to(np.asarray(apical_viscosity_pa_s_per_um, float), (E,)).copy()
        basal = np.broadcast_to(np.asarray(basal_viscosity_pa_s_per_um, float), (E,)).copy()
        constraints = constraints if constraints is not None else standard_constraints(mesh)
        forces = None if applied_forces_pn is None else np.asarray(applied_forces_pn, float)
        problem = cls(mesh, moduli, ratios, apical, basal, constraints, TissueGrowth(mesh, growth_sources, growth_rules),
                      tuple(state_updaters), (), forces)
        parts: list = [DragTerm(problem.drag_coefficients, mesh.positions_um)]
        if forces is not None:
            parts.append(AppliedForcesTerm(forces))
        if contact is not None and contact.any:
            from morphofold.contact.model import ContactModel
            from morphofold.contact.terms import contact_parts

            vol_q, dN_dX = problem.reference_quadrature()
            problem.contact = ContactModel(mesh, contact, problem.reduced, dN_dX, vol_q.sum(axis=1))
            contact_terms = contact_parts(problem)  # packing, ... (the registry CONTACT_PARTS)
            parts.extend(contact_terms)
            # the barrier's adaptive κ is state: the contact model keeps it in the extras
            problem.contact.barrier = next((p for p in contact_terms if getattr(p, "name", None) == "barrier"), None)
            if contact.adhesion_on or contact.collapse_on or problem.contact.barrier is not None:
                problem.state_updaters = problem.state_updaters + (problem.contact,)
        problem.terms = tuple(parts) + tuple(terms)
        return problem

    # --- growth, drag, kinematics (NumPy, input order) -------------------------------------------
    @property
    def growth_sources(self):
        return self.growth.growth_sources

    def grown(self, positions_um: np.ndarray, growth_gradients: np.ndarray, t0_s: float, t1_s: float,
              extras=None) -> np.ndarray:
        """Fg after growing over [t0, t1] from the configuration at t0 (eq. 15-19; ``TissueGrowth``)."""
        return self.growth.grown(positions_um, growth_gradients, t0_s, t1_s, extras)

    def drag_coefficients(self, positions_um: np.ndarray) -> np.ndarray:
        """Nodal drag coefficients c_i (Pa s µm) at the given (previous-step) positions (eq. 14)."""
        m = self.mesh
        return nodal_drag_coefficients(positions_um, m.elements, m.element_has_exposed_apical_face,
                                       m.element_has_exposed_basal_face, self.apical_viscosity, self.basal_viscosity)

    def reference_quadrature(self) -> tuple[np.ndarray, np.ndarray]:
        """(vol_q (E, 6) µm³, dN_dX (E, 6, 6, 3) 1/µm) of the 6-point rule on the input mesh,
        computed once (contact and the FEniCSx engine's output fields share it)."""
        if self._quadrature is None:
            self._quadrature = reference_quadrature(self.mesh.positions_um[self.mesh.elements])
        return self._quadrature

    # --- one sub-step ----------------------------------------------------------------------------
    def reduced_for(self, bindings: np.ndarray) -> ReducedDofs:
        """The reduced DOFs with the extra node bindings (k, 2) (master, slave), all three
        components (adhesion, collapse: eq. 27-30); cached by the binding set, so they are
        rebuilt only when the bindings change (at step boundaries)."""
        bindings = np.asarray(bindings, np.int64).reshape(-1, 2)
        if bindings.size == 0:
            return self.reduced
        key = bindings.tobytes()
        if self._bound is None or self._bound[0] != key:
            self._bound = (key, constraints_with_bindings(self.constraints, bindings).reduce())
        return self._bound[1]

    def bindings(self, extras: dict | None) -> np.ndarray:
        """(k, 2) the contact bindings recorded in the state's extras (none without contact)."""
        return _NO_BINDINGS if self.contact is None else self.contact.bindings(extras or {})

    def substep(self, previous_positions_um, growth_gradients, dt_s: float, extras: dict | None,
                reduced: ReducedDofs | None = None) -> PreparedSubstep:
        """Prepare every part for the sub-step from x_{n-1} with Fg over dt_s; ``reduced``: the
        reduced DOFs of the state's bindings if the caller has them (else ``reduced_for``)."""
        extras = extras or {}
        bindings = self.bindings(extras)
        context = SubstepContext(
            previous_positions_um=np.asarray(previous_positions_um, float).reshape(-1, 3),
            growth_gradients=growth_gradients, dt_s=float(dt_s), extras=extras, bindings=bindings,
            constraints=self.reduced_for(bindings) if reduced is None else reduced,
        )
        prepared = tuple(term.prepare(context) for term in self.terms)
        counts: dict = {} if self.contact is None else self.contact.counts(extras)
        for p in prepared:
            counts.update(getattr(p, "counts", {}))
        return PreparedSubstep(context, prepared, tuple(t.name for t in self.terms), counts)


def problem_of(problem_or_mesh, problem_kw: dict) -> TissueProblem:
    """``problem_or_mesh`` if it is a TissueProblem (then no keywords), else the problem built
    from the mesh and the keywords (``TissueProblem.build``)."""
    if isinstance(problem_or_mesh, TissueProblem):
        if problem_kw:
            raise TypeError(f"an engine built from a TissueProblem takes no problem keywords ({', '.join(problem_kw)})")
        return problem_or_mesh
    return TissueProblem.build(problem_or_mesh, **problem_kw)


class ProblemEngine:
    """What both engines read from their problem, in one place (``morphofold.engine.Engine``)."""

    problem: TissueProblem

    @property
    def mesh(self) -> PrismMesh:
        return self.problem.mesh

    @property
    def constraints(self) -> DofConstraints:
        return self.problem.constraints

    @property
    def reduced(self) -> ReducedDofs:
        return self.problem.reduced

    @property
    def state_updaters(self) -> tuple:
        return self.problem.state_updaters

    @state_updaters.setter
    def state_updaters(self, updaters) -> None:
        self.problem.state_updaters = tuple(updaters)

    @property
    def contact(self):
        return self.problem.contact

    @property
    def growth(self) -> TissueGrowth:
        return self.problem.growth

    @property
    def growth_sources(self):
        return self.problem.growth_sources

    @growth_sources.setter
    def growth_sources(self, sources) -> None:
        self.problem.growth.growth_sources = tuple(sources)

    @property
    def growth_rules(self) -> GrowthRules:
        """How growth is applied (``TissueGrowth.rules``); assignable."""
        return self.problem.growth.rules

    @growth_rules.setter
    def growth_rules(self, rules: GrowthRules) -> None:
        self.problem.growth.rules = rules

    @property
    def youngs_modulus_pa(self) -> np.ndarray:
        return self.problem.youngs_modulus_pa

    @property
    def poisson_ratio(self) -> np.ndarray:
        return self.problem.poisson_ratio

    @property
    def apical_viscosity(self) -> np.ndarray:
        return self.problem.apical_viscosity

    @property
    def basal_viscosity(self) -> np.ndarray:
        return self.problem.basal_viscosity

    @property
    def applied_forces_pn(self) -> np.ndarray | None:
        return self.problem.applied_forces_pn

    def grown(self, positions_um, growth_gradients, t0_s: float, t1_s: float, extras=None) -> np.ndarray:
        """Fg after growing over [t0, t1] from the configuration at t0 (eq. 15-19)."""
        return self.problem.grown(positions_um, growth_gradients, t0_s, t1_s, extras)

    def drag_coefficients(self, positions_um: np.ndarray) -> np.ndarray:
        """Nodal drag coefficients c_i (Pa s µm) at the given positions (eq. 14)."""
        return self.problem.drag_coefficients(positions_um)

    def deformation_gradient_at_centres(self, positions_um: np.ndarray) -> np.ndarray:
        """Total F = dx/dX at each element centre, (E, 3, 3)."""
        return self.problem.growth.deformation_gradient_at_centres(positions_um)

    def tissue_frame_rotation(self, positions_um: np.ndarray) -> np.ndarray:
        """(3, 3) rotation into the frame growth is measured in (``TissueGrowth``)."""
        return self.problem.growth.tissue_frame_rotation(positions_um)

    def element_centres_relative(self, positions_um: np.ndarray) -> np.ndarray:
        """(E, 2) element centres relative to the current xy bounding box of the tissue."""
        return self.problem.growth.element_centres_relative(positions_um)
