"""The pullback of the external drag (spec eq. 14) of one backward-Euler sub-step, shared by both
engines' adjoint backends (the drag is the same NumPy part on both, ``morphofold.physics.terms``):

    r_drag(x_n; x_{n-1}, η) = c(x_{n-1}; η)/Δt (x_n − x_{n-1}),
    c_i = Σ_{exposed triangles ∋ i} η_element A(x_{n-1}) / 3      (Pa·s/µm × µm² = pN·s/µm).

For a cotangent w (3N,) it gives w's pullback to x_n, x_{n-1} (through the nodal weights' areas
too) and to the apical and basal η of every element.
"""

from __future__ import annotations

import numpy as np

__all__ = ["DragAdjoint", "triangle_area_gradients"]


def triangle_area_gradients(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Areas (T,) µm² of triangles p (T, 3, 3) and dA/dp (T, 3, 3)."""
    e1, e2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    n = np.cross(e1, e2)
    norm = np.linalg.norm(n, axis=1)
    unit = n / norm[:, None]
    d1 = 0.5 * np.cross(e2, unit)  # dA/dp1 = ½ (p2 − p0) × n̂
    d2 = 0.5 * np.cross(unit, e1)  # dA/dp2 = ½ n̂ × (p1 − p0)
    return 0.5 * norm, np.stack([-(d1 + d2), d1, d2], axis=1)


class DragAdjoint:
    """The drag's pullback on a ``TissueProblem``'s mesh. The triangles are the exposed apical and
    basal faces of the elements with η > 0 in the run; a key that makes η > 0 elsewhere would add
    triangles (not differentiated: η = 0 there)."""

    def __init__(self, problem):
        mesh = problem.mesh
        el = np.asarray(mesh.elements, np.int64)
        apical = np.flatnonzero(mesh.element_has_exposed_apical_face & (problem.apical_viscosity > 0))
        basal = np.flatnonzero(mesh.element_has_exposed_basal_face & (problem.basal_viscosity > 0))
        self._faces = ((el[apical, 3:], apical), (el[basal, :3], basal))

    def pullback(self, positions_um, previous_positions_um, apical_viscosity, basal_viscosity, dt_s: float,
                 cotangent_full):
        """(x̄_n (N, 3), x̄_{n-1} (N, 3), η̄_apical (E,), η̄_basal (E,)) of w · r_drag for the
        cotangent w (3N,) (η in Pa·s/µm, Δt in s)."""
        x, x_prev = np.asarray(positions_um, float), np.asarray(previous_positions_um, float)
        n = x.shape[0]
        w = np.asarray(cotangent_full, float).reshape(n, 3)
        c = np.zeros(n)
        eta_bars = []
        xp_bar = np.zeros((n, 3))
        s = np.sum(w * (x - x_prev), axis=1) / dt_s  # (N,) d(w·r)/dc_i
        for (tri, el), eta in zip(self._faces, (apical_viscosity, basal_viscosity)):
            eta = np.asarray(eta, float)
            area, d_area = triangle_area_gradients(x_prev[tri])
            c += np.bincount(tri.reshape(-1), weights=np.repeat(eta[el] * area / 3.0, 3), minlength=n)
            per_triangle = s[tri].sum(axis=1) / 3.0  # (T,)
            bar = np.zeros(len(eta))
            np.add.at(bar, el, per_triangle * area)
            eta_bars.append(bar)
            np.add.at(xp_bar, tri.reshape(-1), (eta[el] * per_triangle)[:, None, None].repeat(3, 1).reshape(-1, 1)
                      * d_area.reshape(-1, 3))
        drag = (c / dt_s)[:, None] * w
        return drag, xp_bar - drag, eta_bars[0], eta_bars[1]
