"""6-node prism element: shape functions (Supplementary Table 1) and Gauss rule (Table 2).

Parametric coordinates (xi, eta, zeta): (xi, eta) span the unit triangle, zeta in [-1, 1]
runs basal (-1) to apical (+1). With lambda = 1 - xi - eta, a = (1 - zeta)/2, b = (1 + zeta)/2:

    N0 = lambda a, N1 = xi a, N2 = eta a      (basal triangle)
    N3 = lambda b, N4 = xi b, N5 = eta b      (apical triangle)

The six-point rule is the 3-point triangle rule at (1/6, 1/6), (2/3, 1/6), (1/6, 2/3) times the
2-point Gauss rule zeta = -+1/sqrt(3); all weights are 1/6 (they sum to the reference volume,
1/2 * 2 = 1). It integrates polynomials of degree 2 in (xi, eta) times degree 3 in zeta exactly,
which includes det(dX/dxi) of any (distorted) prism, so element volumes are exact.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "GAUSS_POINTS",
    "GAUSS_WEIGHTS",
    "NODE_PARAMETRIC_COORDINATES",
    "shape_functions_np",
    "shape_function_gradients_np",
    "reference_quadrature",
]

_G = 1.0 / np.sqrt(3.0)
_TRIANGLE_POINTS = np.array([[1 / 6, 1 / 6], [2 / 3, 1 / 6], [1 / 6, 2 / 3]])

GAUSS_POINTS = np.array(
    [[*p, -_G] for p in _TRIANGLE_POINTS] + [[*p, _G] for p in _TRIANGLE_POINTS]
)  # (Q=6, 3) parametric (xi, eta, zeta)
GAUSS_WEIGHTS = np.full(6, 1.0 / 6.0)  # (Q,)

NODE_PARAMETRIC_COORDINATES = np.array(
    [[0, 0, -1], [1, 0, -1], [0, 1, -1], [0, 0, 1], [1, 0, 1], [0, 1, 1]], dtype=float
)  # (6, 3)


def shape_functions_np(points: np.ndarray) -> np.ndarray:
    """N_a at parametric points: (P, 3) -> (P, 6)."""
    xi, eta, zeta = np.moveaxis(np.atleast_2d(points), -1, 0)
    lam = 1.0 - xi - eta
    a = 0.5 * (1.0 - zeta)
    b = 0.5 * (1.0 + zeta)
    return np.stack([lam * a, xi * a, eta * a, lam * b, xi * b, eta * b], axis=-1)


def shape_function_gradients_np(points: np.ndarray) -> np.ndarray:
    """dN_a/d(xi, eta, zeta) at parametric points: (P, 3) -> (P, 6, 3)."""
    xi, eta, zeta = np.moveaxis(np.atleast_2d(points), -1, 0)
    lam = 1.0 - xi - eta
    a = 0.5 * (1.0 - zeta)
    b = 0.5 * (1.0 + zeta)
    zero = np.zeros_like(xi)
    d_xi = np.stack([-a, a, zero, -b, b, zero], axis=-1)
    d_eta = np.stack([-a, zero, a, -b, zero, b], axis=-1)
    d_zeta = 0.5 * np.stack([-lam, -xi, -eta, lam, xi, eta], axis=-1)
    return np.stack([d_xi, d_eta, d_zeta], axis=-1)


def reference_quadrature(X_cells: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Quadrature volumes (E, 6) µm³ and dN_a/dX (E, 6, 6, 3) 1/µm of the 6-point rule for
    prisms with reference vertex positions (E, 6, 3) µm (morphofold's node order)."""
    dN = shape_function_gradients_np(GAUSS_POINTS)  # (Q, 6, 3) d/d(xi, eta, zeta)
    J = np.einsum("qai,eaj->eqji", dN, X_cells)  # (E, Q, 3, 3) dX/dxi
    dN_dX = np.einsum("qai,eqij->eqaj", dN, np.linalg.inv(J))  # (E, Q, 6, 3)
    return np.linalg.det(J) * GAUSS_WEIGHTS, dN_dX
