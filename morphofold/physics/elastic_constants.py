"""Lamé parameters of the compressible neo-Hookean law (spec eq. 8) from Young's modulus and
Poisson's ratio; plain NumPy, shared by both engines."""

from __future__ import annotations

import numpy as np

__all__ = ["lame_parameters"]


def lame_parameters(youngs_modulus_pa, poisson_ratio):
    """(mu, lambda) in Pa from Young's modulus E (Pa) and Poisson ratio nu in (-1, 0.5)."""
    E = np.asarray(youngs_modulus_pa, dtype=float)
    nu = np.asarray(poisson_ratio, dtype=float)
    mu = E / (2.0 * (1.0 + nu))
    lam = E * nu / ((1.0 + nu) * (1.0 - 2.0 * nu))
    return mu, lam
