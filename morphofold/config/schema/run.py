"""How a run proceeds: ``[time]``, ``[solver]``, ``[output]`` and ``[analysis]``."""

from __future__ import annotations

import math
from typing import Annotated, Any, ClassVar, Literal, get_args

from pydantic import BeforeValidator, Field, model_validator

from morphofold.config.schema.base import (
    SECONDS_PER_HOUR,
    _as_tuple,
    _check_window,
    _Model,
    scenario_error,
)

OutputField = Literal[
    "displacement",
    "growth_det",
    "elastic_strain",
    "cauchy_stress",
    "von_mises",
    "layer",
    "compartment",
]
OUTPUT_FIELDS: tuple[str, ...] = get_args(OutputField)
LinearSolverName = Literal["auto", "superlu", "qdldl", "cholespy", "pardiso"]
LINEAR_SOLVERS: tuple[str, ...] = get_args(LinearSolverName)


# ---------------------------------------------------------------------------------------------
# [time]

#: [time.adaptive] min_step_s / max_step_s when omitted, as fractions / multiples of [time] step_s
ADAPTIVE_MIN_STEP_FRACTION = 1.0 / 64.0
ADAPTIVE_MAX_STEP_MULTIPLE = 4.0


def _adaptive_switch(value: Any) -> Any:
    # `adaptive = true` -> the table of defaults; `adaptive = false` -> fixed steps (None)
    if value is True:
        return {}
    if value is False:
        return None
    return value


class AdaptiveStep(_Model):
    """``[time.adaptive]``: the step follows Newton's convergence (on when the table is given, or
    with ``adaptive = true`` in ``[time]`` for the defaults).

    Each step has the length proposed by the last one, shortened so that steps end exactly at
    every output time and every other event time of the scene (growth windows' start and end,
    pin times, force relaxations, the end). After a step that converged in fewer Newton
    iterations than the target the proposal grows by ``growth_factor``, after one that needed
    more it shrinks by ``shrink_factor``; a step that fails is retried from the same state with
    ``shrink_factor`` times its length (instead of [solver] max_step_halvings' sub-steps), and
    the run fails only when a step of ``min_step_s`` fails. Growth, drag and ECM remodelling take
    each step's own length. It bounds the Newton effort, not the time error (first order in the
    steps taken): its accuracy cost is measured in docs/accuracy.md.
    """

    time_keys: ClassVar[tuple[str, ...]] = ("min_step", "max_step")

    target_newton_iterations: int = Field(
        default=5, ge=1, le=1000,
        description=(
            "Newton iterations per step the step length aims at: fewer, and the next step is longer; "
            "more, and it is shorter."
        ),
    )
    growth_factor: float = Field(
        default=1.5, gt=1.0, le=4.0, description="Factor on the step after a step that took fewer iterations than the target."
    )
    shrink_factor: float = Field(
        default=0.5, gt=0.0, lt=1.0,
        description="Factor on the step after a step that took more iterations than the target, or that failed.",
    )
    min_step_s: float | None = Field(
        default=None, gt=0,
        description="Shortest step (s); or min_step_h (h). Omitted: step_s / 64.",
        json_schema_extra={"rule": "<= step_s"},
    )
    max_step_s: float | None = Field(
        default=None, gt=0,
        description="Longest step (s); or max_step_h (h). Omitted: 4 × step_s.",
        json_schema_extra={"rule": ">= step_s"},
    )


class TimeSettings(_Model):
    """``[time]``: simulated time span and step (each in seconds ``_s`` or hours ``_h``)."""

    time_keys: ClassVar[tuple[str, ...]] = ("start", "end", "step")

    start_s: float = Field(default=0.0, description="Simulation start time (s); or start_h (h).")
    end_s: float = Field(
        default=36000.0,
        description="Simulation end time (s); or end_h (h).",
        json_schema_extra={"rule": "> start"},
    )
    step_s: float = Field(
        default=900.0,
        gt=0,
        description="Time step Δt (s); or step_h (h).",
        json_schema_extra={"rule": "<= end - start"},
    )
    adaptive: Annotated[AdaptiveStep | None, BeforeValidator(_adaptive_switch)] = Field(
        default=None,
        description=(
            "Adaptive step: the table [time.adaptive], or true for its defaults; step_s is then the "
            "first step. Omitted: every step is step_s (the last one shorter)."
        ),
    )

    @model_validator(mode="before")
    @classmethod
    def _check_span_raw(cls, data: Any) -> Any:
        _check_window(data, "start", "end", start_default=0.0)
        return data

    @model_validator(mode="before")
    @classmethod
    def _adaptive_limits(cls, data: Any) -> Any:
        # the omitted limits of [time.adaptive] resolved from the step, on the raw input, so that a
        # scenario that writes the defaults out hashes the same as one that omits them
        if not isinstance(data, dict):
            return data
        adaptive = _adaptive_switch(data.get("adaptive"))
        step = data.get("step_s", data.get("step_h", None))
        if not isinstance(adaptive, dict) or isinstance(step, bool) or not isinstance(step, (int, float)):
            return data
        step_s = float(step) * (SECONDS_PER_HOUR if "step_s" not in data and "step_h" in data else 1.0)
        filled = dict(adaptive)
        if "min_step_s" not in filled and "min_step_h" not in filled:
            filled["min_step_s"] = step_s * ADAPTIVE_MIN_STEP_FRACTION
        if "max_step_s" not in filled and "max_step_h" not in filled:
            filled["max_step_s"] = step_s * ADAPTIVE_MAX_STEP_MULTIPLE
        return {**data, "adaptive": filled}

    @model_validator(mode="after")
    def _check_step(self) -> TimeSettings:
        if self.step_s > self.end_s - self.start_s:
            raise scenario_error(
                "step_s",
                f"must be <= end - start = {self.end_s - self.start_s:g} s (got {self.step_s!r})",
            )
        a = self.adaptive
        if a is not None:
            if a.min_step_s is None or a.max_step_s is None:  # built in Python without the raw step
                raise scenario_error("adaptive", "give min_step_s and max_step_s (or build it from a scenario file)")
            if a.min_step_s > self.step_s:
                raise scenario_error("adaptive.min_step_s", f"must be <= step_s = {self.step_s:g} s (got {a.min_step_s:g})")
            if a.max_step_s < self.step_s:
                raise scenario_error("adaptive.max_step_s", f"must be >= step_s = {self.step_s:g} s (got {a.max_step_s:g})")
        return self

    @property
    def start_h(self) -> float:
        return self.start_s / SECONDS_PER_HOUR

    @property
    def end_h(self) -> float:
        return self.end_s / SECONDS_PER_HOUR

    @property
    def step_h(self) -> float:
        return self.step_s / SECONDS_PER_HOUR

    @property
    def num_steps(self) -> int:
        """Number of steps to reach end_s (the last one may be shorter); with [time.adaptive] the
        number at the first step's length, an estimate."""
        return math.ceil((self.end_s - self.start_s) / self.step_s - 1e-9)


# ---------------------------------------------------------------------------------------------
# [solver], [output], [analysis]


class SolverSettings(_Model):
    """``[solver]``: Newton-Raphson and linear solver."""

    linear_solver: LinearSolverName = Field(
        default="auto", description="Sparse direct solver; 'auto' picks the fastest one installed."
    )
    update_tolerance_um: float = Field(
        default=1e-8, gt=0, description="Converged when the Newton update norm ‖δx‖ < this (µm)."
    )
    residual_tolerance: float = Field(
        default=1e-8,
        gt=0,
        description="Also converged when ‖g‖ / ‖g₀‖ < this (relative residual, dimensionless).",
    )
    max_newton_iterations: int = Field(default=25, ge=1, le=1000, description="Newton iterations per step before the step fails.")
    update_criterion: Literal["estimated_error", "last_update"] = Field(
        default="estimated_error",
        description=(
            "How the Newton update is compared with update_tolerance_um: 'last_update' is the "
            "spec's norm(δx) < tol; 'estimated_error' also stops when the error left after the "
            "last update, θ/(1-θ)·‖δx‖ with θ the contraction of the last two updates, is below it "
            "(same accuracy, one iteration fewer once convergence is quadratic)."
        ),
    )
    max_step_halvings: int = Field(
        default=4, ge=0, le=30, description="Times a failed step is retried with half the step."
    )
    inversion_backtracks: int = Field(
        default=6, ge=0, le=30,
        description=(
            "Times a Newton update that would invert an element (det Fe ≤ 0) is halved before the "
            "sub-step counts as failed and the time step is halved (0: never damp)."
        ),
    )
    engine: Literal["fenicsx", "bespoke"] = Field(
        default="fenicsx",
        description=(
            "Which engine solves each step: 'fenicsx' (UFL forms, PETSc SNES; the default) or "
            "'bespoke' (JAX kernels, SciPy solvers: the reference engine the tests compare against)."
        ),
    )
    fenicsx_linear_solver: Literal["auto", "mumps", "mumps_lu", "cholmod", "cg_gamg"] = Field(
        default="auto",
        description=(
            "Linear solver of engine = 'fenicsx' (PETSc): 'mumps' (Cholesky/LDLᵀ), 'mumps_lu', "
            "'cholmod' (SPD only), 'cg_gamg' (CG + algebraic multigrid, for large meshes); 'auto' "
            "takes 'mumps' up to 1M reduced unknowns and 'cg_gamg' above (measured, "
            "docs/performance.md). petsc_options override its options."
        ),
    )
    petsc_options: dict[str, str | int | float | bool] = Field(
        default_factory=dict,
        description=(
            "PETSc options for engine = 'fenicsx' without the leading '-', e.g. "
            "{ksp_type = \"preonly\", pc_type = \"cholesky\"} (default: newtonls, basic line search; "
            "the KSP/PC options of fenicsx_linear_solver)."
        ),
    )
    quadrature_degree: int | None = Field(
        default=None, ge=1, le=8,
        description=(
            "engine = 'fenicsx' only: FFCx's prism rule of this degree for the elastic energy "
            "instead of the specification's 6-point rule (omitted: the spec's rule, as the bespoke "
            "engine has). Degree 1 under-integrates (hourglass modes), degree 4 costs 1.7x for "
            "nothing (docs/accuracy.md)."
        ),
    )
    factorization_reuse: Literal["off", "lagged"] = Field(
        default="off",
        description=(
            "How each Newton system is solved (both engines): 'off' factorizes K_r at every Newton "
            "iteration; 'lagged' keeps the last factorization (MUMPS on the FEniCSx engine, the "
            "[solver] linear_solver on the bespoke one) as the preconditioner of GMRES on the "
            "current K_r (relative residual 1e-10) and refactorizes at a new binding set, when the "
            "sub-step's dt changes, after GMRES needed more than 8 iterations, or when it failed "
            "(that solve is redone). Same equations and convergence test (not hashed)."
        ),
    )
    first_iterate: Literal["previous", "extrapolated"] = Field(
        default="previous",
        description=(
            "Where Newton starts a sub-step (both engines): 'previous' at x_{n-1}; "
            "'extrapolated' at x_{n-1} + (dt_n/dt_{n-1})(x_{n-1} - x_{n-2}) when that inverts no "
            "element and the contact parts allow the step to it (else at x_{n-1}). The solution "
            "is the same to the Newton tolerance (not hashed)."
        ),
    )
    volumetric_integration: Literal["full", "reduced"] = Field(
        default="full",
        description=(
            "engine = 'fenicsx' only: 'reduced' integrates the volumetric (λ) terms of eq. 8 at the "
            "cell centre, the rest at every point: it removes the locking of linear prisms at "
            "ν ≥ 0.45 (docs/accuracy.md) but is not the specification's rule; 'full' (default) is."
        ),
    )

    @model_validator(mode="after")
    def _check_fenicsx_only(self) -> SolverSettings:
        if self.engine != "fenicsx":
            if self.quadrature_degree is not None:
                raise scenario_error("quadrature_degree", "needs engine = 'fenicsx' (the bespoke engine has the "
                                     "specification's 6-point rule only)")
            if self.volumetric_integration != "full":
                raise scenario_error("volumetric_integration", "'reduced' needs engine = 'fenicsx' (the bespoke "
                                     "engine integrates every term at the 6 points)")
        return self


class OutputSettings(_Model):
    """``[output]``: what is written and how often."""

    time_keys: ClassVar[tuple[str, ...]] = ("interval",)

    interval_s: float = Field(default=1800.0, gt=0, description="Time between outputs (s); or interval_h (h).")
    fields: Annotated[tuple[OutputField, ...], BeforeValidator(_as_tuple)] = Field(
        default=OUTPUT_FIELDS, description="Fields written at each output (any of the listed names)."
    )
    checkpoint_interval_steps: int = Field(
        default=20, ge=0, description="Write a restart checkpoint every this many steps (0: never)."
    )
    pictures: bool = Field(default=True, description="Render pictures of the tissue at each output.")

    @model_validator(mode="after")
    def _check_fields(self) -> OutputSettings:
        seen: set[str] = set()
        for i, f in enumerate(self.fields):
            if f in seen:
                raise scenario_error(f"fields[{i}]", f"repeated field '{f}'")
            seen.add(f)
        return self


class AnalysisSettings(_Model):
    """``[analysis]``: fold detection on the results (specification section 3.1)."""

    fold_distance_um: float = Field(
        default=3.0,
        gt=0,
        description="Distance within which facing apical normals mark a fold (µm); the paper uses 6 for uniform growth.",
    )
