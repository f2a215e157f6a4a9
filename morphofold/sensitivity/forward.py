"""Forward (tangent-linear) sensitivities of a run: the same derivatives as the discrete adjoint
of ``morphofold.sensitivity.adjoint``, taken forwards over the same recorded tape; the
cross-check of the adjoint (``gradient_of_run(..., mode="forward")``).

Each converged sub-step n solved N_rᵀ g(x_n; x_{n-1}, Fg_n, p) = 0 with x_n = A x_{n-1} + b + N_r δ_n
(A zeroes the fixed DOFs: a sub-step starts from x_{n-1} with the fixed values set; slaves move
with their masters through N_r) and Fg_n = G(x_{n-1}, Fg_{n-1}, p) (eq. 15-19). Differentiating
along the P parameter directions at once (ẋ (3N, P), Ḟg (E, 3, 3, P)):

    Ḟg_n = ∂G/∂x_{n-1} ẋ_{n-1} + ∂G/∂Fg_{n-1} Ḟg_{n-1} + ∂G/∂(rates, θ_g) d(rates, θ_g)/dp,
    u    = A ẋ_{n-1},
    K_r δ̇ = −N_rᵀ [ K u + ∂g/∂x_{n-1} ẋ_{n-1} + ∂g/∂Fg Ḟg_n + ∂g/∂(E, ν, η) d(E, ν, η)/dp ],
    ẋ_n  = u + N_r δ̇,

with K = ∂g/∂x_n the full tangent at x_n (elasticity, drag and the parts; the barrier's Hessian
exact, its adaptive κ as it was) and K_r = N_rᵀ K N_r factorized once per sub-step (the
adjoint's ``tangent_factor``), P solves with it. Between steps, ECM remodelling (eq. 20-23)
carries Ḟg forward (its half-life a parameter). Then dJ/dp = x̄_final · ẋ_final, x̄ = dJ/dx of
the final positions. This is exactly the transpose of what the adjoint computes (every term
the adjoint pulls back is pushed forward here, with the same quantities held as they happened),
so the two agree to round-off. Its cost grows with P (P solves and P directions of every
derivative per sub-step); the adjoint's does not (docs/fitting.md has the measured costs).
Only the bespoke engine has it; what the adjoint refuses, this refuses too, and so do growth
rates that depend on the positions (ring sources, grid maps at current positions, pins taken
again during the run: the adjoint pulls those back, ``source_position_adjoint``; their push
forward is not written), which ``mode="auto"`` leaves to the adjoint.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from morphofold.config.schema import Scenario
from morphofold.growth.pinning import PINNED_AT_KEY
from morphofold.sensitivity.adjoint import (
    HALF_LIFE_KEY,
    GradientResult,
    RecordedUpdate,
    _remodelling_adjoint,
    gradient_of_run,
    growth_inputs,
)
from morphofold.sensitivity.engines import sensitivity_backend
from morphofold.sensitivity.growth_adjoint import growth_jvp
from morphofold.sensitivity.objective import Objective
from morphofold.sensitivity.parameters import GrowthDirections, NotDifferentiableError, innermost_source, material_directions

__all__ = ["forward_gradient_of_run", "forward_sweep", "forward_unsupported"]


def forward_gradient_of_run(scene: Scenario, parameter_keys: list[str], objective: Objective, *,
                            engine: str | None = None, values: dict[str, float] | None = None) -> GradientResult:
    """``gradient_of_run`` by forward sensitivities (module docstring)."""
    return gradient_of_run(scene, parameter_keys, objective, engine=engine, values=values, mode="forward")


def forward_unsupported(problem, tape: list) -> str | None:
    """Why forward sensitivities cannot take this run (its growth rates depend on the positions:
    ring sources, grid maps read at current positions, pins taken again after the start), or
    None."""
    for source in problem.growth_sources:
        inner = innermost_source(source)
        kind = type(inner).__name__
        if kind == "RingGrowth" or (kind == "GridGrowth" and not getattr(inner, "pinned", False)):
            return f"{source.name} ({kind}) reads the current positions"
    substeps = [e for e in tape if not isinstance(e, RecordedUpdate)]
    start = substeps[0].t0_s if substeps else 0.0
    if any(e.extras.get(PINNED_AT_KEY) is not None and float(e.extras[PINNED_AT_KEY][0]) > start for e in substeps):
        return "grid-map positions were pinned again during the run (pin_times)"
    return None


def _expansion(reduced) -> sp.csr_matrix:
    """N_r (n_full, n_red): a reduced unknown to its DOF and its slaves; fixed DOFs none."""
    rows = np.flatnonzero(reduced.dof_map >= 0)
    return sp.csr_matrix((np.ones(rows.size), (rows, reduced.dof_map[rows])),
                         shape=(reduced.num_full, reduced.num_reduced))


def _growth_push_forward(problem, sub, x_dot, fg_dot, directions: GrowthDirections | None) -> np.ndarray:
    """Ḟg_n (E, 3, 3, P) of the sub-step's growth (eq. 15-19) from ẋ_{n-1} (3N, P) and Ḟg_{n-1}
    (the same inputs ``adjoint._growth_pullback`` pulls back)."""
    growth = problem.growth
    inputs = growth_inputs(problem, sub)
    if inputs is None:
        return fg_dot
    ctx, active, z_mask, corrected, rates, angles, durations = inputs
    P = x_dot.shape[-1]
    rates_dot, angles_dot = np.zeros(rates.shape + (P,)), np.zeros(angles.shape + (P,))
    if directions is not None and directions.moved:
        for s, (index, planar) in enumerate(active):
            rates_dot[s], angles_dot[s] = directions.push_forward(ctx, index, planar, z_mask)
    n = sub.previous_positions_um.shape[0]
    return growth_jvp(sub.previous_positions_um, sub.previous_growth, rates, angles, durations, problem.mesh.elements,
                      growth._centre_grad, corrected, x_dot.reshape(n, 3, P), fg_dot, rates_dot, angles_dot)


def forward_sweep(scene: Scenario, model, keys: list[str], tape: list, final_position_load: np.ndarray,
                  linear_solver) -> np.ndarray:
    """(P,) dJ/d(key) = x̄_final · ẋ_final over the recorded ``tape`` of the run of ``scene`` on
    ``model`` (the unrecorded engine), ``final_position_load`` x̄ = dJ/dx_final (N, 3)."""
    backend = sensitivity_backend(model)
    if not hasattr(backend, "tangent_linear"):
        raise NotDifferentiableError(f"forward sensitivities are implemented on the bespoke engine only, not on "
                                     f"{type(model).__name__} (use mode=\"adjoint\")")
    reason = forward_unsupported(model.problem, tape)
    if reason is not None:
        raise NotDifferentiableError(f"{reason}: forward sensitivities do not take the positions' part of the "
                                     "growth (use mode=\"adjoint\")")
    linear = backend.tangent_linear()
    problem = model.problem
    mesh = problem.mesh
    N, E, P = mesh.num_nodes, mesh.num_elements, len(keys)
    materials = material_directions(scene, mesh, keys)
    element_dots = np.stack([materials.youngs_modulus.T, materials.poisson_ratio.T, materials.apical_viscosity.T,
                             materials.basal_viscosity.T])  # (4, E, P)
    directions = GrowthDirections(scene, problem.growth_sources, keys) if any(k.startswith("growth[") for k in keys) else None
    remodelling = _remodelling_adjoint(model)
    half_life_dot = np.array([1.0 if key == HALF_LIFE_KEY else 0.0 for key in keys])
    x_dot = np.zeros((3 * N, P))  # the initial positions and growth do not depend on the parameters
    fg_dot = np.zeros((E, 3, 3, P))
    for event in tape:
        if isinstance(event, RecordedUpdate):
            name = type(event.updater).__name__
            if name != "ECMRemodelling" or remodelling is None or not np.array_equal(event.positions_um,
                                                                                     event.new_positions_um):
                raise NotDifferentiableError(f"{name} changed the state between steps: not differentiated "
                                             "(gradients go through ECM remodelling, not force relaxation or realignment)")
            fg_dot = remodelling.push_forward(event.positions_um, event.previous_growth, event.dt_s,
                                              x_dot.reshape(N, 3, P), fg_dot, half_life_dot)
            continue
        dt = event.t1_s - event.t0_s
        fg_dot = _growth_push_forward(problem, event, x_dot, fg_dot, directions)
        system, factor = backend.tangent_factor(event.previous_positions_um, event.growth, dt, event.extras,
                                                event.positions_um.reshape(-1), linear_solver, event.part_stiffness)
        reduced = system.reduced
        start = x_dot.copy()
        start[reduced.fixed_dofs] = 0.0  # A: fixed DOFs start each sub-step at their values
        load = linear.residual_directional(system, event.positions_um, event.previous_positions_um, event.growth,
                                           problem.youngs_modulus_pa, problem.poisson_ratio, problem.apical_viscosity,
                                           problem.basal_viscosity, dt, start, x_dot, fg_dot, element_dots)
        expansion = _expansion(reduced)
        x_dot = start + expansion @ factor.solve(-(expansion.T @ load))
    return np.asarray(final_position_load, float).reshape(-1) @ x_dot
