"""The gradient of an objective of a run's final positions with respect to named scene parameters:
the discrete adjoint of the backward-Euler time stepping (spec section 2.8), exact for the
time-discrete problem.

Each converged sub-step n solved the reduced residual by Newton:

    x_n = A x_{n-1} + b + N_r δ_n,   N_rᵀ g(x_n; x_{n-1}, Fg_n, E, ν, η) = 0,
    Fg_n = G(x_{n-1}, Fg_{n-1}, rates, orientations)                       (eq. 15-19)

(A keeps the non-fixed DOFs of x_{n-1}: a step starts from the previous positions with the
fixed values set; slaves move with their masters). By the implicit function theorem, with the
adjoint load x̄_n = dJ/dx_n, the reduced adjoint λ = K_r⁻¹ N_rᵀ x̄_n (K_r symmetric: one solve
with the sub-step's tangent at x_n) and μ = N_r λ,

    x̄_{n-1} = A (x̄_n − K μ) − (∂g/∂x_{n-1})ᵀ μ + (∂G/∂x_{n-1})ᵀ F̄_n,
    F̄_n    += −(∂g/∂Fg)ᵀ μ,   F̄_{n-1} = (∂G/∂Fg_{n-1})ᵀ F̄_n,
    p̄      += −(∂g/∂(E, ν, η))ᵀ μ · d(E, ν, η)/dp + (∂G/∂(rates, θ_g))ᵀ F̄_n · d(rates, θ_g)/dp.

The forward run is the ordinary run (``Simulation`` with the stepper's sub-steps and halvings);
its converged sub-steps are recorded on the way (x_{n-1}, Fg_{n-1}, Fg_n, Δt, x_n: one (N, 3)
and one (E, 3, 3) array per sub-step), then walked backwards once: per sub-step one tangent
assembly and factorization, one solve and the pullbacks (the engine's residual: JAX; the
growth kinematics: ``growth_adjoint``; the sources' rates and orientations as functions of the
positions they are read at, ring sources and grid maps at current or pinned relative positions,
pins taken again during the run carried back to the sub-step that took them:
``source_position_adjoint``). The adjoint's cost does not grow with the number of
parameters; forward sensitivities over the same tape (``morphofold.sensitivity.forward``) cost
less for a few parameters, so ``mode="auto"`` takes them there (docs/fitting.md has the measured
costs). Between steps, ECM remodelling (eq. 20-23) is pulled back too (``remodelling_adjoint``); other
changes of x or Fg between steps (force relaxation, the tissue's realignment) are not
differentiated: such a run is refused. Adhesion
and collapse bindings are held as they happened (they enter as constraints of the sub-steps).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from morphofold.config.schema import Scenario
from morphofold.growth.base import GrowthContext
from morphofold.growth.pinning import PINNED_AT_KEY, PINNED_REL_POSITIONS_KEY
from morphofold.physics.growth_kinematics import rigid_rotation_angle_z
from morphofold.sensitivity.engines import sensitivity_backend
from morphofold.sensitivity.growth_adjoint import growth_vjp
from morphofold.sensitivity.objective import Objective
from morphofold.sensitivity.parameters import (
    GrowthDirections,
    NotDifferentiableError,
    check_differentiable,
    innermost_source,
    material_directions,
    parameter_value,
    with_parameters,
)
from morphofold.sensitivity.source_position_adjoint import (
    POSITION_DEPENDENT,
    POSITION_FREE,
    SourcePositionCotangents,
    centres_pullback,
    relative_positions_pullback,
    source_position_pullback,
)

__all__ = ["GradientResult", "gradient_of_run", "RecordedSubstep", "RecordedUpdate", "DEFAULT_ENGINE"]

#: the engine a gradient runs on unless one is named: None, the scene's own ([solver] engine;
#: both engines have an adjoint backend and their gradients agree, docs/fitting.md)
DEFAULT_ENGINE = None
#: the ways a gradient is taken: the cheaper of the two for the number of parameters (the
#: default), the discrete adjoint, or forward sensitivities (``morphofold.sensitivity.forward``)
MODES = ("auto", "adjoint", "forward")
#: "auto" takes forward sensitivities up to this many parameters (where the engine has them):
#: their sweep costs about 0.9 s + 0.17 s per parameter against the adjoint's 1.5 s (CPU, 3 steps
#: at 5440 prisms; docs/fitting.md, Forward sensitivities)
AUTO_FORWARD_MAX_PARAMETERS = 4
#: the key of the ECM's remodelling half-life (enters through the remodelling's pullback)
HALF_LIFE_KEY = "ecm.remodelling_half_life_s"


@dataclass(frozen=True)
class GradientResult:
    objective: float  # J of the run
    gradient: dict[str, float] = field(default_factory=dict)  # dJ/d(key)
    parameters: dict[str, float] = field(default_factory=dict)  # the keys' values in the run
    final_positions_um: np.ndarray | None = None  # (N, 3) of the run


@dataclass(frozen=True, eq=False)
class RecordedSubstep:
    """One converged sub-step of the forward run."""

    t0_s: float
    t1_s: float
    previous_positions_um: np.ndarray  # (N, 3) x_{n-1}
    previous_growth: np.ndarray  # (E, 3, 3) Fg_{n-1}
    growth: np.ndarray  # (E, 3, 3) Fg_n
    extras: dict
    positions_um: np.ndarray  # (N, 3) x_n
    part_stiffness: dict = field(default_factory=dict)  # {part index: κ} of adaptive parts (the barrier)


@dataclass(frozen=True, eq=False)
class RecordedUpdate:
    """A state updater that changed x or Fg between sub-steps (``before_step`` / ``after_step``)."""

    updater: object
    dt_s: float  # the nominal step it was called for (before_step), 0 after a step
    positions_um: np.ndarray  # (N, 3) x before
    previous_growth: np.ndarray  # (E, 3, 3) Fg before
    new_positions_um: np.ndarray
    growth: np.ndarray  # (E, 3, 3) Fg after


class _RecordingUpdater:
    """A state updater whose changes of x or Fg are recorded."""

    def __init__(self, updater, tape: list):
        self.updater, self.tape = updater, tape

    def __getattr__(self, name):
        return getattr(self.updater, name)

    def _record(self, dt_s, before, after):
        if before.positions_um is after.positions_um and before.growth_gradients is after.growth_gradients:
            return
        self.tape.append(RecordedUpdate(self.updater, float(dt_s), np.array(before.positions_um, float),
                                        np.array(before.growth_gradients, float), np.array(after.positions_um, float),
                                        np.array(after.growth_gradients, float)))

    def before_step(self, model, state, dt_s):
        out = self.updater.before_step(model, state, dt_s)
        self._record(dt_s, state, out)
        return out

    def after_step(self, model, previous, state):
        out = self.updater.after_step(model, previous, state)
        self._record(0.0, state, out)
        return out


class _Recorder:
    """The engine, with every converged sub-step of the stepper recorded (``grown`` is called right
    before ``solve_substep`` with the same state; a failed sub-step is retried, not recorded)."""

    def __init__(self, engine):
        self.__dict__["_engine"] = engine
        self.__dict__["tape"] = []
        self.__dict__["_pending"] = None

    def __getattr__(self, name):
        return getattr(self._engine, name)

    def __setattr__(self, name, value):
        setattr(self._engine, name, value)

    @property
    def state_updaters(self):
        return tuple(_RecordingUpdater(u, self.tape) for u in self._engine.state_updaters)

    def grown(self, positions_um, growth_gradients, t0_s, t1_s, extras=None):
        out = self._engine.grown(positions_um, growth_gradients, t0_s, t1_s, extras)
        self.__dict__["_pending"] = (float(t0_s), float(t1_s), np.array(positions_um, float),
                                     np.array(growth_gradients, float), out)
        return out

    def solve_substep(self, previous_positions_um, growth_gradients, dt_s, extras, *, linear_solver, options):
        result, counts = self._engine.solve_substep(previous_positions_um, growth_gradients, dt_s, extras,
                                                    linear_solver=linear_solver, options=options)
        if result.converged:
            t0, t1, x_prev, fg_prev, fg = self._pending
            if fg is not growth_gradients:
                raise RuntimeError("the recorded growth is not the sub-step's")
            kappa = {i: float(t.stiffness) for i, t in enumerate(self._engine.problem.terms)
                     if getattr(t, "adaptive", False)}
            self.tape.append(RecordedSubstep(t0, t1, x_prev, fg_prev, np.array(fg, float), dict(extras or {}),
                                             np.array(result.positions_flat, float).reshape(-1, 3), kappa))
        return result, counts


def _check_tape(tape: list, initial_positions, initial_growth) -> "_PinnedPositions":
    """Each recorded event starts where the previous one ended (nothing else changed x or Fg);
    the grid-map pins the sub-steps read, grouped by the time they were taken at."""
    x, fg = initial_positions, initial_growth
    for event in tape:
        start_x = event.previous_positions_um if isinstance(event, RecordedSubstep) else event.positions_um
        if not (np.array_equal(start_x, x) and np.array_equal(event.previous_growth, fg)):
            raise RuntimeError("the recorded run is not a chain of sub-steps and updates")
        x = event.positions_um if isinstance(event, RecordedSubstep) else event.new_positions_um
        fg = event.growth
    return _PinnedPositions([e for e in tape if isinstance(e, RecordedSubstep)])


class _PinnedPositions:
    """The pinned relative positions of a run's grid maps, as the adjoint carries them back.

    Pins taken at time t_p (``GrowthPinning``: at the first step and at each pin time) are
    ρ(x) of the positions the first sub-step starting at t_p starts from, and are read by every
    sub-step until the next pin. Walking backwards, their cotangent is summed over the sub-steps
    that read them and added, through ρ, to x̄_{n-1} of the sub-step where they were taken."""

    def __init__(self, substeps: list):
        self.taken_at: set[int] = set()  # id of the first sub-step that reads each pin
        self._carried: set[int] = set()  # id of the sub-steps that read pins taken after the start
        self._bar: np.ndarray | None = None
        seen = set()
        for sub in substeps:
            at = sub.extras.get(PINNED_AT_KEY)
            if sub.extras.get(PINNED_REL_POSITIONS_KEY) is None or at is None:
                continue
            if float(at[0]) not in seen:
                seen.add(float(at[0]))
                self.taken_at.add(id(sub))
            if sub is not substeps[0] and float(at[0]) > substeps[0].t0_s:
                self._carried.add(id(sub))

    def carried(self, sub: RecordedSubstep) -> bool:
        """Whether the pins ``sub`` reads are carried back: those taken at the start are ρ(x₀) of
        the initial positions, which no parameter moves (their cotangent would end in x̄₀)."""
        return id(sub) in self._carried

    def pullback(self, growth, sub: RecordedSubstep, pinned_bar: np.ndarray) -> np.ndarray | None:
        """Add the pins' cotangent read at ``sub``; at the sub-step that took them, their x̄_{n-1} (N, 3)."""
        if np.any(pinned_bar):
            self._bar = pinned_bar.copy() if self._bar is None else self._bar + pinned_bar
        if id(sub) not in self.taken_at or self._bar is None:
            return None
        pins = sub.extras[PINNED_REL_POSITIONS_KEY]
        if not np.array_equal(growth.element_centres_relative(sub.previous_positions_um), pins):
            raise NotDifferentiableError("grid-map pins were not taken at the positions their first sub-step "
                                         "starts from: not differentiated")
        bar, self._bar = self._bar, None
        return relative_positions_pullback(growth, sub.previous_positions_um, bar)


def _update_pullback(event: RecordedUpdate, remodelling, x_bar, fg_bar, grad, half_life_index):
    """(x̄, F̄g) before a state update from those after it (ECM remodelling: eq. 20-23)."""
    name = type(event.updater).__name__
    if name != "ECMRemodelling" or remodelling is None or not np.array_equal(event.positions_um, event.new_positions_um):
        raise NotDifferentiableError(f"{name} changed the state between steps: not differentiated "
                                     "(gradients go through ECM remodelling, not force relaxation or realignment)")
    xb, fg_prev_bar, half_life_bar = remodelling.pullback(event.positions_um, event.previous_growth, event.dt_s, fg_bar)
    if half_life_index is not None:
        grad[half_life_index] += half_life_bar
    return x_bar + xb.reshape(-1), fg_prev_bar


def _remodelling_adjoint(model):
    """The pullback of the run's ECM remodelling, or None without one."""
    from morphofold.physics.prism import reference_quadrature
    from morphofold.sensitivity.remodelling_adjoint import RemodellingAdjoint

    for u in model.state_updaters:
        if type(u).__name__ == "ECMRemodelling":
            mesh = model.mesh
            if u.strain_point == "centre":
                gradients = model.problem.growth._centre_grad
            else:
                gradients = reference_quadrature(mesh.positions_um[mesh.elements])[1][:, 0]
            return RemodellingAdjoint(u, mesh, gradients)
    return None


def _check_growth_sources(problem) -> None:
    """Sources this adjoint pulls back: uniform, ring, grid maps (current or pinned positions)
    and clones of them; not in TissueFolding's rotating tissue frame."""
    if problem.growth.rules.frame_axis_nodes is not None:
        raise NotDifferentiableError("[tissuefolding_compat] rotation_frame_basal_axis is not differentiated")
    for source in problem.growth_sources:
        inner = innermost_source(source)
        kind = type(inner).__name__
        if kind not in POSITION_DEPENDENT + POSITION_FREE:
            raise NotDifferentiableError(f"{source.name} ({kind}): a growth source without an adjoint")


def _growth_context(problem, sub: RecordedSubstep) -> GrowthContext:
    """The context ``TissueGrowth.grown`` gave the sources at this sub-step."""
    growth, mesh, x = problem.growth, problem.mesh, sub.previous_positions_um
    return GrowthContext(sub.t0_s, sub.t1_s, mesh.num_elements, growth.element_centres_relative(x),
                         element_centres_um=x[mesh.elements].mean(axis=1),
                         pinned_centres_rel=sub.extras.get(PINNED_REL_POSITIONS_KEY),
                         window_rule=growth.rules.window_rule)


def growth_inputs(problem, sub: RecordedSubstep):
    """What the growth kinematics (eq. 15-19) of a sub-step take, as ``TissueGrowth.grown`` gave
    it: (context, [(source index, planar growth)] of the active sources, the z mask (E, 3), the
    rotation correction's 0/1 per element, rates (S, E, 3) 1/s, orientations (S, E) rad,
    durations (S, E) s), or None without an active source."""
    growth = problem.growth
    if not growth.growth_sources:
        return None
    ctx = _growth_context(problem, sub)
    E = problem.mesh.num_elements
    z_mask = np.ones((E, 3))
    if growth.rules.no_z_growth is not None:
        z_mask[growth.rules.no_z_growth, 2] = 0.0
    active = [(index, planar) for index, source in enumerate(growth.growth_sources)
              if (planar := source.growth(ctx)) is not None]
    if not active:
        return None
    corrected = np.ones(E)
    if growth.rules.rotation_correction_min_deg > 0.0:
        theta = rigid_rotation_angle_z(growth.deformation_gradient_at_centres(sub.previous_positions_um))
        corrected = (np.degrees(np.abs(theta)) > growth.rules.rotation_correction_min_deg).astype(float)
    rates = np.stack([np.asarray(p.rates_per_s, float) * z_mask for _, p in active])
    angles = np.stack([np.broadcast_to(np.asarray(p.orientation_rad, float), (E,)) for _, p in active])
    durations = np.stack([np.broadcast_to(np.asarray(p.duration_s, float), (E,)) for _, p in active])
    return ctx, active, z_mask, corrected, rates, angles, durations


def _growth_pullback(problem, sub: RecordedSubstep, fg_bar, directions: GrowthDirections | None, grad: np.ndarray,
                     pins: "_PinnedPositions | None" = None):
    """(x̄_{n-1}, F̄_{n-1}) of the sub-step's growth; adds the rates' and orientations' part to ``grad``.
    x̄_{n-1} holds the kinematics' part (θ_z, eq. 16-19), the sources' dependence on the positions
    they are read at (``source_position_adjoint``) and, at a sub-step that took grid-map pins, the
    pins' cotangent summed over the later sub-steps that read them (``pins``)."""
    growth = problem.growth
    inputs = growth_inputs(problem, sub)
    if inputs is None:
        return np.zeros_like(sub.previous_positions_um), fg_bar
    ctx, active, z_mask, corrected, rates, angles, durations = inputs
    x_bar, fg_prev_bar, rates_bar, angles_bar = growth_vjp(
        sub.previous_positions_um, sub.previous_growth, rates, angles, durations, problem.mesh.elements,
        growth._centre_grad, corrected, fg_bar)
    if directions is not None and directions.moved:
        for s, (index, planar) in enumerate(active):
            grad += directions.pullback(ctx, index, planar, rates_bar[s], angles_bar[s], z_mask)
    x_bar = np.array(x_bar) + _source_positions_pullback(problem, sub, ctx, active, rates_bar * z_mask, angles_bar, pins)
    return x_bar, fg_prev_bar


def _source_positions_pullback(problem, sub, ctx, active, rates_bar, angles_bar, pins) -> np.ndarray:
    """(N, 3) x̄_{n-1} of the active sources' rates and orientations through the positions they read."""
    growth, mesh = problem.growth, problem.mesh
    E, N = mesh.num_elements, sub.previous_positions_um.shape[0]
    bars = SourcePositionCotangents(np.zeros((E, 3)), np.zeros((E, 2)), np.zeros((E, 2)))
    pinned = pins is not None and pins.carried(sub)
    for s, (index, _) in enumerate(active):
        source_position_pullback(growth.growth_sources[index], ctx, rates_bar[s], angles_bar[s], bars, pinned=pinned)
    x_bar = centres_pullback(mesh.elements, N, bars.centres_um)
    if np.any(bars.relative):
        x_bar += relative_positions_pullback(growth, sub.previous_positions_um, bars.relative)
    if pinned:
        taken = pins.pullback(growth, sub, bars.pinned)
        if taken is not None:
            x_bar += taken
    return x_bar


def gradient_of_run(scene: Scenario, parameter_keys: list[str], objective: Objective, *, engine: str | None = None,
                    values: dict[str, float] | None = None, mode: str = "auto") -> GradientResult:
    """J of the run of ``scene`` (with ``values`` by key path put in first) and, for each key of
    ``parameter_keys``, dJ/d(key) by the discrete adjoint (module docstring, ``mode="adjoint"``)
    or by forward sensitivities over the same tape (``mode="forward"``,
    ``morphofold.sensitivity.forward``); ``mode="auto"`` takes the cheaper (forward up to
    ``AUTO_FORWARD_MAX_PARAMETERS`` keys where the engine has it)."""
    from morphofold.simulation.simulation import Simulation

    if mode not in MODES:
        raise ValueError(f"mode {mode!r}: one of {', '.join(MODES)}")

    keys = list(parameter_keys)
    for key in keys:
        parameter_value(scene, key)
        check_differentiable(key)
    if values:
        for key in values:
            parameter_value(scene, key)
        scene = with_parameters(scene, values)
    engine = engine or DEFAULT_ENGINE or scene.solver.engine
    if scene.solver.engine != engine:
        scene = scene.model_copy(update={"solver": scene.solver.model_copy(update={"engine": engine})})
    sim = Simulation(scene)
    model = sim.model
    if keys:
        backend = sensitivity_backend(model)
        _check_growth_sources(model.problem)
    recorder = _Recorder(model)
    sim.model = recorder
    initial_x, initial_fg = np.array(sim.state.positions_um, float), np.array(sim.state.growth_gradients, float)
    sim.run()
    x_final = np.array(sim.state.positions_um, float)
    J, x_bar = objective.value_and_gradient(x_final)
    J = float(J)
    parameters = {key: parameter_value(scene, key) for key in keys}
    if not keys:
        return GradientResult(J, {}, parameters, x_final)
    direct = {}
    if hasattr(objective, "parameter_term"):
        term, direct = objective.parameter_term(dict(parameters))
        J += float(term)
    pins = _check_tape(recorder.tape, initial_x, initial_fg)
    from morphofold.sensitivity.forward import forward_sweep, forward_unsupported  # it builds on this module

    if mode == "auto":
        forward = (len(keys) <= AUTO_FORWARD_MAX_PARAMETERS and hasattr(backend, "tangent_linear")
                   and forward_unsupported(model.problem, recorder.tape) is None)
        mode = "forward" if forward else "adjoint"
    if mode == "forward":  # the tangent-linear sweep over the same tape
        grad = forward_sweep(scene, model, keys, recorder.tape, x_bar, sim.linear_solver)
        return GradientResult(J, {key: float(grad[k]) + float(direct.get(key, 0.0)) for k, key in enumerate(keys)},
                              parameters, x_final)

    problem = model.problem
    mesh = problem.mesh
    materials = material_directions(scene, mesh, keys)
    growth_keys = [k for k in keys if k.startswith("growth[")]
    directions = GrowthDirections(scene, problem.growth_sources, keys) if growth_keys else None
    grad = np.zeros(len(keys))
    element_bars = np.zeros((4, mesh.num_elements))  # Ē, ν̄, η̄_apical, η̄_basal summed over the sub-steps
    x_bar = np.asarray(x_bar, float).reshape(-1)
    fg_bar = np.zeros((mesh.num_elements, 3, 3))
    remodelling = _remodelling_adjoint(model)
    half_life_index = keys.index(HALF_LIFE_KEY) if HALF_LIFE_KEY in keys else None
    for sub in reversed(recorder.tape):
        if isinstance(sub, RecordedUpdate):
            x_bar, fg_bar = _update_pullback(sub, remodelling, x_bar, fg_bar, grad, half_life_index)
            continue
        dt = sub.t1_s - sub.t0_s
        system, factor = backend.tangent_factor(sub.previous_positions_um, sub.growth, dt, sub.extras,
                                                sub.positions_um.reshape(-1), sim.linear_solver, sub.part_stiffness)
        reduced = system.reduced
        mu = reduced.expand_increment(factor.solve(reduced.reduce_vector(x_bar)))
        xn_bar, xp_bar, g_bar, *e_bars = backend.residual_pullback(
            sub.positions_um, sub.previous_positions_um, sub.growth, problem.youngs_modulus_pa,
            problem.poisson_ratio, problem.apical_viscosity, problem.basal_viscosity, dt, -mu)
        element_bars += np.stack(e_bars)
        carried = x_bar + xn_bar.reshape(-1) - backend.parts_tangent_product(system, sub.positions_um.reshape(-1), mu)
        carried[reduced.fixed_dofs] = 0.0  # A: fixed DOFs start each sub-step at their values
        gx_bar, fg_bar = _growth_pullback(problem, sub, fg_bar + g_bar, directions, grad, pins)
        x_bar = carried + xp_bar.reshape(-1) + gx_bar.reshape(-1)
    grad += (materials.youngs_modulus @ element_bars[0] + materials.poisson_ratio @ element_bars[1]
             + materials.apical_viscosity @ element_bars[2] + materials.basal_viscosity @ element_bars[3])
    gradient = {key: float(grad[k]) + float(direct.get(key, 0.0)) for k, key in enumerate(keys)}
    return GradientResult(J, gradient, parameters, x_final)

