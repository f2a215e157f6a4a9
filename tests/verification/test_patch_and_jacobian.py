"""Verification 2 (patch test) and 7 (tangent = finite differences; quadratic Newton)."""

import jax.numpy as jnp
import numpy as np
import pytest
from slab import SuperLUSolver, slab_mesh

from morphofold.bespoke import elasticity
from morphofold.bespoke._jax import enable_x64
from morphofold.bespoke.assembly import ReducedAssembler
from morphofold.bespoke.engine import BespokeEngine
from morphofold.bespoke.newton import newton_solve
from morphofold.constraints import DofConstraints, standard_constraints
from morphofold.convergence import NewtonOptions
from morphofold.growth import UniformGrowth


def _jittered_mesh():
    return slab_mesh(4, 3, 3, lx=4.0, ly=3.0, lz=1.5, jitter=0.3, seed=3)


def test_patch_affine_deformation_gives_constant_F_and_balanced_interior_nodes():
    mesh = _jittered_mesh()
    A = np.array([[1.2, 0.1, -0.05], [0.03, 0.9, 0.2], [0.1, -0.02, 1.1]])
    x = mesh.positions_um @ A.T + np.array([0.3, -1.0, 2.0])
    model = BespokeEngine(mesh, youngs_modulus_pa=50.0, poisson_ratio=0.3,
                        constraints=DofConstraints(mesh.num_dofs))
    geom = model.elastic.geometry
    F = np.einsum("eai,eqaj->eqij", x[mesh.elements], geom.shape_gradients_ref)  # (E, Q, 3, 3)
    assert np.allclose(F, A, atol=1e-13)
    g_e, _, _ = model.elastic.residual_and_tangent(x, np.tile(np.eye(3), (mesh.num_elements, 1, 1)))
    g = np.zeros(mesh.num_dofs)
    np.add.at(g, (3 * mesh.elements[:, :, None] + np.arange(3)).reshape(-1, 18), g_e)
    g = g.reshape(-1, 3)
    scale = np.abs(g).max()
    assert scale > 1.0  # a real load: boundary nodes carry the traction sigma n
    interior = ~mesh.node_on_circumference & (mesh.node_surface == 2)
    assert interior.sum() > 0
    assert np.abs(g[interior]).max() < 1e-12 * scale
    assert np.abs(g.sum(axis=0)).max() < 1e-12 * scale  # internal forces are self-equilibrated
    # the same affine state reached by growth (Fg = A) is stress free: zero residual everywhere
    g_e, _, _ = model.elastic.residual_and_tangent(x, np.tile(A, (mesh.num_elements, 1, 1)))
    assert np.abs(g_e).max() < 1e-12 * scale


def _random_state(seed):
    rng = np.random.default_rng(seed)
    mesh = _jittered_mesh()
    E = mesh.num_elements
    Fg = np.eye(3) + 0.15 * rng.normal(size=(E, 3, 3))
    Fg = np.where(np.linalg.det(Fg)[:, None, None] > 0.5, Fg, np.eye(3))
    x = mesh.positions_um + 0.08 * rng.normal(size=mesh.positions_um.shape)
    model = BespokeEngine(
        mesh, youngs_modulus_pa=rng.uniform(10, 100, E), poisson_ratio=rng.uniform(0.0, 0.45, E),
        apical_viscosity_pa_s_per_um=rng.uniform(0, 100, E), basal_viscosity_pa_s_per_um=5.0,
        constraints=standard_constraints(mesh),
    )
    return mesh, model, Fg, x


@pytest.mark.parametrize("seed", [0, 1])
def test_assembled_tangent_equals_central_finite_differences(seed):
    mesh, model, Fg, x = _random_state(seed)
    x_prev = x - 0.01
    problem = model.substep_system(x_prev, Fg, dt_s=60.0)
    red = model.reduced
    x0 = red.enforce(x.reshape(-1))
    K = problem.evaluate(x0, with_matrix=True).matrix.toarray()
    h = 1e-6
    K_fd = np.zeros_like(K)
    for j in range(red.num_reduced):
        e = np.zeros(red.num_reduced)
        e[j] = h
        gp = problem.evaluate(x0 + red.expand_increment(e), with_matrix=False).residual
        gm = problem.evaluate(x0 - red.expand_increment(e), with_matrix=False).residual
        K_fd[:, j] = (gp - gm) / (2 * h)
    assert np.abs(K - K_fd).max() < 1e-6 * np.abs(K).max()
    assert np.allclose(K, K.T, atol=1e-12 * np.abs(K).max())  # Hessian of an energy + drag


def test_closed_form_tangent_equals_autodiff_reference():
    mesh, model, Fg, x = _random_state(2)
    el = model.elastic
    with enable_x64(True):
        args = (jnp.asarray(x[mesh.elements]), el._dN_dX, el._vol_q, jnp.asarray(Fg), el._mu, el._lam)
        g_ref, K_ref, _ = elasticity._batched_residual_tangent_autodiff(*args)
    g, K, _ = el.residual_and_tangent(x, Fg)
    assert np.abs(K - np.asarray(K_ref)).max() < 1e-12 * np.abs(K).max()
    assert np.abs(g - np.asarray(g_ref)).max() < 1e-12 * np.abs(g).max()


def test_residual_is_gradient_of_energy():
    mesh, model, Fg, x = _random_state(3)
    g_e, _, _ = model.elastic.residual_and_tangent(x, Fg)
    g = np.zeros(mesh.num_dofs)
    np.add.at(g, (3 * mesh.elements[:, :, None] + np.arange(3)).reshape(-1, 18), g_e)
    rng = np.random.default_rng(0)
    d = rng.normal(size=x.shape)
    h = 1e-6
    dE = (model.elastic.energy(x + h * d, Fg) - model.elastic.energy(x - h * d, Fg)) / (2 * h)
    assert dE == pytest.approx(np.dot(g, d.reshape(-1)), rel=1e-7)


def test_newton_converges_quadratically_on_a_nonlinear_step():
    mesh = slab_mesh(4, 3, 2, lx=4.0, ly=3.0, lz=1.0)
    growth = UniformGrowth((1.0, 0.3, 0.0), 20.0, 0.0, 3600.0, mesh.layer_mask("tissue") & (mesh.element_centres_um()[:, 0] > 2))
    model = BespokeEngine(mesh, youngs_modulus_pa=100.0, poisson_ratio=0.3,
                        apical_viscosity_pa_s_per_um=10.0, basal_viscosity_pa_s_per_um=10.0,
                        constraints=standard_constraints(mesh), growth_sources=[growth])
    x0 = mesh.positions_um
    fg = model.grown(x0, np.tile(np.eye(3), (mesh.num_elements, 1, 1)), 0.0, 1800.0)  # 50 % growth
    problem = model.substep_system(x0, fg, 1800.0)
    res = newton_solve(problem, x0.reshape(-1), linear_solver=SuperLUSolver(),
                       options=NewtonOptions(update_tolerance_um=1e-12, residual_rtol=1e-14))
    assert res.converged
    r = np.array(res.residual_norms)
    assert 4 <= res.iterations <= 12
    # quadratic convergence: in the asymptotic range r_{k+1} ~ C r_k^2, i.e. the order
    # log(r_{k+1}/r_k) / log(r_k/r_{k-1}) approaches 2
    k = np.flatnonzero(r > 1e-10 * r[0])[-1]
    order = np.log(r[k] / r[k - 1]) / np.log(r[k - 1] / r[k - 2])
    assert order > 1.8, (r, order)


def test_assembler_matches_dense_reduction():
    """N^T K N of eq. (27)-(29) built densely equals the scattered reduced matrix."""
    mesh, model, Fg, x = _random_state(4)
    red = model.reduced
    _, K_e, _ = model.elastic.residual_and_tangent(x, Fg)
    n = mesh.num_dofs
    K = np.zeros((n, n))
    dofs = (3 * mesh.elements[:, :, None] + np.arange(3)).reshape(-1, 18)
    for e in range(mesh.num_elements):
        K[np.ix_(dofs[e], dofs[e])] += K_e[e]
    N = np.zeros((n, red.num_reduced))
    keep = red.dof_map >= 0
    N[np.flatnonzero(keep), red.dof_map[keep]] = 1.0
    dense = N.T @ K @ N
    sparse = ReducedAssembler(mesh.elements, red).matrix(K_e).toarray()
    assert np.abs(dense - sparse).max() < 1e-12 * np.abs(dense).max()
    assert red.slave_dofs.size > 0 and red.fixed_dofs.size > 0  # both mechanisms exercised


def test_estimated_error_criterion_saves_an_iteration_without_losing_accuracy():
    mesh = slab_mesh(4, 3, 2, lx=4.0, ly=3.0, lz=1.0)
    growth = UniformGrowth((0.05, 0.02, 0.0), 20.0, 0.0, 3600.0, mesh.element_centres_um()[:, 0] > 2)
    model = BespokeEngine(mesh, youngs_modulus_pa=100.0, poisson_ratio=0.3,
                        apical_viscosity_pa_s_per_um=1000.0, basal_viscosity_pa_s_per_um=10.0,
                        constraints=standard_constraints(mesh), growth_sources=[growth])
    x0 = mesh.positions_um
    fg = model.grown(x0, np.tile(np.eye(3), (mesh.num_elements, 1, 1)), 0.0, 900.0)
    problem = model.substep_system(x0, fg, 900.0)

    def solve(**kw):
        return newton_solve(problem, x0.reshape(-1), linear_solver=SuperLUSolver(), options=NewtonOptions(**kw))

    exact = solve(update_tolerance_um=1e-14, residual_rtol=1e-15, update_criterion="last_update")
    literal = solve(update_criterion="last_update")
    estimated = solve(update_criterion="estimated_error")
    assert literal.converged and estimated.converged
    assert estimated.iterations == literal.iterations - 1
    err = np.abs(estimated.positions_flat - exact.positions_flat).max()
    assert err < 1e-8  # the tolerance is still met, by the true error
