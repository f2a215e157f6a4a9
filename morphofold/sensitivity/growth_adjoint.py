"""The growth kinematics of one sub-step (eq. 15-19) in JAX, for their reverse-mode derivatives.

    Fg_n = inc_S ... inc_1 Fg_{n-1},   inc_s = R_z(θ_g,s − θ_z) diag(exp(r_s Δt_s)) R_z(θ_g,s − θ_z)ᵀ

with θ_z(x_{n-1}) the rotation about z of the polar rotation of F = dx/dX at each element centre
(eq. 16-19). ``morphofold.physics.tissue_growth.TissueGrowth.grown`` computes the same in NumPy
for the run; here the same function is written in JAX so that ``growth_vjp`` gives the
derivatives of Fg_n with respect to x_{n-1} (through θ_z), Fg_{n-1}, and each source's rates and
orientations (``growth_jvp``: the forward-mode derivatives of the same function, for the forward
sensitivities). The polar rotation is the fixed point of Newton's iteration R <- (R + R^-T)/2
(quadratic convergence from R = F for det F > 0; the iterations' derivative converges with it);
TissueFolding's threshold on θ_z (``rotation_correction_min_deg``) is held as it happened (a
mask of the corrected elements).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["growth_vjp", "growth_jvp", "grown_jax", "rotation_angle_z_jax"]

try:  # jax >= 0.6 spells the scoped switch jax.enable_x64
    _enable_x64 = jax.enable_x64
except AttributeError:  # jax 0.4.x
    from jax.experimental import enable_x64 as _enable_x64

#: Newton iterations of the polar rotation: stretches up to 3 converge to round-off in 8
_POLAR_ITERATIONS = 12


def _inv_transpose3(a):
    """a^-T of (..., 3, 3) by the cofactors."""
    c = jnp.stack([
        jnp.cross(a[..., 1, :], a[..., 2, :]),
        jnp.cross(a[..., 2, :], a[..., 0, :]),
        jnp.cross(a[..., 0, :], a[..., 1, :]),
    ], axis=-2)  # cofactor matrix (rows: cofactors of the rows of a)
    det = jnp.sum(a[..., 0, :] * c[..., 0, :], axis=-1)
    return c / det[..., None, None]


def rotation_angle_z_jax(F):
    """θ_z = atan2(−R01, R00) of the polar rotation R of F (E, 3, 3) (eq. 18-19)."""
    # a loop, not unrolled: the compiled pullback stays small (compile time)
    R = jax.lax.fori_loop(0, _POLAR_ITERATIONS, lambda _, r: 0.5 * (r + _inv_transpose3(r)), F)
    return jnp.arctan2(-R[..., 0, 1], R[..., 0, 0])


def _rotation_z(angle):
    c, s = jnp.cos(angle), jnp.sin(angle)
    z, o = jnp.zeros_like(angle), jnp.ones_like(angle)
    return jnp.stack([jnp.stack([c, -s, z], -1), jnp.stack([s, c, z], -1), jnp.stack([z, z, o], -1)], -2)


def grown_jax(x_prev, fg_prev, rates, orientations, durations, elements, centre_gradients, corrected):
    """Fg_n (E, 3, 3) of eq. 15: ``rates`` (S, E, 3) 1/s, ``orientations`` (S, E) rad,
    ``durations`` (S, E) s of the active sources in order; ``centre_gradients`` (E, 6, 3) dN_a/dX
    at the centres; ``corrected`` (E,) 1.0 where θ_z is removed, 0.0 where not."""
    F = jnp.einsum("eai,eaj->eij", x_prev[elements], centre_gradients)
    theta = rotation_angle_z_jax(F) * corrected
    fg = fg_prev
    for s in range(rates.shape[0]):
        R = _rotation_z(orientations[s] - theta)
        stretch = jnp.exp(rates[s] * durations[s][:, None])  # (E, 3)
        inc = jnp.einsum("eij,ej,ekj->eik", R, stretch, R)
        fg = inc @ fg
    return fg


@jax.jit
def _vjp(x_prev, fg_prev, rates, orientations, durations, elements, centre_gradients, corrected, fg_bar):
    f = functools.partial(grown_jax, durations=durations, elements=elements, centre_gradients=centre_gradients,
                          corrected=corrected)
    _, pullback = jax.vjp(f, x_prev, fg_prev, rates, orientations)
    return pullback(fg_bar)


def growth_vjp(x_prev: np.ndarray, fg_prev: np.ndarray, rates: np.ndarray, orientations: np.ndarray,
               durations: np.ndarray, elements: np.ndarray, centre_gradients: np.ndarray, corrected: np.ndarray,
               fg_bar: np.ndarray):
    """The cotangents (x̄_{n-1} (N, 3), F̄g_{n-1} (E, 3, 3), r̄ (S, E, 3), θ̄_g (S, E)) of ``grown_jax``
    for the cotangent F̄g_n = ``fg_bar`` (E, 3, 3)."""
    with _enable_x64(True):
        out = _vjp(jnp.asarray(x_prev, jnp.float64), jnp.asarray(fg_prev, jnp.float64),
                   jnp.asarray(rates, jnp.float64), jnp.asarray(orientations, jnp.float64),
                   jnp.asarray(durations, jnp.float64), jnp.asarray(elements), jnp.asarray(centre_gradients),
                   jnp.asarray(corrected, jnp.float64), jnp.asarray(fg_bar, jnp.float64))
        return tuple(np.asarray(o) for o in out)


@jax.jit
def _jvp(x_prev, fg_prev, rates, orientations, durations, elements, centre_gradients, corrected,
         x_dot, fg_dot, rates_dot, orientations_dot):
    f = functools.partial(grown_jax, durations=durations, elements=elements, centre_gradients=centre_gradients,
                          corrected=corrected)
    _, linear = jax.linearize(f, x_prev, fg_prev, rates, orientations)  # the primal once, P directions
    return jax.vmap(linear, in_axes=-1, out_axes=-1)(x_dot, fg_dot, rates_dot, orientations_dot)


def growth_jvp(x_prev: np.ndarray, fg_prev: np.ndarray, rates: np.ndarray, orientations: np.ndarray,
               durations: np.ndarray, elements: np.ndarray, centre_gradients: np.ndarray, corrected: np.ndarray,
               x_dot: np.ndarray, fg_dot: np.ndarray, rates_dot: np.ndarray, orientations_dot: np.ndarray) -> np.ndarray:
    """Ḟg_n (E, 3, 3, P) of ``grown_jax`` along P directions: x_{n-1} dot (N, 3, P) µm, Fg_{n-1} dot
    (E, 3, 3, P), rates dot (S, E, 3, P) 1/s and orientations dot (S, E, P) rad (the transpose of
    ``growth_vjp``)."""
    with _enable_x64(True):
        out = _jvp(jnp.asarray(x_prev, jnp.float64), jnp.asarray(fg_prev, jnp.float64),
                   jnp.asarray(rates, jnp.float64), jnp.asarray(orientations, jnp.float64),
                   jnp.asarray(durations, jnp.float64), jnp.asarray(elements), jnp.asarray(centre_gradients),
                   jnp.asarray(corrected, jnp.float64), jnp.asarray(x_dot, jnp.float64),
                   jnp.asarray(fg_dot, jnp.float64), jnp.asarray(rates_dot, jnp.float64),
                   jnp.asarray(orientations_dot, jnp.float64))
        return np.asarray(out)
