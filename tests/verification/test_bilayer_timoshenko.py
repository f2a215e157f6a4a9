"""Verification 9: a bilayer strip with differential in-plane growth bends as Timoshenko (1925) says.

A strip of length L = 10 h along x (one element wide in y) is made of two bonded layers: the top
layer (thickness t1, Young's modulus E1) grows along x by the small strain eps (Fg = diag(1 + eps,
1, 1), exp(r_x t) - 1 = eps), the bottom layer (t2, E2) does not grow. Poisson ratio 0, so a
beam, a plate and a strip of any width are the same problem (no anticlastic bending). Timoshenko's
bimetal formula gives the curvature

    kappa = 6 eps (1 + m)^2 / ( h [ 3 (1 + m)^2 + (1 + m n)(m^2 + 1/(m n)) ] ),
    m = t1/t2, n = E1/E2, h = t1 + t2.

It is invariant under (m, n) -> (1/m, 1/n), so it does not matter which layer is called "1" as
long as m and n refer to the same one (checked below). With nu = 0 the plane-section field
u = (a + kappa z) x, w = -kappa x^2/2 is an exact (small-strain) elasticity solution away from the
free end, so the only deviations are the Saint-Venant layer at the free end (excluded from the fit),
O(eps) geometric nonlinearity (measured ~1e-4 relative for eps = 1e-3) and discretisation error.

Boundary conditions are symmetry/minimal: x fixed on the plane x = 0 (a symmetry plane of a strip
of length 2L), y fixed on the plane y = 0, z fixed at the single node (0, 0, 0); no drag, one
quasi-static step.

Curvature is measured from the rotation theta(X) of the cross-sections (least-squares line through
the deformed nodes of each section, y = 0): kappa = d theta / dX fitted over X <= L - 3h. A circle
fitted to the deformed interface nodes is the second, independent measure.

Discretisation error, expected and measured: linear prisms (bilinear in the x-z plane) cannot
represent w = -kappa x^2/2, so each element carries a parasitic shear gamma = kappa (x - x_c)
("shear locking"); its energy per unit length is S dx^2 kappa^2 / 2 with S = sum_i G_i t_i / 12,
which adds to the bending energy D (kappa - kappa_0)^2 / 2 (D: flexural rigidity of the composite
about its neutral axis), giving kappa_h = kappa_0 D / (D + S dx^2): the relative error is
-S dx^2 / D, second order in the element length and independent of the number of rows through the
thickness. The test refines dx and dz together (dx = dz) and checks that this estimate predicts the
measured error, that the fitted order is ~2 and that the Richardson-extrapolated curvature equals
Timoshenko's. The larger study is bench/bilayer_convergence.py.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from slab import SuperLUSolver, slab_mesh

from morphofold.bespoke.engine import BespokeEngine
from morphofold.constraints import DofConstraints
from morphofold.growth import UniformGrowth
from morphofold.simulation.stepper import advance
from morphofold.state import TissueState
from morphofold.study.quantities import circle_curvature, timoshenko_curvature  # the study measures the same way

# the configuration of the test (µm, Pa): top layer thinner and stiffer
T_TOP, T_BOTTOM = 1.0 / 3.0, 2.0 / 3.0  # m = t1/t2 = 0.5, h = 1
E_TOP, E_BOTTOM = 200.0, 100.0  # n = E1/E2 = 2
LENGTH = 10.0  # L = 10 h
EPS = 1e-3  # growth strain of the top layer along x



def locking_error_estimate(dx: float, t_top: float, t_bottom: float, e_top: float, e_bottom: float) -> float:
    """Leading relative curvature error -S dx^2 / D of linear prisms in bending (nu = 0, G = E/2)."""
    t = np.array([t_bottom, t_top])
    E = np.array([e_bottom, e_top])
    zc = np.array([t_bottom / 2.0, t_bottom + t_top / 2.0])
    zn = np.sum(E * t * zc) / np.sum(E * t)  # neutral axis
    D = np.sum(E * (t**3 / 12.0 + t * (zc - zn) ** 2))
    S = np.sum(0.5 * E * t) / 12.0
    return -S * dx**2 / D


@dataclass(frozen=True)
class BilayerResult:
    rows_per_h: int
    nx: int
    nz: int
    dx: float
    dz: float
    num_elements: int
    kappa_rotation: float  # d theta / dX of the cross-sections, 1/µm (> 0: top convex)
    kappa_circle: float  # 1 / radius of a circle through the deformed interface nodes
    newton_iterations: int
    max_uy: float  # largest |u_y| (µm); 0 in the exact nu = 0 solution



def solve_bilayer(
    rows_per_h: int,
    *,
    aspect: float = 1.0,
    length: float = LENGTH,
    t_top: float = T_TOP,
    t_bottom: float = T_BOTTOM,
    e_top: float = E_TOP,
    e_bottom: float = E_BOTTOM,
    eps: float = EPS,
    width: float | None = None,
    free_end_exclusion: float = 3.0,
    engine_class=BespokeEngine,
) -> BilayerResult:
    """Grow the top layer by eps along x in one quasi-static step; measure the curvature.

    rows_per_h: element rows per unit thickness h (each layer must get an integer number);
    aspect: dx / dz; width: strip width (default dz, one element).
    """
    h = t_top + t_bottom
    dz = h / rows_per_h
    nz_bottom, nz_top = round(t_bottom / dz), round(t_top / dz)
    assert np.isclose(nz_bottom * dz, t_bottom) and np.isclose(nz_top * dz, t_top), "layers need whole rows"
    nx = round(length / (aspect * dz))
    z_levels = np.concatenate([np.linspace(0.0, t_bottom, nz_bottom + 1), np.linspace(t_bottom, h, nz_top + 1)[1:]])
    mesh = slab_mesh(
        nx, 1, nz_bottom + nz_top, lx=length, ly=dz if width is None else width, lz=h, z_levels=z_levels,
        layer_of_row=np.array([0] * nz_bottom + [1] * nz_top), layer_names=("bottom", "top"),
    )
    P = mesh.positions_um
    top = mesh.layer_mask("top")
    on_x0 = np.flatnonzero(np.isclose(P[:, 0], 0.0))
    on_y0 = np.flatnonzero(np.isclose(P[:, 1], 0.0))
    origin = np.flatnonzero(np.all(np.isclose(P, 0.0), axis=1))
    assert origin.size == 1
    constraints = (
        DofConstraints(mesh.num_dofs).fix(3 * on_x0, 0.0).fix(3 * on_y0 + 1, 0.0).fix(3 * origin + 2, 0.0)
    )
    growth = UniformGrowth((np.log1p(eps), 0.0, 0.0), 0.0, 0.0, 3600.0, top)  # exp(r_x * 1 h) - 1 = eps
    model = engine_class(
        mesh, youngs_modulus_pa=np.where(top, e_top, e_bottom), poisson_ratio=0.0,
        apical_viscosity_pa_s_per_um=0.0, basal_viscosity_pa_s_per_um=0.0,
        constraints=constraints, growth_sources=[growth],
    )
    state0 = TissueState.initial(P, mesh.num_elements)
    state, report = advance(model, state0, 3600.0, linear_solver=SuperLUSolver())
    assert np.allclose(state.growth_gradients[top], np.diag([1.0 + eps, 1.0, 1.0]), atol=1e-15)
    x = state.positions_um

    # section rotations on the y = 0 face
    face = np.isclose(P[:, 1], 0.0)
    xs = np.unique(np.round(P[face, 0], 12))
    theta = np.empty(xs.size)
    for i, xv in enumerate(xs):
        q = x[face & np.isclose(P[:, 0], xv)][:, [0, 2]]
        _, _, vt = np.linalg.svd(q - q.mean(axis=0))
        d = vt[0] * np.sign(vt[0][1])  # section direction, pointing up
        theta[i] = np.arctan2(d[0], d[1])  # tilt towards +x: > 0 when the top is convex
    keep = xs <= length - free_end_exclusion * h
    kappa_rot = float(np.polyfit(xs[keep], theta[keep], 1)[0])
    # circle through the deformed interface nodes (y = 0) away from the free end
    sel = face & np.isclose(P[:, 2], t_bottom) & (P[:, 0] <= length - free_end_exclusion * h)
    kappa_circ = circle_curvature(x[sel][:, [0, 2]])
    return BilayerResult(
        rows_per_h=rows_per_h, nx=nx, nz=nz_bottom + nz_top, dx=length / nx, dz=dz,
        num_elements=mesh.num_elements, kappa_rotation=kappa_rot, kappa_circle=float(kappa_circ),
        newton_iterations=report.newton_iterations, max_uy=float(np.abs(x[:, 1] - P[:, 1]).max()),
    )


def fitted_order(h: np.ndarray, err: np.ndarray) -> float:
    """Least-squares slope of log|err| against log h."""
    return float(np.polyfit(np.log(h), np.log(np.abs(err)), 1)[0])


# --- tests -----------------------------------------------------------------------------------


def test_timoshenko_formula_does_not_depend_on_which_layer_is_called_1():
    for m, n in [(0.5, 2.0), (2.0, 0.3), (1.0, 1.0), (0.2, 7.0)]:
        swapped = timoshenko_curvature(1.0, 1.0, 1 / m, 1 / n)
        assert timoshenko_curvature(1.0, 1.0, m, n) == pytest.approx(swapped, rel=1e-14)
    # equal layers: kappa = 3 eps / (2 h)
    assert timoshenko_curvature(1e-3, 2.0, 1.0, 1.0) == pytest.approx(1.5e-3 / 2.0, rel=1e-14)


ROWS_PER_H = (3, 6, 9)  # one, two, three rows in the top layer; dx = dz = h / rows


@pytest.fixture(scope="module")
def convergence(engine_class):
    return [solve_bilayer(r, engine_class=engine_class) for r in ROWS_PER_H]


def test_bilayer_curvature_converges_to_timoshenko(convergence):
    kappa_t = timoshenko_curvature(EPS, T_TOP + T_BOTTOM, T_TOP / T_BOTTOM, E_TOP / E_BOTTOM)
    dx = np.array([r.dx for r in convergence])
    kappa = np.array([r.kappa_rotation for r in convergence])
    err = kappa / kappa_t - 1.0
    print("\nTimoshenko kappa =", kappa_t)
    for r, e in zip(convergence, err):
        print(f"rows/h={r.rows_per_h} nx={r.nx} nz={r.nz} E={r.num_elements} dx={r.dx:.4f} "
              f"kappa={r.kappa_rotation:.8e} err={e:+.5f} circle={r.kappa_circle:.8e} it={r.newton_iterations}")
    # bends the right way: the growing top layer is on the convex side (measured err > -6 %)
    assert np.all(kappa > 0)
    # linear prisms lock in bending: too stiff, so the curvature is too small and grows to the limit
    assert np.all(err < 0) and np.all(np.diff(np.abs(err)) < 0)
    order = fitted_order(dx, err)
    print("fitted order", order)
    # parasitic shear predicts 2 in dx (measured 1.94 here: the O(eps) geometric nonlinearity adds
    # ~1e-4 that does not converge away); a first-order or non-converging result fails
    assert 1.7 < order < 2.3
    # finest mesh (dx = h/9): estimate -S dx^2/D = -0.60 %, measured -0.61 %; "a few %" is 1 %
    assert abs(err[-1]) < 0.01
    # the measured error is the shear-locking estimate (measured 0.95, 0.99, 1.01)
    est = np.array([locking_error_estimate(d, T_TOP, T_BOTTOM, E_TOP, E_BOTTOM) for d in dx])
    assert np.all(np.abs(err / est - 1.0) < 0.1)
    # Richardson extrapolation of the two finest meshes with the fitted order: the continuum limit
    # of the (nonlinear) FE model is Timoshenko's curvature (measured +8.1e-5; limited by O(eps))
    r = dx[-2] / dx[-1]
    kappa_inf = kappa[-1] + (kappa[-1] - kappa[-2]) / (r**order - 1.0)
    print("error / locking estimate", err / est, "Richardson limit error", kappa_inf / kappa_t - 1.0)
    assert abs(kappa_inf / kappa_t - 1.0) < 1e-3


def test_bilayer_independent_curvature_measures_agree(convergence):
    """Circle through the interface vs section rotations: they differ by O(eps) (deformed arc
    length vs X, interface fibre vs section) plus discretisation (measured -1.1e-3, -6.8e-4,
    -6.4e-4). nu = 0: no lateral motion in the continuum; the FE u_y (from the one-sided
    triangle diagonals) is measured 8.2e-4, 1.9e-4, ... of the axial end displacement eps L,
    independent of eps (so not a nonlinear effect) and vanishing as dx^2."""
    uy = np.array([r.max_uy for r in convergence]) / (EPS * LENGTH)
    print("\nmax|u_y| / (eps L):", uy)
    for r in convergence:
        assert r.kappa_circle == pytest.approx(r.kappa_rotation, rel=2e-3)
        assert r.newton_iterations <= 8
    assert uy[0] < 2e-3 and np.all(np.diff(uy) < 0)
    assert fitted_order(np.array([r.dx for r in convergence]), uy) > 1.5
