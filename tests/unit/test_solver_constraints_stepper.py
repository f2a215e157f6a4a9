"""Master-slave constraints, step halving and step failure (issue 2, Solver)."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from slab import SuperLUSolver, slab_mesh  # noqa: E402

from morphofold.bespoke.engine import BespokeEngine
from morphofold.constraints import ConstraintError, DofConstraints, standard_constraints
from morphofold.convergence import NewtonOptions
from morphofold.growth import UniformGrowth
from morphofold.simulation.stepper import StepFailedError, advance
from morphofold.state import TissueState


def test_binding_chains_resolve_to_one_master_and_fixed_groups_propagate():
    c = DofConstraints(12).bind([3], [0]).bind([6], [3]).bind([9], [6]).fix([1], 5.0).bind([4], [1])
    red = c.reduce()
    assert red.dof_map[3] == red.dof_map[6] == red.dof_map[9] == red.dof_map[0] >= 0
    assert red.dof_map[1] == -1 and red.dof_map[4] == -1  # the slave of a fixed DOF is fixed too
    assert red.num_reduced == 12 - 3 - 2
    x = red.enforce(np.arange(12.0))
    assert x[3] == x[6] == x[9] == 0.0 and x[1] == x[4] == 5.0
    g = np.arange(12.0)
    gr = red.reduce_vector(g)
    assert gr[red.dof_map[0]] == 0 + 3 + 6 + 9  # N^T g sums the slaves' forces onto the master
    assert gr.sum() == pytest.approx(g.sum() - 1 - 4)


def test_conflicting_fixed_values_are_an_error():
    with pytest.raises(ConstraintError, match="fixed to two values"):
        DofConstraints(6).fix([0], 1.0).fix([3], 2.0).bind([3], [0]).reduce()
    with pytest.raises(ConstraintError, match="out of range"):
        DofConstraints(6).fix([6], 1.0)


def test_no_bending_columns_keep_xy_and_symmetry_line_keeps_y():
    mesh = slab_mesh(3, 2, 3, lx=3.0, ly=2.0, lz=1.0)
    growth = UniformGrowth((0.3, 0.1, 0.0), 0.0, 0.0, 1e9, mesh.element_centres_um()[:, 0] > 1.5)
    model = BespokeEngine(mesh, youngs_modulus_pa=50.0, poisson_ratio=0.3, apical_viscosity_pa_s_per_um=100.0,
                        basal_viscosity_pa_s_per_um=100.0, constraints=standard_constraints(mesh),
                        growth_sources=[growth])
    state, _ = advance(model, TissueState.initial(mesh.positions_um, mesh.num_elements), 3600.0,
                       linear_solver=SuperLUSolver())
    x = state.positions_um
    moved = np.abs(x - mesh.positions_um).max()
    assert moved > 1e-3
    for col in mesh.node_columns:
        if mesh.node_on_circumference[col[0]]:
            assert np.abs(x[col, :2] - x[col[0], :2]).max() < 1e-12
    sym = mesh.node_on_symmetry_line
    assert np.abs(x[sym, 1]).max() < 1e-14
    interior_cols = [c for c in mesh.node_columns if not mesh.node_on_circumference[c[0]]]
    assert max(np.abs(x[c, :2] - x[c[0], :2]).max() for c in interior_cols) > 1e-6  # free columns tilt


def _violent_model(mesh, rate):
    growth = UniformGrowth((rate, 0.0, 0.0), 0.0, 0.0, 1e9, mesh.element_centres_um()[:, 0] > 1.0)
    return BespokeEngine(mesh, youngs_modulus_pa=50.0, poisson_ratio=0.45, apical_viscosity_pa_s_per_um=1e4,
                       basal_viscosity_pa_s_per_um=1e4, constraints=standard_constraints(mesh),
                       growth_sources=[growth])


def test_failed_step_is_retried_with_half_the_step():
    mesh = slab_mesh(4, 2, 2, lx=4.0, ly=2.0, lz=1.0)
    model = _violent_model(mesh, 3.0)
    state = TissueState.initial(mesh.positions_um, mesh.num_elements)
    undamped = NewtonOptions(inversion_backtracks=0)  # the halving path itself
    new, report = advance(model, state, 3600.0, linear_solver=SuperLUSolver(), max_halvings=8, options=undamped)
    assert report.halvings >= 1 and report.substeps >= 2
    # each halving says why its sub-step failed, with the sub-step it was
    assert len(report.halving_reasons) == report.halvings
    assert report.halving_reasons[0].endswith("(sub-step 3600 s)") and len(report.halving_reasons[0]) > 20
    assert new.time_s == 3600.0
    # growth over the nominal step is the same however it was split: det Fg = exp(r t)
    grown = mesh.element_centres_um()[:, 0] > 1.0
    assert np.allclose(np.linalg.det(new.growth_gradients[grown]), np.exp(3.0), rtol=1e-12)


def test_an_update_that_inverts_an_element_is_damped_instead_of_halving_the_step():
    """The same violent step: with damped updates (the default) Newton converges in one sub-step
    of the full hour, to an equilibrium (residual at tolerance) with every element upright, and
    the converged iterate is a Newton fixed point: one more undamped iteration moves < 1e-8 µm."""
    mesh = slab_mesh(4, 2, 2, lx=4.0, ly=2.0, lz=1.0)
    model = _violent_model(mesh, 3.0)
    state = TissueState.initial(mesh.positions_um, mesh.num_elements)
    new, report = advance(model, state, 3600.0, linear_solver=SuperLUSolver(), max_halvings=8)
    assert report.halvings == 0 and report.substeps == 1 and report.damped_updates >= 1
    fg = new.growth_gradients
    problem = model.substep_system(state.positions_um, fg, 3600.0)
    ev = problem.evaluate(new.positions_um.reshape(-1), with_matrix=True)
    assert np.all(ev.min_det_fe > 0)
    assert np.max(np.abs(ev.residual)) < 1e-6
    dx = SuperLUSolver().factorize(ev.matrix).solve(ev.residual)
    assert np.max(np.abs(dx)) < 1e-8


def test_step_that_cannot_succeed_names_time_step_and_elements_and_keeps_state():
    mesh = slab_mesh(4, 2, 2, lx=4.0, ly=2.0, lz=1.0)
    model = _violent_model(mesh, 40.0)
    state = TissueState.initial(mesh.positions_um, mesh.num_elements)
    with pytest.raises(StepFailedError) as info:  # undamped: the inversion itself ends the sub-steps
        advance(model, state, 3600.0, linear_solver=SuperLUSolver(), max_halvings=1,
                options=NewtonOptions(inversion_backtracks=0))
    err = info.value
    assert err.step_index == 1 and err.time_s == 0.0
    text = str(err)
    assert "step 1 failed at t = 0 s" in text and "halvings" in text
    assert err.elements.size > 0 and "inverted element" in text
    assert "elements involved: " + str(int(err.elements[0])) in text
    assert np.array_equal(state.positions_um, mesh.positions_um)  # the last good state is untouched
