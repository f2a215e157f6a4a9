"""The bespoke engine's lagged factorization (``[solver] factorization_reuse = "lagged"``, issue
25, ``morphofold.bespoke.lagged``): the same Newton path (iterations per step, positions within
the Newton tolerance) with far fewer factorizations, on the default demo (through the scenario's
key), on two slabs pushed against the IPC barrier (K_r's pattern changes between iterates) and on
slabs that adhere (new binding sets); the refactorization rules on small matrices; and "off"
bit-identical with the Newton loop without the option."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from contact_meshes import facing_slabs, pushed_slab_engine  # noqa: E402

import morphofold  # noqa: E402
from morphofold.bespoke.engine import BespokeEngine  # noqa: E402
from morphofold.bespoke.lagged import LaggedFactorization  # noqa: E402
from morphofold.bespoke.linear import LinearSolverError, SuperLUSolver  # noqa: E402
from morphofold.bespoke.newton import newton_solve  # noqa: E402
from morphofold.config.schema.contact import ContactSection  # noqa: E402
from morphofold.constraints import DofConstraints  # noqa: E402
from morphofold.contact.model import ADHESION_KEY, COLLAPSE_KEY  # noqa: E402
from morphofold.convergence import NewtonOptions  # noqa: E402
from morphofold.growth import UniformGrowth  # noqa: E402
from morphofold.simulation.simulation import Simulation  # noqa: E402
from morphofold.simulation.stepper import advance  # noqa: E402
from morphofold.state import TissueState  # noqa: E402

DEMO = Path(__file__).resolve().parents[2] / "demos" / "default.toml"
OPTIONS = NewtonOptions(update_tolerance_um=1e-11, residual_rtol=1e-12)


def _total(reports, key):
    return sum(int(r.timings_s.get(key, 0)) for r in reports)


def _demo(reuse: str, steps: int = 4):
    scenario = morphofold.load_scenario(DEMO)
    solver = scenario.solver.model_copy(update={"engine": "bespoke", "factorization_reuse": reuse})
    sim = Simulation(scenario.model_copy(update={"solver": solver}))
    return sim, [sim.step() for _ in range(steps)]


def test_default_demo_lagged_takes_the_same_newton_path_with_few_factorizations():
    ref, ref_reports = _demo("off")
    new, new_reports = _demo("lagged")
    assert new.model.factorization_reuse.mode == "lagged"  # the scenario's key reached the engine
    assert [r.newton_iterations_per_substep for r in new_reports] == [r.newton_iterations_per_substep
                                                                        for r in ref_reports]
    tol = ref.scenario.solver.update_tolerance_um
    assert np.max(np.abs(new.positions_um - ref.positions_um)) < tol
    assert np.max(np.abs(ref.positions_um - ref.mesh.positions_um)) > 0.1  # the demo moves
    its = sum(r.newton_iterations for r in ref_reports)
    assert _total(ref_reports, "factorizations") == its  # off: one per Newton iteration
    assert _total(new_reports, "factorizations") <= 3  # one dt, one binding set: 1-2 (a stale one)
    assert _total(new_reports, "linear_iterations") > its  # GMRES did the solves


def _pushed(reuse: str, barrier: bool, dts=(0.1,) * 12):
    contact = ContactSection(barrier={"activation_distance_um": 0.1}) if barrier else None
    mesh, engine = pushed_slab_engine(BespokeEngine, contact, gap_um=0.4, shift_xy=(0.13, 0.07),
                                      factorization_reuse=reuse)
    state = TissueState.initial(mesh.positions_um, mesh.num_elements)
    solver, reports = SuperLUSolver(), []
    for dt in dts:
        state, report = advance(engine, state, dt, linear_solver=solver, options=OPTIONS)
        reports.append(report)
    return state.positions_um, reports, mesh


@pytest.mark.parametrize("barrier", [False, True], ids=["no contact", "barrier"])
def test_pushed_slabs_lagged_take_the_same_newton_path(barrier):
    ref, ref_reports, mesh = _pushed("off", barrier)
    new, new_reports, _ = _pushed("lagged", barrier)
    assert [r.newton_iterations_per_substep for r in new_reports] == [r.newton_iterations_per_substep
                                                                        for r in ref_reports]
    assert np.max(np.abs(new - ref)) < 10 * OPTIONS.update_tolerance_um
    assert np.max(np.abs(ref - mesh.positions_um)) > 0.2  # the slabs moved
    # without contact one factorization serves the whole run; against the barrier (K_r's pattern
    # changes with the pairs) GMRES climbs past 8 iterations now and then
    assert _total(new_reports, "factorizations") <= (1 if not barrier else _total(ref_reports, "factorizations") / 4)


def test_a_new_dt_refactorizes():
    _, reports, _ = _pushed("lagged", False, dts=(0.1, 0.1, 0.1, 0.05, 0.05))
    assert [_total([r], "factorizations") for r in reports] == [1, 0, 0, 1, 0]


def _adhering(reuse: str, steps: int = 10):
    """Two slabs thickening into each other (apical faces 1.2 µm apart, basal faces fixed), their
    apical nodes adhering (and collapsing) between steps: (positions, reports, per sub-step its
    reduced DOFs (the binding set) and factorizations, bindings at the end)."""
    mesh = facing_slabs(3, 3, 1, lx=6.0, ly=6.0, lz=2.0, gap_um=1.2, shift_xy=(0.1, 0.0))
    basal = np.flatnonzero(mesh.node_surface == 0)
    constraints = DofConstraints(mesh.num_dofs).fix((3 * basal[:, None] + np.arange(3)).ravel(),
                                                    mesh.positions_um[basal].ravel())
    engine = BespokeEngine(
        mesh, youngs_modulus_pa=100.0, poisson_ratio=0.29, apical_viscosity_pa_s_per_um=1000.0,
        basal_viscosity_pa_s_per_um=10.0, constraints=constraints, factorization_reuse=reuse,
        growth_sources=[UniformGrowth((0.0, 0.0, 0.5), 0.0, 0.0, 1e9, np.ones(mesh.num_elements, bool))],
        contact=ContactSection(packing=True, adhesion=True, collapse=True),
    )
    substeps = []
    solve_substep = engine.solve_substep

    def logged(previous, fg, dt_s, extras, **keywords):
        reduced = engine.problem.reduced_for(engine.problem.bindings(extras))  # the sub-step's (cached)
        result, counts = solve_substep(previous, fg, dt_s, extras, **keywords)
        substeps.append((reduced, int(result.timings_s["factorizations"])))
        return result, counts

    engine.solve_substep = logged
    state = TissueState.initial(mesh.positions_um, mesh.num_elements)
    solver, reports = SuperLUSolver(), []
    for _ in range(steps):
        state, report = advance(engine, state, 360.0, linear_solver=solver, options=OPTIONS)
        reports.append(report)
    bindings = sum(np.asarray(state.extras.get(k, np.zeros((0, 2)))).size for k in (ADHESION_KEY, COLLAPSE_KEY))
    return state.positions_um, reports, substeps, bindings


def test_a_new_binding_set_refactorizes():
    ref, ref_reports, ref_substeps, ref_bindings = _adhering("off")
    new, reports, substeps, bindings = _adhering("lagged")
    assert bindings == ref_bindings > 0
    assert [r.newton_iterations_per_substep for r in reports] == [r.newton_iterations_per_substep
                                                                   for r in ref_reports]
    assert np.max(np.abs(new - ref)) < 10 * OPTIONS.update_tolerance_um
    changes = [k for k in range(1, len(substeps)) if substeps[k][0] is not substeps[k - 1][0]]
    assert changes and substeps[changes[0]][0].num_reduced < substeps[0][0].num_reduced  # nodes bound
    assert all(substeps[k][1] >= 1 for k in changes)  # a new binding set: a factorization of its own
    assert _total(reports, "factorizations") < _total(ref_reports, "factorizations") / 3


# --- the rules on small matrices -----------------------------------------------------------------


def _laplacian(c: float, n: int = 200) -> sp.csr_matrix:
    """1D Laplacian + c I: SPD for c > 0, indefinite for c < 0 (eigenvalues in (c, 4 + c))."""
    return (sp.diags([-np.ones(n - 1), 2 * np.ones(n), -np.ones(n - 1)], [-1, 0, 1]) + c * sp.eye(n)).tocsr()


def _solve(lagged, solver, matrix, layout="A", dt_s=1.0):
    timing = {"factorization": 0.0, "solve": 0.0}
    b = np.random.default_rng(1).standard_normal(matrix.shape[0])
    x = lagged.solve(solver, matrix, b, layout=layout, dt_s=dt_s, timing=timing)
    residual = np.linalg.norm(matrix @ x - b) / np.linalg.norm(b)
    return timing.get("factorizations", 0), timing.get("linear_iterations", 0), timing.get("krylov_failures", 0), residual


class _OneFactorizationAtATime:
    """SuperLU under the contract of the backends that overwrite their storage (PARDISO,
    CHOLMOD, QDLDL: ``morphofold.bespoke.linear``): an earlier factorization raises once the
    solver object has factorized another matrix."""

    name = "superlu"

    def __init__(self):
        self._solver, self._generation = SuperLUSolver(), 0

    def factorize(self, matrix):
        self._generation += 1
        factor, generation, owner = self._solver.factorize(matrix), self._generation, self

        class Factor:
            shape = matrix.shape

            def solve(self, rhs):
                if owner._generation != generation:
                    raise LinearSolverError("stale factorisation")
                return factor.solve(rhs)

        return Factor()


def test_refactorization_rules():
    lagged, solver = LaggedFactorization("lagged"), _OneFactorizationAtATime()
    assert _solve(lagged, solver, _laplacian(1.0))[0] == 1  # nothing kept yet
    f, its, _, res = _solve(lagged, solver, _laplacian(1.1))  # a nearby K_r: GMRES on the kept factor
    assert f == 0 and 1 <= its <= 8 and res < 1e-10
    assert _solve(lagged, solver, _laplacian(1.1), dt_s=0.5)[0] == 1  # a new dt
    assert _solve(lagged, solver, _laplacian(1.1), layout="B", dt_s=0.5)[0] == 1  # a new binding set
    assert _solve(lagged, solver, _laplacian(1.1, 150), layout="B", dt_s=0.5)[0] == 1  # another size
    f, its, _, res = _solve(lagged, solver, _laplacian(4.0, 150), layout="B", dt_s=0.5)  # far: > 8 iterations
    assert f == 0 and its > 8 and res < 1e-10
    assert _solve(lagged, solver, _laplacian(4.0, 150), layout="B", dt_s=0.5)[0] == 1  # ... so refactorized next
    # indefinite against an SPD factor: GMRES fails in 60 iterations, the solve is redone exactly
    f, its, failures, res = _solve(lagged, solver, _laplacian(-0.5, 150), layout="B", dt_s=0.5)
    assert (f, its, failures) == (1, 60, 1) and res < 1e-13
    # the solver object factorized another matrix since (an adjoint's K_r): the kept factor is stale
    solver.factorize(_laplacian(2.0, 150))
    f, _, failures, res = _solve(lagged, solver, _laplacian(-0.5, 150), layout="B", dt_s=0.5)
    assert (f, failures) == (1, 1) and res < 1e-13


def test_off_never_keeps_a_factorization():
    lagged, solver = LaggedFactorization("off"), SuperLUSolver()
    assert [_solve(lagged, solver, _laplacian(1.0))[:2] for _ in range(3)] == [(1, 0)] * 3
    with pytest.raises(ValueError, match="factorization_reuse"):
        LaggedFactorization("sometimes")


@pytest.mark.parametrize("contact", [None, ContactSection(packing={"force_per_volume_pa_per_um": 100.0})],
                         ids=["no contact", "packing"])
def test_off_is_bit_identical_with_the_newton_loop_without_the_option(contact):
    """Sub-steps of the engine with "off" against ``newton_solve`` called as before the option
    (no ``lagged``), from the same states: the same bits; "lagged" is not (GMRES's round-off), so
    the comparison can tell the two paths apart. (Not on the barrier scene: ipctk's threaded sums
    make two runs of the same code differ by ~4e-16 µm.)"""
    runs = {}
    for reuse in ("off", "lagged", None):
        keywords = {} if reuse is None else {"factorization_reuse": reuse}
        mesh, engine = pushed_slab_engine(BespokeEngine, contact, gap_um=0.4, shift_xy=(0.13, 0.07), **keywords)
        x, fg, extras, solver, out = mesh.positions_um, np.tile(np.eye(3), (mesh.num_elements, 1, 1)), {}, \
            SuperLUSolver(), []
        for _ in range(8):
            if reuse is None:
                problem = engine.substep_system(x, fg, 0.1, extras)
                result = newton_solve(problem, x.reshape(-1), linear_solver=solver, options=OPTIONS)
            else:
                result, _ = engine.solve_substep(x, fg, 0.1, extras, linear_solver=solver, options=OPTIONS)
            assert result.converged
            x = result.positions_flat.reshape(-1, 3)
            out.append((x.copy(), list(result.residual_norms)))
        runs[reuse] = out
    for (x_off, r_off), (x_before, r_before) in zip(runs["off"], runs[None]):
        assert np.array_equal(x_off, x_before) and r_off == r_before
    assert not all(np.array_equal(a[0], b[0]) for a, b in zip(runs["lagged"], runs[None]))
    assert max(np.max(np.abs(a[0] - b[0])) for a, b in zip(runs["lagged"], runs[None])) < 1e-9
