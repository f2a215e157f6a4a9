"""The FEniCSx engine against its own residual (finite differences), against the bespoke engine
(same scenes, same 6-point rule: agreement to round-off) and against closed forms."""

from __future__ import annotations

import numpy as np
import pytest
from jacobian_checks import reduced_jacobian_errors  # noqa: E402
from scipy.optimize import brentq  # noqa: E402
from slab import SuperLUSolver, slab_mesh  # noqa: E402

from morphofold.bespoke.engine import BespokeEngine  # noqa: E402
from morphofold.bespoke.neohookean import lame_parameters  # noqa: E402
from morphofold.constraints import DofConstraints, standard_constraints  # noqa: E402
from morphofold.convergence import NewtonOptions  # noqa: E402
from morphofold.fenicsx import dolfinx_compat  # noqa: E402,F401  (DOLFINx through the compat module: it keeps VTK working)
from morphofold.fenicsx.engine import FenicsxEngine  # noqa: E402
from morphofold.growth import UniformGrowth  # noqa: E402
from morphofold.mesh import build_outline_mesh  # noqa: E402
from morphofold.physics.drag import nodal_drag_coefficients  # noqa: E402
from morphofold.simulation.stepper import StepFailedError, advance  # noqa: E402
from morphofold.state import TissueState  # noqa: E402

TIGHT = NewtonOptions(update_tolerance_um=1e-11, residual_rtol=1e-12)
H = 3600.0


def _run(model, steps, dt_s, options=TIGHT, state=None):
    state = state or TissueState.initial(model.mesh.positions_um, model.mesh.num_elements)
    reports = []
    for _ in range(steps):
        state, report = advance(model, state, dt_s, linear_solver=SuperLUSolver(), options=options)
        reports.append(report)
    return state, reports


def _both(mesh, steps, dt_s, **kw):
    """The same scene on both engines: (fenicsx state, bespoke state, fenicsx reports, bespoke reports)."""
    fx, fx_reports = _run(FenicsxEngine(mesh, **kw), steps, dt_s)
    bs, bs_reports = _run(BespokeEngine(mesh, **kw), steps, dt_s)
    return fx, bs, fx_reports, bs_reports


def _assert_agree(fx, bs, mesh, rel=1e-8):
    displacement = np.abs(bs.positions_um - mesh.positions_um).max()
    assert displacement > 1e-2  # the scene does move
    assert np.abs(fx.positions_um - bs.positions_um).max() <= rel * displacement
    assert np.abs(fx.growth_gradients - bs.growth_gradients).max() <= 1e-12


def test_residual_equals_the_bespoke_one_at_a_random_state():
    """Same 6-point rule, same law: the elastic nodal forces agree to round-off for any x, Fg."""
    mesh = slab_mesh(3, 2, 2, lx=3.0, ly=2.0, lz=1.0, jitter=0.2)
    kw = dict(youngs_modulus_pa=np.linspace(50, 150, mesh.num_elements), poisson_ratio=0.3,
              constraints=DofConstraints(mesh.num_dofs))
    fx, bs = FenicsxEngine(mesh, **kw), BespokeEngine(mesh, **kw)
    rng = np.random.default_rng(1)
    x = mesh.positions_um + 0.05 * rng.normal(size=mesh.positions_um.shape)
    fg = np.eye(3) + 0.05 * rng.normal(size=(mesh.num_elements, 3, 3))  # not symmetric
    fx.set_growth_gradients(fg)
    g_fx = fx.evaluate_full(x.ravel())
    g_e, _ = bs.elastic.residual(x, fg)
    g_bs = np.zeros(mesh.num_dofs)
    np.add.at(g_bs, (3 * mesh.elements[:, :, None] + np.arange(3)).reshape(-1, 18), g_e)
    assert np.abs(g_fx - g_bs).max() <= 1e-12 * np.abs(g_bs).max()


def test_output_fields_equal_the_bespoke_ones_at_a_random_state():
    """The FEniCSx engine's NumPy fields (morphofold.physics.element_fields) and the bespoke JAX
    kernels: the same stress, strain, von Mises and det at a random x and Fg, to round-off."""
    mesh = slab_mesh(3, 2, 2, lx=3.0, ly=2.0, lz=1.0, jitter=0.2)
    kw = dict(youngs_modulus_pa=np.linspace(50, 150, mesh.num_elements), poisson_ratio=np.linspace(0.0, 0.45, mesh.num_elements),
              constraints=DofConstraints(mesh.num_dofs))
    fx, bs = FenicsxEngine(mesh, **kw), BespokeEngine(mesh, **kw)
    rng = np.random.default_rng(2)
    x = mesh.positions_um + 0.1 * rng.normal(size=mesh.positions_um.shape)
    fg = np.eye(3) + 0.1 * rng.normal(size=(mesh.num_elements, 3, 3))
    a, b = fx.fields(x, fg), bs.fields(x, fg)
    assert np.abs(b.cauchy_stress_pa).max() > 1.0 and np.ptp(b.min_det_fe) > 0.05  # a state that is stressed
    for name in ("cauchy_stress_pa", "elastic_strain", "von_mises_pa", "min_det_f", "min_det_fe"):
        va, vb = getattr(a, name), getattr(b, name)
        assert va.shape == vb.shape
        assert np.abs(va - vb).max() <= 1e-12 * max(np.abs(vb).max(), 1.0), name


def test_reduced_jacobian_equals_finite_differences_of_the_reduced_residual():
    mesh = build_outline_mesh("ellipse", length_x_um=20.0, width_y_um=12.0, target_side_um=4.0,
                              layers=[("columnar", 4.0, 2)], half_domain=True)
    engine = FenicsxEngine(mesh, youngs_modulus_pa=100.0, poisson_ratio=0.3, apical_viscosity_pa_s_per_um=20.0,
                           basal_viscosity_pa_s_per_um=5.0)
    rng = np.random.default_rng(2)
    fg = np.eye(3) + 0.05 * rng.normal(size=(mesh.num_elements, 3, 3))
    x_prev = mesh.positions_um + 0.1 * rng.normal(size=mesh.positions_um.shape)
    system = engine.substep_system(x_prev, fg, 100.0)
    red = engine.reduced
    x = red.enforce(x_prev.ravel() + 0.05 * rng.normal(size=mesh.num_dofs))
    _, asymmetry, fd_error = reduced_jacobian_errors(system, red, x, rng, directions=3)
    assert asymmetry <= 1e-10  # the Hessian of the stored energy + drag
    assert fd_error <= 1e-7


def test_free_growing_slab_equals_fg_x_and_the_bespoke_engine():
    """A freely growing slab (3-2-1 support) stays stress free: x = Fg X up to a rigid motion."""
    mesh = slab_mesh(3, 3, 2, lx=6.0, ly=4.0, lz=2.0, jitter=0.2)
    X = mesh.positions_um
    a, b, c = 0, 3, 12
    constraints = (DofConstraints(mesh.num_dofs).fix([3 * a, 3 * a + 1, 3 * a + 2], X[a])
                   .fix([3 * b + 1, 3 * b + 2], X[b, 1:]).fix([3 * c + 2], X[c, 2]))
    growth = UniformGrowth((0.25, 0.05, 0.1), 35.0, 0.0, 4 * H, np.ones(mesh.num_elements, bool))
    fx, bs, fx_rep, bs_rep = _both(mesh, 4, 900.0, youngs_modulus_pa=100.0, poisson_ratio=0.3, constraints=constraints,
                         growth_sources=[growth])
    _assert_agree(fx, bs, mesh)
    assert [r.newton_iterations for r in fx_rep] == [r.newton_iterations for r in bs_rep]
    Fg = fx.growth_gradients[0]
    x = fx.positions_um
    expected = (X - X[a]) @ Fg.T + X[a]  # Fg X about the fixed node; Fg symmetric here
    R = np.linalg.svd((x - x[a]).T @ (expected - expected[a]))
    rot = R[0] @ R[2]
    assert np.abs((x - x[a]) - (expected - expected[a]) @ rot.T).max() <= 1e-9 * np.abs(x - X).max()


def test_growing_bilayer_bends_the_same_on_both_engines():
    mesh = slab_mesh(8, 1, 2, lx=16.0, ly=2.0, lz=2.0, layer_of_row=np.array([0, 1]), layer_names=("lower", "upper"))
    upper = mesh.element_layer == 1
    growth = UniformGrowth((0.05, 0.0, 0.0), 0.0, 0.0, 1e9, upper)
    fx, bs, fx_rep, bs_rep = _both(mesh, 3, 1800.0, youngs_modulus_pa=100.0, poisson_ratio=0.29,
                                   apical_viscosity_pa_s_per_um=1.0, basal_viscosity_pa_s_per_um=1.0,
                                   constraints=DofConstraints(mesh.num_dofs), growth_sources=[growth])
    _assert_agree(fx, bs, mesh)
    assert [r.newton_iterations for r in fx_rep] == [r.newton_iterations for r in bs_rep]
    z = fx.positions_um[:, 2] - mesh.positions_um[:, 2]
    ends = np.isin(mesh.positions_um[:, 0], [0.0, 16.0])
    assert z[ends].mean() < z[~ends].mean() - 1e-2  # it bends, the growing layer outside


def test_half_disc_with_symmetry_circumference_and_drag_agrees_with_bespoke():
    mesh = build_outline_mesh("ellipse", length_x_um=30.0, width_y_um=20.0, target_side_um=4.0,
                              layers=[("basal", 2.0, 1), ("apical", 2.0, 1)], half_domain=True)
    apical = mesh.element_layer == 1
    growth = UniformGrowth((0.1, 0.03, 0.0), 20.0, 0.0, 1e9, apical)
    kw = dict(youngs_modulus_pa=np.where(apical, 100.0, 25.0), poisson_ratio=0.29,
              apical_viscosity_pa_s_per_um=1600.0, basal_viscosity_pa_s_per_um=10.0,
              constraints=standard_constraints(mesh), growth_sources=[growth])
    fx, bs, fx_rep, bs_rep = _both(mesh, 3, 900.0, **kw)
    _assert_agree(fx, bs, mesh)
    sym = np.flatnonzero(mesh.node_on_symmetry_line)
    assert np.array_equal(fx.positions_um[sym, 1], mesh.positions_um[sym, 1])  # y fixed
    cols = mesh.node_columns[np.any(mesh.node_on_circumference[np.maximum(mesh.node_columns, 0)], axis=1)]
    for col in cols[:5]:
        col = col[col >= 0]
        assert np.array_equal(fx.positions_um[col, :2], np.repeat(fx.positions_um[col[:1], :2], col.size, 0))


@pytest.mark.parametrize("stretch", [1.5, 0.7])
def test_uniaxial_stretch_equals_the_closed_form(stretch):
    L, E, nu = 2.0, 60.0, 0.35
    mesh = slab_mesh(3, 3, 3, lx=L, ly=1.0, lz=1.0, jitter=0.2)
    X = mesh.positions_um
    left, right = np.flatnonzero(X[:, 0] == 0.0), np.flatnonzero(X[:, 0] == L)
    y0, z0 = np.flatnonzero(X[:, 1] == 0.0), np.flatnonzero(X[:, 2] == 0.0)
    c = (DofConstraints(mesh.num_dofs).fix(3 * left, 0.0).fix(3 * right, stretch * L)
         .fix(3 * y0 + 1, 0.0).fix(3 * z0 + 2, 0.0))
    engine = FenicsxEngine(mesh, youngs_modulus_pa=E, poisson_ratio=nu, constraints=c)
    start = TissueState(0.0, 0, X * [stretch, 1.0, 1.0], np.tile(np.eye(3), (mesh.num_elements, 1, 1)))
    state, reports = _run(engine, 1, 1.0, state=start)
    assert reports[0].newton_iterations >= 3  # a genuinely nonlinear solve
    mu, lam = lame_parameters(E, nu)
    lt = brentq(lambda t: mu * (t * t - 1) + lam * np.log(stretch * t * t), 0.05, 5.0, xtol=1e-15)
    assert np.allclose(state.positions_um, X * [stretch, lt, lt], atol=1e-10)
    # reaction on the pulled face = sigma_xx times the current cross-section (closed form)
    J = stretch * lt * lt
    sxx = (mu * (stretch**2 - 1) + lam * np.log(J)) / J
    g = engine.evaluate_full(state.positions_um.ravel()).reshape(-1, 3)
    assert g[right, 0].sum() == pytest.approx(sxx * lt * lt, rel=1e-9)


def test_drag_alone_translates_at_force_over_eta_area():
    mesh = slab_mesh(3, 2, 2, lx=3.0, ly=2.0, lz=1.0, jitter=0.2)
    eta, area = 250.0, 6.0
    F_total = np.array([30.0, -12.0, 6.0])  # pN
    c = nodal_drag_coefficients(mesh.positions_um, mesh.elements, mesh.element_has_exposed_apical_face,
                                mesh.element_has_exposed_basal_face, eta, 0.0)
    engine = FenicsxEngine(mesh, youngs_modulus_pa=10.0, poisson_ratio=0.3, apical_viscosity_pa_s_per_um=eta,
                           constraints=DofConstraints(mesh.num_dofs), applied_forces_pn=np.outer(c / c.sum(), F_total))
    state = TissueState.initial(mesh.positions_um, mesh.num_elements)
    for dt in (10.0, 100.0, 1000.0):
        new, _ = _run(engine, 1, dt, state=state)
        assert np.allclose((new.positions_um - state.positions_um) / dt, F_total / (eta * area), rtol=1e-9, atol=1e-14)
        state = new


def test_a_step_too_large_fails_with_step_failed_error_and_no_nan():
    """Fast growth of the upper layer in one huge step inverts elements: the sub-step returns
    converged=False (never NaN), the stepper halves it and finally raises StepFailedError."""
    mesh = slab_mesh(4, 1, 2, lx=8.0, ly=2.0, lz=2.0, layer_of_row=np.array([0, 1]), layer_names=("lower", "upper"))
    growth = UniformGrowth((5.0, 0.0, -5.0), 0.0, 0.0, 1e9, mesh.element_layer == 1)
    engine = FenicsxEngine(mesh, youngs_modulus_pa=100.0, poisson_ratio=0.45, apical_viscosity_pa_s_per_um=1.0,
                           basal_viscosity_pa_s_per_um=1.0, constraints=DofConstraints(mesh.num_dofs),
                           growth_sources=[growth])
    state = TissueState.initial(mesh.positions_um, mesh.num_elements)
    fg = engine.grown(state.positions_um, state.growth_gradients, 0.0, 10 * H)
    result, _ = engine.solve_substep(state.positions_um, fg, 10 * H, None, options=NewtonOptions(max_iterations=8))
    assert not result.converged and result.reason
    assert np.all(np.isfinite(result.positions_flat))
    with pytest.raises(StepFailedError):
        advance(engine, state, 10 * H, linear_solver=None, options=NewtonOptions(max_iterations=8), max_halvings=1)


def test_an_engine_takes_its_petsc_options_with_it():
    """PETSc's options table holds 512 entries: each engine's prefixed SNES/KSP/MUMPS options
    go when it is collected (a suite building ~85 engines in one process once filled it)."""
    import gc

    from petsc4py import PETSc

    mesh = slab_mesh(2, 2, 1, lx=2.0, ly=2.0, lz=1.0)
    engine = FenicsxEngine(mesh, youngs_modulus_pa=100.0, poisson_ratio=0.3)
    engine.solver_for(engine.reduced_layout)  # the SNES read them
    prefix = engine._prefix
    mine = [k for k in PETSc.Options().getAll() if k.startswith(prefix)]
    assert len(mine) == len(engine.petsc_options) >= 2
    del engine
    gc.collect()
    assert not [k for k in PETSc.Options().getAll() if k.startswith(prefix)]
