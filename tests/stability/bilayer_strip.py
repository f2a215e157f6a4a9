"""A bilayer strip in plane strain (u_y = 0 everywhere) for the stability cases.

Growth strain eps along x in the top layer only: with u_y = 0 the stress of each layer is
E/(1 - nu^2) (eps_xx - eps) and sigma_zz = 0, so Timoshenko's bimetal curvature holds for every
Poisson ratio with E replaced by E/(1 - nu^2) in both layers, which leaves n = E1/E2 and hence the
curvature unchanged: kappa(nu) = kappa(0). A closed form at nu = 0.49, where linear prisms lock.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from slab import SuperLUSolver, slab_mesh

from morphofold.constraints import DofConstraints
from morphofold.growth import UniformGrowth
from morphofold.simulation.stepper import advance
from morphofold.state import TissueState
from morphofold.study.quantities import timoshenko_curvature


@dataclass(frozen=True)
class StripResult:
    kappa: float  # 1/µm, from the section rotations
    kappa_timoshenko: float
    newton_iterations: int
    halvings: int
    model: object
    state: object

    @property
    def error(self) -> float:
        return self.kappa / self.kappa_timoshenko - 1.0


def solve_strip(engine_class, *, rows_per_h: int, poisson_ratio: float, t_top: float = 1 / 3, t_bottom: float = 2 / 3,
                e_top: float = 200.0, e_bottom: float = 100.0, eps: float = 1e-3, length: float | None = None,
                nx: int | None = None, steps: int = 1, layer_rows: tuple[int, int] | None = None,
                drag_pa_s_per_um: float = 0.0) -> StripResult:
    """Grow the top layer by eps along x over ``steps`` equal steps (quasi-static); measure kappa."""
    h = t_top + t_bottom
    if layer_rows is None:
        dz = h / rows_per_h
        nz_b, nz_t = round(t_bottom / dz), round(t_top / dz)
    else:
        nz_b, nz_t = layer_rows
        dz = h / rows_per_h
    length = 10.0 * h if length is None else length
    nx = round(length / dz) if nx is None else nx
    z = np.concatenate([np.linspace(0.0, t_bottom, nz_b + 1), np.linspace(t_bottom, h, nz_t + 1)[1:]])
    mesh = slab_mesh(nx, 1, nz_b + nz_t, lx=length, ly=length / nx, lz=h, z_levels=z,
                     layer_of_row=np.array([0] * nz_b + [1] * nz_t), layer_names=("bottom", "top"))
    P = mesh.positions_um
    top = mesh.layer_mask("top")
    on_x0 = np.flatnonzero(np.isclose(P[:, 0], 0.0))
    origin = np.flatnonzero(np.all(np.isclose(P, 0.0), axis=1))
    every = np.arange(mesh.num_nodes)
    constraints = DofConstraints(mesh.num_dofs).fix(3 * on_x0, 0.0).fix(3 * every + 1, P[:, 1]).fix(3 * origin + 2, 0.0)
    total_s = 3600.0 * steps
    growth = UniformGrowth((np.log1p(eps) / steps, 0.0, 0.0), 0.0, 0.0, total_s, top)  # per hour
    model = engine_class(mesh, youngs_modulus_pa=np.where(top, e_top, e_bottom), poisson_ratio=poisson_ratio,
                         apical_viscosity_pa_s_per_um=drag_pa_s_per_um, basal_viscosity_pa_s_per_um=drag_pa_s_per_um,
                         constraints=constraints, growth_sources=[growth])
    state = TissueState.initial(P, mesh.num_elements)
    iterations = halvings = 0
    for _ in range(steps):
        state, report = advance(model, state, 3600.0, linear_solver=SuperLUSolver())
        iterations += report.newton_iterations
        halvings += report.halvings
    x = state.positions_um
    face = np.isclose(P[:, 1], 0.0)
    xs = np.unique(np.round(P[face, 0], 12))
    theta = np.empty(xs.size)
    for i, xv in enumerate(xs):
        q = x[face & np.isclose(P[:, 0], xv)][:, [0, 2]]
        _, _, vt = np.linalg.svd(q - q.mean(axis=0))
        d = vt[0] * np.sign(vt[0][1])
        theta[i] = np.arctan2(d[0], d[1])
    keep = xs <= length - 3.0 * h
    kappa = float(np.polyfit(xs[keep], np.unwrap(theta[keep]), 1)[0])
    return StripResult(kappa, timoshenko_curvature(eps, h, t_top / t_bottom, e_top / e_bottom), iterations, halvings,
                       model, state)
