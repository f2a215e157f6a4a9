"""One sub-step of the FEniCSx engine: its reduced system and the SNES callbacks (residual,
Jacobian, the update pre-check, the convergence test of ``morphofold.convergence``).

The problem's parts (``morphofold.physics.terms``) enter as on the bespoke engine: at every
residual the iterate is gathered to every rank (``ReducedLayout.positions_from_reduced``), each
part's (3N,) residual is summed and the owned rows are added to g before g_r = Pᵀ g; their
diagonals go into K_r's diagonal, and their blocks (node pairs of packing, eq. 26; any stencil),
mapped to the reduced unknowns (Pᵀ C P, this rank's rows only), into a matrix of the sub-step's
extended pattern: K_step = K_r + C_r. The blocks' DOFs may change between iterates: each new
set gets its C_r pattern (kept by the DOFs' bytes) and K_step's pattern grows to hold it.

Every update SNES proposes is first shortened to the parts' ``max_step_fraction`` and then, if
it inverts an element, halved (``inversion_damping``), in the line search's pre-check.
"""

from __future__ import annotations

import contextlib
import hashlib
import time
from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse
from mpi4py import MPI
from petsc4py import PETSc

from morphofold.convergence import (
    NON_FINITE_RESIDUAL,
    NewtonOptions,
    inversion_damping,
    inversion_failure,
    iterate_converged,
    no_convergence_failure,
)
from morphofold.engine import SubstepResult
from morphofold.fenicsx.dofs import ReducedLayout
from morphofold.fenicsx.step_matrix import BlockEntries, StepMatrix
from morphofold.physics.terms import gathered_tangents, term_couples_nodes
from morphofold.problem import PreparedSubstep

if TYPE_CHECKING:
    from morphofold.fenicsx.engine import FenicsxEngine

__all__ = ["FenicsxSubstep"]

_KEPT_BLOCK_PATTERNS = 4  # C_r patterns kept per sub-step (an active set that flips back and forth)
_STEP_PATTERN_GROWTH = 2.0  # K_step's pattern restarts from K_r's when it holds more than this x K_r's nonzeros


def _block_entries(rl: ReducedLayout, block_dofs: list[np.ndarray], K_r: PETSc.Mat) -> BlockEntries:
    """The blocks' entries of one set of block DOFs in the reduced unknowns, this rank's rows."""
    rows, cols = [], []
    for dofs in block_dofs:  # (P, k) input DOFs
        red = rl.reduced.dof_map[dofs]  # reduced unknown (master of a slave), -1 fixed
        glob = np.where(red >= 0, rl.petsc_index[np.maximum(red, 0)], -1)  # PETSc index
        k = dofs.shape[1]
        rows.append(np.broadcast_to(glob[:, :, None], glob.shape + (k,)).ravel())
        cols.append(np.broadcast_to(glob[:, None, :], glob.shape + (k,)).ravel())
    return BlockEntries(np.concatenate(rows), np.concatenate(cols), K_r.getOwnershipRange(), K_r.getSize()[1])


class StepBlocks:
    """K_step (K_r's pattern + the blocks') and the block patterns of one reduced layout. With
    ``factorization_reuse = "lagged"`` kept across sub-steps while the layout is: K_step's
    pattern only grows (the union of the block patterns seen; a barrier's pairs change from
    iterate to iterate), so MUMPS's symbolic analysis of it is redone only when new block DOFs
    extend it, and only at a refactorization. Otherwise one per sub-step (the pattern, and so
    MUMPS's ordering and round-off, of the sub-step's own blocks only)."""

    def __init__(self, layout: ReducedLayout):
        self.layout = layout
        self.step_matrix: StepMatrix | None = None
        self.patterns: dict[bytes, BlockEntries] = {}
        self.pc_version = 0  # the step matrix's pattern version the PC last saw
        self.layout_nonzeros = float("inf")  # K_r's, set with step_matrix

    def outgrown(self) -> bool:
        """K_step holds more than ``_STEP_PATTERN_GROWTH`` x K_r's nonzeros (blocks of old contacts)."""
        if self.step_matrix is None:
            return False
        return self.step_matrix.mat.getInfo()["nz_allocated"] > _STEP_PATTERN_GROWTH * self.layout_nonzeros

    def destroy(self) -> None:
        if self.step_matrix is not None:
            self.step_matrix.destroy()
        self.patterns.clear()
        self.step_matrix = None


class FenicsxSubstep:
    """One sub-step's reduced system and its SNES callbacks (``run`` solves it)."""

    def __init__(self, engine: "FenicsxEngine", rl: ReducedLayout, prepared: PreparedSubstep,
                 options: NewtonOptions):
        self.engine, self.rl, self.options = engine, rl, options
        self.prepared = prepared
        self.x_prev_flat = prepared.context.previous_positions_um.reshape(-1)
        # the binding acts on increments (spec 2.6.2): a slave keeps its offset from its master
        # at x_{n-1} (zero unless the tissue was turned between steps: tissue_realignment)
        red = rl.reduced
        offset = np.zeros(red.num_full)
        x_prev = np.asarray(self.x_prev_flat, float)
        offset[red.slave_dofs] = x_prev[red.slave_dofs] - x_prev[red.master_dofs]
        self.slave_offset_flat = offset  # (3 N,) µm, morphofold order
        self.slave_offset_owned = engine.layout.owned(offset)
        self.timing = {k: 0.0 for k in ("assembly", "factorization", "solve", "assembly_cpu", "factorization_cpu",
                                        "solve_cpu")}
        self.timing["factorizations"] = 0  # numeric factorizations (or AMG set-ups) of K_r
        self.timing["linear_iterations_redone"] = 0  # Krylov iterations after a failed lagged solve
        self.timing["extrapolated_start"] = 0  # 1: Newton started from the extrapolated iterate
        self.dt_s = float(prepared.context.dt_s)
        self._snes: PETSc.SNES | None = None
        self.residual_norms: list[float] = []
        self.update_norms: list[float] = []
        self.r0 = None
        self.damped = 0
        self.last_damped = False
        self.failure = ""
        self.bad_local = np.zeros(0, np.int64)
        self.last_x: np.ndarray | None = None
        self.u_full = rl.prolongation.createVecLeft()
        self._owned_dofs = engine.layout.owned_input_dofs
        self._couples = any(term_couples_nodes(t) for t in prepared.terms)
        blocks = engine.step_blocks
        if blocks is None or blocks.layout is not rl or not engine.factorization_reuse.lagged or blocks.outgrown():
            if blocks is not None:
                blocks.destroy()
            blocks = engine.step_blocks = StepBlocks(rl)
        self._blocks = blocks  # K_step, when a part has blocks, and the block patterns

    @property
    def packing(self):
        """The prepared packing part (``morphofold.contact.terms.PreparedPacking``), or None."""
        return self.prepared.term("packing")

    # --- the parts ---------------------------------------------------------------------------------
    def _positions_full(self, x_r: PETSc.Vec) -> np.ndarray:
        """(3 N,) the iterate on every rank (a part may join nodes of two ranks)."""
        return self.rl.positions_from_reduced(x_r) + self.slave_offset_flat

    def _add_parts_residual(self, x_r: PETSc.Vec, g_owned: np.ndarray) -> None:
        """g_owned += the owned rows of each part's residual at x_r, part by part (pN)."""
        x = self._positions_full(x_r)
        for term in self.prepared.terms:
            g_owned += term.residual(x)[self._owned_dofs]

    def _jacobian_matrix(self) -> PETSc.Mat:
        """The matrix SNES factorizes: K_r, or K_step (K_r's pattern + the blocks') with blocks."""
        K_r = self.engine.solver_for(self.rl).jacobian
        if not self._couples:
            return K_r
        if self._blocks.step_matrix is None:
            self._blocks.step_matrix = StepMatrix(K_r)
            self._blocks.layout_nonzeros = K_r.getInfo()["nz_allocated"]
        return self._blocks.step_matrix.mat

    def _add_blocks(self, block_dofs: list[np.ndarray], blocks: list[np.ndarray]) -> None:
        """K_step = K_r + C_r of these blocks; K_step's pattern grows when the block DOFs are new."""
        K_r = self.engine.solver_for(self.rl).jacobian
        digest = hashlib.blake2b(digest_size=16)
        for d in block_dofs:
            digest.update(bytes(str(d.shape), "ascii"))
            digest.update(np.ascontiguousarray(d).tobytes())
        key = digest.digest()  # 16 bytes a pattern: K_step's history of patterns stays small
        patterns = self._blocks.patterns
        pattern = patterns.get(key)
        self._jacobian_matrix()
        step = self._blocks.step_matrix
        if pattern is None:
            if len(patterns) >= _KEPT_BLOCK_PATTERNS:
                step.forget(patterns.pop(next(iter(patterns))))  # K_step keeps its entries
            pattern = patterns[key] = _block_entries(self.rl, block_dofs, K_r)
        # the union of the patterns, in the same Mat object that SNES holds
        step.assemble(K_r, pattern, np.concatenate([np.asarray(b, float).ravel() for b in blocks]))

    # --- checks (serial) ---------------------------------------------------------------------------
    def reduced_residual(self, positions_flat: np.ndarray) -> np.ndarray:
        """g_r (pN) at (3 N,) positions (serial)."""
        g_r = self.engine.solver_for(self.rl).residual
        x_r = self.rl.create_reduced_vector()
        self.rl.set_reduced_from_positions(x_r, positions_flat)
        self.residual(None, x_r, g_r)
        return g_r.array.copy()

    def reduced_jacobian(self, positions_flat: np.ndarray):
        """K_r (Pa µm) at (3 N,) positions as a SciPy CSR matrix (serial)."""
        K = self._jacobian_matrix()
        x_r = self.rl.create_reduced_vector()
        self.rl.set_reduced_from_positions(x_r, positions_flat)
        self.jacobian(None, x_r, K, None)
        indptr, indices, data = K.getValuesCSR()
        return scipy.sparse.csr_matrix((data, indices, indptr), shape=K.getSize())

    # --- SNES callbacks ----------------------------------------------------------------------------
    # positions: u = P x_r + (x_fixed - X) + the slaves' offsets
    def _set_u(self, x_r: PETSc.Vec) -> None:
        self.rl.prolongation.mult(x_r, self.u_full)
        self.engine.set_displacements_owned(self.u_full.array + self.rl.fixed_offset_um + self.slave_offset_owned)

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
        g = e.residual_vector.array[:n]  # a view: the owned entries of g
        self._add_parts_residual(x_r, g)
        self.rl.prolongation.multTranspose(e.residual_vector, g_r)  # g_r = Pᵀ g
        self.bad_local = e.bad_cells_local()
        if self.r0 is None:
            self.force_scale = e.element_force_scale()

    def jacobian(self, snes, x_r, K_r, _pc):
        with self._timed("assembly"):
            self._jacobian(x_r)
        if snes is not None:  # factorize (or set up the AMG) here, so that it is timed apart from the solve
            with self._timed("factorization"):
                ksp = snes.getKSP()
                step = self._blocks.step_matrix
                if step is not None and step.version != self._blocks.pc_version:
                    # K_step was re-preallocated: under MPI its nonzero state (the sum of its local
                    # blocks') may repeat an old one, so the PC is handed another matrix first,
                    # which makes its next set-up a symbolic one (PCSetOperators)
                    ksp.setOperators(self.engine.solver_for(self.rl).jacobian)
                    self._blocks.pc_version = step.version
                ksp.setOperators(K_r)
                reuse = self.engine.factorization_reuse
                if reuse.refactorize(self.dt_s):  # else the last one preconditions the Krylov solve
                    self._factorize(ksp.getPC())

    def _factorize(self, pc) -> None:
        pc.setReusePreconditioner(False)
        pc.setUp()  # numeric only while the Mat's nonzero pattern is unchanged
        self.engine.factorization_reuse.factorized(self.dt_s)
        self.timing["factorizations"] += 1

    def _check_krylov_solve(self, y) -> None:
        """With a lagged factorization: note how the Krylov solve went, and redo a failed one
        after a fresh factorization (SNES would otherwise give the sub-step up)."""
        reuse = self.engine.factorization_reuse
        if not reuse.lagged or self._snes is None:
            return
        ksp = self._snes.getKSP()
        converged = ksp.getConvergedReason() > 0
        reuse.after_krylov_solve(ksp.getIterationNumber(), converged)
        if not converged:
            with self._timed("factorization"):
                self._factorize(ksp.getPC())
            ksp.solve(self._snes.getFunction()[0], y)
            self.timing["linear_iterations_redone"] += int(ksp.getIterationNumber())

    def _jacobian(self, x_r):
        e = self.engine
        self._set_u(x_r)
        e.solver_for(self.rl)  # builds K_r's pattern for this layout if it is new
        x = self._positions_full(x_r)
        diagonal, block_dofs, blocks = gathered_tangents(self.prepared.terms, x)
        n_owned = self._owned_dofs.size
        e.assemble_reduced_jacobian(np.zeros(n_owned) if diagonal is None else diagonal[self._owned_dofs])
        if block_dofs:  # K_step = Pᵀ K P + Pᵀ C P, C the parts' blocks (eq. 26 for packing)
            self._add_blocks(block_dofs, blocks)
        elif self._couples and self._blocks.step_matrix is not None:
            self._blocks.step_matrix.assemble(e.solver_for(self.rl).jacobian)

    def precheck(self, x_r, y, *args):
        """Shorten the update to the parts' step limit, then halve it while it inverts an element
        (det Fe <= 0), as the bespoke Newton; SNES steps x <- x - y."""
        self._check_krylov_solve(y)
        with self._timed("assembly"):  # step limits and det Fe checks count as assembly
            self.last_damped = False
            self._limit(x_r, y)
            self._damp(x_r, y)

    def _limit(self, x_r, y):
        if not self.prepared.limits_step:
            return
        trial = x_r.duplicate()
        trial.waxpy(-1.0, y, x_r)
        x = self._positions_full(x_r)
        alpha = self.prepared.max_step_fraction(x, self._positions_full(trial) - x)
        trial.destroy()  # now, not on PETSc's garbage list (dolfinx_compat.collect_petsc_garbage)
        alpha = self.engine.comm.allreduce(alpha, op=MPI.MIN)  # every rank sees the same arrays; to be sure
        if alpha < 1.0:
            y.scale(alpha)
            self.damped += 1
            self.last_damped = True

    def _damp(self, x_r, y):
        if self.options.inversion_backtracks <= 0:
            return
        trial = x_r.duplicate()
        try:
            trial.waxpy(-1.0, y, x_r)
            self._set_u(trial)
            if not self._any_bad():
                return

            def admissible(alpha: float) -> bool:
                trial.waxpy(-alpha, y, x_r)
                self._set_u(trial)
                return not self._any_bad()

            alpha = inversion_damping(admissible, self.options)
        finally:
            trial.destroy()
        if alpha is not None:
            y.scale(alpha)
            if not self.last_damped:
                self.damped += 1
            self.last_damped = True
            return
        y.scale(0.5 ** self.options.inversion_backtracks)  # as the halvings left it
        self.failure = inversion_failure(len(self.update_norms) + 1, self.options.inversion_backtracks)

    def _any_bad(self) -> bool:
        return bool(self.engine.comm.allreduce(self.engine.bad_cells_local().size, op=MPI.SUM))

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
                self.failure = inversion_failure(it)
            return R.DIVERGED_FUNCTION_DOMAIN
        rnorm = snes.getFunction()[0].norm(PETSc.NormType.NORM_INFINITY)
        if not np.isfinite(rnorm):
            self.failure = NON_FINITE_RESIDUAL
            return R.DIVERGED_FNORM_NAN
        self.residual_norms.append(float(rnorm))
        if self.r0 is None:
            self.r0 = max(rnorm, self.force_scale)
        if iterate_converged(it, self.residual_norms, self.update_norms, self.r0, o, self.last_damped):
            return R.CONVERGED_FNORM_ABS
        if it >= o.max_iterations:
            self.failure = no_convergence_failure(o, self.update_norms[-1], rnorm)
            return R.DIVERGED_MAX_IT
        return R.ITERATING

    def _start_extrapolated(self, x_r: PETSc.Vec) -> None:
        """x_r = the extrapolated first iterate (``StepHistory``) when every element keeps
        det Fe > 0 there and the parts allow the whole step to it from x_{n-1} (a contact
        barrier's collision-free fraction, packing's limit); else x_r stays x_{n-1}."""
        guess = self.engine.step_history.extrapolated(self.x_prev_flat, self.dt_s, self.rl.reduced)
        if guess is None:
            return
        trial = x_r.duplicate()
        try:
            self.rl.set_reduced_from_positions(trial, guess)
            start = self._positions_full(x_r)
            if self.prepared.limits_step:
                alpha = self.prepared.max_step_fraction(start, self._positions_full(trial) - start)
                if self.engine.comm.allreduce(alpha, op=MPI.MIN) < 1.0:
                    return
            self._set_u(trial)
            if self._any_bad():
                return
            trial.copy(x_r)
            self.timing["extrapolated_start"] = 1
        finally:
            trial.destroy()

    def run(self) -> SubstepResult:
        e, rl = self.engine, self.rl
        solver = e.solver_for(rl)
        snes, g_r = solver.snes, solver.residual
        K = self._jacobian_matrix()
        snes.setFunction(self.residual, g_r)
        snes.setJacobian(self.jacobian, K)
        snes.setConvergenceTest(self.converged)
        snes.setLineSearchPreCheck(self.precheck)
        snes.setTolerances(max_it=self.options.max_iterations + 1)
        self._snes = snes
        x_r = rl.create_reduced_vector()
        rl.set_reduced_from_positions(x_r, self.x_prev_flat)  # x0 = x_{n-1} with the constraints enforced
        if e.first_iterate == "extrapolated":
            self._start_extrapolated(x_r)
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
        if converged:
            e.step_history.remember(self.x_prev_flat, positions, self.dt_s)
        if not converged and not np.all(np.isfinite(positions)):
            positions = rl.reduced.with_fixed_values(self.x_prev_flat)  # never hand back NaN
        return SubstepResult(bool(converged), int(snes.getIterationNumber()), positions, self.residual_norms,
                             self.update_norms, "" if converged else (self.failure or error), bad, dict(self.timing),
                             self.damped, int(reason))


def _reason_name(reason: int) -> str:
    """PETSc's name of a SNESConvergedReason code, e.g. DIVERGED_LINEAR_SOLVE."""
    names = {v: k for k, v in vars(PETSc.SNES.ConvergedReason).items() if k.isupper()}
    name = names.get(reason, str(reason))
    return {"DIVERGED_FNORM_NAN": NON_FINITE_RESIDUAL}.get(name, name)
