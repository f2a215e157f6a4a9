"""The bespoke engine's part of the adjoint of a run (``morphofold.sensitivity``).

For one converged backward-Euler sub-step the adjoint needs

- the reduced tangent K_r at the converged positions x_n, factorized (the engine's own
  ``BespokeSubstep.evaluate``; K_r is symmetric, so Kᵣᵀ λ = b is K_r λ = b), and
- the pullback of the full residual g(x_n; x_{n-1}, Fg_n, E, ν, η) = g_elast + c(x_{n-1})/Δt (x_n − x_{n-1})
  (eq. 4-14) with respect to all of its inputs for a cotangent −μ: the elastic element residual
  of ``morphofold.bespoke.elasticity`` and the drag coefficients of eq. 14 written in JAX and
  pulled back by ``jax.vjp`` (the Lamé parameters from E, ν inside, eq. 8).

The other parts (packing, applied forces) enter through their tangents at x_n; their dependence
on x_{n-1} (packing's pair set and nodal volumes) is held as it happened.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from morphofold.bespoke._jax import enable_x64
from morphofold.bespoke.elasticity import _element_residual
from morphofold.physics.terms import gathered_tangents

__all__ = ["BespokeSensitivity"]


def _triangle_areas(x, triangles):
    p = x[triangles]  # (T, 3, 3)
    return 0.5 * jnp.linalg.norm(jnp.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)


def _full_residual(x_n, x_prev, fg, youngs, poisson, eta_apical, eta_basal, *, dt, elements, dN_dX, vol_q,
                   apical_triangles, apical_elements, basal_triangles, basal_elements):
    """(3N,) g_elast(x_n; Fg, μ, λ) + c(x_{n-1}; η)/Δt (x_n − x_{n-1}), pN."""
    mu = youngs / (2.0 * (1.0 + poisson))
    lam = youngs * poisson / ((1.0 + poisson) * (1.0 - 2.0 * poisson))
    g_e, _ = jax.vmap(_element_residual)(x_n[elements], dN_dX, vol_q, fg, mu, lam)  # (E, 18)
    n = x_n.shape[0]
    dofs = (3 * elements[:, :, None] + jnp.arange(3)).reshape(-1)
    g = jnp.zeros(3 * n).at[dofs].add(g_e.reshape(-1))
    c = jnp.zeros(n)
    for tri, el, eta in ((apical_triangles, apical_elements, eta_apical), (basal_triangles, basal_elements, eta_basal)):
        share = eta[el] * _triangle_areas(x_prev, tri) / 3.0
        c = c.at[tri.reshape(-1)].add(jnp.repeat(share, 3))
    return g + jnp.repeat(c / dt, 3) * (x_n - x_prev).reshape(-1)


@jax.jit
def _pullback(x_n, x_prev, fg, youngs, poisson, eta_apical, eta_basal, cotangent, dt, geometry):
    f = functools.partial(_full_residual, dt=dt, **geometry)
    _, pull = jax.vjp(f, x_n, x_prev, fg, youngs, poisson, eta_apical, eta_basal)
    return pull(cotangent)


class BespokeSensitivity:
    """What the adjoint of a run needs from a ``BespokeEngine`` (one sub-step at a time)."""

    def __init__(self, engine):
        self.engine = engine
        problem = engine.problem
        mesh = problem.mesh
        el = np.asarray(mesh.elements, np.int64)
        apical = np.flatnonzero(mesh.element_has_exposed_apical_face & (problem.apical_viscosity > 0))
        basal = np.flatnonzero(mesh.element_has_exposed_basal_face & (problem.basal_viscosity > 0))
        geometry = engine.elastic.geometry
        with enable_x64(True):
            # the triangles' elements are those with an exposed face and η > 0 in the run; a
            # key that makes η > 0 elsewhere would add triangles (not differentiated: η = 0 there)
            self._geometry = {
                "elements": jnp.asarray(el), "dN_dX": jnp.asarray(geometry.shape_gradients_ref),
                "vol_q": jnp.asarray(geometry.quadrature_volumes_um3),
                "apical_triangles": jnp.asarray(el[apical, 3:]), "apical_elements": jnp.asarray(apical),
                "basal_triangles": jnp.asarray(el[basal, :3]), "basal_elements": jnp.asarray(basal),
            }

    def tangent_factor(self, previous_positions_um, growth_gradients, dt_s: float, extras, positions_flat,
                       linear_solver):
        """(the sub-step's system, the factorized K_r at x_n)."""
        system = self.engine.substep_system(previous_positions_um, growth_gradients, dt_s, extras)
        ev = system.evaluate(np.asarray(positions_flat, float), with_matrix=True)
        return system, linear_solver.factorize(ev.matrix)

    def parts_tangent_product(self, system, positions_flat, vector_full) -> np.ndarray:
        """(3N,) the parts' tangent (all but drag, which the pullback holds) times a full vector."""
        terms = [t for t, name in zip(system.prepared.terms, system.prepared.names) if name != "drag"]
        diagonal, block_dofs, blocks = gathered_tangents(terms, np.asarray(positions_flat, float))
        out = np.zeros_like(vector_full)
        if diagonal is not None:
            out += diagonal * vector_full
        for dofs, b in zip(block_dofs, blocks):
            np.add.at(out, dofs, np.einsum("pij,pj->pi", b, vector_full[dofs]))
        return out

    def residual_pullback(self, positions_um, previous_positions_um, growth_gradients, youngs_modulus_pa,
                          poisson_ratio, apical_viscosity, basal_viscosity, dt_s: float, cotangent_full):
        """The cotangents (x̄_n (N, 3), x̄_{n-1} (N, 3), F̄g (E, 3, 3), Ē, ν̄, η̄_apical, η̄_basal (E,))
        of the full residual (elasticity + drag) for the cotangent (3N,)."""
        with enable_x64(True):
            f64 = functools.partial(jnp.asarray, dtype=jnp.float64)
            out = _pullback(f64(positions_um), f64(previous_positions_um), f64(growth_gradients),
                            f64(youngs_modulus_pa), f64(poisson_ratio), f64(apical_viscosity), f64(basal_viscosity),
                            f64(cotangent_full), f64(dt_s), self._geometry)
            return tuple(np.asarray(o) for o in out)
