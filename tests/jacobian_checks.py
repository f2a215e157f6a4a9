"""The finite-difference check of a sub-step's reduced Jacobian, shared by the FEniCSx tests."""

from __future__ import annotations

import numpy as np


def reduced_jacobian_errors(system, reduced, x, rng, *, directions: int, h: float = 1e-6):
    """(K_r, asymmetry, fd_error) at reduced positions ``x``: K_r = ``system.reduced_jacobian(x)``
    (SciPy CSR), its largest |K - Kᵀ| over its largest |K| (0 for the Hessian of the stored
    energy plus drag), and the largest |K d - FD(d)| over |K d| along ``directions`` random reduced
    directions d, FD the central difference of ``system.reduced_residual`` with step ``h``."""
    K = system.reduced_jacobian(x)
    assert K.shape == (reduced.num_reduced, reduced.num_reduced)
    asymmetry = abs(K - K.T).max() / abs(K).max()
    fd_error = 0.0
    for _ in range(directions):
        d = rng.normal(size=reduced.num_reduced)
        step = reduced.expand_increment(d)
        fd = (system.reduced_residual(x + h * step) - system.reduced_residual(x - h * step)) / (2 * h)
        fd_error = max(fd_error, np.abs(K @ d - fd).max() / np.abs(K @ d).max())
    return K, asymmetry, fd_error


def central_difference_jacobian(system, reduced, x, *, h: float, order=None) -> np.ndarray:
    """The dense central-difference derivative of ``system.reduced_residual`` at positions ``x``,
    one reduced unknown at a time (step ``h``), rows and columns permuted by ``order`` if given:
    the whole matrix, for small systems whose every entry is compared with K_r's."""
    n = reduced.num_reduced
    order = np.arange(n) if order is None else order
    fd = np.empty((n, n))
    for k in range(n):
        dx = np.zeros(n)
        dx[k] = h
        fd[:, k] = (system.reduced_residual(x + reduced.expand_increment(dx))[order]
                    - system.reduced_residual(x - reduced.expand_increment(dx))[order]) / (2 * h)
    return fd
