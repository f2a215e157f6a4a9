"""Lamé parameters of the compressible neo-Hookean law (spec eq. 8) from Young's modulus and
Poisson's ratio; plain NumPy, shared by both engines."""

from __future__ import annotations

import numpy as np

__all__ = ["lame_parameters", "lame_parameters_pullback", "element_moduli"]


def lame_parameters(youngs_modulus_pa, poisson_ratio):
    """(mu, lambda) in Pa from Young's modulus E (Pa) and Poisson ratio nu in (-1, 0.5)."""
    E = np.asarray(youngs_modulus_pa, dtype=float)
    nu = np.asarray(poisson_ratio, dtype=float)
    mu = E / (2.0 * (1.0 + nu))
    lam = E * nu / ((1.0 + nu) * (1.0 - 2.0 * nu))
    return mu, lam


def lame_parameters_pullback(youngs_modulus_pa, poisson_ratio, mu_bar, lam_bar):
    """(Ē, ν̄): the cotangents of E and ν from those of mu and lambda (the transpose of the
    derivative of eq. 8's ``lame_parameters``), for the adjoints of both engines."""
    E = np.asarray(youngs_modulus_pa, dtype=float)
    nu = np.asarray(poisson_ratio, dtype=float)
    e_bar = mu_bar / (2.0 * (1.0 + nu)) + lam_bar * nu / ((1.0 + nu) * (1.0 - 2.0 * nu))
    nu_bar = (-mu_bar * E / (2.0 * (1.0 + nu) ** 2)
              + lam_bar * E * (1.0 + 2.0 * nu**2) / ((1.0 + nu) * (1.0 - 2.0 * nu)) ** 2)
    return e_bar, nu_bar


def element_moduli(youngs_modulus_pa, poisson_ratio, num_elements: int) -> tuple[np.ndarray, np.ndarray]:
    """Per-element (E,) arrays of Young's modulus (Pa) and Poisson ratio from scalars or arrays,
    checked: E > 0 and nu in (-1, 0.5) (the neo-Hookean law of eq. 8 needs lambda, mu > 0)."""
    E = np.broadcast_to(np.asarray(youngs_modulus_pa, float), (num_elements,)).copy()
    nu = np.broadcast_to(np.asarray(poisson_ratio, float), (num_elements,)).copy()
    if np.any(E <= 0):
        raise ValueError("Young's modulus must be > 0 Pa for every element")
    if np.any((nu <= -1) | (nu >= 0.5)):
        raise ValueError("Poisson ratio must be in (-1, 0.5) for every element")
    return E, nu
