"""Verification 10: morphofold against an independent FE code (scikit-fem) on identical discrete problems.

Same mesh: scikit-fem's ``MeshWedge1`` gets morphofold's node array and connectivity unchanged. Both
reference wedges list the nodes (0,0),(1,0),(0,1) of the bottom triangle, then the same three on
the top, so the local node order maps 1:1; only the prism axis differs: morphofold's zeta runs over
[-1, 1], scikit-fem's z over [0, 1] (z = (1 + zeta)/2). Both map isoparametrically with the same
six trilinear-type shape functions.

Same quadrature: scikit-fem's built-in wedge rule is not the paper's (and in scikit-fem 12.0.2
it is wrong: it puts the line rule on x and pairs every triangle x-coordinate with every
y-coordinate, so ``Basis(MeshWedge1(), ElementWedge1())`` gives the unit cube volume 0.5 and
int x^2 = 0.25 for every intorder), so we pass the paper's 6-point rule explicitly, written on
scikit-fem's reference cell: triangle points
(1/6,1/6), (2/3,1/6), (1/6,2/3) times z = (1 -+ 1/sqrt 3)/2, weights 1/12 (the cell has volume
1/2, against 1 for morphofold's, and det(dx/dxi) doubles: w det J is the same at every point). So the
discrete problems are identical, not just consistent, and must agree to round-off.

Same law: W = mu/2 (tr Ce - 3) - mu ln Je + lambda/2 (ln Je)^2 on Fe = F Fg^-1 integrated over
the grown volume (factor Jg). We write energy, residual (P = mu (Fe - Fe^-T) + lambda ln Je Fe^-T)
and tangent (dP = mu dFe + (mu - lambda ln Je) Fe^-T dFe^T Fe^-T + lambda tr(Fe^-1 dFe) Fe^-T)
as scikit-fem forms with skfem.helpers only (morphofold's closed form is written through spatial
gradients n_a = Fe^-T D_a; this one is the material form, derived separately), and run our own
Newton loop with skfem.condense.

Two loads on a distorted mesh (every node moved randomly, so no face is planar), with per-element
random E and nu:
A. Fg = I, one face clamped, the opposite face displaced by 25 % of the length plus shear;
B. a prescribed, element-wise random, incompatible Fg (residual stresses) with 3-2-1 supports.

DOF ordering: scikit-fem's ElementVector numbers the DOFs of node i as 3 i + c, as morphofold does
(asserted), so vectors and matrices are compared without permutation.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from skfem import (  # noqa: E402
    Basis,
    BilinearForm,
    ElementVector,
    ElementWedge1,
    Functional,
    LinearForm,
    MeshWedge1,
    asm,
    condense,
)
from skfem.helpers import ddot, det, grad, inv, trace, transpose  # noqa: E402
from slab import SuperLUSolver, slab_mesh  # noqa: E402

from morphofold.bespoke.engine import BespokeEngine  # noqa: E402
from morphofold.bespoke.neohookean import lame_parameters  # noqa: E402
from morphofold.constraints import DofConstraints  # noqa: E402
from morphofold.convergence import NewtonOptions  # noqa: E402
from morphofold.physics.prism import GAUSS_POINTS, GAUSS_WEIGHTS, shape_functions_np  # noqa: E402
from morphofold.simulation.stepper import advance  # noqa: E402
from morphofold.state import TissueState  # noqa: E402

LX, LY, LZ = 4.0, 3.0, 1.5
TIGHT = NewtonOptions(update_tolerance_um=1e-12, residual_rtol=1e-14, residual_atol=1e-11, max_iterations=40)

# --- the shared discrete problem ------------------------------------------------------------


def _distorted_mesh(seed=7):
    mesh = slab_mesh(5, 4, 3, lx=LX, ly=LY, lz=LZ, jitter=0.25, seed=seed)
    rng = np.random.default_rng(seed)
    h = np.array([LX / 5, LY / 4, LZ / 3])
    P = mesh.positions_um + 0.12 * h * rng.uniform(-1, 1, mesh.positions_um.shape)
    return dataclasses.replace(mesh, positions_um=P).check(), mesh.positions_um  # (mesh, undistorted)


def _materials(num_elements, seed=11):
    rng = np.random.default_rng(seed)
    return rng.uniform(20.0, 200.0, num_elements), rng.uniform(0.05, 0.45, num_elements)


def _random_growth(num_elements, seed=5):
    rng = np.random.default_rng(seed)
    A = 0.08 * rng.normal(size=(num_elements, 3, 3))
    Fg = np.eye(3) + A
    assert np.all(np.linalg.det(Fg) > 0.5)
    return Fg


# --- scikit-fem side ------------------------------------------------------------------------


def skfem_quadrature():
    """The paper's 6-point rule (Table 2) written on scikit-fem's reference wedge (z in [0, 1]):
    (1/6,1/6), (2/3,1/6), (1/6,2/3) x z = (1 -+ 1/sqrt 3)/2, weights 1/12. Written from the
    spec, not copied from morphofold (the test compares the two)."""
    tri = [(1 / 6, 1 / 6), (2 / 3, 1 / 6), (1 / 6, 2 / 3)]
    z = [(1 - 1 / np.sqrt(3)) / 2, (1 + 1 / np.sqrt(3)) / 2]
    X = np.array([(a, b, c) for c in z for (a, b) in tri])  # basal points first, like morphofold
    return X.T.copy(), np.full(6, 1.0 / 12.0)


def mul_mm(A, B):
    """Matrix-matrix product of (3, 3, E, Q) fields (skfem.helpers.mul is matrix-vector)."""
    return np.einsum("ij...,jk...->ik...", A, B)


class SkfemNeoHookean:
    """Grown compressible neo-Hookean solid in scikit-fem forms (helpers only)."""

    def __init__(self, positions, elements, mu, lam, growth_gradients):
        self.mesh = MeshWedge1(np.asarray(positions, float).T.copy(), np.asarray(elements).T.copy())
        self.basis = Basis(self.mesh, ElementVector(ElementWedge1()), quadrature=skfem_quadrature())
        nq = self.basis.X.shape[1]
        E = elements.shape[0]
        q = np.ones((E, nq))
        self.params = dict(
            mu=mu[:, None] * q, lam=lam[:, None] * q,
            fgi=np.einsum("eij,eq->ijeq", np.linalg.inv(growth_gradients), q),
            jg=np.linalg.det(growth_gradients)[:, None] * q,
        )

        def kin(w):
            F = grad(w["disp"]) + np.eye(3)[:, :, None, None]
            Fe = mul_mm(F, w["fgi"])
            Je = det(Fe)
            return Fe, Je, transpose(inv(Fe))

        @Functional
        def energy(w):
            Fe, Je, _ = kin(w)
            lnj = np.log(Je)
            return w["jg"] * (0.5 * w["mu"] * (ddot(Fe, Fe) - 3.0) - w["mu"] * lnj + 0.5 * w["lam"] * lnj**2)

        @LinearForm
        def residual(v, w):
            Fe, Je, FeiT = kin(w)
            P = w["mu"] * (Fe - FeiT) + w["lam"] * np.log(Je) * FeiT
            return w["jg"] * ddot(P, mul_mm(grad(v), w["fgi"]))

        @BilinearForm
        def tangent(u, v, w):
            Fe, Je, FeiT = kin(w)
            dFe = mul_mm(grad(u), w["fgi"])
            dP = (w["mu"] * dFe
                  + (w["mu"] - w["lam"] * np.log(Je)) * mul_mm(mul_mm(FeiT, transpose(dFe)), FeiT)
                  + w["lam"] * trace(mul_mm(transpose(FeiT), dFe)) * FeiT)
            return w["jg"] * ddot(dP, mul_mm(grad(v), w["fgi"]))

        self._energy, self._residual, self._tangent = energy, residual, tangent

    def _w(self, u):
        return dict(disp=self.basis.interpolate(u), **self.params)

    def energy(self, u):
        return float(asm(self._energy, self.basis, **self._w(u)))

    def residual(self, u):
        return asm(self._residual, self.basis, **self._w(u))

    def tangent(self, u):
        return asm(self._tangent, self.basis, **self._w(u)).tocsr()

    def newton(self, u0, fixed_dofs, tol=1e-12, max_iterations=40):
        """Newton on the displacement u (fixed DOFs keep their values in u0)."""
        u = np.array(u0, float)
        for it in range(max_iterations):
            du = np.zeros_like(u)
            K, r = self.tangent(u), self.residual(u)
            Kc, rc, _, free = condense(K, -r, D=fixed_dofs)
            du[free] = spla.splu(Kc.tocsc()).solve(rc)
            u = u + du
            if np.abs(du).max() < tol:
                return u, it + 1
        raise AssertionError("scikit-fem Newton did not converge")


# --- morphofold side ---------------------------------------------------------------------------


def _morphofold_model(mesh, E, nu, constraints):
    return BespokeEngine(mesh, youngs_modulus_pa=E, poisson_ratio=nu, apical_viscosity_pa_s_per_um=0.0,
                       basal_viscosity_pa_s_per_um=0.0, constraints=constraints, growth_sources=[])


def _morphofold_global(model, x, Fg):
    """Full (unreduced) residual vector and tangent matrix, DOF 3 node + component."""
    g_e, K_e, _ = model.elastic.residual_and_tangent(x, Fg)
    dofs = (3 * model.mesh.elements[:, :, None] + np.arange(3)).reshape(-1, 18)  # (E, 18)
    n = model.mesh.num_dofs
    g = np.bincount(dofs.ravel(), weights=g_e.ravel(), minlength=n)
    rows = np.broadcast_to(dofs[:, :, None], K_e.shape).ravel()
    cols = np.broadcast_to(dofs[:, None, :], K_e.shape).ravel()
    return g, sp.coo_matrix((K_e.ravel(), (rows, cols)), shape=(n, n)).tocsr()


def _rel(a, b):
    return float(np.abs(a - b).max() / np.abs(b).max())


# --- tests ----------------------------------------------------------------------------------


def test_skfem_dof_order_and_quadrature_match_morphofold():
    mesh, _ = _distorted_mesh()
    E, nu = _materials(mesh.num_elements)
    mu, lam = lame_parameters(E, nu)
    sk = SkfemNeoHookean(mesh.positions_um, mesh.elements, mu, lam, np.tile(np.eye(3), (mesh.num_elements, 1, 1)))
    nd = sk.basis.nodal_dofs  # (3, N)
    assert np.array_equal(nd, 3 * np.arange(mesh.num_nodes)[None, :] + np.arange(3)[:, None])
    assert np.array_equal(sk.basis.element_dofs.T, (3 * mesh.elements[:, :, None] + np.arange(3)).reshape(-1, 18))
    # the rule: morphofold's points/weights are the spec's, mapped zeta -> z = (1 + zeta)/2
    Xq, Wq = skfem_quadrature()
    assert np.allclose(Xq[2], 0.5 * (1 + GAUSS_POINTS[:, 2]), atol=1e-15)
    assert np.allclose(Xq[:2], GAUSS_POINTS[:, :2].T, atol=1e-15)
    assert np.allclose(2 * Wq, GAUSS_WEIGHTS, atol=1e-15)
    # ... and it integrates the volume and a quadratic exactly on scikit-fem's own unit-cube mesh
    cube = Basis(MeshWedge1(), ElementWedge1(), quadrature=(Xq, Wq))
    assert Functional(lambda w: 1.0 + 0.0 * w.x[0]).assemble(cube) == pytest.approx(1.0, rel=1e-14)
    assert Functional(lambda w: w.x[0] ** 2 + w.x[1] * w.x[2]).assemble(cube) == pytest.approx(1 / 3 + 1 / 4, rel=1e-14)
    # w_q det J per Gauss point: the same numbers in both codes
    model = _morphofold_model(mesh, E, nu, DofConstraints(mesh.num_dofs))
    assert np.allclose(sk.basis.dx, model.elastic.geometry.quadrature_volumes_um3, rtol=1e-13, atol=0)
    # the global Gauss point locations coincide (same isoparametric map and the same points)
    xq_epi = np.einsum("qa,eai->ieq", shape_functions_np(GAUSS_POINTS), mesh.positions_um[mesh.elements])
    assert np.allclose(np.asarray(sk.basis.global_coordinates()), xq_epi, atol=1e-13)


@pytest.mark.parametrize("load", ["clamped_stretch_shear", "incompatible_growth"])
def test_morphofold_matches_skfem(load):
    mesh, X0 = _distorted_mesh()
    P = mesh.positions_um
    Ne = mesh.num_elements
    E, nu = _materials(Ne)
    mu, lam = lame_parameters(E, nu)
    if load == "clamped_stretch_shear":
        Fg = np.tile(np.eye(3), (Ne, 1, 1))
        left = np.flatnonzero(np.isclose(X0[:, 0], 0.0))
        right = np.flatnonzero(np.isclose(X0[:, 0], LX))
        u_right = np.array([0.25 * LX, 0.05 * LX, 0.1 * LX])  # 25 % stretch, 5 % and 10 % shear
        fixed = np.concatenate([(3 * nodes[:, None] + np.arange(3)).ravel() for nodes in (left, right)])
        u_fixed = np.concatenate([np.zeros(3 * left.size), np.tile(u_right, right.size)])
    else:
        Fg = _random_growth(Ne)
        n0 = np.flatnonzero(np.all(np.isclose(X0, [0, 0, 0]), axis=1))[0]
        n1 = np.flatnonzero(np.all(np.isclose(X0, [LX, 0, 0]), axis=1))[0]
        n2 = np.flatnonzero(np.all(np.isclose(X0, [0, LY, 0]), axis=1))[0]
        fixed = np.array([3 * n0, 3 * n0 + 1, 3 * n0 + 2, 3 * n1 + 1, 3 * n1 + 2, 3 * n2 + 2])
        u_fixed = np.zeros(fixed.size)
    x_fixed = P.reshape(-1)[fixed] + u_fixed

    # morphofold: one quasi-static step (no drag, no growth source: Fg is the state's)
    model = _morphofold_model(mesh, E, nu, DofConstraints(mesh.num_dofs).fix(fixed, x_fixed))
    state = dataclasses.replace(TissueState.initial(P, Ne), growth_gradients=Fg)
    new, report = advance(model, state, 1.0, linear_solver=SuperLUSolver(), options=TIGHT, max_halvings=0)
    u_epi = (new.positions_um - P).reshape(-1)

    # scikit-fem: its own Newton from the same start
    sk = SkfemNeoHookean(P, mesh.elements, mu, lam, Fg)
    u0 = np.zeros(mesh.num_dofs)
    u0[fixed] = u_fixed
    u_sk, its = sk.newton(u0, fixed)

    # tangent and residual at the initial state (before any Newton step) and at the solution
    x_start = P.reshape(-1).copy()
    x_start[fixed] = x_fixed
    checks = {}
    for name, u in (("start", x_start - P.reshape(-1)), ("solution", u_sk)):
        g_epi, K_epi = _morphofold_global(model, (P.reshape(-1) + u).reshape(-1, 3), Fg)
        g_sk, K_sk = sk.residual(u), sk.tangent(u)
        checks[name] = (_rel(g_epi, g_sk) if name == "start" else None,
                        float(abs(K_epi - K_sk).max() / abs(K_sk).max()))
        assert abs(K_epi - K_epi.T).max() <= 1e-12 * abs(K_epi).max()
        assert checks[name][1] < 1e-12
    e_epi = model.elastic.energy(new.positions_um, Fg)
    e_sk = sk.energy(u_sk)
    g_free = sk.residual(u_epi)
    g_free[fixed] = 0.0
    diff = _rel(u_epi, u_sk)
    print(f"\n{load}: max|u| = {np.abs(u_sk).max():.4f} um, max|u_epi - u_sk|/max|u| = {diff:.2e}, "
          f"Newton its morphofold {report.newton_iterations} skfem {its}; residual start rel diff "
          f"{checks['start'][0]:.1e}; tangent rel diff start {checks['start'][1]:.1e}, solution "
          f"{checks['solution'][1]:.1e}; energy {e_epi:.10g} vs {e_sk:.10g}; skfem residual at "
          f"morphofold's solution {np.abs(g_free).max():.1e} pN")
    assert np.abs(u_sk).max() > 0.1  # a real, nonlinear deformation
    assert diff < 1e-10  # required: 1e-6
    assert checks["start"][0] < 1e-12
    assert e_epi == pytest.approx(e_sk, rel=1e-12)
    assert np.abs(g_free).max() < 1e-9 * np.abs(sk.residual(u0)).max()
