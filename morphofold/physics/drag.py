"""External viscous drag on the exposed apical and basal surfaces (spec section 2.3, eq. 14).

Backward-Euler form: g_i^ext = c_i (x_i,n - x_i,n-1) / dt with the nodal drag coefficient
c_i = sum over the elements e owning node i on an exposed surface of eta_e A_e,n-1 / 3, where
A_e,n-1 is the area of the element's exposed triangle at the start of the step and 3 the
number of its nodes on that surface (eq. 14). Its Jacobian is c_i / dt * I.
Units: eta in Pa s/µm, areas in µm^2, so c_i is in Pa s µm = pN s/µm.
"""

from __future__ import annotations

import numpy as np

__all__ = ["triangle_areas_um2", "nodal_drag_coefficients"]


def triangle_areas_um2(positions_um: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Areas (µm^2) of triangles (T, 3) of node indices at the given positions."""
    p = positions_um[triangles]  # (T, 3, 3)
    return 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)


def nodal_drag_coefficients(
    positions_um: np.ndarray,
    elements: np.ndarray,
    apical_face_exposed: np.ndarray,
    basal_face_exposed: np.ndarray,
    apical_viscosity_pa_s_per_um: np.ndarray,
    basal_viscosity_pa_s_per_um: np.ndarray,
) -> np.ndarray:
    """Nodal drag coefficients c_i (Pa s µm), shape (num_nodes,), from eq. (14).

    ``positions_um`` are the positions at t_{n-1}; the masks and viscosities are per element.
    """
    num_nodes = positions_um.shape[0]
    c = np.zeros(num_nodes)
    for face, mask, eta in (
        (elements[:, 3:], apical_face_exposed, apical_viscosity_pa_s_per_um),
        (elements[:, :3], basal_face_exposed, basal_viscosity_pa_s_per_um),
    ):
        eta = np.broadcast_to(np.asarray(eta, float), mask.shape)
        sel = mask & (eta > 0)
        if not np.any(sel):
            continue
        tri = face[sel]  # (T, 3)
        share = eta[sel] * triangle_areas_um2(positions_um, tri) / 3.0  # (T,)
        c += np.bincount(tri.ravel(), weights=np.repeat(share, 3), minlength=num_nodes)
    return c
