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

    @model_validator(mode="before")
    @classmethod
    def _check_span_raw(cls, data: Any) -> Any:
        _check_window(data, "start", "end", start_default=0.0)
        return data

    @model_validator(mode="after")
    def _check_step(self) -> TimeSettings:
        if self.step_s > self.end_s - self.start_s:
            raise scenario_error(
                "step_s",
                f"must be <= end - start = {self.end_s - self.start_s:g} s (got {self.step_s!r})",
            )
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
        """Number of steps to reach end_s (the last one may be shorter)."""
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
            "engine = 'fenicsx' only: 'off' factorizes K_r at every Newton iteration; 'lagged' "
            "keeps the last factorization as the preconditioner of GMRES on the current K_r "
            "(relative residual 1e-10) and refactorizes when GMRES needs more than 8 iterations or "
            "the sub-step's dt changes. Same equations and convergence test (not hashed)."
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
            if self.factorization_reuse != "off":
                raise scenario_error("factorization_reuse", "'lagged' needs engine = 'fenicsx' (the bespoke "
                                     "engine factorizes at every Newton iteration)")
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
