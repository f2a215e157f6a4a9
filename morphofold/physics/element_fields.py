"""Per-element output fields of the grown neo-Hookean solid, in NumPy (no JAX): volume-averaged
Cauchy stress (eq. 9), Green-Lagrange elastic strain, von Mises stress, smallest det F and det Fe
over the 6 Gauss points.

The bespoke engine computes the same with its JAX kernels (``morphofold.bespoke.elasticity``);
the FEniCSx engine uses this module, so that a FEniCSx run loads no JAX for its outputs
(tests/fenicsx/test_engine.py holds the two equal to round-off).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["ElementFields", "element_fields"]

#: Elements per NumPy batch: bounds the (batch, 6, 3, 3) temporaries on large meshes.
_BATCH = 65536


@dataclass(frozen=True)
class ElementFields:
    """Per-element output fields (volume averages over the Gauss points)."""

    cauchy_stress_pa: np.ndarray  # (E, 3, 3)
    elastic_strain: np.ndarray  # (E, 3, 3) Green-Lagrange Ee = (Fe^T Fe - I)/2
    von_mises_pa: np.ndarray  # (E,)
    min_det_f: np.ndarray  # (E,)
    min_det_fe: np.ndarray  # (E,)


def element_fields(x_cells: np.ndarray, dN_dX: np.ndarray, vol_q: np.ndarray, growth_gradients: np.ndarray,
                   mu_pa: np.ndarray, lam_pa: np.ndarray) -> ElementFields:
    """The fields of prisms at current vertex positions ``x_cells`` (E, 6, 3) µm, with
    ``dN_dX`` and ``vol_q`` of :func:`morphofold.physics.prism.reference_quadrature`, Fg (E, 3, 3) and Lamé parameters
    (E,) Pa."""
    parts = [_fields(x_cells[s], dN_dX[s], vol_q[s], growth_gradients[s], mu_pa[s], lam_pa[s])
             for s in (slice(i, i + _BATCH) for i in range(0, max(len(x_cells), 1), _BATCH))]
    return ElementFields(*(np.concatenate([p[k] for p in parts]) for k in range(5)))


def _fields(x, dN_dX, vol_q, fg, mu, lam):
    F = np.einsum("eai,eqaj->eqij", x, dN_dX)  # (E, Q, 3, 3) deformation gradient
    Fe = F @ np.linalg.inv(fg)[:, None]  # eq. 7: F = Fe Fg
    Je = np.linalg.det(Fe)  # (E, Q)
    eye = np.eye(3)
    be = Fe @ np.swapaxes(Fe, -1, -2)
    sigma = (mu[:, None, None, None] * (be - eye) + (lam[:, None] * np.log(Je))[..., None, None] * eye) / Je[..., None, None]
    strain = 0.5 * (np.swapaxes(Fe, -1, -2) @ Fe - eye)
    w = vol_q / vol_q.sum(axis=1, keepdims=True)  # (E, Q) volume weights
    sigma_mean = np.einsum("eq,eqij->eij", w, sigma)
    dev = sigma_mean - np.trace(sigma_mean, axis1=-2, axis2=-1)[:, None, None] / 3.0 * eye
    von_mises = np.sqrt(1.5 * np.sum(dev * dev, axis=(-2, -1)))
    min_je = Je.min(axis=1)
    return sigma_mean, np.einsum("eq,eqij->eij", w, strain), von_mises, min_je * np.linalg.det(fg), min_je
