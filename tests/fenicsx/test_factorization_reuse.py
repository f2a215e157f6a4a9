"""The FEniCSx engine's reuse options (issue 25: ``[solver] factorization_reuse = "lagged"``,
``first_iterate = "extrapolated"``) solve the same sub-steps: final positions equal those of a
factorization per Newton iteration from x_{n-1} within the Newton tolerance, on the default demo
and on the contact scenes (packing blocks, adhesion/collapse bindings: new K_r patterns and new
prolongations; the IPC barrier, whose block pattern changes between Newton iterates), with fewer
factorizations, fewer MUMPS symbolic analyses and no more Newton iterations."""

from __future__ import annotations

import functools
import gc
import weakref
from pathlib import Path

import numpy as np
import pytest
from mpi_contact_scene import OPTIONS, barrier_scene, binding_scene, packing_scene  # noqa: E402
from petsc4py import PETSc  # noqa: E402

import morphofold  # noqa: E402
from morphofold.fenicsx import dolfinx_compat  # noqa: F401  (DOLFINx through the compat module)
from morphofold.fenicsx.engine import FenicsxEngine  # noqa: E402
from morphofold.fenicsx.reuse import FactorizationReuse  # noqa: E402
from morphofold.first_iterate import StepHistory  # noqa: E402
from morphofold.simulation.simulation import Simulation  # noqa: E402

DEMO = Path(__file__).resolve().parents[2] / "demos" / "default.toml"


def _demo(reuse: str, first: str, steps: int):
    scenario = morphofold.load_scenario(DEMO)
    solver = scenario.solver.model_copy(update={"engine": "fenicsx", "factorization_reuse": reuse,
                                                "first_iterate": first})
    sim = Simulation(scenario.model_copy(update={"solver": solver}))
    reports = [sim.step() for _ in range(steps)]
    return sim, reports


def _total(reports, key):
    return sum(int(r.timings_s.get(key, 0)) for r in reports)


def test_default_demo_reuse_gives_todays_positions_with_fewer_factorizations():
    steps = 4
    ref, ref_reports = _demo("off", "previous", steps)
    new, new_reports = _demo("lagged", "extrapolated", steps)
    tol = ref.scenario.solver.update_tolerance_um  # per sub-step; 4 steps, each within it
    assert np.max(np.abs(new.positions_um - ref.positions_um)) < steps * tol
    # the demo moves (the comparison is not of two resting tissues): 1e-3 µm or more
    assert np.max(np.abs(ref.positions_um - ref.mesh.positions_um)) > 1e-3
    assert _total(ref_reports, "factorizations") == sum(r.newton_iterations for r in ref_reports)
    assert _total(new_reports, "factorizations") < _total(ref_reports, "factorizations") / 2
    assert sum(r.newton_iterations for r in new_reports) <= sum(r.newton_iterations for r in ref_reports)
    # every step after the first started from the extrapolated iterate
    assert _total(new_reports, "extrapolated_start") == steps - 1


@pytest.mark.parametrize("scene", [packing_scene, binding_scene, barrier_scene], ids=["packing", "bindings", "barrier"])
def test_contact_scenes_reuse_gives_todays_positions(scene):
    ref, ref_pairs, ref_bindings, _ = scene(FenicsxEngine)
    lagged = functools.partial(FenicsxEngine, factorization_reuse="lagged", first_iterate="extrapolated")
    new, pairs, bindings, engine = scene(lagged)
    # the same bindings (their order is that of near-equal distances: round-off may swap two)
    assert pairs == ref_pairs and set(map(tuple, bindings)) == set(map(tuple, ref_bindings))
    assert np.max(np.abs(new - ref)) < 10 * OPTIONS.update_tolerance_um
    # contact is active: packing pairs, bindings, or the barrier holding the walls apart (the
    # forces push each node 0.25 µm or more)
    assert ref_pairs > 0 or ref_bindings.size > 0 or np.max(np.abs(ref - engine.mesh.positions_um)) > 0.2


def _factorizations(engine_class, scene):
    """(symbolic analyses, numeric factorizations) MUMPS made in ``scene`` (PETSc's event log)."""
    PETSc.Log.begin()
    symbolic, numeric = PETSc.Log.Event("MatCholFctrSym"), PETSc.Log.Event("MatCholFctrNum")
    before = symbolic.getPerfInfo()["count"], numeric.getPerfInfo()["count"]
    scene(engine_class)
    return symbolic.getPerfInfo()["count"] - before[0], numeric.getPerfInfo()["count"] - before[1]


def test_barrier_pairs_changing_between_iterates_need_few_analyses_with_the_lagged_factorization():
    """The barrier's pairs, and so K_step's pattern, change between Newton iterates; the reduced
    unknowns do not, so the last factorization stays a valid preconditioner and K_step's
    pattern (kept across sub-steps, the union of the pairs seen) needs a new symbolic analysis
    only at a refactorization that meets new pairs."""
    off = _factorizations(FenicsxEngine, barrier_scene)
    lagged = _factorizations(functools.partial(FenicsxEngine, factorization_reuse="lagged",
                                               first_iterate="extrapolated"), barrier_scene)
    assert off[1] > 50 and off[0] > 12  # a factorization per iterate, an analysis per sub-step or more (12 steps)
    assert lagged[1] < off[1] / 3
    assert lagged[0] <= lagged[1] and lagged[0] < off[0] / 2


def test_an_extrapolated_iterate_that_inverts_an_element_falls_back_to_the_previous_positions():
    mesh = packing_scene(FenicsxEngine, steps=0)[3].mesh
    fg = np.tile(np.eye(3), (mesh.num_elements, 1, 1))
    x = mesh.positions_um.reshape(-1)
    positions = {}
    for first in ("extrapolated", "previous"):
        engine = packing_scene(functools.partial(FenicsxEngine, first_iterate=first), steps=0)[3]
        # a "last step" whose extrapolation mirrors z about the mean (z -> 2 m - z): every prism inverted
        start = mesh.positions_um.copy()
        start[:, 2] = 3 * start[:, 2] - 2 * start[:, 2].mean()
        engine.step_history.remember(start.reshape(-1), x, 0.1)
        result, _ = engine.solve_substep(mesh.positions_um, fg, 0.1, None, options=OPTIONS)
        assert result.converged
        assert result.timings_s["extrapolated_start"] == 0
        positions[first] = result.positions_flat
    np.testing.assert_array_equal(positions["extrapolated"], positions["previous"])


def test_step_history_extrapolates_linearly_and_only_from_where_it_ended():
    h = StepHistory()
    x0, x1 = np.zeros(3), np.array([1.0, 2.0, 3.0])
    assert h.extrapolated(x1, 10.0) is None  # nothing yet
    h.remember(x0, x1, 10.0)
    np.testing.assert_allclose(h.extrapolated(x1, 5.0), 1.5 * x1)  # half the step: half the increment
    assert h.extrapolated(x1 + 1e-12, 5.0) is None  # moved between steps (a state updater)


def test_factorization_reuse_refactorizes_on_new_dt_and_slow_krylov():
    r = FactorizationReuse("lagged")
    assert r.refactorize(900.0)  # none yet
    r.factorized(900.0)
    assert not r.refactorize(900.0)
    assert r.refactorize(450.0)  # drag c/dt on the diagonal changed
    r.after_krylov_solve(r.max_krylov_iterations, True)
    assert not r.refactorize(900.0)
    r.after_krylov_solve(r.max_krylov_iterations + 1, True)
    assert r.refactorize(900.0)
    off = FactorizationReuse("off")
    off.factorized(900.0)
    assert off.refactorize(900.0)  # "off": at every Newton iteration
    with pytest.raises(ValueError, match="factorization_reuse"):
        FactorizationReuse("sometimes")



def test_caches_keyed_by_binding_set_keep_only_the_current_one():
    """Each new binding set (adhesion, collapse) builds its reduced DOFs, P, K_r's pattern, a
    SNES and a MUMPS analysis; the caches keyed by binding set (``TissueProblem.reduced_for``,
    ``FenicsxEngine.reduced_layout_for`` and ``solver_for``) hold the current one only, so the
    late contact steps of a long run do not keep every old system alive."""
    engine = binding_scene(FenicsxEngine, steps=0)[3]
    free = np.flatnonzero(engine.mesh.node_surface != 0)  # not the held basal nodes
    layouts, reduced = [], []
    for k in range(4):  # four binding sets, one after the other (each builds P, K_r's pattern, a SNES)
        bindings = np.array([[free[k], free[k + 4]]])
        layout = engine.reduced_layout_for(bindings)
        assert layout.reduced is engine.problem.reduced_for(bindings)  # the same system, not a rebuild
        layouts.append(weakref.ref(layout))
        reduced.append(weakref.ref(layout.reduced))
        del layout
    gc.collect()
    assert len(engine.binding_rebuild_s) == 4
    # the last binding set's layout and reduced DOFs live; the three before are freed
    assert [r() is not None for r in layouts] == [False, False, False, True]
    assert [r() is not None for r in reduced] == [False, False, False, True]
    assert engine._solver.layout is layouts[-1]()
