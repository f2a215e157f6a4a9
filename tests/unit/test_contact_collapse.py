"""Elemental node collapse (spec 2.6.2, Fig. S1E): it stops an element from flipping."""

from __future__ import annotations

import numpy as np
import pytest

from morphofold.bespoke.engine import BespokeEngine
from morphofold.config.schema.contact import ContactSection
from morphofold.constraints import DofConstraints
from morphofold.contact.binding import collapse_candidates, element_edges, min_det_f
from morphofold.contact.model import COLLAPSE_KEY
from morphofold.convergence import NewtonOptions
from morphofold.simulation.stepper import StepFailedError, advance
from morphofold.state import TissueState
from tests.slab import SuperLUSolver, slab_mesh

PUSH_PN = 700.0


def _pushed_node_model(collapse: bool):
    # one row of prisms, basal face fixed; the middle apical node is pushed down onto its basal
    # partner (an extreme apical constriction of the six elements around it)
    mesh = slab_mesh(2, 2, 1, lx=2.0, ly=2.0, lz=1.0)
    basal = np.flatnonzero(mesh.node_surface == 0)
    c = DofConstraints(mesh.num_dofs).fix((3 * basal[:, None] + np.arange(3)).ravel(), mesh.positions_um[basal].ravel())
    top = int(np.flatnonzero((mesh.node_surface == 1) & np.all(np.isclose(mesh.positions_um[:, :2], 1.0), axis=1))[0])
    bottom = int(np.flatnonzero((mesh.node_surface == 0) & np.all(np.isclose(mesh.positions_um[:, :2], 1.0), axis=1))[0])
    f = np.zeros((mesh.num_nodes, 3))
    f[top, 2] = -PUSH_PN
    model = BespokeEngine(mesh, youngs_modulus_pa=100.0, poisson_ratio=0.3, apical_viscosity_pa_s_per_um=100.0,
                        constraints=c, applied_forces_pn=f,
                        contact=ContactSection(packing=False, adhesion=False, collapse=collapse))
    return model, top, bottom


def _run(collapse: bool, options: NewtonOptions = NewtonOptions()):
    """Small steps until the lateral edge is below 10 % of its 1 µm length, then one 2 s step."""
    model, top, bottom = _pushed_node_model(collapse)
    state = TissueState.initial(model.mesh.positions_um, model.mesh.num_elements)
    solver = SuperLUSolver()
    while state.positions_um[top, 2] > 0.1:
        state, _ = advance(model, state, 0.02, linear_solver=solver, max_halvings=2, options=options)
    approach = state
    state, report = advance(model, state, 2.0, linear_solver=solver, max_halvings=2, options=options)
    return model, top, bottom, approach, state, report


def test_collapse_candidates_are_edges_below_the_fraction_of_their_reference_length():
    mesh = slab_mesh(1, 1, 1)
    x = mesh.positions_um.copy()
    x[4, 2] = 0.09  # apical node above basal node 0 at 9 % of the 1 µm lateral edge
    pairs, lengths = collapse_candidates(x, mesh.positions_um, element_edges(mesh.elements), 0.1)
    assert pairs.tolist() == [[0, 4]] and lengths == pytest.approx([0.09])
    x[4, 2] = 0.11
    assert collapse_candidates(x, mesh.positions_um, element_edges(mesh.elements), 0.1)[0].shape == (0, 2)


def test_collapse_prevents_an_element_from_inverting():
    # without collapse, undamped Newton overshoots into det Fe <= 0 and the step fails ...
    with pytest.raises(StepFailedError, match=r"inverted element\(s\) \(det Fe <= 0\)"):
        _run(collapse=False, options=NewtonOptions(inversion_backtracks=0))
    # ... and damped Newton (the default) keeps det Fe > 0 at the Gauss points while the pushed
    # apical node passes through its basal partner: the elements around it are inverted as a
    # whole, which only the collapse prevents
    _, top, bottom, _, through, _ = _run(collapse=False)
    assert through.positions_um[top, 2] < through.positions_um[bottom, 2] - 0.5
    model, top, bottom, approach, state, report = _run(collapse=True)
    # the pushed node collapsed onto its (fixed) basal partner and stays there
    assert approach.positions_um[top, 2] < 0.1
    assert state.extras[COLLAPSE_KEY].tolist() == [[bottom, top]]
    assert report.counts["collapses"] == 1
    np.testing.assert_array_equal(state.positions_um[top], model.mesh.positions_um[bottom])
    mesh = model.mesh
    det = min_det_f(state.positions_um, mesh.elements, model.elastic.geometry.shape_gradients_ref,
                    np.arange(mesh.num_elements))
    assert np.all(det > 0.05)  # every element keeps det F > 0 at all its Gauss points
