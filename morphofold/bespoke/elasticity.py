"""Elastic residual and consistent tangent of grown neo-Hookean prisms (spec eq. 4, 11-13, 31-37).

The elastic nodal forces of eq. (4)/(34), g_a = int sigma grad_x N_a dv, are the gradient of the
stored energy Pi(x) = sum_e sum_q w_q det(dX/dxi) det(Fg) W(F Fg^-1): with Fe = F Fg^-1,
dv = Je Jg dV and grad_x N = F^-T grad_X N one gets int sigma grad_x N_a dv =
int Jg P Fg^-T grad_X N_a dV. So the tangent of eq. (11)-(13), (36)-(37) is the Hessian of Pi and
is symmetric. We compute it per element as

    K_(a i)(b k) = sum_q w_q |dX/dxi| Jg  D_aJ  A_iJkL  D_bL,    D = grad_X N Fg^-1,

with A = d^2 W / dFe dFe at each Gauss point from autodiff of the 9-variable W (cheap, and it
is the same tensor as eq. 12-13 pushed forward; checked against finite differences of the
residual in tests/verification). Shapes carry a comment: E elements, Q = 6 Gauss points,
a, b = 6 element nodes, i, k = 3 spatial components.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from morphofold.bespoke._jax import det3, enable_x64, float64, inv3
from morphofold.bespoke.neohookean import cauchy_stress, strain_energy_density, von_mises
from morphofold.physics.element_fields import ElementFields  # noqa: F401  (re-exported: the fields' type)
from morphofold.physics.prism import GAUSS_WEIGHTS, reference_quadrature

__all__ = ["ReferenceGeometry", "reference_geometry", "ElasticModel", "ElementFields"]


@dataclass(frozen=True, eq=False)
class ReferenceGeometry:
    """Per-element, per-Gauss-point reference quantities, computed once per mesh."""

    shape_gradients_ref: np.ndarray  # (E, Q, 6, 3) dN_a/dX_J at the Gauss points
    quadrature_volumes_um3: np.ndarray  # (E, Q) w_q det(dX/dxi): reference volume per point
    min_reference_jacobian: np.ndarray  # (E,) smallest det(dX/dxi) over the Gauss points

    @property
    def element_volumes_um3(self) -> np.ndarray:
        return self.quadrature_volumes_um3.sum(axis=1)


def reference_geometry(positions_um: np.ndarray, elements: np.ndarray) -> ReferenceGeometry:
    """Shape-function gradients in reference coordinates (eq. 31-33) and Gauss volumes."""
    vol_q, dN_dX = reference_quadrature(positions_um[elements])  # (E, Q), (E, Q, 6, 3)
    return ReferenceGeometry(
        shape_gradients_ref=dN_dX,
        quadrature_volumes_um3=vol_q,
        min_reference_jacobian=(vol_q / GAUSS_WEIGHTS).min(axis=1),  # det(dX/dxi); the weights are > 0
    )


# --- single-element kernels (batched with vmap) --------------------------------------------

_dW_dFe = jax.grad(strain_energy_density, argnums=0)  # (3, 3) -> (3, 3)
_d2W_dFe2 = jax.hessian(strain_energy_density, argnums=0)  # (3, 3) -> (3, 3, 3, 3)


def _element_kinematics(x_e, dN_dX, growth_gradient):
    fg_inv = inv3(growth_gradient)  # (3, 3)
    jg = det3(growth_gradient)  # ()
    D = dN_dX @ fg_inv  # (Q, 6, 3) D_aJ = dN_a/dX_K (Fg^-1)_KJ
    Fe = jnp.einsum("ai,qaJ->qiJ", x_e, D)  # (Q, 3, 3)
    return D, Fe, jg


def _element_energy(x_e, dN_dX, vol_q, growth_gradient, mu, lam):
    _, Fe, jg = _element_kinematics(x_e, dN_dX, growth_gradient)
    W = jax.vmap(strain_energy_density, in_axes=(0, None, None))(Fe, mu, lam)  # (Q,)
    return jnp.sum(vol_q * jg * W)


def _element_residual_tangent_autodiff(x_e, dN_dX, vol_q, growth_gradient, mu, lam):
    """Reference implementation: A = d2W/dFe2 from autodiff. Used by the tests to check the
    closed form below; ~3x slower."""
    D, Fe, jg = _element_kinematics(x_e, dN_dX, growth_gradient)
    P = jax.vmap(_dW_dFe, in_axes=(0, None, None))(Fe, mu, lam)  # (Q, 3, 3)
    A = jax.vmap(_d2W_dFe2, in_axes=(0, None, None))(Fe, mu, lam)  # (Q, 3, 3, 3, 3)
    wq = vol_q * jg  # (Q,) grown volume per Gauss point
    g = jnp.einsum("q,qiJ,qaJ->ai", wq, P, D)  # (6, 3)
    AD = jnp.einsum("qiJkL,qbL->qiJkb", A, D)  # (Q, 3, 3, 3, 6)
    K = jnp.einsum("q,qaJ,qiJkb->aibk", wq, D, AD)  # (6, 3, 6, 3)
    return g.reshape(18), K.reshape(18, 18), jnp.min(det3(Fe))


def _element_residual_tangent(x_e, dN_dX, vol_q, growth_gradient, mu, lam):
    """Closed form of eq. (11)-(13) for the neo-Hookean law.

    With n_a = Fe^-T D_a (spatial gradients grad_x N_a), mu' = mu - lambda ln Je and the spatial
    tangent c = lambda I(x)I + 2 mu' II (Bonet & Wood, eq. 12-13 pushed forward), the geometric
    term of eq. (11)/(37) and the mu' part of the material term combine, because
    Je sigma = mu be - mu' I and n_a . be n_b = D_a . D_b, into

        g_ai          = sum_q Vg_q [ mu (Fe D_a)_i - mu' n_ai ]
        K_(a i)(b k)  = sum_q Vg_q [ lambda n_ai n_bk + mu' n_ak n_bi + mu delta_ik D_a . D_b ]

    where Vg_q = w_q det(dX/dxi) det(Fg) is the grown volume of the Gauss point.
    """
    D, Fe, jg = _element_kinematics(x_e, dN_dX, growth_gradient)
    je = det3(Fe)  # (Q,)
    fe_inv = inv3(Fe)  # (Q, 3, 3)
    n = D @ fe_inv  # (Q, 6, 3) n_ai = D_aJ (Fe^-1)_Ji
    mu_prime = mu - lam * jnp.log(je)  # (Q,)
    wq = vol_q * jg  # (Q,)
    fe_d = jnp.einsum("qiJ,qaJ->qai", Fe, D)  # (Q, 6, 3)
    g = jnp.einsum("q,qai->ai", wq * mu, fe_d) - jnp.einsum("q,qai->ai", wq * mu_prime, n)
    dd = jnp.einsum("qaJ,qbJ->qab", D, D)  # (Q, 6, 6)
    k_lam = jnp.einsum("q,qai,qbk->aibk", wq * lam, n, n)  # (6, 3, 6, 3)
    k_mu_prime = jnp.einsum("q,qak,qbi->aibk", wq * mu_prime, n, n)
    k_mu = jnp.einsum("q,qab,ik->aibk", wq * mu, dd, jnp.eye(3))
    K = k_lam + k_mu_prime + k_mu
    return g.reshape(18), K.reshape(18, 18), jnp.min(je)


def _element_residual(x_e, dN_dX, vol_q, growth_gradient, mu, lam):
    """Residual only (the g of ``_element_residual_tangent``), for convergence checks."""
    D, Fe, jg = _element_kinematics(x_e, dN_dX, growth_gradient)
    je = det3(Fe)
    n = D @ inv3(Fe)  # (Q, 6, 3)
    wq = vol_q * jg
    fe_d = jnp.einsum("qiJ,qaJ->qai", Fe, D)
    g = jnp.einsum("q,qai->ai", wq * mu, fe_d) - jnp.einsum("q,qai->ai", wq * (mu - lam * jnp.log(je)), n)
    return g.reshape(18), jnp.min(je)


def _element_fields(x_e, dN_dX, vol_q, growth_gradient, mu, lam):
    """Volume-averaged Cauchy stress, Green-Lagrange elastic strain, von Mises, det F."""
    _, Fe, jg = _element_kinematics(x_e, dN_dX, growth_gradient)
    sig = cauchy_stress(Fe, mu, lam)  # (Q, 3, 3)
    Ee = 0.5 * (jnp.swapaxes(Fe, -1, -2) @ Fe - jnp.eye(3))  # (Q, 3, 3)
    w = vol_q / jnp.sum(vol_q)  # (Q,)
    sig_mean = jnp.einsum("q,qij->ij", w, sig)
    return (
        sig_mean,
        jnp.einsum("q,qij->ij", w, Ee),
        von_mises(sig_mean),
        jnp.min(det3(Fe)) * jg,
        jnp.min(det3(Fe)),
    )


_batched_energy = jax.jit(jax.vmap(_element_energy))
_batched_residual_tangent = jax.jit(jax.vmap(_element_residual_tangent))
_batched_residual_tangent_autodiff = jax.jit(jax.vmap(_element_residual_tangent_autodiff))
_batched_fields = jax.jit(jax.vmap(_element_fields))
_batched_residual = jax.jit(jax.vmap(_element_residual))


class ElasticModel:
    """Elastic part of the residual/tangent for one mesh and fixed per-element materials.

    Parameters
    ----------
    positions_um, elements:
        Reference mesh (elements in morphofold's node order).
    shear_modulus_pa, lame_lambda_pa:
        (E,) Lame parameters per element (from E, nu by ``lame_parameters``).
    """

    def __init__(self, positions_um, elements, shear_modulus_pa, lame_lambda_pa):
        self.elements = np.asarray(elements, dtype=np.int64)
        self.geometry = reference_geometry(np.asarray(positions_um, float), self.elements)
        if np.any(self.geometry.min_reference_jacobian <= 0):
            bad = np.flatnonzero(self.geometry.min_reference_jacobian <= 0)
            raise ValueError(f"inverted reference elements: {bad[:10].tolist()}")
        E = self.elements.shape[0]
        mu = np.broadcast_to(np.asarray(shear_modulus_pa, float), (E,))
        lam = np.broadcast_to(np.asarray(lame_lambda_pa, float), (E,))
        with enable_x64(True):
            # device copies made once: these are constant for the whole run
            self._dN_dX = jnp.asarray(self.geometry.shape_gradients_ref)
            self._vol_q = jnp.asarray(self.geometry.quadrature_volumes_um3)
            self._mu = jnp.asarray(mu)
            self._lam = jnp.asarray(lam)

    @property
    def num_elements(self) -> int:
        return self.elements.shape[0]

    def _gather(self, positions_um):
        return jnp.asarray(np.asarray(positions_um, float)[self.elements])  # (E, 6, 3)

    @float64
    def energy(self, positions_um, growth_gradients) -> float:
        """Stored elastic energy of the whole mesh in Pa µm^3 (= 1e-18 J)."""
        e = _batched_energy(
            self._gather(positions_um), self._dN_dX, self._vol_q,
            jnp.asarray(growth_gradients), self._mu, self._lam,
        )
        return float(jnp.sum(e))

    @float64
    def residual_and_tangent(self, positions_um, growth_gradients):
        """Element residuals (E, 18), tangents (E, 18, 18) and min det Fe per element (E,).

        Residual rows are ordered (node a, component i) -> 3 a + i; forces in Pa µm^2 (= 1 pN).
        """
        g, K, min_je = _batched_residual_tangent(
            self._gather(positions_um), self._dN_dX, self._vol_q,
            jnp.asarray(growth_gradients), self._mu, self._lam,
        )
        return np.asarray(g), np.asarray(K), np.asarray(min_je)

    @float64
    def residual(self, positions_um, growth_gradients):
        """Element residuals (E, 18) and min det Fe per element (E,), without the tangent."""
        g, min_je = _batched_residual(
            self._gather(positions_um), self._dN_dX, self._vol_q,
            jnp.asarray(growth_gradients), self._mu, self._lam,
        )
        return np.asarray(g), np.asarray(min_je)

    @float64
    def fields(self, positions_um, growth_gradients) -> ElementFields:
        sig, strain, vm, det_f, det_fe = _batched_fields(
            self._gather(positions_um), self._dN_dX, self._vol_q,
            jnp.asarray(growth_gradients), self._mu, self._lam,
        )
        return ElementFields(
            np.asarray(sig), np.asarray(strain), np.asarray(vm), np.asarray(det_f), np.asarray(det_fe)
        )
