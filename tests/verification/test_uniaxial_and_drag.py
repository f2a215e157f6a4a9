"""Verification 6 (uniaxial stretch, closed form) and 8 (drag alone: v = F / (eta A))."""

import numpy as np
import pytest
from scipy.optimize import brentq
from slab import SuperLUSolver, slab_mesh

from morphofold.bespoke.engine import BespokeEngine
from morphofold.bespoke.neohookean import lame_parameters
from morphofold.constraints import DofConstraints
from morphofold.convergence import NewtonOptions
from morphofold.physics.drag import nodal_drag_coefficients
from morphofold.simulation.stepper import advance
from morphofold.state import TissueState

TIGHT = NewtonOptions(update_tolerance_um=1e-11, residual_rtol=1e-12)


def uniaxial_closed_form(stretch, E, nu):
    mu, lam = lame_parameters(E, nu)
    lt = brentq(lambda lateral: mu * (lateral * lateral - 1) + lam * np.log(stretch * lateral * lateral), 0.05, 5.0,
                xtol=1e-15)
    J = stretch * lt * lt
    return lt, (mu * (stretch**2 - 1) + lam * np.log(J)) / J


@pytest.mark.parametrize("stretch", [1.5, 0.7])
def test_uniaxial_stretch_of_neo_hookean_block_equals_closed_form(stretch):
    L = 2.0
    mesh = slab_mesh(3, 3, 3, lx=L, ly=1.0, lz=1.0, jitter=0.2)
    X = mesh.positions_um
    left, right = np.flatnonzero(X[:, 0] == 0.0), np.flatnonzero(X[:, 0] == L)
    y0, z0 = np.flatnonzero(X[:, 1] == 0.0), np.flatnonzero(X[:, 2] == 0.0)
    c = (DofConstraints(mesh.num_dofs).fix(3 * left, 0.0).fix(3 * right, stretch * L)
         .fix(3 * y0 + 1, 0.0).fix(3 * z0 + 2, 0.0))
    E, nu = 60.0, 0.35
    model = BespokeEngine(mesh, youngs_modulus_pa=E, poisson_ratio=nu, constraints=c)
    # start from the stretch applied affinely along x (a prescribed jump of the end face alone
    # would invert the elements next to it); the lateral contraction is left to Newton
    start = TissueState(0.0, 0, X * [stretch, 1.0, 1.0], np.tile(np.eye(3), (mesh.num_elements, 1, 1)))
    state, report = advance(model, start, 1.0, linear_solver=SuperLUSolver(), options=TIGHT)
    assert report.newton_iterations >= 3  # a genuinely nonlinear solve
    lt, sxx = uniaxial_closed_form(stretch, E, nu)
    x = state.positions_um
    assert np.allclose(x, X * [stretch, lt, lt], atol=1e-10)
    sig = model.fields(x, state.growth_gradients).cauchy_stress_pa
    assert np.allclose(sig[:, 0, 0], sxx, rtol=1e-9)
    assert np.abs(sig[:, 1:, 1:]).max() < 1e-9 * abs(sxx)
    # reaction on the pulled face = sigma_xx times the current cross-section
    g_e, _, _ = model.elastic.residual_and_tangent(x, state.growth_gradients)
    g = np.zeros(mesh.num_dofs)
    np.add.at(g, (3 * mesh.elements[:, :, None] + np.arange(3)).reshape(-1, 18), g_e)
    reaction = g.reshape(-1, 3)[right, 0].sum()
    assert reaction == pytest.approx(sxx * lt * lt * 1.0 * 1.0, rel=1e-9)


def test_drag_alone_translates_at_force_over_eta_area():
    """Forces only on the apical nodes, drag only on the apical surface: at the exact solution the
    tissue translates rigidly (no strain) with v = F_total / (eta A_apical), for any step."""
    mesh = slab_mesh(3, 2, 2, lx=3.0, ly=2.0, lz=1.0, jitter=0.2)
    eta = 250.0  # Pa s / µm
    area = 3.0 * 2.0
    F_total = np.array([30.0, -12.0, 6.0])  # pN
    c = nodal_drag_coefficients(mesh.positions_um, mesh.elements, mesh.element_has_exposed_apical_face,
                                mesh.element_has_exposed_basal_face, eta, 0.0)
    assert c.sum() == pytest.approx(eta * area, rel=1e-13)  # eq. (14) shares all the area
    forces = np.outer(c / c.sum(), F_total)  # proportional to each node's share of the area
    model = BespokeEngine(mesh, youngs_modulus_pa=10.0, poisson_ratio=0.3, apical_viscosity_pa_s_per_um=eta,
                        basal_viscosity_pa_s_per_um=0.0, constraints=DofConstraints(mesh.num_dofs),
                        applied_forces_pn=forces)
    state = TissueState.initial(mesh.positions_um, mesh.num_elements)
    v_expected = F_total / (eta * area)  # µm/s
    for dt in (10.0, 100.0, 1000.0):
        new, _ = advance(model, state, dt, linear_solver=SuperLUSolver(), options=TIGHT)
        v = (new.positions_um - state.positions_um) / dt
        assert np.allclose(v, v_expected, rtol=1e-9, atol=1e-14)
        state = new
    assert np.abs(model.fields(state.positions_um, state.growth_gradients).cauchy_stress_pa).max() < 1e-9


def test_nodal_drag_areas_follow_eq14_on_a_single_prism():
    X = np.array([[0, 0, 0], [2, 0, 0], [0, 3, 0], [0, 0, 1], [2, 0, 1], [0, 3, 1.0]])
    el = np.arange(6)[None]
    c = nodal_drag_coefficients(X, el, np.array([True]), np.array([True]), 10.0, 1.0)
    assert np.allclose(c, [1.0, 1.0, 1.0, 10.0, 10.0, 10.0])  # eta * (3 µm^2) / 3 nodes
