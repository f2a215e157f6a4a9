"""The FEniCSx engine: UFL forms, FFCx kernels and PETSc SNES, built from the same
``morphofold.problem.TissueProblem`` as the bespoke engine and interchangeable with it in the
time loop (``morphofold.engine.Engine``).

One backward-Euler sub-step (spec sections 2.1-2.3) solves, in the reduced unknowns x_r of the
constraints (x = P x_r + x_fixed, eq. 27-30),

    g_r(x_r) = Pᵀ [ g_elast(x; Fg) + sum_parts residual(x) ] = 0,
    K_r      = Pᵀ [ K_elast + sum_parts tangent(x) ] P

with g_elast, K_elast from the UFL forms of ``morphofold.fenicsx.forms`` (eq. 4, 7-13) and the
problem's parts (``morphofold.physics.terms``: drag c/dt (x - x_{n-1}) of eq. 14, applied
forces, packing, ...), the same NumPy code as on the bespoke engine. The forms' FFCx kernels
run cell by cell and their element tensors go straight into g and K_r
(``morphofold.fenicsx.cell_assembly``: K_r's COO pattern maps every element-matrix entry to its
reduced row and column, so Pᵀ K P is summed without a full K or a MatPtAP). PETSc SNES
(newtonls, basic line search) solves it (``morphofold.fenicsx.substep.FenicsxSubstep``) with the
linear solver of ``morphofold.fenicsx.linear_solvers`` (by default MUMPS LDLᵀ up to 1M reduced
unknowns, CG + GAMG above); the convergence test and the damping of an update are those of
``morphofold.convergence``, so both engines stop at the same iterate. Growth, the state
updaters and all state arrays are NumPy in the input mesh's order, identical on every rank.

Contact bindings (adhesion, node collapse, eq. 27-30) become constraints of a new prolongation
P, rebuilt only when the binding set changes (``reduced_layout_for``; ``binding_rebuild_s``
keeps the seconds of each rebuild). P has the slave row in its own rank and the master's column
in the master's, so master and slave may sit on different ranks.
"""

from __future__ import annotations

import itertools
import time
import weakref
from typing import NamedTuple

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

from morphofold.constraints import ReducedDofs
from morphofold.convergence import NewtonOptions
from morphofold.engine import SubstepResult
from morphofold.fenicsx import dolfinx_compat as compat
from morphofold.fenicsx.cell_assembly import CellKernels, ReducedMatrix
from morphofold.fenicsx.dofs import DofLayout, ReducedLayout
from morphofold.fenicsx.forms import grown_neo_hookean_forms
from morphofold.fenicsx.linear_solvers import linear_solver_options, rigid_body_modes, set_near_nullspace
from morphofold.fenicsx.reuse import LAGGED_KSP_OPTIONS, LAGGED_SNES_OPTIONS, FactorizationReuse
from morphofold.fenicsx.substep import FenicsxSubstep
from morphofold.first_iterate import StepHistory, check_first_iterate
from morphofold.physics.elastic_constants import lame_parameters
from morphofold.physics.element_fields import ElementFields, element_fields
from morphofold.problem import ProblemEngine, TissueProblem, problem_of

__all__ = ["FenicsxEngine", "FenicsxSubstep", "LayoutSolver", "DEFAULT_PETSC_OPTIONS"]

#: what SNES does unless the scenario's [solver] petsc_options say otherwise (the KSP/PC options
#: come from the linear solver, ``morphofold.fenicsx.linear_solvers``)
DEFAULT_PETSC_OPTIONS = {
    "snes_type": "newtonls",
    "snes_linesearch_type": "basic",
}

_prefix_counter = itertools.count()


class LayoutSolver(NamedTuple):
    """The PETSc objects of one reduced layout: its SNES, K_r and g_r."""

    layout: ReducedLayout
    snes: PETSc.SNES
    jacobian: PETSc.Mat
    residual: PETSc.Vec


class FenicsxEngine(ProblemEngine):
    """A problem on a DOLFINx mesh (``morphofold.engine.Engine``).

    ``FenicsxEngine(problem, ...)`` with a ``TissueProblem``, or ``FenicsxEngine(mesh, ...,
    **keywords)`` with the keywords of ``TissueProblem.build``; the engine's own settings:

    linear_solver: a name of ``morphofold.fenicsx.linear_solvers.LINEAR_SOLVER_OPTIONS`` or "auto"
        (direct or iterative by the number of reduced unknowns).
    petsc_options: PETSc options (without prefix) over ``DEFAULT_PETSC_OPTIONS`` and the linear
        solver's.
    comm: the MPI communicator to distribute the mesh over.
    quadrature_degree, reduced_volumetric: see ``morphofold.fenicsx.forms.grown_neo_hookean_forms``
        (default: the spec's 6-point rule for every term).
    factorization_reuse: "off" (a factorization per Newton iteration) or "lagged" (the last one
        preconditions GMRES on the current K_r, ``morphofold.fenicsx.reuse.FactorizationReuse``).
    first_iterate: "previous" (Newton starts at x_{n-1}) or "extrapolated" (at x_{n-1} + (dt_n /
        dt_{n-1}) (x_{n-1} - x_{n-2}) when that inverts no element and the parts allow the step
        to it, else at x_{n-1}: ``morphofold.first_iterate``).
    """

    def __init__(self, problem: TissueProblem | object, *, petsc_options: dict | None = None,
                 comm: MPI.Comm = MPI.COMM_WORLD, quadrature_degree: int | None = None,
                 reduced_volumetric: bool = False, linear_solver: str = "auto", factorization_reuse: str = "off",
                 first_iterate: str = "previous", **problem_keywords):
        self.problem = problem_of(problem, problem_keywords)
        self.factorization_reuse = FactorizationReuse(factorization_reuse)
        self.first_iterate = check_first_iterate(first_iterate)
        self.step_history = StepHistory()
        self.quadrature_degree = None if quadrature_degree is None else int(quadrature_degree)
        self.reduced_volumetric = bool(reduced_volumetric)
        #: seconds of each rebuild of P and the reduced system after the binding set changed
        self.binding_rebuild_s: list[float] = []

        # --- DOLFINx mesh, spaces, per-cell data --------------------------------------------
        self.comm = comm
        mesh = self.problem.mesh
        E = mesh.num_elements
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
        self.reduced_layout = ReducedLayout.build(self.layout, self.reduced, mesh.positions_um)
        self.residual_vector = compat.create_vector(self.forms.residual)
        with self.residual_vector.localForm() as local:
            if local.getSize() != self.layout.local_input_dofs.size:
                raise RuntimeError("the residual vector's local DOFs are not those of the DOF layout")
        #: the linear solver's resolved name ("mumps", "cg_gamg", ...; "auto" picks by size)
        self.linear_solver_name, solver_options = linear_solver_options(linear_solver, self.reduced.num_reduced)
        if self.factorization_reuse.lagged and solver_options.get("ksp_type") == "preonly":
            solver_options.update(LAGGED_KSP_OPTIONS)  # the factorization preconditions GMRES
        if self.factorization_reuse.lagged:
            # SNES sets the PC's reuse flag after each Jacobian from its lag: -1 keeps the last
            # factorization, which FenicsxSubstep.jacobian refreshes itself when it is due
            solver_options.update(LAGGED_SNES_OPTIONS)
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
        self._solver: LayoutSolver | None = None
        self._reduced_matrix: ReducedMatrix | None = None  # K_r of _solver's layout
        self._binding_layout: tuple[ReducedDofs, ReducedLayout] | None = None
        #: K_step and the block patterns of the current layout (``substep.StepBlocks``), kept across sub-steps
        self.step_blocks = None

    def fields(self, positions_um, growth_gradients) -> ElementFields:
        """Per-element stress and strain on the 6-point rule, for every input element (NumPy:
        morphofold.physics.element_fields; equal to the bespoke engine's JAX kernels)."""
        vol_q, dN_dX = self.problem.reference_quadrature()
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
        """The reduced layout with extra node bindings (k, 2) rows (master, slave) (adhesion,
        collapse: eq. 27-30; ``TissueProblem.reduced_for``); kept while the binding set is, so P
        (and, in ``solver_for``, K_r's COO pattern and the SNES) are rebuilt only when it changes."""
        t = time.perf_counter()
        reduced = self.problem.reduced_for(bindings)
        if reduced is self.problem.reduced:
            return self.reduced_layout
        if self._binding_layout is None or self._binding_layout[0] is not reduced:
            self._binding_layout = (reduced, ReducedLayout.build(self.layout, reduced, self.mesh.positions_um))
            self.solver_for(self._binding_layout[1])
            self.binding_rebuild_s.append(time.perf_counter() - t)
        return self._binding_layout[1]

    def solver_for(self, reduced_layout: ReducedLayout) -> LayoutSolver:
        """The SNES, K_r and g_r of ``reduced_layout``, built when the layout is new (K_r's nonzero
        pattern: every element-matrix entry and the owned diagonal, in the reduced unknowns, the
        pattern of Pᵀ (K + D) P); kept while the layout is."""
        if self._solver is None or self._solver.layout is not reduced_layout:
            if self._solver is not None:  # its MUMPS factors, K_r (with its COO maps) and g_r now
                for obj in (self._solver.snes, self._solver.jacobian, self._solver.residual):
                    obj.destroy()
            self._reduced_matrix = ReducedMatrix(reduced_layout.local_reduced_index, self.cells.cell_dofs,
                                                 self.layout.owned_input_dofs.size, reduced_layout.owned_reduced.size,
                                                 self.comm)
            K_r = self._reduced_matrix.mat
            g_r = reduced_layout.create_reduced_vector()
            snes = PETSc.SNES().create(self.comm)
            snes.setOptionsPrefix(self._prefix)
            snes.setFromOptions()
            if self.factorization_reuse.lagged:
                # a Krylov solve that fails (a stale factorization) is redone after a fresh one in
                # the pre-check (FenicsxSubstep.precheck), so SNES must not stop on it
                snes.setMaxLinearSolveFailures(10 ** 6)
            self.factorization_reuse.forget()
            if self.petsc_options.get("pc_type") == "gamg":  # elasticity's near-nullspace for AMG
                set_near_nullspace(K_r, rigid_body_modes(reduced_layout, self.mesh.positions_um))
            self._solver = LayoutSolver(reduced_layout, snes, K_r, g_r)
        return self._solver

    def solve_substep(self, previous_positions_um, growth_gradients, dt_s: float, extras: dict | None, *,
                      linear_solver=None, options: NewtonOptions = NewtonOptions()) -> tuple[SubstepResult, dict]:
        """One backward-Euler sub-step solved by SNES from x_{n-1} (``morphofold.engine.Engine``).
        ``linear_solver`` is ignored: the linear solver is PETSc's (``petsc_options``)."""
        step = self.substep_system(previous_positions_um, growth_gradients, dt_s, extras, options=options)
        result = step.run()
        self.collect_petsc_garbage()  # every rank ends every sub-step here: a collective point
        return result, step.prepared.counts

    def collect_petsc_garbage(self) -> None:
        """Destroy the PETSc objects that Python dropped on the engine's communicators (its own
        and the DOLFINx mesh's duplicate, on which P and its vectors live; PETSc keeps one list
        per communicator): petsc4py only queues them (``dolfinx_compat.collect_petsc_garbage``),
        and a Fig. 5G run queued a K_r with its COO maps (~30 MiB) at every new binding set.
        Collective."""
        for comm in (self.comm, self.dolfinx_mesh.comm):
            compat.collect_petsc_garbage(comm)

    def substep_system(self, previous_positions_um, growth_gradients, dt_s: float, extras: dict | None = None, *,
                       options: NewtonOptions = NewtonOptions()) -> FenicsxSubstep:
        """The reduced system of one sub-step with the problem's parts prepared (``FenicsxSubstep``;
        ``run`` solves it, ``reduced_residual`` / ``reduced_jacobian`` evaluate it)."""
        self.set_growth_gradients(growth_gradients)
        rl = self.reduced_layout_for(self.problem.bindings(extras))
        prepared = self.problem.substep(previous_positions_um, growth_gradients, dt_s, extras, rl.reduced)
        return FenicsxSubstep(self, rl, prepared, options)

    def make_linear_solver(self, name: str):
        """None: the linear solver is PETSc's, set by ``linear_solver`` and ``petsc_options``."""
        return None

    def evaluate_full(self, positions_flat: np.ndarray) -> np.ndarray:
        """(3 N,) elastic nodal forces g_elast(x) in input order (pN), for checks."""
        self.set_displacements_owned(self.layout.owned(positions_flat) - self.layout.owned(self.mesh.positions_um))
        self.assemble_elastic_forces()
        return self.layout.gather_full(self.residual_vector.array[: self.layout.owned_input_dofs.size].copy())

    def assemble_elastic_forces(self) -> None:
        """residual_vector = g_elast at the current u (owned entries complete), and ``element_forces``."""
        self.cells.tabulate(self._residual_kernel, out=self.element_forces)
        with self.residual_vector.localForm() as local:
            local.array[:] = self.cells.add_vectors(self.element_forces, local.getSize())
        self.residual_vector.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)

    def assemble_reduced_jacobian(self, diagonal_owned: np.ndarray) -> None:
        """K_r (of the current layout) = Pᵀ (K_elast + diag(diagonal_owned)) P at the current u;
        diagonal_owned: (owned DOFs,) the parts' diagonal (c/dt of eq. 14), Pa µm."""
        K = self._reduced_matrix
        self.cells.tabulate(self._jacobian_kernel, out=K.element_matrices)
        K.diagonal[:] = diagonal_owned
        K.assemble()

    def set_displacements_owned(self, u_owned: np.ndarray) -> None:
        """u (µm) of the owned DOFs, scattered to the ghosts."""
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
