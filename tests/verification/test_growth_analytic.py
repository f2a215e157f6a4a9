"""Verification 3 (free growth), 4 (rotation correction), 5 (laterally confined growth)."""

import numpy as np
import pytest
from scipy.optimize import brentq
from slab import SuperLUSolver, slab_mesh

from morphofold.bespoke.engine import BespokeEngine
from morphofold.bespoke.neohookean import lame_parameters
from morphofold.constraints import DofConstraints
from morphofold.convergence import NewtonOptions
from morphofold.growth import UniformGrowth
from morphofold.mesh.prism_mesh import reference_jacobian_determinants
from morphofold.physics.growth_kinematics import rotation_z
from morphofold.physics.prism import GAUSS_WEIGHTS
from morphofold.simulation.stepper import advance
from morphofold.state import TissueState

TIGHT = NewtonOptions(update_tolerance_um=1e-11, residual_rtol=1e-12)
E_PA, NU = 100.0, 0.3


def support_321(mesh, nodes):
    """Isostatic support: node a fixed, node b fixed in y and z, node c fixed in z."""
    a, b, c = nodes
    X = mesh.positions_um
    return (DofConstraints(mesh.num_dofs).fix([3 * a, 3 * a + 1, 3 * a + 2], X[a])
            .fix([3 * b + 1, 3 * b + 2], X[b, 1:]).fix([3 * c + 2], X[c, 2]))


def procrustes_residual(x, y):
    """min over rotations R and shifts c of max |x - (R y + c)|."""
    xc, yc = x - x.mean(0), y - y.mean(0)
    U, _, Vt = np.linalg.svd(xc.T @ yc)
    D = np.diag([1, 1, np.sign(np.linalg.det(U @ Vt))])
    R = U @ D @ Vt
    return np.abs(xc - yc @ R.T).max()


def run(model, state, steps, dt):
    for _ in range(steps):
        state, _ = advance(model, state, dt, linear_solver=SuperLUSolver(), options=TIGHT)
    return state


@pytest.mark.parametrize(
    "rates_per_h, angle_deg",
    [((0.1, 0.1, 0.1), 0.0), ((0.25, 0.05, 0.1), 35.0)],
    ids=["isotropic", "anisotropic-35deg"],
)
def test_free_growth_is_stress_free_and_equals_Fg_X(rates_per_h, angle_deg, engine_class):
    mesh = slab_mesh(3, 3, 2, lx=6.0, ly=4.0, lz=2.0, jitter=0.2)
    nx1 = 3  # node (lx, 0, 0); node (0, ly, 0) = 3 * 4
    growth = UniformGrowth(rates_per_h, angle_deg, 0.0, 4 * 3600.0, np.ones(mesh.num_elements, bool))
    model = engine_class(mesh, youngs_modulus_pa=E_PA, poisson_ratio=NU,
                        constraints=support_321(mesh, (0, nx1, 12)), growth_sources=[growth])
    state = run(model, TissueState.initial(mesh.positions_um, mesh.num_elements), 4, 3600.0)
    fields = model.fields(state.positions_um, state.growth_gradients)
    assert np.abs(fields.cauchy_stress_pa).max() < 1e-8 * E_PA
    Fg = state.growth_gradients[0]
    assert np.allclose(state.growth_gradients, Fg, atol=1e-12)  # uniform growth stays uniform
    assert procrustes_residual(state.positions_um, mesh.positions_um @ Fg.T) < 1e-8 * 6.0


def test_free_anisotropic_growth_in_one_step_gives_the_analytic_growth_tensor(engine_class):
    """Over one step the element starts unrotated (theta_z = 0), so Fg = R_g diag(exp(r t)) R_g^T
    exactly, the support being isostatic. (Over several steps an isostatic support that pins a
    rotation makes the tissue turn, and R_er then rightly re-aims the later increments.)"""
    mesh = slab_mesh(3, 3, 2, lx=6.0, ly=4.0, lz=2.0, jitter=0.2)
    angle_deg, rates = 35.0, np.array([0.25, 0.05, 0.1])
    growth = UniformGrowth(tuple(rates), angle_deg, 0.0, 1e9, np.ones(mesh.num_elements, bool))
    model = engine_class(mesh, youngs_modulus_pa=E_PA, poisson_ratio=NU,
                        constraints=support_321(mesh, (0, 3, 12)), growth_sources=[growth])
    state, report = advance(model, TissueState.initial(mesh.positions_um, mesh.num_elements), 3600.0,
                            linear_solver=SuperLUSolver(), options=TIGHT)
    assert report.halvings == 0 and report.substeps == 1
    Rg = rotation_z(np.radians(angle_deg))
    expected = Rg @ np.diag(np.exp(rates)) @ Rg.T
    assert np.allclose(state.growth_gradients, expected, atol=1e-12)
    assert procrustes_residual(state.positions_um, mesh.positions_um @ expected.T) < 1e-8 * 6.0
    sig = model.fields(state.positions_um, state.growth_gradients).cauchy_stress_pa
    assert np.abs(sig).max() < 1e-8 * E_PA


def test_growth_volume_follows_the_summed_rates_whatever_the_rotations(engine_class):
    mesh = slab_mesh(3, 3, 2, lx=6.0, ly=4.0, lz=2.0, jitter=0.2)
    rates = (0.25, 0.05, 0.1)
    growth = UniformGrowth(rates, 35.0, 0.0, 1e9, np.ones(mesh.num_elements, bool))
    model = engine_class(mesh, youngs_modulus_pa=E_PA, poisson_ratio=NU,
                        constraints=support_321(mesh, (0, 3, 12)), growth_sources=[growth])
    state = run(model, TissueState.initial(mesh.positions_um, mesh.num_elements), 4, 3600.0)
    assert np.allclose(np.linalg.det(state.growth_gradients), np.exp(sum(rates) * 4.0), rtol=1e-12)
    volume = float(np.sum(reference_jacobian_determinants(mesh.positions_um, mesh.elements) * GAUSS_WEIGHTS))
    F = model.deformation_gradient_at_centres(state.positions_um)
    assert np.allclose(np.linalg.det(F), np.exp(sum(rates) * 4.0), rtol=1e-8)
    assert volume == pytest.approx(24.0 * 2.0, rel=1e-12)


def _single_element_model(rates, angle_deg, positions, mask=None):
    mesh = slab_mesh(1, 1, 1, lx=2.0, ly=1.0, lz=1.0)
    growth = UniformGrowth(rates, angle_deg, 0.0, 1e9, np.ones(mesh.num_elements, bool))
    model = BespokeEngine(mesh, youngs_modulus_pa=E_PA, poisson_ratio=NU,
                        apical_viscosity_pa_s_per_um=1e-3, basal_viscosity_pa_s_per_um=1e-3,
                        constraints=DofConstraints(mesh.num_dofs), growth_sources=[growth])
    return mesh, model


def test_element_rotated_90_degrees_about_z_keeps_growing_along_world_x():
    mesh, model = _single_element_model((0.5, 0.0, 0.0), 0.0, None)
    R = rotation_z(np.pi / 2)
    rotated = mesh.positions_um @ R.T
    fg0 = np.tile(np.eye(3), (mesh.num_elements, 1, 1))
    fg = model.grown(rotated, fg0, 0.0, 3600.0)
    g = np.exp(0.5)
    # in the material frame the growth is along material y (which now points along world -x)
    assert np.allclose(fg, np.diag([1.0, g, 1.0]), atol=1e-12)
    # the stress-free grown shape is elongated along world x, not world y
    world = (mesh.positions_um @ fg[0].T) @ R.T
    extent = np.ptp(world, axis=0)
    assert extent == pytest.approx([1.0 * g, 2.0, 1.0], rel=1e-12)
    # without the R_er correction the same element would have grown along world y
    naive = (mesh.positions_um @ np.diag([g, 1, 1]).T) @ R.T
    assert np.ptp(naive, axis=0)[1] == pytest.approx(2.0 * g)


def test_full_step_of_rotated_element_grows_along_world_axis(engine_class):
    mesh = slab_mesh(2, 2, 1, lx=2.0, ly=2.0, lz=1.0)
    R = rotation_z(np.pi / 2)
    X_rot = mesh.positions_um @ R.T
    growth = UniformGrowth((0.3, 0.0, 0.0), 0.0, 0.0, 1e9, np.ones(mesh.num_elements, bool))
    # support in the rotated placement (isostatic: does not resist growth)
    c = (DofConstraints(mesh.num_dofs).fix([0, 1, 2], X_rot[0]).fix([3 * 2 + 2], X_rot[2, 2])
         .fix([3 * 2 + 0], X_rot[2, 0]).fix([3 * 6 + 2], X_rot[6, 2]))
    model = engine_class(mesh, youngs_modulus_pa=E_PA, poisson_ratio=NU, constraints=c, growth_sources=[growth])
    state = TissueState(0.0, 0, X_rot, np.tile(np.eye(3), (mesh.num_elements, 1, 1)))
    state = run(model, state, 3, 3600.0)
    extent = np.ptp(state.positions_um, axis=0)
    assert extent == pytest.approx([2.0 * np.exp(0.9), 2.0, 1.0], rel=1e-9)


@pytest.mark.parametrize("tilt_deg", [30.0, 90.0])
def test_tilted_element_does_not_elongate_apical_basally(tilt_deg):
    mesh, model = _single_element_model((0.4, 0.4, 0.0), 10.0, None)
    c, s = np.cos(np.radians(tilt_deg)), np.sin(np.radians(tilt_deg))
    Rx = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    for R in (Rx, rotation_z(0.7) @ Rx):  # tilt alone, and tilt followed by a turn about z
        tilted = mesh.positions_um @ R.T
        fg = model.grown(tilted, np.tile(np.eye(3), (mesh.num_elements, 1, 1)), 0.0, 3600.0)
        # material apical-basal axis untouched: Fg e_z = e_z, so the thickness is unchanged
        assert np.allclose(fg[:, :, 2], [0, 0, 1], atol=1e-12)
        assert np.allclose(fg[:, 2, :], [0, 0, 1], atol=1e-12)
        assert np.linalg.det(fg[0]) == pytest.approx(np.exp(0.8), rel=1e-12)
    # a naive correction with the full rigid rotation R_rigid would mix z into the growth
    naive = Rx.T @ np.diag([np.exp(0.4), np.exp(0.4), 1.0]) @ Rx
    assert abs(naive[2, 2] - 1.0) > 1e-3


def confined_closed_form(g, E, nu):
    mu, lam = lame_parameters(E, nu)
    # Fe = diag(1/g, 1/g, lz); sigma_zz = 0: mu (lz^2 - 1) + lam ln(lz / g^2) = 0
    lz = brentq(lambda stretch: mu * (stretch * stretch - 1) + lam * np.log(stretch / g**2), 1e-3, 10.0, xtol=1e-15)
    J = lz / g**2
    sxx = (mu * (1 / g**2 - 1) + lam * np.log(J)) / J
    return lz, sxx


def test_laterally_confined_slab_under_in_plane_growth_matches_closed_form(engine_class):
    mesh = slab_mesh(3, 2, 3, lx=3.0, ly=2.0, lz=1.5, jitter=0.25)
    X = mesh.positions_um
    nodes = np.arange(mesh.num_nodes)
    basal = mesh.node_surface == 0
    c = (DofConstraints(mesh.num_dofs).fix(3 * nodes, X[:, 0]).fix(3 * nodes + 1, X[:, 1])
         .fix(3 * nodes[basal] + 2, X[basal, 2]))
    growth = UniformGrowth((0.1, 0.1, 0.0), 0.0, 0.0, 1e9, np.ones(mesh.num_elements, bool))
    model = engine_class(mesh, youngs_modulus_pa=E_PA, poisson_ratio=NU, constraints=c, growth_sources=[growth])
    state = run(model, TissueState.initial(X, mesh.num_elements), 3, 3600.0)
    g = np.exp(0.3)
    lz, sxx = confined_closed_form(g, E_PA, NU)
    sig = model.fields(state.positions_um, state.growth_gradients).cauchy_stress_pa
    assert sxx < -10.0  # a real compressive stress
    assert np.allclose(sig[:, 0, 0], sxx, rtol=1e-8)
    assert np.allclose(sig[:, 1, 1], sxx, rtol=1e-8)
    assert np.abs(sig[:, 2, 2]).max() < 1e-8 * abs(sxx)
    assert np.allclose(state.positions_um[:, 2], lz * X[:, 2], rtol=1e-10, atol=1e-12)
