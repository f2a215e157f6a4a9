"""Compressible neo-Hookean law on the elastic part of F = Fe Fg (spec eq. 7-10).

    W(Ce) = mu/2 (tr Ce - 3) - mu ln Je + lambda/2 (ln Je)^2          (eq. 8)
    S     = mu (I - Ce^-1) + lambda ln Je Ce^-1                       (eq. 10)
    sigma = Je^-1 Fe S Fe^T = Je^-1 [mu (be - I) + lambda ln Je I]    (eq. 9)

Energies per unit grown (intermediate) volume in Pa; stresses in Pa.
"""

from __future__ import annotations

import jax.numpy as jnp

from morphofold.bespoke._jax import det3, inv3
from morphofold.physics.elastic_constants import lame_parameters  # re-exported

__all__ = [
    "lame_parameters",
    "strain_energy_density",
    "first_piola_kirchhoff",
    "cauchy_stress",
    "von_mises",
]


def strain_energy_density(Fe, mu, lam):
    """W (Pa) of one elastic deformation gradient Fe (3, 3); NaN when det Fe <= 0 (inverted)."""
    Je = det3(Fe)
    log_je = jnp.log(Je)  # NaN for Je <= 0: an inverted element fails the step, never flips sign
    trace_c = jnp.sum(Fe * Fe)
    return 0.5 * mu * (trace_c - 3.0) - mu * log_je + 0.5 * lam * log_je**2


def first_piola_kirchhoff(Fe, mu, lam):
    """P = dW/dFe = mu (Fe - Fe^-T) + lambda ln Je Fe^-T, (..., 3, 3) in Pa."""
    Je = det3(Fe)
    fe_inv_t = jnp.swapaxes(inv3(Fe), -1, -2)
    return mu[..., None, None] * (Fe - fe_inv_t) + (lam * jnp.log(Je))[..., None, None] * fe_inv_t


def cauchy_stress(Fe, mu, lam):
    """sigma (eq. 9), (..., 3, 3) in Pa."""
    Je = det3(Fe)
    be = Fe @ jnp.swapaxes(Fe, -1, -2)
    eye = jnp.eye(3)
    return (mu[..., None, None] * (be - eye) + (lam * jnp.log(Je))[..., None, None] * eye) / Je[
        ..., None, None
    ]


def von_mises(sigma):
    """Von Mises equivalent stress (Pa) of (..., 3, 3) Cauchy stresses."""
    dev = sigma - jnp.trace(sigma, axis1=-2, axis2=-1)[..., None, None] / 3.0 * jnp.eye(3)
    return jnp.sqrt(1.5 * jnp.sum(dev * dev, axis=(-2, -1)))
