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
