"""The FEniCSx engine: a drop-in for ``morphofold.bespoke.model.TissueModel`` in the time loop.

One backward-Euler sub-step (spec sections 2.1-2.3) solves, in the reduced unknowns x_r of the
constraints (x = P x_r + x_fixed, eq. 27-30),

    g_r(x_r) = Pᵀ [ g_elast(x; Fg) + c/dt (x - x_{n-1}) - f_applied ] = 0,
    K_r      = Pᵀ [ K_elast + c/dt I ] P

with g_elast, K_elast from the UFL forms of ``morphofold.fenicsx.forms`` (eq. 4, 7-13) and the
nodal drag coefficients c of eq. (14) from the apical/basal triangles at x_{n-1}
(``morphofold.physics.drag``, the bespoke engine's code). The forms' FFCx kernels run cell by
cell and their element tensors go straight into g and K_r (``morphofold.fenicsx.cell_assembly``:
K_r's COO pattern maps every element-matrix entry to its reduced row and column, so Pᵀ K P is
summed without a full K or a MatPtAP). PETSc SNES (newtonls, basic line
search) solves it with the linear solver of ``morphofold.fenicsx.linear_solvers`` (by default
MUMPS LDLᵀ up to 1M reduced unknowns, CG + GAMG above); the convergence test and the damping
of an update that inverts an element are those of ``morphofold.bespoke.newton`` (same NewtonOptions, same
max-norms of the reduced residual and update), so both engines stop at the same iterate.
Growth, the state updaters and all state arrays are NumPy in the input mesh's order
(``morphofold.physics.tissue_growth``), identical on every rank.

Contact (spec section 2.6), only when the scenario names it (``contact``):

- packing (eq. 24-26): the pairs are searched once per sub-step at x_{n-1}, which every rank
  holds whole (``morphofold.contact.ContactModel.packing_terms``, the bespoke engine's code); at
  each SNES residual the iterate is gathered to every rank, the pair forces are subtracted from
  the owned rows of g, and the Jacobian blocks of eq. (26), mapped to the reduced unknowns
  (Pᵀ C P of the pair blocks C), are added to K_r in a matrix of the step's extended pattern;
- adhesion and node collapse (eq. 27-30): ``ContactModel.before_step`` binds pairs between steps
  (a state updater, NumPy); the bindings become constraints of a new prolongation P, rebuilt
  only when the binding set changes (``reduced_layout_for``; ``binding_rebuild_s`` keeps the
  seconds of each rebuild). P has the slave row in its own rank and the master's column in the
  master's, so master and slave may sit on different ranks.
"""

from __future__ import annotations

import contextlib
import itertools
import time
import weakref
from dataclasses import dataclass, field

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

from morphofold.bespoke.newton import NewtonOptions, update_converged
from morphofold.constraints import DofConstraints, ReducedDofs, standard_constraints
from morphofold.fenicsx import dolfinx_compat as compat
from morphofold.fenicsx.cell_assembly import CellKernels, ReducedMatrix
from morphofold.fenicsx.dofs import DofLayout, ReducedLayout
from morphofold.fenicsx.forms import grown_neo_hookean_forms
from morphofold.fenicsx.linear_solvers import linear_solver_options, rigid_body_modes, set_near_nullspace
from morphofold.mesh.prism_mesh import PrismMesh
from morphofold.physics.drag import nodal_drag_coefficients
from morphofold.physics.elastic_constants import element_moduli, lame_parameters
from morphofold.physics.element_fields import ElementFields, element_fields
from morphofold.physics.prism import reference_quadrature
from morphofold.growth.rules import GrowthRules
from morphofold.physics.tissue_growth import TissueGrowth
from morphofold.state import StateUpdater

__all__ = ["FenicsxEngine", "SnesResult", "SubstepSystem", "DEFAULT_PETSC_OPTIONS"]

#: what SNES does unless the scenario's [solver] petsc_options say otherwise (the KSP/PC options
#: come from the linear solver, ``morphofold.fenicsx.linear_solvers``)
DEFAULT_PETSC_OPTIONS = {
    "snes_type": "newtonls",
    "snes_linesearch_type": "basic",
}

_prefix_counter = itertools.count()


@dataclass(frozen=True)
class SnesResult:
    """The outcome of one sub-step (``morphofold.engine.SubstepResult``)."""

    converged: bool
    iterations: int  # linear solves performed
    positions_flat: np.ndarray  # (3 N,) µm, input order: the solution when converged, else the last iterate
    residual_norms: list[float]  # max-norm of the reduced residual (pN) before each solve and at the end
    update_norms: list[float]  # max-norm of each update, µm
    reason: str = ""
    bad_elements: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    #: assembly / factorization (PCSetUp) / solve, wall s, the same with "_cpu" (this process's CPU s,
    #: the comparable figure on a loaded machine); linear_iterations
    timings_s: dict = field(default_factory=dict)
    damped_updates: int = 0
    snes_reason: int = 0  # PETSc's SNESConvergedReason


class FenicsxEngine:
    """Everything constant during a run, on a DOLFINx mesh (``morphofold.engine.Engine``).

    Parameters (as ``TissueModel``)
    ----------
    mesh: the prism mesh (input order is kept for every state array).
    youngs_modulus_pa, poisson_ratio: (E,) or scalars.
    apical_viscosity_pa_s_per_um, basal_viscosity_pa_s_per_um: (E,) or scalars (eq. 14).
    constraints: DofConstraints (default ``standard_constraints(mesh)``).
    growth_sources, state_updaters: as ``TissueModel``.
    applied_forces_pn: optional constant nodal forces (N, 3) in pN.
    contact: optional ``morphofold.contact.ContactSettings`` (packing, adhesion, collapse); None
        or all off: no contact model is built, nothing is searched.
    linear_solver: a name of ``morphofold.fenicsx.linear_solvers.LINEAR_SOLVER_OPTIONS`` or "auto"
        (direct or iterative by the number of reduced unknowns).
    petsc_options: PETSc options (without prefix) over ``DEFAULT_PETSC_OPTIONS`` and the linear
        solver's.
    comm: the MPI communicator to distribute the mesh over.
    quadrature_degree, reduced_volumetric: see ``morphofold.fenicsx.forms.grown_neo_hookean_forms``
        (default: the spec's 6-point rule for every term).
    """

    def __init__(self, mesh: PrismMesh, *, youngs_modulus_pa, poisson_ratio, apical_viscosity_pa_s_per_um=0.0,
                 basal_viscosity_pa_s_per_um=0.0, constraints: DofConstraints | None = None, growth_sources=(),
                 applied_forces_pn: np.ndarray | None = None, state_updaters=(), contact=None,
                 petsc_options: dict | None = None, growth_rules: GrowthRules | None = None,
                 comm: MPI.Comm = MPI.COMM_WORLD, quadrature_degree: int | None = None,
                 reduced_volumetric: bool = False, linear_solver: str = "auto"):
        E = mesh.num_elements
        self.mesh = mesh
        self._quadrature = None  # (vol_q, dN_dX) of the input mesh, see _reference_quadrature
        self.quadrature_degree = None if quadrature_degree is None else int(quadrature_degree)
        self.reduced_volumetric = bool(reduced_volumetric)
        self.youngs_modulus_pa, self.poisson_ratio = element_moduli(youngs_modulus_pa, poisson_ratio, E)
        self.apical_viscosity = np.broadcast_to(np.asarray(apical_viscosity_pa_s_per_um, float), (E,)).copy()
        self.basal_viscosity = np.broadcast_to(np.asarray(basal_viscosity_pa_s_per_um, float), (E,)).copy()
        self.growth = TissueGrowth(mesh, growth_sources, growth_rules)
        self.growth_sources = self.growth.growth_sources
        self.state_updaters: tuple[StateUpdater, ...] = tuple(state_updaters)
        self.applied_forces_pn = None if applied_forces_pn is None else np.asarray(applied_forces_pn, float)
        self.constraints = constraints if constraints is not None else standard_constraints(mesh)
        self.reduced: ReducedDofs = self.constraints.reduce()
        self.contact = None
        if contact is not None and contact.any:
            from morphofold.contact.model import ContactModel

            vol_q, dN_dX = self._reference_quadrature()
            self.contact = ContactModel(mesh, contact, self.reduced, dN_dX, vol_q.sum(axis=1))
            if contact.adhesion or contact.collapse:
                self.state_updaters = self.state_updaters + (self.contact,)
        #: seconds of each rebuild of P and the reduced system after the binding set changed
        self.binding_rebuild_s: list[float] = []

        # --- DOLFINx mesh, spaces, per-cell data --------------------------------------------
        self.comm = comm
        self.dolfinx_mesh = compat.create_prism_mesh(mesh.positions_um, mesh.elements, comm)
        V = compat.vector_p1_space(self.dolfinx_mesh)
        self.u = compat.function(V)  # displacement x - X, µm
        # Fg^-1 and det Fg per cell (DG0), set once per sub-step: no kernel inverts Fg
        self.growth_inverse_fn = compat.function(compat.cell_dg0_space(self.dolfinx_mesh, (3, 3)))
        self.growth_det_fn = compat.function(compat.cell_dg0_space(self.dolfinx_mesh))
        # the materials (layers, ECM, actin, patterns, noise) as one value per cell (DG0), Pa
        self.shear_modulus_fn = mu_fn = compat.function(compat.cell_dg0_space(self.dolfinx_mesh))
        self.lame_lambda_fn = lam_fn = compat.function(compat.cell_dg0_space(self.dolfinx_mesh))
        #: (local cells,) input element of each local DOLFINx cell
        self.local_cells = compat.original_cell_indices(self.dolfinx_mesh)[: compat.cell_dofs(mu_fn.function_space).shape[0]]
        self._tensor_dofs = compat.cell_dofs(self.growth_inverse_fn.function_space)[:, 0]  # (cells,) DG0 block
        self._scalar_dofs = scalar_dofs = compat.cell_dofs(mu_fn.function_space)[:, 0]
        self._lame_pa = mu, lam = lame_parameters(self.youngs_modulus_pa, self.poisson_ratio)  # (E,) each
        mu_fn.x.array[scalar_dofs] = mu[self.local_cells]
        lam_fn.x.array[scalar_dofs] = lam[self.local_cells]
        self.forms = grown_neo_hookean_forms(self.u, self.growth_inverse_fn, self.growth_det_fn, mu_fn, lam_fn,
                                             quadrature_degree=quadrature_degree,
                                             reduced_volumetric=reduced_volumetric)
        self.set_growth_gradients(np.broadcast_to(np.eye(3), (E, 3, 3)))
        # the forms' FFCx kernels, run cell by cell (morphofold.fenicsx.cell_assembly)
        self.cells = CellKernels(self.dolfinx_mesh, V)
        self._residual_kernel = compat.cell_kernel_of_form(self.forms.residual)
        self._jacobian_kernel = compat.cell_kernel_of_form(self.forms.jacobian)
        self._det_fe_kernel = compat.cell_kernel_of_expression(self.forms.det_fe)
        #: (local cells, 18) elastic nodal forces of each cell at the last residual, pN
        self.element_forces = np.zeros((self.cells.num_cells, self.cells.cell_dofs.shape[1]))
        self._det_fe_values = np.zeros((self.cells.num_cells, self._det_fe_kernel.tensor_size))
        self._checked_u: np.ndarray | None = None  # u at the last det Fe check, and its bad cells
        self._checked_bad = np.zeros(0, np.int64)

        # --- DOF maps, prolongation, PETSc objects --------------------------------------------
        self.layout = DofLayout(V, mesh.num_nodes)
        self._reduced_layout = ReducedLayout.build(self.layout, self.reduced, mesh.positions_um)
        self._g_full = compat.create_vector(self.forms.residual)
        with self._g_full.localForm() as local:
            if local.getSize() != self.layout.local_input_dofs.size:
                raise RuntimeError("the residual vector's local DOFs are not those of the DOF layout")
        #: the linear solver's resolved name ("mumps", "cg_gamg", ...; "auto" picks by size)
        self.linear_solver_name, solver_options = linear_solver_options(linear_solver, self.reduced.num_reduced)
        self.petsc_options = {**DEFAULT_PETSC_OPTIONS, **solver_options,
                              **{k: str(v) for k, v in (petsc_options or {}).items()}}
        self._prefix = f"morphofold_fenicsx_{next(_prefix_counter)}_"
        opts = PETSc.Options()
        for k, v in self.petsc_options.items():
            opts[self._prefix + k] = v
        # the options stay while the engine lives (MUMPS reads its own at the first factorization
        # of each layout's SNES) and go with it: PETSc's options table holds 512 entries, which a
        # process building ~85 engines (the test suite) filled ("Number of options 512 < max")
        weakref.finalize(self, _delete_options, [self._prefix + k for k in self.petsc_options]).atexit = False
        self._snes_for: tuple[ReducedLayout, PETSc.SNES, PETSc.Mat, PETSc.Vec] | None = None
        self._reduced_matrix: ReducedMatrix | None = None  # K_r of _snes_for's layout
        self._binding_layout: tuple[bytes, ReducedLayout] | None = None

    # --- engine-neutral pieces (NumPy, input order) -------------------------------------------
    @property
    def growth_rules(self) -> GrowthRules:
        """How growth is applied (``TissueGrowth.rules``, shared with the bespoke engine)."""
        return self.growth.rules

    def deformation_gradient_at_centres(self, positions_um: np.ndarray) -> np.ndarray:
        return self.growth.deformation_gradient_at_centres(positions_um)

    def element_centres_relative(self, positions_um: np.ndarray) -> np.ndarray:
        return self.growth.element_centres_relative(positions_um)

    def grown(self, positions_um, growth_gradients, t0_s: float, t1_s: float, extras=None) -> np.ndarray:
        """Fg after growing over [t0, t1] (eq. 15-19): the same code as the bespoke engine."""
        return self.growth.grown(positions_um, growth_gradients, t0_s, t1_s, extras)

    def drag_coefficients(self, positions_um: np.ndarray) -> np.ndarray:
        """Nodal drag coefficients c_i (Pa s µm) at the given (previous-step) positions (eq. 14)."""
        return nodal_drag_coefficients(positions_um, self.mesh.elements, self.mesh.element_has_exposed_apical_face,
                                       self.mesh.element_has_exposed_basal_face, self.apical_viscosity,
                                       self.basal_viscosity)

    def _reference_quadrature(self) -> tuple[np.ndarray, np.ndarray]:
        """(vol_q (E, 6) µm³, dN_dX (E, 6, 6, 3) 1/µm) of the 6-point rule on the input mesh
        (input element order), computed once (contact and the output fields share it)."""
        if self._quadrature is None:
            self._quadrature = reference_quadrature(self.mesh.positions_um[self.mesh.elements])
        return self._quadrature

    def fields(self, positions_um, growth_gradients) -> ElementFields:
        """Per-element stress and strain on the 6-point rule, for every input element (NumPy:
        morphofold.physics.element_fields; equal to the bespoke engine's JAX kernels)."""
        vol_q, dN_dX = self._reference_quadrature()
        x = np.asarray(positions_um, float).reshape(-1, 3)[self.mesh.elements]
        return element_fields(x, dN_dX, vol_q, np.asarray(growth_gradients, float), *self._lame_pa)

    # --- one sub-step ----------------------------------------------------------------------------
    def set_growth_gradients(self, growth_gradients: np.ndarray) -> None:
        """Fg per input element (E, 3, 3): the forms' Fg^-1 and det Fg of the local cells."""
        fg = np.asarray(growth_gradients, float)[self.local_cells]  # (local cells, 3, 3)
        self.growth_inverse_fn.x.array.reshape(-1, 9)[self._tensor_dofs] = np.linalg.inv(fg).reshape(-1, 9)
        self.growth_det_fn.x.array[self._scalar_dofs] = np.linalg.det(fg)
        compat.scatter_forward(self.growth_inverse_fn)
        compat.scatter_forward(self.growth_det_fn)
        self._checked_u = None  # det Fe depends on Fg: check again

    def reduced_layout_for(self, bindings: np.ndarray) -> ReducedLayout:
        """The reduced layout with extra node bindings (k, 2) rows (master, slave), all three
        components (adhesion, collapse: eq. 27-30); cached by the binding set, so P (and, in
        ``_solver``, K_r's COO pattern and the SNES) are rebuilt only when the bindings change."""
        bindings = np.asarray(bindings, np.int64).reshape(-1, 2)
        if bindings.size == 0:
            return self._reduced_layout
        key = bindings.tobytes()
        if self._binding_layout is None or self._binding_layout[0] != key:
            t = time.perf_counter()
            m, s = bindings[:, 0], bindings[:, 1]
            constraints = self.constraints
            for comp in range(3):
                constraints = constraints.bind(3 * s + comp, 3 * m + comp)
            self._binding_layout = (key, ReducedLayout.build(self.layout, constraints.reduce(), self.mesh.positions_um))
            self._solver(self._binding_layout[1])
            self.binding_rebuild_s.append(time.perf_counter() - t)
        return self._binding_layout[1]

    def _solver(self, reduced_layout: ReducedLayout):
        if self._snes_for is None or self._snes_for[0] is not reduced_layout:
            if self._snes_for is not None:
                self._snes_for[1].destroy()
            # K_r's nonzero pattern: every element-matrix entry and the owned diagonal, in the
            # reduced unknowns (the pattern of Pᵀ (K + D) P); kept while the layout is
            self._reduced_matrix = ReducedMatrix(reduced_layout.local_reduced_index, self.cells.cell_dofs,
                                                 self.layout.owned_input_dofs.size, reduced_layout.owned_reduced.size,
                                                 self.comm)
            K_r = self._reduced_matrix.mat
            g_r = reduced_layout.create_reduced_vector()
            snes = PETSc.SNES().create(self.comm)
            snes.setOptionsPrefix(self._prefix)
            snes.setFromOptions()
            if self.petsc_options.get("pc_type") == "gamg":  # elasticity's near-nullspace for AMG
                set_near_nullspace(K_r, rigid_body_modes(reduced_layout, self.mesh.positions_um))
            self._snes_for = (reduced_layout, snes, K_r, g_r)
        return self._snes_for

    def solve_substep(self, previous_positions_um, growth_gradients, dt_s: float, extras: dict | None, *,
                      linear_solver=None, options: NewtonOptions = NewtonOptions()) -> tuple[SnesResult, dict]:
        """One backward-Euler sub-step solved by SNES from x_{n-1} (``morphofold.engine.Engine``).
        ``linear_solver`` is ignored: the linear solver is PETSc's (``petsc_options``)."""
        x_prev = np.asarray(previous_positions_um, float).reshape(-1)
        self.set_growth_gradients(growth_gradients)
        rl, packing, counts = self._reduced_layout, None, {}
        if self.contact is not None:
            bindings = self.contact.bindings(extras or {})
            rl = self.reduced_layout_for(bindings)
            packing = self.contact.packing_terms(x_prev.reshape(-1, 3), growth_gradients, bindings, None)
            counts = self.contact.counts(extras or {}, packing)
        step = SubstepSystem(self, rl, x_prev, float(dt_s), options, packing=packing)
        return step.run(), counts

    def substep_system(self, previous_positions_um, growth_gradients, dt_s: float,
                       options: NewtonOptions = NewtonOptions(), extras: dict | None = None) -> "SubstepSystem":
        """The reduced residual and Jacobian of one sub-step, for checks (``SubstepSystem``),
        with the contact terms of ``solve_substep``."""
        self.set_growth_gradients(growth_gradients)
        x_prev = np.asarray(previous_positions_um, float).reshape(-1)
        rl, packing = self._reduced_layout, None
        if self.contact is not None:
            bindings = self.contact.bindings(extras or {})
            rl = self.reduced_layout_for(bindings)
            packing = self.contact.packing_terms(x_prev.reshape(-1, 3), growth_gradients, bindings, None)
        return SubstepSystem(self, rl, x_prev, float(dt_s), options, packing=packing)

    def evaluate_full(self, positions_flat: np.ndarray) -> np.ndarray:
        """(3 N,) elastic nodal forces g_elast(x) in input order (pN), for checks."""
        self._set_positions_owned(self.layout.owned(positions_flat) - self.layout.owned(self.mesh.positions_um))
        self.assemble_elastic_forces()
        return self.layout.gather_full(self._g_full.array[: self.layout.owned_input_dofs.size].copy())

    def assemble_elastic_forces(self) -> None:
        """_g_full = g_elast at the current u (owned entries complete), and ``element_forces``."""
        self.cells.tabulate(self._residual_kernel, out=self.element_forces)
        with self._g_full.localForm() as local:
            local.array[:] = self.cells.add_vectors(self.element_forces, local.getSize())
        self._g_full.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)

    def assemble_reduced_jacobian(self, drag_owned: np.ndarray) -> None:
        """K_r (of the current layout) = Pᵀ (K_elast + diag(drag_owned)) P at the current u;
        drag_owned: (owned DOFs,) c/dt of eq. 14, Pa µm."""
        K = self._reduced_matrix
        self.cells.tabulate(self._jacobian_kernel, out=K.element_matrices)
        K.diagonal[:] = drag_owned
        K.assemble()

    def _set_positions_owned(self, u_owned: np.ndarray) -> None:
        n = u_owned.size
        self.u.x.array[:n] = u_owned
        compat.scatter_forward(self.u)

    def min_det_fe_local(self) -> np.ndarray:
        """(local cells,) smallest det Fe over the 6 quadrature points at the current u."""
        return self.cells.tabulate(self._det_fe_kernel, out=self._det_fe_values).min(axis=1)

    def bad_cells_local(self) -> np.ndarray:
        """Local cells with det Fe <= 0 (or NaN) at a quadrature point, at the current u. The
        last answer is kept with its u: SNES evaluates the residual at the iterate whose update
        the pre-check has just checked, and it is not checked twice."""
        u = self.u.x.array
        if self._checked_u is None or not np.array_equal(self._checked_u, u):
            self._checked_bad = np.flatnonzero(~(self.min_det_fe_local() > 0))  # catches NaN too
            self._checked_u = u.copy()
        return self._checked_bad

    def element_force_scale(self) -> float:
        """The largest elastic nodal force of any element (pN) at the u of the last residual,
        as the bespoke engine's ``Evaluation.force_scale``: the element vectors of g_elast,
        sum_q V_q dPsi/dF grad_X N_a."""
        return float(self.comm.allreduce(float(np.max(np.abs(self.element_forces), initial=0.0)), op=MPI.MAX))


def _delete_options(names: list[str]) -> None:
    opts = PETSc.Options()
    for name in names:
        opts.delValue(name)


def _reason_name(reason: int) -> str:
    """PETSc's name of a SNESConvergedReason code, e.g. DIVERGED_LINEAR_SOLVE."""
    names = {v: k for k, v in vars(PETSc.SNES.ConvergedReason).items() if k.isupper()}
    name = names.get(reason, str(reason))
    return {"DIVERGED_FNORM_NAN": "non-finite residual (NaN/inf)"}.get(name, name)


class SubstepSystem:
    """One sub-step's reduced system and its SNES callbacks: residual, Jacobian, damping
    pre-check, convergence test (``run`` solves it)."""

    def __init__(self, engine: FenicsxEngine, rl: ReducedLayout, x_prev_flat: np.ndarray, dt_s: float,
                 options: NewtonOptions, packing=None):
        self.engine, self.rl, self.options = engine, rl, options
        self.packing = packing  # morphofold.contact.PackingTerms of this sub-step, or None
        layout = engine.layout
        c = engine.drag_coefficients(x_prev_flat.reshape(-1, 3))  # (N,) Pa s µm at x_{n-1}
        self.drag_owned = np.repeat(c, 3)[layout.owned_input_dofs] / dt_s  # (owned DOFs,) Pa µm
        X_owned = layout.owned(engine.mesh.positions_um)
        self.u_prev_owned = layout.owned(x_prev_flat) - X_owned
        self.f_owned = None if engine.applied_forces_pn is None else layout.owned(engine.applied_forces_pn)
        self.x_prev_flat = x_prev_flat
        # the binding acts on increments (spec 2.6.2): a slave keeps its offset from its master
        # at x_{n-1} (zero unless the tissue was turned between steps: tissue_realignment)
        red = rl.reduced
        offset = np.zeros(red.num_full)
        x_prev = np.asarray(x_prev_flat, float).reshape(-1)
        offset[red.slave_dofs] = x_prev[red.slave_dofs] - x_prev[red.master_dofs]
        self.slave_offset_flat = offset  # (3 N,) µm, morphofold order
        self.slave_offset_owned = layout.owned(offset)
        self.timing = {k: 0.0 for k in ("assembly", "factorization", "solve", "assembly_cpu", "factorization_cpu",
                                        "solve_cpu")}
        self.residual_norms: list[float] = []
        self.update_norms: list[float] = []
        self.r0 = None
        self.damped = 0
        self.last_damped = False
        self.failure = ""
        self.bad_local = np.zeros(0, np.int64)
        self.last_x: np.ndarray | None = None
        self.u_full = rl.prolongation.createVecLeft()
        self._packing_matrices = None if packing is None else self._packing_pattern()

    # --- packing (eq. 24-26): the pair blocks in the reduced unknowns ---------------------------
    def _packing_pattern(self):
        """(C_r, K_step, rows, cols, keep): the matrix of the pair blocks Pᵀ C P (this rank's
        rows) and the step's Jacobian matrix with the elastic pattern plus C_r's."""
        e, rl = self.engine, self.rl
        pairs = self.packing.pairs  # (P, 2)
        dofs = (3 * pairs[:, :, None] + np.arange(3)).reshape(-1, 6)  # (P, 6) x_i then x_j
        red = rl.reduced.dof_map[dofs]  # (P, 6) reduced unknown (master of a slave), -1 fixed
        glob = np.where(red >= 0, rl.petsc_index[np.maximum(red, 0)], -1)  # (P, 6) PETSc index
        rows = np.broadcast_to(glob[:, :, None], (pairs.shape[0], 6, 6)).ravel()
        cols = np.broadcast_to(glob[:, None, :], (pairs.shape[0], 6, 6)).ravel()
        _, _, K_r, _ = e._solver(rl)
        lo, hi = K_r.getOwnershipRange()
        keep = (rows >= lo) & (rows < hi) & (cols >= 0)  # this rank's rows only: no communication
        self._pair_rows, self._pair_cols, self._pair_keep, self._row_range = rows, cols, keep, (lo, hi)
        C_r = PETSc.Mat().createAIJ(size=K_r.getSizes(), csr=self._pair_csr(np.ones(keep.sum())), comm=e.comm)
        C_r.assemble()
        K_step = K_r.copy()
        K_step.axpy(1.0, C_r, structure=PETSc.Mat.Structure.DIFFERENT_NONZERO_PATTERN)
        return C_r, K_step

    def _pair_csr(self, values: np.ndarray):
        """This rank's rows of the pair blocks as CSR (indptr, global columns, values), summed."""
        import scipy.sparse

        lo, hi = self._row_range
        keep = self._pair_keep
        m = scipy.sparse.coo_matrix((values, (self._pair_rows[keep] - lo, self._pair_cols[keep])),
                                    shape=(hi - lo, self.engine._snes_for[2].getSize()[1])).tocsr()
        m.sort_indices()
        return (m.indptr.astype(PETSc.IntType), m.indices.astype(PETSc.IntType), m.data)

    def _positions_full(self, x_r: PETSc.Vec) -> np.ndarray:
        """(N, 3) the iterate on every rank (packing pairs may join nodes of two ranks)."""
        return (self.rl.positions_from_reduced(x_r) + self.slave_offset_flat).reshape(-1, 3)

    def reduced_residual(self, positions_flat: np.ndarray) -> np.ndarray:
        """g_r (pN) at (3 N,) positions (serial)."""
        _, _, _, g_r = self.engine._solver(self.rl)
        x_r = self.rl.create_reduced_vector()
        self.rl.set_reduced_from_positions(x_r, positions_flat)
        self.residual(None, x_r, g_r)
        return g_r.array.copy()

    def reduced_jacobian(self, positions_flat: np.ndarray):
        """K_r (Pa µm) at (3 N,) positions as a SciPy CSR matrix (serial)."""
        import scipy.sparse

        _, _, K_r, _ = self.engine._solver(self.rl)
        if self._packing_matrices is not None:
            K_r = self._packing_matrices[1]
        x_r = self.rl.create_reduced_vector()
        self.rl.set_reduced_from_positions(x_r, positions_flat)
        self.jacobian(None, x_r, K_r, None)
        indptr, indices, data = K_r.getValuesCSR()
        return scipy.sparse.csr_matrix((data, indices, indptr), shape=K_r.getSize())

    # positions: u = P x_r + (x_fixed - X) + the slaves' offsets
    def _set_u(self, x_r: PETSc.Vec) -> None:
        self.rl.prolongation.mult(x_r, self.u_full)
        self.engine._set_positions_owned(self.u_full.array + self.rl.fixed_offset_um + self.slave_offset_owned)

    def _bad_cells(self) -> np.ndarray:
        return self.engine.bad_cells_local()

    @contextlib.contextmanager
    def _timed(self, part: str):
        """Add the wall and CPU seconds of the block to timing[part] and timing[part + "_cpu"]."""
        t, c = time.perf_counter(), time.process_time()
        try:
            yield
        finally:
            self.timing[part] += time.perf_counter() - t
            self.timing[part + "_cpu"] += time.process_time() - c

    def residual(self, snes, x_r, g_r):
        with self._timed("assembly"):
            self._residual(x_r, g_r)

    def _residual(self, x_r, g_r):
        e = self.engine
        self._set_u(x_r)
        e.assemble_elastic_forces()
        n = self.u_full.getLocalSize()
        g = e._g_full.array[:n]
        g += self.drag_owned * (e.u.x.array[:n] - self.u_prev_owned)  # eq. 14, backward Euler
        if self.f_owned is not None:
            g -= self.f_owned
        if self.packing is not None:  # packing forces are external nodal forces (eq. 26)
            x = self._positions_full(x_r)
            f_i, _ = self.packing.forces(x)
            g -= self.packing.nodal_forces(x, f_i)[e.layout.owned_input_dofs]
        self.rl.prolongation.multTranspose(e._g_full, g_r)  # g_r = Pᵀ g
        self.bad_local = self._bad_cells()
        if self.r0 is None:
            self.force_scale = e.element_force_scale()

    def jacobian(self, snes, x_r, K_r, _pc):
        with self._timed("assembly"):
            self._jacobian(x_r)
        if snes is not None:  # factorize (or set up the AMG) here, so that it is timed apart from the solve
            with self._timed("factorization"):
                ksp = snes.getKSP()
                ksp.setOperators(K_r)
                ksp.getPC().setUp()  # numeric only while the Mat's nonzero pattern is unchanged

    def _jacobian(self, x_r):
        e = self.engine
        self._set_u(x_r)
        _, _, K_el, _ = e._solver(self.rl)  # builds K_r's pattern for this layout if it is new
        e.assemble_reduced_jacobian(self.drag_owned)  # K_el = K_r = Pᵀ (K + c/dt I) P, eq. 11-14
        if self._packing_matrices is not None:  # K_step = Pᵀ K P + Pᵀ C P, C the pair blocks of eq. (26)
            C_r, K_step = self._packing_matrices
            _, B = self.packing.forces(self._positions_full(x_r))
            values = self.packing.residual_blocks(B).ravel()[self._pair_keep]
            indptr, indices, data = self._pair_csr(values)
            C_r.zeroEntries()
            C_r.setValuesCSR(indptr, indices + 0, data, addv=PETSc.InsertMode.INSERT_VALUES)
            C_r.assemble()
            K_el.copy(K_step, structure=PETSc.Mat.Structure.SUBSET_NONZERO_PATTERN)
            K_step.axpy(1.0, C_r, structure=PETSc.Mat.Structure.SUBSET_NONZERO_PATTERN)

    def precheck(self, x_r, y, *args):
        """Halve an update that inverts an element (det Fe <= 0), as ``bespoke.newton``; SNES
        steps x <- x - y."""
        with self._timed("assembly"):  # det Fe checks count as assembly
            self._damp(x_r, y)

    def _damp(self, x_r, y):
        trial = x_r.duplicate()
        self.last_damped = False
        if self.options.inversion_backtracks <= 0:
            return
        trial.waxpy(-1.0, y, x_r)
        self._set_u(trial)
        if not self._any_bad():
            return
        for _ in range(self.options.inversion_backtracks):
            y.scale(0.5)
            trial.waxpy(-1.0, y, x_r)
            self._set_u(trial)
            if not self._any_bad():
                self.damped += 1
                self.last_damped = True
                return
        self.failure = (f"inverted element(s) (det Fe <= 0) after {len(self.update_norms) + 1} Newton iteration(s), "
                        f"the update halved {self.options.inversion_backtracks} times")

    def _any_bad(self) -> bool:
        return bool(self.engine.comm.allreduce(self._bad_cells().size, op=MPI.SUM))

    def converged(self, snes, it, norms):
        R = PETSc.SNES.ConvergedReason
        o = self.options
        x = snes.getSolution()
        if it > 0 and self.last_x is not None:
            local = float(np.max(np.abs(x.array - self.last_x), initial=0.0))
            self.update_norms.append(self.engine.comm.allreduce(local, op=MPI.MAX))
        self.last_x = x.array.copy()
        bad = self.engine.comm.allreduce(self.bad_local.size, op=MPI.SUM)
        if self.failure or bad:
            if not self.failure:
                self.failure = f"inverted element(s) (det Fe <= 0) after {it} Newton iteration(s)"
            return R.DIVERGED_FUNCTION_DOMAIN
        rnorm = snes.getFunction()[0].norm(PETSc.NormType.NORM_INFINITY)
        if not np.isfinite(rnorm):
            self.failure = "non-finite residual (NaN/inf)"
            return R.DIVERGED_FNORM_NAN
        self.residual_norms.append(float(rnorm))
        if self.r0 is None:
            self.r0 = max(rnorm, self.force_scale)
        small = rnorm <= max(o.residual_atol, o.residual_rtol * self.r0)
        if not small and it >= 2 and not self.last_damped:  # the residual's round-off floor (bespoke.newton)
            small = self.update_norms[-1] <= 1e-3 * o.update_tolerance_um and rnorm > 0.5 * self.residual_norms[-2]
        if (it == 0 and rnorm <= o.residual_atol) or (
                it > 0 and small and update_converged(self.update_norms, o, self.last_damped)):
            return R.CONVERGED_FNORM_ABS
        if it >= o.max_iterations:
            self.failure = (f"no convergence in {o.max_iterations} Newton iterations "
                            f"(last |dx| = {self.update_norms[-1]:.3g} µm, |g| = {rnorm:.3g} pN)")
            return R.DIVERGED_MAX_IT
        return R.ITERATING

    def run(self) -> SnesResult:
        e, rl = self.engine, self.rl
        _, snes, K_r, g_r = e._solver(rl)
        if self._packing_matrices is not None:
            K_r = self._packing_matrices[1]  # the step's extended pattern
        snes.setFunction(self.residual, g_r)
        snes.setJacobian(self.jacobian, K_r)
        snes.setConvergenceTest(self.converged)
        snes.setLineSearchPreCheck(self.precheck)
        snes.setTolerances(max_it=self.options.max_iterations + 1)
        x_r = rl.create_reduced_vector()
        rl.set_reduced_from_positions(x_r, self.x_prev_flat)  # x0 = x_{n-1} with the constraints enforced
        t, c = time.perf_counter(), time.process_time()
        error = ""
        try:
            snes.solve(None, x_r)
        except PETSc.Error as exc:  # e.g. a singular factorization: a failed step
            error = f"PETSc failed: {exc}"
        total, total_cpu = time.perf_counter() - t, time.process_time() - c
        # solve: all of SNES's time that is neither assembly nor factorization (KSPSolve, SNES's own work)
        self.timing["solve"] = max(total - self.timing["assembly"] - self.timing["factorization"], 0.0)
        self.timing["solve_cpu"] = max(total_cpu - self.timing["assembly_cpu"] - self.timing["factorization_cpu"], 0.0)
        self.timing["linear_iterations"] = int(snes.getLinearSolveIterations())
        reason = snes.getConvergedReason()
        converged = reason > 0 and not error and not self.failure
        bad = np.zeros(0, np.int64)
        if not converged:
            bad = np.unique(np.concatenate(e.comm.allgather(e.local_cells[self.bad_local]))).astype(np.int64)
            if not (self.failure or error):
                self.failure = f"SNES diverged ({_reason_name(reason)})"
        positions = rl.positions_from_reduced(x_r) + self.slave_offset_flat
        if not converged and not np.all(np.isfinite(positions)):
            positions = rl.reduced.with_fixed_values(self.x_prev_flat)  # never hand back NaN
        return SnesResult(bool(converged), int(snes.getIterationNumber()), positions, self.residual_norms,
                          self.update_norms, "" if converged else (self.failure or error), bad, dict(self.timing),
                          self.damped, int(reason))
