"""``[fit]``: what ``morphofold fit`` fits, to what, and how (SciPy's L-BFGS-B).

The parameters are scene key paths (``growth[0].rates_per_h[0]``, as ``morphofold gradient
--param`` takes them) with bounds and a starting value; the objective is one ``--objective``
spec (``morphofold.fitting.specs``: ``folds:0.31,0.62``, ``positions:RUN_DIR``,
``profile:FILE.csv``, joined by `` + ``); control grids name k x m of the parameters whose
neighbouring values a smoothness term keeps close. A parameter's ``truth`` (a synthetic test:
the value that made the target) is drawn beside the fitted one. The section changes nothing
that a run simulates: ``morphofold run`` ignores it and the scenario hash leaves it out.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

from pydantic import BeforeValidator, Field, model_validator

from morphofold.config.schema.base import _as_tuple, _Model, scenario_error

__all__ = ["FitParameter", "ControlGrid", "FitOptimizer", "FitSettings"]

# names with [i] or [a,b] indices joined by dots: growth[0].rates_per_h[1], growth[2].control[1,3]
_KEY_PATTERN = r"^[A-Za-z_][A-Za-z0-9_]*(\[\d+(,\d+)*\])*(\.[A-Za-z_][A-Za-z0-9_]*(\[\d+(,\d+)*\])*)*$"


class FitParameter(_Model):
    """``[[fit.parameters]]``: one fitted number of the scene, by its key path."""

    key: str = Field(pattern=_KEY_PATTERN, description="Scene key path, e.g. growth[0].rates_per_h[0].")
    lower: float | None = Field(default=None, description="Lower bound (omitted: none).")
    upper: float | None = Field(default=None, description="Upper bound (omitted: none).")
    initial: float | None = Field(default=None, description="Starting value (omitted: the scene's value).")
    truth: float | None = Field(default=None, description="The true value, when known (a synthetic test): drawn beside the fit.")

    @model_validator(mode="after")
    def _check(self) -> "FitParameter":
        lo = -math.inf if self.lower is None else self.lower
        hi = math.inf if self.upper is None else self.upper
        if not lo < hi:
            raise scenario_error("upper", f"must be greater than lower ({self.upper:g} <= {self.lower:g})")
        if self.initial is not None and not lo <= self.initial <= hi:
            raise scenario_error("initial", f"must lie within [lower, upper] (got {self.initial:g})")
        return self


class ControlGrid(_Model):
    """``[[fit.control_grids]]``: k x m of the fitted parameters forming a grid (row-major)."""

    parameters: Annotated[tuple[str, ...], BeforeValidator(_as_tuple)] = Field(
        description="The k*m parameter keys, row-major (each one of [[fit.parameters]])."
    )
    shape: Annotated[tuple[int, int], BeforeValidator(_as_tuple)] = Field(description="[k, m], the grid's shape.")

    @model_validator(mode="after")
    def _check(self) -> "ControlGrid":
        k, m = self.shape
        if k < 1 or m < 1:
            raise scenario_error("shape", f"must be two positive counts (got [{k}, {m}])")
        if len(self.parameters) != k * m:
            raise scenario_error("parameters", f"a {k} x {m} grid needs {k * m} keys (got {len(self.parameters)})")
        return self


class FitOptimizer(_Model):
    """``[fit.optimizer]``: SciPy's L-BFGS-B (``scipy.optimize.minimize``) settings."""

    method: Literal["L-BFGS-B"] = Field(default="L-BFGS-B", description="The optimiser (bounded quasi-Newton).")
    maxiter: int = Field(default=30, ge=1, description="Most iterations.")
    ftol: float = Field(default=1e-9, gt=0, description="Stop when the relative decrease of J is below this.")
    gtol: float = Field(default=1e-7, gt=0, description="Stop when the largest projected gradient component is below this.")
    maxcor: int = Field(default=10, ge=1, description="Number of stored corrections of the Hessian approximation.")


class FitSettings(_Model):
    """``[fit]``: parameters, objective, regularisation and optimiser of ``morphofold fit``.

    The optimiser works on the parameters scaled to [0, 1] by their bounds (by |initial|, else
    1, for an unbounded one), so that rates (1/h) and moduli (Pa) weigh alike.
    """

    parameters: Annotated[tuple[FitParameter, ...], BeforeValidator(_as_tuple)] = Field(
        description="The fitted parameters ([[fit.parameters]])."
    )
    objective: str = Field(min_length=1, description="Objective spec, e.g. 'folds:0.31,0.62' (see docs/fitting.md).")
    smoothness_weight: float = Field(
        default=0.0, ge=0.0,
        description="Weight of the squared differences of neighbouring control-grid values (0: none).",
    )
    control_grids: Annotated[tuple[ControlGrid, ...], BeforeValidator(_as_tuple)] = Field(
        default=(), description="Control grids among the parameters ([[fit.control_grids]])."
    )
    optimizer: FitOptimizer = Field(default=FitOptimizer(), description="L-BFGS-B settings.")
    engine: Literal["bespoke", "fenicsx"] | None = Field(
        default=None, description="Engine of the gradients (omitted: that of the sensitivities' default)."
    )

    @model_validator(mode="after")
    def _check(self) -> "FitSettings":
        if not self.parameters:
            raise scenario_error("parameters", "name at least one parameter")
        keys = [p.key for p in self.parameters]
        seen: set[str] = set()
        for i, key in enumerate(keys):
            if key in seen:
                raise scenario_error(f"parameters[{i}].key", f"'{key}' is named twice")
            seen.add(key)
        for g, grid in enumerate(self.control_grids):
            for key in grid.parameters:
                if key not in seen:
                    raise scenario_error(f"control_grids[{g}].parameters", f"'{key}' is not one of fit.parameters")
        return self

    @property
    def keys(self) -> list[str]:
        return [p.key for p in self.parameters]

    @property
    def has_truth(self) -> bool:
        return all(p.truth is not None for p in self.parameters)
