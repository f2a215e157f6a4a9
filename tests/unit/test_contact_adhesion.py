"""Adhesion of facing surfaces (spec 2.6.2, eq. 27-30): mid-point binding, moving as one, force balance."""

from __future__ import annotations

import numpy as np

from morphofold.bespoke.assembly import element_dofs
from morphofold.bespoke.engine import BespokeEngine
from morphofold.config.schema.contact import ContactSection
from morphofold.constraints import DofConstraints
from morphofold.contact.model import ADHESION_KEY
from morphofold.simulation.stepper import advance
from morphofold.state import TissueState
from tests.contact_meshes import facing_slabs
from tests.slab import SuperLUSolver


def _model(mesh, forces=None, **contact):
    basal = np.flatnonzero(mesh.node_surface == 0)
    constraints = DofConstraints(mesh.num_dofs).fix((3 * basal[:, None] + np.arange(3)).ravel(),
                                                    mesh.positions_um[basal].ravel())
    return BespokeEngine(
        mesh, youngs_modulus_pa=100.0, poisson_ratio=0.3, apical_viscosity_pa_s_per_um=10.0,
        basal_viscosity_pa_s_per_um=10.0, constraints=constraints, applied_forces_pn=forces,
        contact=ContactSection(**{"packing": True, "adhesion": True, "collapse": False, **contact}),
    )


def _full_residual(model, problem, x_flat):
    """(N, 3) nodal forces before the master-slave reduction: elastic + drag - applied."""
    g_e, _ = model.elastic.residual(x_flat.reshape(-1, 3), problem.growth_gradients)
    g = np.bincount(element_dofs(model.mesh.elements).ravel(), weights=g_e.ravel(), minlength=x_flat.size)
    g += problem.drag_diagonal_full * (x_flat - problem.previous_positions_flat)
    if model.applied_forces_pn is not None:
        g -= model.applied_forces_pn.reshape(-1)
    return g.reshape(-1, 3)


def test_facing_surfaces_bind_at_the_midpoint_then_move_as_one_and_the_pair_force_balances():
    mesh = facing_slabs(3, 3, 1, lx=3.0, ly=3.0, lz=1.0, gap_um=0.3, shift_xy=(0.05, 0.0))
    n_a = mesh.num_nodes // 2
    # pull the slabs apart: the adhesions must hold them together
    forces = np.zeros((mesh.num_nodes, 3))
    top_a = np.flatnonzero(mesh.node_surface[:n_a] == 1)
    bottom_b = n_a + np.flatnonzero(mesh.node_surface[n_a:] == 1)
    forces[top_a, 2] = -3.0
    forces[bottom_b, 2] = 3.0
    model = _model(mesh, forces)
    state = TissueState.initial(mesh.positions_um, mesh.num_elements)
    bound_state = model.contact.before_step(model, state, 60.0)
    pairs = bound_state.extras[ADHESION_KEY]
    # each of the 4 x 4 facing node pairs (0.30 µm apart vertically, 0.05 µm sideways) binds
    assert pairs.shape == (16, 2)
    assert sorted(pairs.ravel().tolist()) == sorted(top_a.tolist() + bottom_b.tolist())
    x0, x1 = mesh.positions_um, bound_state.positions_um
    np.testing.assert_allclose(x1[pairs[:, 0]], 0.5 * (x0[pairs[:, 0]] + x0[pairs[:, 1]]), rtol=0, atol=1e-15)
    np.testing.assert_array_equal(x1[pairs[:, 0]], x1[pairs[:, 1]])

    solver = SuperLUSolver()
    state, report = advance(model, state, 60.0, linear_solver=solver)
    assert report.counts["adhesions"] == 16 and report.counts["packing_pairs"] == 0
    for _ in range(3):
        previous = state
        state, report = advance(model, state, 60.0, linear_solver=solver)
    x = state.positions_um
    np.testing.assert_array_equal(x[pairs[:, 0]], x[pairs[:, 1]])  # one node
    assert np.abs(x[pairs[:, 0]] - x1[pairs[:, 0]]).max() > 0.01  # and it moved
    # total force on every bound pair balances; each node alone carries the binding force
    problem = model.substep_system(previous.positions_um, previous.growth_gradients, 60.0, previous.extras)
    g = _full_residual(model, problem, x.reshape(-1))
    pair_total = g[pairs[:, 0]] + g[pairs[:, 1]]
    assert np.abs(g[pairs[:, 0]]).max() > 1.0  # pN: the slabs pull on the adhesion
    assert np.abs(pair_total).max() < 1e-8 * np.abs(g[pairs[:, 0]]).max()


def test_a_binding_that_would_flip_an_element_is_left_to_packing():
    # thin slabs (0.1 µm); one node of B has gone 0.35 µm below its partner in A: the mid-point
    # lies below A's basal face, so binding would invert A's elements
    mesh = facing_slabs(2, 2, 1, lx=2.0, ly=2.0, lz=0.1, gap_um=1.0)
    n_a = mesh.num_nodes // 2
    i = int(np.flatnonzero((mesh.node_surface[:n_a] == 1) & np.all(np.isclose(mesh.positions_um[:n_a, :2], 1.0), axis=1))[0])
    j = n_a + i
    x = mesh.positions_um.copy()
    x[j] = x[i] - np.array([0.0, 0.0, 0.35])
    model = _model(mesh)
    state = TissueState(0.0, 0, x, np.tile(np.eye(3), (mesh.num_elements, 1, 1)))
    after = model.contact.before_step(model, state, 60.0)
    assert after.extras[ADHESION_KEY].shape == (0, 2)
    np.testing.assert_array_equal(after.positions_um, x)
    terms = model.contact.packing_terms(x, state.growth_gradients, np.zeros((0, 2), np.int64))
    assert terms is not None and terms.pairs.tolist() == [[i, j]]
    # with an element-safe distance (B's node 0.35 µm above) the same pair binds
    x[j] = x[i] + np.array([0.0, 0.0, 0.35])
    after = model.contact.before_step(model, TissueState(0.0, 0, x, state.growth_gradients), 60.0)
    assert after.extras[ADHESION_KEY].tolist() == [[i, j]]
