"""The extrapolated first iterate (``[solver] first_iterate = "extrapolated"``, issue 25) on the
bespoke engine: the same sub-steps to the Newton tolerance in fewer Newton iterations, on two
slabs pushed into each other against the IPC barrier (its collision-free step limit decides
whether the extrapolated iterate may be used); and ``StepHistory``'s extrapolation itself."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from contact_meshes import pushed_slab_engine  # noqa: E402
from slab import SuperLUSolver  # noqa: E402

from morphofold.bespoke.engine import BespokeEngine  # noqa: E402
from morphofold.config.schema.contact import ContactSection  # noqa: E402
from morphofold.constraints import DofConstraints  # noqa: E402
from morphofold.convergence import NewtonOptions  # noqa: E402
from morphofold.first_iterate import StepHistory, check_first_iterate  # noqa: E402
from morphofold.simulation.stepper import advance  # noqa: E402
from morphofold.state import TissueState  # noqa: E402

OPTIONS = NewtonOptions(update_tolerance_um=1e-11, residual_rtol=1e-12)


def _pushed_slabs(first_iterate: str, barrier: bool, steps: int = 12):
    """Two facing slabs pushed together by 2 pN per node, against the barrier (d̂ = 0.1 µm) or
    through each other without contact: (final positions (N, 3) µm, Newton iterations,
    extrapolated starts, the mesh)."""
    contact = ContactSection(barrier={"activation_distance_um": 0.1}) if barrier else None
    mesh, engine = pushed_slab_engine(BespokeEngine, contact, gap_um=0.4, shift_xy=(0.13, 0.07),
                                      first_iterate=first_iterate)
    state = TissueState.initial(mesh.positions_um, mesh.num_elements)
    its = starts = 0
    for _ in range(steps):
        state, report = advance(engine, state, 0.1, linear_solver=SuperLUSolver(), options=OPTIONS)
        its += report.newton_iterations
        starts += int(report.timings_s.get("extrapolated_start", 0))
    return state.positions_um, its, starts, mesh


@pytest.mark.parametrize("barrier", [False, True], ids=["no contact", "barrier"])
def test_bespoke_extrapolated_first_iterate_gives_todays_positions(barrier):
    ref, ref_its, ref_starts, mesh = _pushed_slabs("previous", barrier)
    new, its, starts, _ = _pushed_slabs("extrapolated", barrier)
    assert ref_starts == 0 and starts > 0
    assert np.max(np.abs(new - ref)) < 10 * OPTIONS.update_tolerance_um
    assert np.max(np.abs(ref - mesh.positions_um)) > 0.2  # the slabs moved
    if not barrier:  # a smooth motion: the extrapolation starts Newton nearer the solution
        assert its < ref_its


def test_step_history_extrapolates_the_increment_under_this_substeps_constraints():
    h = StepHistory()
    x1 = np.arange(6.0)
    assert h.extrapolated(x1, 10.0) is None  # nothing yet
    h.remember(x1 - 1.0, x1, 10.0)  # every DOF moved +1 µm in 10 s
    np.testing.assert_allclose(h.extrapolated(x1, 5.0), x1 + 0.5)  # half the step: half the increment
    assert h.extrapolated(x1 + 1e-12, 5.0) is None  # moved between steps (a state updater)
    # DOF 0 fixed, DOF 5 a slave of DOF 2 in this sub-step: the fixed one stays, the slave moves with its master
    reduced = DofConstraints(6).fix(np.array([0]), np.array([0.0])).bind(np.array([5]), np.array([2])).reduce()
    h.remember(x1 - np.array([0.0, 1.0, 2.0, 3.0, 4.0, 7.0]), x1, 10.0)
    np.testing.assert_allclose(h.extrapolated(x1, 10.0, reduced) - x1, [0.0, 1.0, 2.0, 3.0, 4.0, 2.0])


def test_an_unknown_first_iterate_is_refused():
    with pytest.raises(ValueError, match="first_iterate"):
        check_first_iterate("sideways")
