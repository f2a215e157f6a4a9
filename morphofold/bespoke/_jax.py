"""JAX helpers shared by the physics kernels.

morphofold needs float64 everywhere, but flipping ``jax_enable_x64`` globally on import would
change the behaviour of a user's other JAX code (style.md: no global config flips on import).
So every public kernel runs inside ``jax.enable_x64(True)`` through the ``float64`` decorator.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

try:  # jax >= 0.6 spells the scoped switch jax.enable_x64
    enable_x64 = jax.enable_x64
except AttributeError:  # jax 0.4.x (0.4.38 is the last release for the system's numpy 1.24)
    from jax.experimental import enable_x64

__all__ = ["float64", "enable_x64", "det3", "inv3", "cofactor3"]


def float64(fn):
    """Run ``fn`` (typically a jitted kernel) with 64-bit JAX types enabled."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with enable_x64(True):
            return fn(*args, **kwargs)

    return wrapper


# Explicit 3x3 formulas: jnp.linalg inside vmap/hessian made compile times explode (minutes);
# these compile in milliseconds and differentiate cleanly.
def det3(a: jnp.ndarray) -> jnp.ndarray:
    """Determinant of (..., 3, 3)."""
    return (
        a[..., 0, 0] * (a[..., 1, 1] * a[..., 2, 2] - a[..., 1, 2] * a[..., 2, 1])
        - a[..., 0, 1] * (a[..., 1, 0] * a[..., 2, 2] - a[..., 1, 2] * a[..., 2, 0])
        + a[..., 0, 2] * (a[..., 1, 0] * a[..., 2, 1] - a[..., 1, 1] * a[..., 2, 0])
    )


def cofactor3(a: jnp.ndarray) -> jnp.ndarray:
    """Cofactor matrix of (..., 3, 3): cof(A) = det(A) A^{-T}."""
    c00 = a[..., 1, 1] * a[..., 2, 2] - a[..., 1, 2] * a[..., 2, 1]
    c01 = a[..., 1, 2] * a[..., 2, 0] - a[..., 1, 0] * a[..., 2, 2]
    c02 = a[..., 1, 0] * a[..., 2, 1] - a[..., 1, 1] * a[..., 2, 0]
    c10 = a[..., 0, 2] * a[..., 2, 1] - a[..., 0, 1] * a[..., 2, 2]
    c11 = a[..., 0, 0] * a[..., 2, 2] - a[..., 0, 2] * a[..., 2, 0]
    c12 = a[..., 0, 1] * a[..., 2, 0] - a[..., 0, 0] * a[..., 2, 1]
    c20 = a[..., 0, 1] * a[..., 1, 2] - a[..., 0, 2] * a[..., 1, 1]
    c21 = a[..., 0, 2] * a[..., 1, 0] - a[..., 0, 0] * a[..., 1, 2]
    c22 = a[..., 0, 0] * a[..., 1, 1] - a[..., 0, 1] * a[..., 1, 0]
    row0 = jnp.stack([c00, c01, c02], axis=-1)
    row1 = jnp.stack([c10, c11, c12], axis=-1)
    row2 = jnp.stack([c20, c21, c22], axis=-1)
    return jnp.stack([row0, row1, row2], axis=-2)


def inv3(a: jnp.ndarray) -> jnp.ndarray:
    """Inverse of (..., 3, 3) by the adjugate."""
    return jnp.swapaxes(cofactor3(a), -1, -2) / det3(a)[..., None, None]
