"""ECM remodelling (eq. 20-23, ``morphofold.simulation.remodelling.ECMRemodelling``) in JAX, for
its reverse-mode derivatives in the adjoint of a run (and its forward-mode ones in the forward
sensitivities: ``RemodellingAdjoint.push_forward``).

At the start of each nominal step the remodelling elements get Fg <- Fr Fg with

    Fr = I + T (f(E₂) − I₂) Tᵀ,   f(e) = √(2e+1) / (1 + (√(2e+1) − 1) · (1/2)^(Δt/t½))

where E₂ = Tᵀ E T is the in-plane block of the elastic Green strain E = (FeᵀFe − I)/2,
Fe = F Fg⁻¹, T the in-plane basis of the intermediate normal n ∝ Fg⁻ᵀ N (eq. 20-22). NumPy
computes Fr through the eigen-decomposition of E₂; here f(E₂) is the same matrix function
written as α I + β E₂ (β the divided difference of f over the two eigenvalues, f' where they
coincide), which is smooth where the eigenvectors are not. The choice of the seed axis of T
(x, or y where n is close to x) is held as it happened.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from morphofold.physics.remodelling import reference_normals

__all__ = ["RemodellingAdjoint"]

try:  # jax >= 0.6 spells the scoped switch jax.enable_x64
    _enable_x64 = jax.enable_x64
except AttributeError:  # jax 0.4.x
    from jax.experimental import enable_x64 as _enable_x64


def _stretch_ratio(e, factor):
    """f(e) of eq. 20-22: the elastic stretch over its relaxed value."""
    s = jnp.sqrt(2.0 * e + 1.0)
    return s / (1.0 + (s - 1.0) * factor)


def _matrix_function_2x2(G, factor):
    """f(G) of symmetric (M, 2, 2) G as α I + β G."""
    a, b, d = G[:, 0, 0], G[:, 0, 1], G[:, 1, 1]
    m = 0.5 * (a + d)
    s2 = (0.5 * (a - d)) ** 2 + b**2
    distinct = s2 > 1e-24
    # r = 0 where the eigenvalues coincide (both branches stay finite: jnp.where's gradient
    # multiplies the unused branch by 0, and 0 * NaN would be NaN)
    r = jnp.where(distinct, jnp.sqrt(jnp.where(distinct, s2, 1.0)), 0.0)
    f_plus, f_minus = _stretch_ratio(m + r, factor), _stretch_ratio(m - r, factor)
    slope = jax.vmap(jax.grad(_stretch_ratio), in_axes=(0, None))(m, factor)
    beta = jnp.where(distinct, (f_plus - f_minus) / jnp.where(distinct, 2.0 * r, 1.0), slope)
    alpha = f_plus - beta * (m + r)
    return alpha[:, None, None] * jnp.eye(2) + beta[:, None, None] * G


def _remodelled(x, fg, factor, elements, gradients, normals, seed):
    """Fr Fg (M, 3, 3) of the remodelling elements from positions x (N, 3) and their Fg (M, 3, 3)."""
    F = jnp.einsum("mai,maj->mij", x[elements], gradients)
    fg_inv = jnp.linalg.inv(fg)
    fe = F @ fg_inv
    green = 0.5 * (jnp.einsum("mki,mkj->mij", fe, fe) - jnp.eye(3))
    n = jnp.einsum("mji,mj->mi", fg_inv, normals)  # Fg^-T N
    n = n / jnp.linalg.norm(n, axis=1, keepdims=True)
    t1 = seed - jnp.sum(seed * n, axis=1, keepdims=True) * n
    t1 = t1 / jnp.linalg.norm(t1, axis=1, keepdims=True)
    T = jnp.stack([t1, jnp.cross(n, t1)], axis=2)  # (M, 3, 2)
    g2 = jnp.einsum("mia,mij,mjb->mab", T, green, T)
    fr = jnp.eye(3) + jnp.einsum("mia,mab,mjb->mij", T, _matrix_function_2x2(g2, factor) - jnp.eye(2), T)
    return fr @ fg


@jax.jit
def _pullback(x, fg, factor, elements, gradients, normals, seed, cotangent):
    f = functools.partial(_remodelled, elements=elements, gradients=gradients, normals=normals, seed=seed)
    _, pull = jax.vjp(f, x, fg, factor)
    return pull(cotangent)


@jax.jit
def _push_forward(x, fg, factor, elements, gradients, normals, seed, x_dot, fg_dot, factor_dot):
    f = functools.partial(_remodelled, elements=elements, gradients=gradients, normals=normals, seed=seed)
    _, linear = jax.linearize(f, x, fg, factor)  # the primal once, P directions
    return jax.vmap(linear, in_axes=-1, out_axes=-1)(x_dot, fg_dot, factor_dot)


class RemodellingAdjoint:
    """The pullback of one ``ECMRemodelling.before_step`` (Fg of its elements)."""

    def __init__(self, updater, mesh, strain_gradients: np.ndarray):
        """``strain_gradients``: (E, 6, 3) dN_a/dX at the strain point of every element."""
        self.ids = np.flatnonzero(updater.element_mask)
        self.half_life_s = float(updater.half_life_s)
        self.elements = np.asarray(mesh.elements[self.ids], np.int64)
        self.gradients = np.asarray(strain_gradients[self.ids], float)
        self.normals = reference_normals(mesh.positions_um, mesh.elements[self.ids])

    def factor(self, dt_s: float) -> float:
        return 0.5 ** (dt_s / self.half_life_s)

    def value(self, x, fg, dt_s: float) -> np.ndarray:
        """Fg after the remodelling (all elements), for the tests against the NumPy updater."""
        with _enable_x64(True):
            out = np.array(fg, float)
            out[self.ids] = np.asarray(_remodelled(jnp.asarray(x), jnp.asarray(fg[self.ids]), self.factor(dt_s),
                                                   self.elements, self.gradients, self.normals, self._seed(fg)))
            return out

    def _seed(self, fg) -> np.ndarray:
        n = np.linalg.solve(np.swapaxes(fg[self.ids], 1, 2), self.normals[..., None])[..., 0]
        near_x = np.abs(n[:, 0] / np.linalg.norm(n, axis=1)) > 0.9
        seed = np.zeros((self.ids.size, 3))
        seed[~near_x, 0] = 1.0
        seed[near_x, 1] = 1.0
        return seed

    def pullback(self, x, fg, dt_s: float, fg_bar):
        """(x̄ (N, 3), F̄g before (E, 3, 3), d J/d t½ (1/s)) for the cotangent F̄g after."""
        factor = self.factor(dt_s)
        with _enable_x64(True):
            x_bar, fg_ids_bar, factor_bar = _pullback(
                jnp.asarray(x, jnp.float64), jnp.asarray(fg[self.ids], jnp.float64), jnp.float64(factor),
                jnp.asarray(self.elements), jnp.asarray(self.gradients), jnp.asarray(self.normals),
                jnp.asarray(self._seed(fg)), jnp.asarray(fg_bar[self.ids], jnp.float64))
        out = np.array(fg_bar, float)
        out[self.ids] = np.asarray(fg_ids_bar)
        # factor = 2^(-Δt/t½): d factor / d t½ = factor ln 2 Δt / t½²
        dfactor = factor * np.log(2.0) * dt_s / self.half_life_s**2
        return np.asarray(x_bar), out, float(factor_bar) * dfactor

    def push_forward(self, x, fg, dt_s: float, x_dot, fg_dot, half_life_dot):
        """Ḟg after (E, 3, 3, P) along P directions: x dot (N, 3, P) µm, Ḟg before (E, 3, 3, P) and
        the half-life's t½ dot (P,) s (the transpose of ``pullback``)."""
        factor = self.factor(dt_s)
        # factor = 2^(-Δt/t½): d factor / d t½ = factor ln 2 Δt / t½²
        factor_dot = np.asarray(half_life_dot, float) * factor * np.log(2.0) * dt_s / self.half_life_s**2
        with _enable_x64(True):
            ids_dot = _push_forward(
                jnp.asarray(x, jnp.float64), jnp.asarray(fg[self.ids], jnp.float64), jnp.float64(factor),
                jnp.asarray(self.elements), jnp.asarray(self.gradients), jnp.asarray(self.normals),
                jnp.asarray(self._seed(fg)), jnp.asarray(x_dot, jnp.float64),
                jnp.asarray(fg_dot[self.ids], jnp.float64), jnp.asarray(factor_dot))
        out = np.array(fg_dot, float)
        out[self.ids] = np.asarray(ids_dot)
        return out
