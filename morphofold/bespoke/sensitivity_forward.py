"""The bespoke engine's part of the forward (tangent-linear) sensitivities of a run
(``morphofold.sensitivity.forward``): the directional derivatives of one sub-step's full residual

    g(x_n; x_{n-1}, Fg_n, E, ν, η) = g_elast(x_n; Fg_n, μ(E, ν), λ(E, ν)) + c(x_{n-1}; η)/Δt (x_n − x_{n-1})
                                     + the parts' residuals (packing, barrier, applied forces)

(eq. 4-14) for P tangent directions at once; the transpose of what
``morphofold.bespoke.sensitivity.BespokeSensitivity.residual_pullback`` and ``parts_tangent_product``
give the adjoint. The elastic element residual of ``morphofold.bespoke.elasticity`` is linearised
per element by ``jax.linearize`` (its primal computed once) and the linear map applied to the P
directions with ``vmap``; the Lamé parameters of eq. 8 and the drag of eq. 14 (nodal
coefficients c_i = Σ_triangles∋i η A(x_{n-1}) / 3 of the exposed apical and basal faces) are
differentiated by hand. The parts enter through their tangents at x_n; their dependence on
x_{n-1} is held as it happened (as in the adjoint).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from morphofold.bespoke._jax import enable_x64
from morphofold.bespoke.elasticity import _element_residual
from morphofold.physics.terms import gathered_tangents

__all__ = ["BespokeTangentLinear", "area_directional_derivatives", "lame_directional_derivatives"]


def _element_directional(x_e, dN_dX, vol_q, fg, mu, lam, x_dot, fg_dot, mu_dot, lam_dot):
    """d g_e (18, P) of one element's residual along P directions (x_dot (6, 3, P), fg_dot (3, 3, P),
    mu_dot, lam_dot (P,))."""
    f = functools.partial(_element_residual, dN_dX=dN_dX, vol_q=vol_q)
    _, linear = jax.linearize(lambda x_, fg_, mu_, lam_: f(x_, growth_gradient=fg_, mu=mu_, lam=lam_)[0],
                              x_e, fg, mu, lam)
    return jax.vmap(linear, in_axes=-1, out_axes=-1)(x_dot, fg_dot, mu_dot, lam_dot)


_batched_directional = jax.jit(jax.vmap(_element_directional))
#: directions per call of the batched element derivative: its intermediates grow with E × Q × P
#: (hundreds of MB at 5440 prisms and 24 directions at once)
DIRECTIONS_PER_CALL = 8


def lame_directional_derivatives(youngs_modulus_pa, poisson_ratio, e_dot, nu_dot):
    """(μ̇, λ̇) (E, P) Pa of eq. 8, μ = E / (2 (1 + ν)), λ = E ν / ((1 + ν)(1 − 2ν)), along (Ė, ν̇) (E, P)."""
    E, nu = np.asarray(youngs_modulus_pa, float)[:, None], np.asarray(poisson_ratio, float)[:, None]
    mu_dot = e_dot / (2.0 * (1.0 + nu)) - nu_dot * E / (2.0 * (1.0 + nu) ** 2)
    lam_dot = (e_dot * nu / ((1.0 + nu) * (1.0 - 2.0 * nu))
               + nu_dot * E * (1.0 + 2.0 * nu**2) / ((1.0 + nu) * (1.0 - 2.0 * nu)) ** 2)
    return mu_dot, lam_dot


def area_directional_derivatives(p: np.ndarray, p_dot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Areas A (T,) µm² of triangles p (T, 3, 3) and dA (T, P) along p_dot (T, 3, 3, P):
    A = ½ |e1 × e2|, dA = ½ n̂ · (ė1 × e2 + e1 × ė2)."""
    e1, e2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    n = np.cross(e1, e2)
    norm = np.linalg.norm(n, axis=1)
    unit = n / norm[:, None]
    e1_dot, e2_dot = p_dot[:, 1] - p_dot[:, 0], p_dot[:, 2] - p_dot[:, 0]  # (T, 3, P)
    # n̂ · (ė1 × e2) = ė1 · (e2 × n̂), n̂ · (e1 × ė2) = ė2 · (n̂ × e1)
    d_area = 0.5 * (np.einsum("tip,ti->tp", e1_dot, np.cross(e2, unit))
                    + np.einsum("tip,ti->tp", e2_dot, np.cross(unit, e1)))
    return 0.5 * norm, d_area


class BespokeTangentLinear:
    """What the forward sensitivities of a run need from a ``BespokeEngine`` (one sub-step at a time);
    the factorized tangent comes from ``BespokeSensitivity.tangent_factor`` (the adjoint's)."""

    def __init__(self, engine):
        self.engine = engine
        problem = engine.problem
        mesh = problem.mesh
        el = np.asarray(mesh.elements, np.int64)
        # the drag's triangles as the adjoint takes them: the exposed faces of elements with η > 0
        apical = np.flatnonzero(mesh.element_has_exposed_apical_face & (problem.apical_viscosity > 0))
        basal = np.flatnonzero(mesh.element_has_exposed_basal_face & (problem.basal_viscosity > 0))
        geometry = engine.elastic.geometry
        self._elements = el
        self._dofs = (3 * el[:, :, None] + np.arange(3)).reshape(len(el), 18)
        self._drag_faces = ((el[apical, 3:], apical), (el[basal, :3], basal))
        with enable_x64(True):
            self._dN_dX = jnp.asarray(geometry.shape_gradients_ref)
            self._vol_q = jnp.asarray(geometry.quadrature_volumes_um3)

    def _scatter(self, per_element: np.ndarray, n_dofs: int) -> np.ndarray:
        """(3N, P) of element rows (E, 18, P) summed onto their DOFs."""
        out = np.zeros((n_dofs, per_element.shape[-1]))
        np.add.at(out, self._dofs.reshape(-1), per_element.reshape(-1, per_element.shape[-1]))
        return out

    def elastic_directional(self, positions_um, growth_gradients, youngs_modulus_pa, poisson_ratio,
                            x_dot, fg_dot, e_dot, nu_dot) -> np.ndarray:
        """(3N, P) d g_elast along x_dot (3N, P) at x_n, Fg_n dot (E, 3, 3, P), Ė and ν̇ (E, P)."""
        x = np.asarray(positions_um, float).reshape(-1, 3)
        P = x_dot.shape[-1]
        E, nu = np.asarray(youngs_modulus_pa, float), np.asarray(poisson_ratio, float)
        mu = E / (2.0 * (1.0 + nu))
        lam = E * nu / ((1.0 + nu) * (1.0 - 2.0 * nu))
        mu_dot, lam_dot = lame_directional_derivatives(E, nu, e_dot, nu_dot)
        xe_dot = x_dot.reshape(-1, 3, P)[self._elements]  # (E, 6, 3, P)
        out = np.empty((len(self._elements), 18, P))
        with enable_x64(True):
            xe, fg = jnp.asarray(x[self._elements]), jnp.asarray(growth_gradients, jnp.float64)
            for s in range(0, P, DIRECTIONS_PER_CALL):
                d = slice(s, s + DIRECTIONS_PER_CALL)
                out[..., d] = np.asarray(_batched_directional(
                    xe, self._dN_dX, self._vol_q, fg, jnp.asarray(mu), jnp.asarray(lam), jnp.asarray(xe_dot[..., d]),
                    jnp.asarray(fg_dot[..., d], jnp.float64), jnp.asarray(mu_dot[:, d]), jnp.asarray(lam_dot[:, d])))
        return self._scatter(out, 3 * x.shape[0])

    def drag_coefficients(self, previous_positions_um, apical_viscosity, basal_viscosity, x_prev_dot,
                          eta_apical_dot, eta_basal_dot) -> tuple[np.ndarray, np.ndarray]:
        """c (N,) Pa s µm of eq. 14, c_i = Σ_triangles∋i η A(x_{n-1}) / 3, and ċ (N, P) along
        x_{n-1} dot (3N, P) (the areas at x_{n-1}) and η̇ (E, P)."""
        x_prev = np.asarray(previous_positions_um, float)
        n, P = x_prev.shape[0], x_prev_dot.shape[-1]
        xp_dot = x_prev_dot.reshape(n, 3, P)
        c, c_dot = np.zeros(n), np.zeros((n, P))
        for (tri, el), eta, eta_dot in zip(self._drag_faces, (apical_viscosity, basal_viscosity),
                                           (eta_apical_dot, eta_basal_dot)):
            eta = np.asarray(eta, float)[el]  # (T,)
            area, d_area = area_directional_derivatives(x_prev[tri], xp_dot[tri])
            c += np.bincount(tri.reshape(-1), weights=np.repeat(eta * area / 3.0, 3), minlength=n)
            per_triangle = (eta[:, None] * d_area + eta_dot[el] * area[:, None]) / 3.0  # (T, P)
            np.add.at(c_dot, tri.reshape(-1), np.repeat(per_triangle, 3, axis=0))
        return c, c_dot

    def parts_tangent_matrix_product(self, system, positions_flat, vectors_full) -> np.ndarray:
        """(3N, P) the parts' tangent at x_n (all but drag, which ``drag_coefficients`` holds) times (3N, P)."""
        terms = [t for t, name in zip(system.prepared.terms, system.prepared.names) if name != "drag"]
        diagonal, block_dofs, blocks = gathered_tangents(terms, np.asarray(positions_flat, float))
        out = np.zeros_like(vectors_full)
        if diagonal is not None:
            out += diagonal[:, None] * vectors_full
        for dofs, b in zip(block_dofs, blocks):
            np.add.at(out, dofs, np.einsum("pij,pjk->pik", b, vectors_full[dofs]))
        return out

    def residual_directional(self, system, positions_um, previous_positions_um, growth_gradients, youngs_modulus_pa,
                             poisson_ratio, apical_viscosity, basal_viscosity, dt_s: float, x_dot, x_prev_dot, fg_dot,
                             element_dots) -> np.ndarray:
        """(3N, P) d g of the full residual (module docstring) along x_n dot (3N, P), x_{n-1} dot
        (3N, P), Fg_n dot (E, 3, 3, P) and (Ė, ν̇, η̇_apical, η̇_basal) (4, E, P)."""
        x, x_prev = np.asarray(positions_um, float), np.asarray(previous_positions_um, float)
        e_dot, nu_dot, eta_a_dot, eta_b_dot = element_dots
        out = self.elastic_directional(x, growth_gradients, youngs_modulus_pa, poisson_ratio, x_dot, fg_dot, e_dot, nu_dot)
        out += self.parts_tangent_matrix_product(system, x.reshape(-1), x_dot)
        # drag (eq. 14): (c/Δt)(ẋ_n − ẋ_{n-1}) + (ċ/Δt)(x_n − x_{n-1})
        n, P = x.shape[0], x_dot.shape[-1]
        c, c_dot = self.drag_coefficients(x_prev, apical_viscosity, basal_viscosity, x_prev_dot, eta_a_dot, eta_b_dot)
        drag = ((c / dt_s)[:, None, None] * (x_dot - x_prev_dot).reshape(n, 3, P)
                + (c_dot / dt_s)[:, None, :] * (x - x_prev)[:, :, None])
        return out + drag.reshape(3 * n, P)
