"""A tissue model: one mesh with its materials, drag, constraints and growth sources.

It owns everything that is constant during a run (reference geometry, scatter pattern) and
turns a state into the nonlinear problem of one backward-Euler step:

    g(x) = g_elast(x; Fg_n) + c (x - x_{n-1}) / dt - f_applied = 0,     K = K_elast + c/dt I

with c the nodal drag coefficients of eq. (14) at x_{n-1} (spec sections 2.1-2.3).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from morphofold.growth.base import GrowthSource
from morphofold.growth.rules import GrowthRules
from morphofold.mesh.prism_mesh import PrismMesh
from morphofold.physics.drag import nodal_drag_coefficients
from morphofold.bespoke.elasticity import ElasticModel, ElementFields
from morphofold.bespoke.neohookean import lame_parameters
from morphofold.physics.elastic_constants import element_moduli
from morphofold.physics.tissue_growth import TissueGrowth
from morphofold.bespoke.assembly import ReducedAssembler
from morphofold.constraints import DofConstraints, ReducedDofs, standard_constraints
from morphofold.bespoke.newton import Evaluation, NewtonOptions, NewtonResult, newton_solve

from morphofold.contact.model import ContactModel, ContactSettings, PackingTerms
from morphofold.state import StateUpdater

if TYPE_CHECKING:
    from morphofold.state import TissueState

__all__ = ["TissueModel", "StepProblem"]


@dataclass(frozen=True, eq=False)
class StepProblem:
    """The nonlinear system of one step, evaluated by the Newton solver."""

    model: "TissueModel"
    previous_positions_flat: np.ndarray  # (n_full,) x_{n-1}
    growth_gradients: np.ndarray  # (E, 3, 3) Fg_n
    dt_s: float
    drag_diagonal_full: np.ndarray  # (n_full,) c_i / dt per DOF, Pa µm
    # step-specific constraints with the contact bindings, and the packing pairs (section 2.6);
    # None: the model's own
    step_reduced: ReducedDofs | None = None
    step_assembler: ReducedAssembler | None = None
    packing: "PackingTerms | None" = None
    counts: dict = field(default_factory=dict)  # contact counts of this step (packing pairs, ...)

    @property
    def reduced(self) -> ReducedDofs:
        return self.model.reduced if self.step_reduced is None else self.step_reduced

    def evaluate(self, positions_flat: np.ndarray, *, with_matrix: bool) -> Evaluation:
        m = self.model
        assembler = m.assembler if self.step_assembler is None else self.step_assembler
        x = positions_flat.reshape(-1, 3)
        nodal = self.drag_diagonal_full * (positions_flat - self.previous_positions_flat)
        if m.applied_forces_pn is not None:
            nodal = nodal - m.applied_forces_pn.reshape(-1)
        if self.packing is not None:  # packing forces are external forces on the nodes (eq. 26)
            f_i, B = self.packing.forces(x)
            nodal = nodal - self.packing.nodal_forces(x, f_i)
        if with_matrix:
            g_e, K_e, min_je = m.elastic.residual_and_tangent(x, self.growth_gradients)
            if self.packing is None:
                K = assembler.matrix(K_e, self.drag_diagonal_full)
            else:
                K = self.packing.scatter.matrix(K_e, self.drag_diagonal_full, self.packing.residual_blocks(B))
        else:
            g_e, min_je = m.elastic.residual(x, self.growth_gradients)
            K = None
        return Evaluation(assembler.vector(g_e, nodal), K, min_je, float(np.max(np.abs(g_e), initial=0.0)))


class TissueModel:
    """Everything constant during a run.

    Parameters
    ----------
    mesh: the prism mesh (checked).
    youngs_modulus_pa, poisson_ratio: (E,) or scalars.
    apical_viscosity_pa_s_per_um, basal_viscosity_pa_s_per_um: (E,) or scalars, drag coefficients
        applied on the element's exposed apical / basal triangles.
    constraints: DofConstraints (default: ``standard_constraints(mesh)``).
    growth_sources: sequence of GrowthSource, applied in order each step.
    applied_forces_pn: optional constant nodal forces (N, 3) in pN (= Pa µm^2).
    state_updaters: sequence of StateUpdater, called around every nominal step (remodelling,
        events, pinning): ``before_step`` in order before it, ``after_step`` in order after it.
    contact: optional ContactSettings (packing, adhesion, node collapse, spec section 2.6); the
        ContactModel built from it is ``self.contact`` and, with adhesion or collapse on, the
        last of the state updaters.
    growth_rules: GrowthRules, TissueFolding's own growth rules ([tissuefolding_compat]);
        default: the specification's.
    """

    def __init__(
        self,
        mesh: PrismMesh,
        *,
        youngs_modulus_pa,
        poisson_ratio,
        apical_viscosity_pa_s_per_um=0.0,
        basal_viscosity_pa_s_per_um=0.0,
        constraints: DofConstraints | None = None,
        growth_sources=(),
        applied_forces_pn: np.ndarray | None = None,
        state_updaters=(),
        contact: "ContactSettings | None" = None,
        growth_rules: "GrowthRules | None" = None,
    ):
        E = mesh.num_elements
        self.mesh = mesh
        self.youngs_modulus_pa, self.poisson_ratio = element_moduli(youngs_modulus_pa, poisson_ratio, E)
        mu, lam = lame_parameters(self.youngs_modulus_pa, self.poisson_ratio)
        self.elastic = ElasticModel(mesh.positions_um, mesh.elements, mu, lam)
        self.apical_viscosity = np.broadcast_to(np.asarray(apical_viscosity_pa_s_per_um, float), (E,)).copy()
        self.basal_viscosity = np.broadcast_to(np.asarray(basal_viscosity_pa_s_per_um, float), (E,)).copy()
        self._apical_exposed = mesh.element_has_exposed_apical_face
        self._basal_exposed = mesh.element_has_exposed_basal_face
        self.constraints = constraints if constraints is not None else standard_constraints(mesh)
        self.reduced = self.constraints.reduce()
        self.assembler = ReducedAssembler(mesh.elements, self.reduced)
        # growth (eq. 15-19) and the centre kinematics it needs: shared with the FEniCSx engine
        self.growth = TissueGrowth(mesh, growth_sources, growth_rules)
        self.growth_sources: tuple[GrowthSource, ...] = self.growth.growth_sources
        self.state_updaters: tuple[StateUpdater, ...] = tuple(state_updaters)
        self.contact = None
        self._reduced_cache: tuple[bytes, ReducedDofs, ReducedAssembler] | None = None
        if contact is not None and contact.any:
            self.contact = ContactModel(mesh, contact, self.reduced, self.elastic.geometry.shape_gradients_ref,
                                        self.elastic.geometry.element_volumes_um3)
            if contact.adhesion or contact.collapse:
                self.state_updaters = self.state_updaters + (self.contact,)
        self.applied_forces_pn = None if applied_forces_pn is None else np.asarray(applied_forces_pn, float)
    @property
    def growth_rules(self) -> GrowthRules:
        """How growth is applied (``TissueGrowth.rules``); assignable."""
        return self.growth.rules

    @growth_rules.setter
    def growth_rules(self, rules: GrowthRules) -> None:
        self.growth.rules = rules

    # --- per-step pieces ---------------------------------------------------------------------
    def deformation_gradient_at_centres(self, positions_um: np.ndarray) -> np.ndarray:
        """Total F = dx/dX at each element centre, (E, 3, 3)."""
        return self.growth.deformation_gradient_at_centres(positions_um)

    def tissue_frame_rotation(self, positions_um: np.ndarray) -> np.ndarray:
        """(3, 3) rotation into the frame growth is measured in (``TissueGrowth``)."""
        return self.growth.tissue_frame_rotation(positions_um)

    def element_centres_relative(self, positions_um: np.ndarray) -> np.ndarray:
        """(E, 2) element centres relative to the current xy bounding box of the tissue."""
        return self.growth.element_centres_relative(positions_um)

    def grown(self, positions_um: np.ndarray, growth_gradients: np.ndarray, t0_s: float, t1_s: float,
              extras=None) -> np.ndarray:
        """Fg after growing over [t0, t1] from the configuration at t0 (eq. 15-19; ``TissueGrowth``)."""
        return self.growth.grown(positions_um, growth_gradients, t0_s, t1_s, extras)

    def drag_coefficients(self, positions_um: np.ndarray) -> np.ndarray:
        """Nodal drag coefficients c_i (Pa s µm) at the given (previous-step) positions."""
        return nodal_drag_coefficients(
            positions_um, self.mesh.elements, self._apical_exposed, self._basal_exposed,
            self.apical_viscosity, self.basal_viscosity,
        )

    def step_problem(self, previous_positions_um, growth_gradients, dt_s: float, extras: dict | None = None) -> StepProblem:
        """The step's nonlinear problem; ``extras`` (the state's) carry the contact bindings."""
        c = self.drag_coefficients(previous_positions_um)
        reduced, assembler, packing, counts = self.reduced, self.assembler, None, {}
        if self.contact is not None:
            bindings = self.contact.bindings(extras or {})
            reduced, assembler = self.reduced_for(bindings)
            packing = self.contact.packing_terms(np.asarray(previous_positions_um, float), growth_gradients,
                                                 bindings, assembler)
            counts = self.contact.counts(extras or {}, packing)
        return StepProblem(
            model=self,
            previous_positions_flat=np.asarray(previous_positions_um, float).reshape(-1),
            growth_gradients=growth_gradients,
            dt_s=float(dt_s),
            drag_diagonal_full=np.repeat(c / dt_s, 3),
            step_reduced=reduced,
            step_assembler=assembler,
            packing=packing,
            counts=counts,
        )

    def solve_substep(self, previous_positions_um, growth_gradients, dt_s: float, extras: dict | None, *,
                      linear_solver, options: NewtonOptions) -> tuple[NewtonResult, dict]:
        """One backward-Euler sub-step solved by Newton from x_{n-1} (``morphofold.engine.Engine``)."""
        problem = self.step_problem(previous_positions_um, growth_gradients, dt_s, extras)
        x0 = np.asarray(previous_positions_um, float).reshape(-1)
        return newton_solve(problem, x0, linear_solver=linear_solver, options=options), problem.counts

    def reduced_for(self, bindings: np.ndarray) -> tuple[ReducedDofs, ReducedAssembler]:
        """Reduced DOFs and assembler with extra node bindings (k, 2) rows (master, slave), all
        three components (adhesion, collapse: eq. 27-30). Cached by the binding set: rebuilt only
        when the bindings change (at step boundaries)."""
        bindings = np.asarray(bindings, np.int64).reshape(-1, 2)
        if bindings.size == 0:
            return self.reduced, self.assembler
        key = bindings.tobytes()
        if self._reduced_cache is None or self._reduced_cache[0] != key:
            m, s = bindings[:, 0], bindings[:, 1]
            constraints = self.constraints
            for comp in range(3):
                constraints = constraints.bind(3 * s + comp, 3 * m + comp)
            reduced = constraints.reduce()
            self._reduced_cache = (key, reduced, self.assembler.coarsened(reduced))
        return self._reduced_cache[1], self._reduced_cache[2]

    def fields(self, positions_um, growth_gradients) -> ElementFields:
        return self.elastic.fields(positions_um, growth_gradients)
