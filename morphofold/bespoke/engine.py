"""The bespoke engine: JAX element kernels, SciPy sparse assembly and morphofold's own Newton.

Built from a ``morphofold.problem.TissueProblem`` (or from a mesh and the problem's keywords),
it adds the elasticity (``ElasticModel``, eq. 4-13) and the reduced sparse assembly, and turns a
state into the nonlinear problem of one backward-Euler sub-step (``BespokeSubstep``):

    g_r(x) = N_rᵀ [ g_elast(x; Fg_n) + sum_parts residual(x) ],
    K_r    = N_rᵀ [ K_elast + sum_parts tangent(x) ] N_r

with the problem's parts (``morphofold.physics.terms``: drag c/dt (x - x_{n-1}) of eq. 14,
applied forces, packing, ...) added by one loop: their diagonals into the element pattern's
diagonal, their blocks through the pattern extended by the blocks' DOFs (``BlockScatter``,
cached by the block DOFs).

With ``factorization_reuse = "lagged"`` the engine keeps the last factorization of K_r across
Newton iterations and sub-steps as GMRES's preconditioner (``morphofold.bespoke.lagged``).
"""

from __future__ import annotations

import numpy as np

from morphofold.bespoke.assembly import BlockScatter, ReducedAssembler
from morphofold.bespoke.elasticity import ElasticModel, ElementFields
from morphofold.bespoke.lagged import LaggedFactorization
from morphofold.bespoke.neohookean import lame_parameters
from morphofold.bespoke.newton import Evaluation, newton_solve
from morphofold.constraints import ReducedDofs
from morphofold.convergence import NewtonOptions
from morphofold.engine import SubstepResult
from morphofold.first_iterate import StepHistory, check_first_iterate
from morphofold.physics.terms import gathered_tangents
from morphofold.problem import PreparedSubstep, ProblemEngine, TissueProblem, problem_of

__all__ = ["BespokeEngine", "BespokeSubstep"]


class BespokeSubstep:
    """The nonlinear system of one sub-step, evaluated by the Newton solver (``newton_solve``)."""

    def __init__(self, engine: "BespokeEngine", prepared: PreparedSubstep, assembler: ReducedAssembler):
        self.engine = engine
        self.prepared = prepared
        self.reduced: ReducedDofs = prepared.context.constraints
        self.assembler = assembler
        self.growth_gradients = prepared.context.growth_gradients
        self.dt_s = prepared.context.dt_s
        self.previous_positions_flat = prepared.context.previous_positions_um.reshape(-1)
        self.counts = prepared.counts
        self._scatter: tuple[bytes, BlockScatter] | None = None

    @property
    def packing(self):
        """The prepared packing part (``morphofold.contact.terms.PreparedPacking``), or None."""
        return self.prepared.term("packing")

    @property
    def drag_diagonal_full(self) -> np.ndarray:
        """(3N,) c_i / dt per DOF of eq. 14, Pa µm."""
        return self.prepared.term("drag").diagonal

    def max_step_fraction(self, positions_flat: np.ndarray, update_flat: np.ndarray) -> float:
        """The parts' step limit of an update (1.0 when no part limits it)."""
        return self.prepared.max_step_fraction(positions_flat, update_flat)

    def _block_scatter(self, block_dofs: list[np.ndarray]) -> BlockScatter:
        """The element pattern extended by these blocks' DOFs, kept while they stay the same."""
        key = b"".join(np.ascontiguousarray(d, np.int64).tobytes() + bytes(str(d.shape), "ascii") for d in block_dofs)
        if self._scatter is None or self._scatter[0] != key:
            self._scatter = (key, BlockScatter(self.assembler, block_dofs))
        return self._scatter[1]

    def evaluate(self, positions_flat: np.ndarray, *, with_matrix: bool) -> Evaluation:
        elastic = self.engine.elastic
        x = positions_flat.reshape(-1, 3)
        nodal = None
        for term in self.prepared.terms:  # the parts' residuals, summed in the problem's order
            r = term.residual(positions_flat)
            nodal = np.array(r, float) if nodal is None else nodal + r
        if with_matrix:
            g_e, K_e, min_je = elastic.residual_and_tangent(x, self.growth_gradients)
            diagonal, block_dofs, blocks = gathered_tangents(self.prepared.terms, positions_flat)
            if block_dofs:
                K = self._block_scatter(block_dofs).matrix(K_e, diagonal, blocks)
            else:
                K = self.assembler.matrix(K_e, diagonal)
        else:
            g_e, min_je = elastic.residual(x, self.growth_gradients)
            K = None
        return Evaluation(self.assembler.vector(g_e, nodal), K, min_je, float(np.max(np.abs(g_e), initial=0.0)))


class BespokeEngine(ProblemEngine):
    """A problem on the bespoke engine (``morphofold.engine.Engine``).

    ``BespokeEngine(problem)`` with a ``TissueProblem``, or ``BespokeEngine(mesh, **keywords)``
    with the keywords of ``TissueProblem.build`` (youngs_modulus_pa, poisson_ratio, viscosities,
    constraints, growth_sources, applied_forces_pn, state_updaters, contact, growth_rules, terms).
    ``factorization_reuse``: "off" (a factorization per Newton iteration) or "lagged" (the last
    one preconditions GMRES on the current K_r: ``morphofold.bespoke.lagged``).
    """

    def __init__(self, problem: TissueProblem | object, *, first_iterate: str = "previous",
                 factorization_reuse: str = "off", **problem_keywords):
        self.problem = problem_of(problem, problem_keywords)
        #: the kept factorization of K_r and when it is refreshed ("off": never kept)
        self.factorization_reuse = LaggedFactorization(factorization_reuse)
        #: where Newton starts a sub-step ("previous" or "extrapolated": ``morphofold.first_iterate``)
        self.first_iterate = check_first_iterate(first_iterate)
        self.step_history = StepHistory()
        mesh = self.problem.mesh
        mu, lam = lame_parameters(self.problem.youngs_modulus_pa, self.problem.poisson_ratio)
        self.elastic = ElasticModel(mesh.positions_um, mesh.elements, mu, lam)
        self.assembler = ReducedAssembler(mesh.elements, self.problem.reduced)
        self._bound_assembler: tuple[ReducedDofs, ReducedAssembler] | None = None

    def assembler_for(self, reduced: ReducedDofs) -> ReducedAssembler:
        """The assembler of ``reduced`` (the problem's reduced DOFs with a binding set), coarsened
        from the element pattern; kept while the binding set is."""
        if reduced is self.problem.reduced:
            return self.assembler
        if self._bound_assembler is None or self._bound_assembler[0] is not reduced:
            self._bound_assembler = (reduced, self.assembler.coarsened(reduced))
        return self._bound_assembler[1]

    def reduced_for(self, bindings: np.ndarray) -> tuple[ReducedDofs, ReducedAssembler]:
        """Reduced DOFs and assembler with extra node bindings (k, 2) (master, slave)."""
        reduced = self.problem.reduced_for(bindings)
        return reduced, self.assembler_for(reduced)

    def substep_system(self, previous_positions_um, growth_gradients, dt_s: float,
                       extras: dict | None = None) -> BespokeSubstep:
        """The sub-step's nonlinear problem; ``extras`` (the state's) carry the contact bindings."""
        prepared = self.problem.substep(previous_positions_um, growth_gradients, dt_s, extras)
        return BespokeSubstep(self, prepared, self.assembler_for(prepared.context.constraints))

    def solve_substep(self, previous_positions_um, growth_gradients, dt_s: float, extras: dict | None, *,
                      linear_solver, options: NewtonOptions) -> tuple[SubstepResult, dict]:
        """One backward-Euler sub-step solved by Newton from x_{n-1}, or from the extrapolated
        first iterate (``first_iterate``) (``morphofold.engine.Engine``)."""
        problem = self.substep_system(previous_positions_um, growth_gradients, dt_s, extras)
        x_prev = np.asarray(previous_positions_um, float).reshape(-1)
        x0 = self._first_iterate(problem, x_prev, dt_s)
        result = newton_solve(problem, x0, linear_solver=linear_solver, options=options,
                              lagged=self.factorization_reuse, dt_s=dt_s)
        result.timings_s["extrapolated_start"] = int(x0 is not x_prev)
        if result.converged:
            self.step_history.remember(x_prev, result.positions_flat, dt_s)
        return result, problem.counts

    def _first_iterate(self, problem: BespokeSubstep, x_prev: np.ndarray, dt_s: float) -> np.ndarray:
        """The extrapolated iterate when it is admissible (det Fe > 0 everywhere and the parts
        allow the whole step to it from x_{n-1}), else x_{n-1} itself."""
        if self.first_iterate != "extrapolated":
            return x_prev
        guess = self.step_history.extrapolated(x_prev, dt_s, problem.reduced)
        if guess is None or problem.max_step_fraction(x_prev, guess - x_prev) < 1.0:
            return x_prev
        if not np.all(problem.evaluate(guess, with_matrix=False).min_det_fe > 0):
            return x_prev
        return guess

    def make_linear_solver(self, name: str):
        """The scenario's [solver] linear_solver (``morphofold.bespoke.linear``)."""
        from morphofold.bespoke.linear import make_solver

        return make_solver(name)

    def fields(self, positions_um, growth_gradients) -> ElementFields:
        return self.elastic.fields(positions_um, growth_gradients)
