"""The FEniCSx engine's part of the adjoint of a run (``morphofold.sensitivity``), with the same
interface as the bespoke engine's (``tangent_factor``, ``parts_tangent_product``,
``residual_pullback``).

For one converged backward-Euler sub-step the adjoint needs

- the reduced tangent K_r = Pᵀ (K_elast + the parts' tangents) P at the converged positions x_n,
  assembled as the sub-step's SNES assembles it (``FenicsxSubstep.jacobian``: the FFCx kernel
  cell by cell, the barrier's Hessian exact and its κ as it was), factorized by a PETSc KSP with
  the engine's linear solver options (MUMPS LDLᵀ by default; K_r is symmetric, so Kᵣᵀ λ = b is
  K_r λ = b);
- the pullback of the elastic residual g_elast(u; Fg⁻¹, det Fg, μ, λ) (eq. 4, 7-13) for a
  cotangent w: UFL differentiates the action a(u) = g_elast(u; v = w) of the engine's residual
  form, with respect to u (a P1 form: Kᵀ w) and to each DG0 coefficient (one DG0 form of 12
  values per cell: ∂a/∂Fg⁻¹ (9), ∂a/∂det Fg, ∂a/∂μ, ∂a/∂λ); both run cell by cell like the
  engine's kernels (``cell_assembly.CellKernels``). The chain rule to Fg is
  d(Fg⁻¹) = −Fg⁻¹ dFg Fg⁻¹ and d det Fg = det Fg Fg⁻ᵀ : dFg, to E and ν eq. 8;
- the drag's pullback (eq. 14) and the parts' tangents: the engine-neutral NumPy of
  ``morphofold.sensitivity.drag_adjoint`` and ``parts_adjoint``.

All arrays in and out are NumPy in the input mesh's order, identical on every rank: the cells of
each rank are pulled back there and summed over the ranks (``allreduce``), the reduced solve is
PETSc's, distributed, and its solution is gathered to every rank.
"""

from __future__ import annotations

import numpy as np
import ufl
from mpi4py import MPI
from petsc4py import PETSc

from morphofold.fenicsx import dolfinx_compat as compat
from morphofold.physics.elastic_constants import lame_parameters, lame_parameters_pullback
from morphofold.sensitivity.drag_adjoint import DragAdjoint
from morphofold.sensitivity.parts_adjoint import exact_hessians, parts_tangent_product

__all__ = ["FenicsxSensitivity", "AdjointSystem", "ReducedFactor"]

#: per cell in the coefficient form: Fg⁻¹ (row-major 9), det Fg, μ, λ
_COEFFICIENT_VALUES = 12


class AdjointSystem:
    """One sub-step's system as the adjoint driver reads it: ``reduced`` (the ``ReducedDofs``,
    NumPy in input order) and ``prepared`` (the parts of the sub-step)."""

    def __init__(self, substep):
        self.substep = substep
        self.reduced = substep.rl.reduced
        self.prepared = substep.prepared


class ReducedFactor:
    """K_r factorized by a PETSc KSP; ``solve`` maps reduced NumPy vectors (input order, the same
    on every rank) to reduced NumPy vectors."""

    def __init__(self, ksp: PETSc.KSP, layout):
        self.ksp, self.layout = ksp, layout

    def solve(self, rhs_reduced: np.ndarray) -> np.ndarray:
        rl = self.layout
        b = rl.create_reduced_vector()
        b.array[:] = np.asarray(rhs_reduced, float)[rl.owned_reduced]
        x = b.duplicate()
        self.ksp.solve(b, x)
        reason = self.ksp.getConvergedReason()
        if reason <= 0:
            raise RuntimeError(f"the adjoint solve with K_r failed (KSP reason {reason})")
        out = np.empty(rl.reduced.num_reduced)
        comm = rl.layout.comm
        for idx, vals in zip(comm.allgather(rl.owned_reduced), comm.allgather(x.array.copy())):
            out[idx] = vals
        b.destroy()
        x.destroy()
        return out


class FenicsxSensitivity:
    """What the adjoint of a run needs from a ``FenicsxEngine`` (one sub-step at a time)."""

    def __init__(self, engine):
        self.engine = engine
        self.comm = engine.comm
        self._drag = DragAdjoint(engine.problem)
        V = engine.u.function_space
        #: the cotangent w as a P1 Function (the pullbacks are linear in it)
        self.cotangent_fn = compat.function(V)
        action = ufl.action(engine.forms.residual_ufl, self.cotangent_fn)  # the test function v -> w
        coefficient_space = compat.cell_dg0_vector_space(engine.dolfinx_mesh, _COEFFICIENT_VALUES)
        q = ufl.TestFunction(coefficient_space)
        growth_inverse_direction = ufl.as_matrix([[q[3 * i + j] for j in range(3)] for i in range(3)])
        coefficient_form = (ufl.derivative(action, engine.growth_inverse_fn, growth_inverse_direction)
                            + ufl.derivative(action, engine.growth_det_fn, q[9])
                            + ufl.derivative(action, engine.shear_modulus_fn, q[10])
                            + ufl.derivative(action, engine.lame_lambda_fn, q[11]))
        positions_form = ufl.derivative(action, engine.u, ufl.TestFunction(V))  # Kᵀ w
        # the compiled forms are kept: their kernels' addresses point into the forms' JIT modules
        self._forms = compat.compile_form(coefficient_form), compat.compile_form(positions_form)
        self._coefficient_kernel, self._positions_kernel = (compat.cell_kernel_of_form(f) for f in self._forms)
        cells = engine.cells
        #: (local cells, 18) input DOF of each row of a cell's P1 vector
        self._cell_input_dofs = engine.layout.local_input_dofs[cells.cell_dofs]
        self._local_cells = engine.local_cells
        self._ksp: PETSc.KSP | None = None
        self._ksp_matrix: PETSc.Mat | None = None

    # --- the factorized tangent ----------------------------------------------------------------
    def tangent_factor(self, previous_positions_um, growth_gradients, dt_s: float, extras, positions_flat,
                       linear_solver=None, part_stiffness: dict | None = None):
        """(the sub-step's ``AdjointSystem``, the factorized K_r at x_n). ``part_stiffness``
        {part index: κ} puts back the parts' stiffness of the forward sub-step (the barrier's
        adaptive κ); a part's Hessian that the run projected onto PSD (the barrier's) is taken
        exact here. ``linear_solver`` (the driver's; None on this engine) is not used: K_r is
        factorized with the engine's PETSc options."""
        engine = self.engine
        # the previous backward sub-step's dropped PETSc objects (petsc4py only queues them;
        # every rank walks the same tape, so this is a collective point)
        engine.collect_petsc_garbage()
        terms = engine.problem.terms
        adaptive = {index: terms[index].adaptive for index in part_stiffness or {}}
        try:
            for index in adaptive:
                terms[index].adaptive = False  # κ as it was in the forward sub-step, not raised again
            step = engine.substep_system(previous_positions_um, growth_gradients, dt_s, extras)
            for index, kappa in (part_stiffness or {}).items():
                terms[index].stiffness = kappa
            exact_hessians(step.prepared.terms)
            x_r = step.rl.create_reduced_vector()
            step.rl.set_reduced_from_positions(x_r, np.asarray(positions_flat, float))
            K = step._jacobian_matrix()  # K_r, or K_step with the parts' blocks: what SNES factorizes
            step.jacobian(None, x_r, K, None)  # assembles K at x_r (no SNES: no factorization there)
            x_r.destroy()
        finally:
            for index, flag in adaptive.items():
                terms[index].adaptive = flag
        return AdjointSystem(step), ReducedFactor(self._factorized(K), step.rl)

    def _factorized(self, K: PETSc.Mat) -> PETSc.KSP:
        """A KSP on K with the engine's linear solver: a direct factorization is applied once
        (preonly; the lagged reuse's GMRES is not needed for an exact solve), an iterative one
        is converged to 1e-12 relative."""
        if self._ksp is None:
            self._release_forward_factorization()
            ksp = PETSc.KSP().create(self.comm)
            ksp.setOptionsPrefix(self.engine._prefix)
            ksp.setFromOptions()
            if ksp.getPC().getType() in ("cholesky", "lu"):
                ksp.setType("preonly")
            else:
                ksp.setTolerances(rtol=1e-12, atol=0.0, max_it=10000)
            self._ksp = ksp
        elif self._ksp_matrix is not K:
            # another Mat (a new binding layout's K_r, a sub-step's K_step), perhaps of another
            # size: the KSP's work vectors and the factorization's analysis are rebuilt
            self._ksp.reset()
        self._ksp_matrix = K
        self._ksp.setOperators(K)
        self._ksp.setUp()  # the factorization (numeric only while K's nonzero pattern is the same)
        return self._ksp

    def _release_forward_factorization(self) -> None:
        """Free the forward run's last factorization (held by its SNES): the backward pass has its
        own, and two of them would double the solver's memory."""
        solver = self.engine._solver
        if solver is not None:
            solver.snes.getKSP().reset()
            self.engine.factorization_reuse.forget()  # a later sub-step factorizes afresh

    # --- the parts and the residual's pullback ---------------------------------------------------
    def parts_tangent_product(self, system: AdjointSystem, positions_flat, vector_full) -> np.ndarray:
        """(3N,) the parts' tangent (all but drag, which the pullback holds) times a full vector."""
        return parts_tangent_product(system.prepared, positions_flat, vector_full)

    def _gathered_cells(self, per_cell: np.ndarray, num_elements: int) -> np.ndarray:
        """(E, k) values per input element from every rank's (local cells, k) values."""
        out = np.zeros((num_elements, per_cell.shape[1]))
        out[self._local_cells] = per_cell
        return self.comm.allreduce(out, op=MPI.SUM) if self.comm.size > 1 else out

    def residual_pullback(self, positions_um, previous_positions_um, growth_gradients, youngs_modulus_pa,
                          poisson_ratio, apical_viscosity, basal_viscosity, dt_s: float, cotangent_full):
        """The cotangents (x̄_n (N, 3), x̄_{n-1} (N, 3), F̄g (E, 3, 3), Ē, ν̄, η̄_apical, η̄_basal (E,))
        of the full residual g_elast(x_n; Fg, μ(E, ν), λ(E, ν)) + c(x_{n-1}; η)/Δt (x_n − x_{n-1})
        (eq. 4-14) for the cotangent (3N,): the elastic part by UFL's derivatives, the drag by hand."""
        engine = self.engine
        x, x_prev = np.asarray(positions_um, float), np.asarray(previous_positions_um, float)
        w = np.asarray(cotangent_full, float).reshape(-1)
        fg = np.asarray(growth_gradients, float)
        n, num_elements = x.shape[0], fg.shape[0]
        layout = engine.layout
        engine.set_growth_gradients(fg)
        engine.set_displacements_owned(layout.owned(x.reshape(-1)) - layout.owned(engine.mesh.positions_um))
        self.cotangent_fn.x.array[:] = w[layout.local_input_dofs]  # owned and ghost DOFs: w is on every rank
        cells = engine.cells
        # x̄_n (elastic) = Kᵀ w, summed from the cells' vectors at their input DOFs
        kw = cells.tabulate(self._positions_kernel)
        xn_bar = np.bincount(self._cell_input_dofs.ravel(), weights=kw.ravel(), minlength=3 * n)
        if self.comm.size > 1:
            xn_bar = self.comm.allreduce(xn_bar, op=MPI.SUM)
        bars = self._gathered_cells(cells.tabulate(self._coefficient_kernel), num_elements)
        inverse_bar, det_bar, mu_bar, lam_bar = bars[:, :9].reshape(-1, 3, 3), bars[:, 9], bars[:, 10], bars[:, 11]
        inverse = np.linalg.inv(fg)
        inverse_t = np.swapaxes(inverse, 1, 2)
        # d(Fg⁻¹) = −Fg⁻¹ dFg Fg⁻¹  ->  F̄g = −Fg⁻ᵀ (Fg⁻¹)‾ Fg⁻ᵀ;  d det Fg = det Fg Fg⁻ᵀ : dFg
        fg_bar = -inverse_t @ inverse_bar @ inverse_t + (det_bar * np.linalg.det(fg))[:, None, None] * inverse_t
        E, nu = np.asarray(youngs_modulus_pa, float), np.asarray(poisson_ratio, float)
        # eq. 8: μ = E / (2 (1 + ν)), λ = E ν / ((1 + ν)(1 − 2ν))
        e_bar, nu_bar = lame_parameters_pullback(E, nu, mu_bar, lam_bar)
        # the DG0 μ, λ the forms hold are those of E, ν (the run's): the derivative above is at them
        mu, lam = lame_parameters(E, nu)
        held_mu, held_lam = engine._lame_pa
        if not (np.allclose(mu, held_mu, rtol=1e-14, atol=0) and np.allclose(lam, held_lam, rtol=1e-14, atol=0)):
            raise ValueError("the pullback's E, ν are not the engine's")
        xn_drag, xp_bar, eta_apical_bar, eta_basal_bar = self._drag.pullback(
            x, x_prev, apical_viscosity, basal_viscosity, dt_s, w)
        return (xn_bar.reshape(n, 3) + xn_drag, xp_bar, fg_bar, e_bar, nu_bar, eta_apical_bar, eta_basal_bar)
