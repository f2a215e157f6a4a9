"""The bespoke engine's part of the adjoint of a run (``morphofold.sensitivity``).

For one converged backward-Euler sub-step the adjoint needs

- the reduced tangent K_r at the converged positions x_n, factorized (the engine's own
  ``BespokeSubstep.evaluate``; K_r is symmetric, so Kᵣᵀ λ = b is K_r λ = b), and
- the pullback of the full residual g(x_n; x_{n-1}, Fg_n, E, ν, η) = g_elast + c(x_{n-1})/Δt (x_n − x_{n-1})
  (eq. 4-14) with respect to all of its inputs for a cotangent −μ: the elastic element residual
  of ``morphofold.bespoke.elasticity`` pulled back per element by ``jax.vjp`` (batched with
  ``vmap``), the Lamé parameters of eq. 8 and the drag of eq. 14 (triangle areas at x_{n-1}) by
  hand (``morphofold.sensitivity.drag_adjoint``).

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
from morphofold.physics.elastic_constants import lame_parameters, lame_parameters_pullback
from morphofold.sensitivity.drag_adjoint import DragAdjoint
from morphofold.sensitivity.parts_adjoint import exact_hessians, parts_tangent_product

__all__ = ["BespokeSensitivity"]


def _element_pullback(x_e, dN_dX, vol_q, fg, mu, lam, cotangent):
    """Cotangents (x̄_e (6, 3), F̄g (3, 3), μ̄, λ̄) of one element's residual (18,) for ``cotangent`` (18,)."""
    f = functools.partial(_element_residual, dN_dX=dN_dX, vol_q=vol_q)
    _, pull = jax.vjp(lambda x_, fg_, mu_, lam_: f(x_, growth_gradient=fg_, mu=mu_, lam=lam_)[0], x_e, fg, mu, lam)
    return pull(cotangent)


_batched_pullback = jax.jit(jax.vmap(_element_pullback))


class BespokeSensitivity:
    """What the adjoint of a run needs from a ``BespokeEngine`` (one sub-step at a time)."""

    def __init__(self, engine):
        self.engine = engine
        problem = engine.problem
        mesh = problem.mesh
        el = np.asarray(mesh.elements, np.int64)
        geometry = engine.elastic.geometry
        self._elements = el
        self._dofs = (3 * el[:, :, None] + np.arange(3)).reshape(len(el), 18)
        self._drag = DragAdjoint(problem)
        with enable_x64(True):
            self._dN_dX = jnp.asarray(geometry.shape_gradients_ref)
            self._vol_q = jnp.asarray(geometry.quadrature_volumes_um3)

    def tangent_factor(self, previous_positions_um, growth_gradients, dt_s: float, extras, positions_flat,
                       linear_solver, part_stiffness: dict | None = None):
        """(the sub-step's system, the factorized K_r at x_n). ``part_stiffness`` {part index: κ}
        puts back the parts' stiffness of the forward sub-step (the barrier's adaptive κ); a
        part's Hessian that the run projected onto PSD (the barrier's) is taken exact here."""
        terms = self.engine.problem.terms
        adaptive = {index: terms[index].adaptive for index in part_stiffness or {}}
        try:
            for index in adaptive:
                terms[index].adaptive = False  # κ as it was in the forward sub-step, not raised again
            system = self.engine.substep_system(previous_positions_um, growth_gradients, dt_s, extras)
            for index, kappa in (part_stiffness or {}).items():
                terms[index].stiffness = kappa
            exact_hessians(system.prepared.terms)
            ev = system.evaluate(np.asarray(positions_flat, float), with_matrix=True)
        finally:
            for index, flag in adaptive.items():
                terms[index].adaptive = flag
        return system, linear_solver.factorize(ev.matrix)

    def parts_tangent_product(self, system, positions_flat, vector_full) -> np.ndarray:
        """(3N,) the parts' tangent (all but drag, which the pullback holds) times a full vector."""
        return parts_tangent_product(system.prepared, positions_flat, vector_full)

    def residual_pullback(self, positions_um, previous_positions_um, growth_gradients, youngs_modulus_pa,
                          poisson_ratio, apical_viscosity, basal_viscosity, dt_s: float, cotangent_full):
        """The cotangents (x̄_n (N, 3), x̄_{n-1} (N, 3), F̄g (E, 3, 3), Ē, ν̄, η̄_apical, η̄_basal (E,))
        of the full residual g_elast(x_n; Fg, μ(E, ν), λ(E, ν)) + c(x_{n-1}; η)/Δt (x_n − x_{n-1})
        (eq. 4-14) for the cotangent (3N,): the elastic part by JAX (per element), the drag by hand."""
        x, x_prev = np.asarray(positions_um, float), np.asarray(previous_positions_um, float)
        w = np.asarray(cotangent_full, float)
        E, nu = np.asarray(youngs_modulus_pa, float), np.asarray(poisson_ratio, float)
        mu, lam = lame_parameters(E, nu)
        with enable_x64(True):
            xe_bar, fg_bar, mu_bar, lam_bar = (np.asarray(o) for o in _batched_pullback(
                jnp.asarray(x[self._elements]), self._dN_dX, self._vol_q, jnp.asarray(growth_gradients, jnp.float64),
                jnp.asarray(mu), jnp.asarray(lam), jnp.asarray(w[self._dofs])))
        n = x.shape[0]
        xn_bar = np.bincount(self._dofs.reshape(-1), weights=xe_bar.reshape(-1), minlength=3 * n).reshape(n, 3)
        # eq. 8: μ = E / (2 (1 + ν)), λ = E ν / ((1 + ν)(1 − 2ν))
        e_bar, nu_bar = lame_parameters_pullback(E, nu, mu_bar, lam_bar)
        # drag (eq. 14), shared with the FEniCSx engine (morphofold.sensitivity.drag_adjoint)
        xn_drag, xp_bar, eta_apical_bar, eta_basal_bar = self._drag.pullback(
            x, x_prev, apical_viscosity, basal_viscosity, dt_s, w)
        return xn_bar + xn_drag, xp_bar, fg_bar, e_bar, nu_bar, eta_apical_bar, eta_basal_bar

    def tangent_linear(self):
        """The forward sensitivities' part of this engine (``morphofold.bespoke.sensitivity_forward``)."""
        from morphofold.bespoke.sensitivity_forward import BespokeTangentLinear

        return BespokeTangentLinear(self.engine)
