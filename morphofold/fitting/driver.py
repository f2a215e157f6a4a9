"""The optimiser of ``morphofold fit``: SciPy's L-BFGS-B on the scaled parameters, every
evaluation kept on disk so that a stopped fit resumes where it was.

1. **Scaling.** Parameter v_i (its unit: that of its key) is optimised as u_i = (v_i - a_i) / s_i:
   with both bounds a_i = lower, s_i = upper - lower (u in [0, 1]); otherwise a_i = the initial
   value and s_i = |initial| (1 when 0). dJ/du_i = s_i dJ/dv_i.
2. **Evaluations.** A gradient provider maps the parameter values to (J, {key: dJ/dkey}) (one
   run and its adjoint, ``morphofold.sensitivity.gradient_of_run``; the tests inject analytic
   functions). Each evaluation is appended to ``evaluations.jsonl`` in the fit folder (one JSON
   line, flushed and fsynced) before the optimiser sees it.
3. **Resume.** L-BFGS-B is deterministic: given the same answers it asks for the same points.
   A restarted fit replays the stored evaluations in order, each answered from the file when the
   optimiser asks for exactly (bit for bit) the stored point, and computes from the first point
   it has not seen on. So a fit stopped by Ctrl-C or a kill (a half-written last line is dropped)
   ends as the uninterrupted one would, at the cost of no repeated run. A file whose points the
   optimiser does not ask for (another [fit], another scene) is an error, not a silent restart;
   ``fit.json`` records the scenario hash and the [fit] section it belongs to.
4. **Iterations.** After each L-BFGS-B iteration a row (iteration, evaluations so far, J, the
   largest projected gradient component in u, the values) goes to the caller.

``run_fit`` returns a :class:`FitResult`; ``morphofold.fitting.outputs`` writes the tables,
pictures and the fitted scene.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.optimize import minimize

from morphofold.config.schema.fit import FitSettings
from morphofold.io.atomic import OutputDirError, atomic_write_text

__all__ = ["EVALUATIONS_NAME", "GradientProvider", "Evaluation", "IterationRow", "FitResult", "Scaling",
           "read_evaluations", "run_fit"]

EVALUATIONS_NAME = "evaluations.jsonl"

#: values by key -> (J, dJ/dvalue by key)
GradientProvider = Callable[[dict[str, float]], tuple[float, dict[str, float]]]


@dataclass(frozen=True)
class Scaling:
    """u = (v - offset) / scale per parameter, and the bounds of u."""

    keys: tuple[str, ...]
    offset: np.ndarray
    scale: np.ndarray
    bounds: tuple[tuple[float | None, float | None], ...]

    @classmethod
    def of(cls, settings: FitSettings, initial: Mapping[str, float]) -> "Scaling":
        offset, scale, bounds = [], [], []
        for p in settings.parameters:
            v0 = float(initial[p.key])
            if p.lower is not None and p.upper is not None:
                a, s = p.lower, p.upper - p.lower
            else:
                a, s = v0, abs(v0) if v0 != 0 else 1.0
            offset.append(a)
            scale.append(s)
            bounds.append((None if p.lower is None else (p.lower - a) / s, None if p.upper is None else (p.upper - a) / s))
        return cls(tuple(settings.keys), np.array(offset), np.array(scale), tuple(bounds))

    def to_values(self, u: np.ndarray) -> dict[str, float]:
        v = self.offset + self.scale * np.asarray(u, dtype=np.float64)
        return {k: float(x) for k, x in zip(self.keys, v)}

    def to_u(self, values: Mapping[str, float]) -> np.ndarray:
        return (np.array([values[k] for k in self.keys], dtype=np.float64) - self.offset) / self.scale

    def projected_gradient(self, u: np.ndarray, du: np.ndarray) -> float:
        """Largest |component| of the gradient in u projected on the bounds (L-BFGS-B's pgtol)."""
        lo = np.array([-np.inf if b[0] is None else b[0] for b in self.bounds])
        hi = np.array([np.inf if b[1] is None else b[1] for b in self.bounds])
        step = np.clip(u - du, lo, hi) - u
        return float(np.max(np.abs(step))) if step.size else 0.0


@dataclass(frozen=True)
class Evaluation:
    """One run: the point u, the values, J and dJ/dvalue, its wall time (s)."""

    u: tuple[float, ...]
    values: dict[str, float]
    objective: float
    gradient: dict[str, float]
    wall_s: float

    def to_json(self) -> str:
        return json.dumps({"u": list(self.u), "values": self.values, "objective": self.objective,
                           "gradient": self.gradient, "wall_s": self.wall_s}, allow_nan=True)


@dataclass(frozen=True)
class IterationRow:
    """The state after one L-BFGS-B iteration (iteration 0: the starting point)."""

    iteration: int
    evaluations: int
    objective: float
    projected_gradient: float
    values: dict[str, float]
    replayed: bool


@dataclass
class FitResult:
    values: dict[str, float]
    objective: float
    rows: list[IterationRow] = field(default_factory=list)
    evaluations: int = 0
    replayed: int = 0
    converged: bool = False
    message: str = ""


def read_evaluations(path: Path) -> list[Evaluation]:
    """The evaluations of a fit folder's file, in order; a half-written last line is dropped."""
    if not path.is_file():
        return []
    out: list[Evaluation] = []
    lines = path.read_text(encoding="utf-8").splitlines()
    for i, line in enumerate(lines):
        try:
            d = json.loads(line)
            out.append(Evaluation(tuple(float(x) for x in d["u"]), {k: float(v) for k, v in d["values"].items()},
                                  float(d["objective"]), {k: float(v) for k, v in d["gradient"].items()},
                                  float(d["wall_s"])))
        except (ValueError, KeyError, TypeError):
            if i == len(lines) - 1:  # killed while writing it
                break
            raise OutputDirError(f"{path}: line {i + 1} is not an evaluation of morphofold fit") from None
    return out


class _Evaluator:
    """The function L-BFGS-B calls: answers from the stored evaluations while they match, then
    from the provider, appending each new evaluation to the file."""

    def __init__(self, provider: GradientProvider, scaling: Scaling, path: Path, stored: list[Evaluation]):
        self.provider, self.scaling, self.path = provider, scaling, path
        self.stored = stored
        self.calls = 0
        self.replayed = 0
        self.by_point: dict[tuple[float, ...], Evaluation] = {}
        self.on_evaluation: Callable[[Evaluation, bool], None] | None = None
        self.last: Evaluation | None = None
        self.initial: dict[str, float] | None = None
        self.u0: tuple[float, ...] = ()

    def __call__(self, u: np.ndarray) -> tuple[float, np.ndarray]:
        point = tuple(float(x) for x in u)
        if self.calls < len(self.stored):
            ev = self.stored[self.calls]
            if ev.u != point:
                raise OutputDirError(
                    f"{self.path}: evaluation {self.calls + 1} was at another point than this fit asks for "
                    "(another scene or [fit] section); start in a new folder or with --overwrite"
                )
            self.replayed += 1
            replayed = True
        else:
            # the starting point runs with the initial values as given (no scaling round-off)
            values = dict(self.initial) if self.initial is not None and point == self.u0 else self.scaling.to_values(u)
            start = time.perf_counter()
            j, grad = self.provider(values)
            missing = [k for k in self.scaling.keys if k not in grad]
            if missing:
                raise ValueError(f"the gradient provider gave no derivative for '{missing[0]}'")
            ev = Evaluation(point, values, float(j), {k: float(grad[k]) for k in self.scaling.keys},
                            time.perf_counter() - start)
            with open(self.path, "a", encoding="utf-8") as f:
                f.write(ev.to_json() + "\n")
                f.flush()
                os.fsync(f.fileno())
            replayed = False
        self.calls += 1
        self.by_point[point] = ev
        self.last = ev
        if self.on_evaluation is not None:
            self.on_evaluation(ev, replayed)
        du = self.scaling.scale * np.array([ev.gradient[k] for k in self.scaling.keys])
        return ev.objective, du


def run_fit(
    settings: FitSettings,
    provider: GradientProvider,
    out_dir: str | os.PathLike[str],
    *,
    initial: Mapping[str, float],
    on_iteration: Callable[[IterationRow], None] | None = None,
    on_evaluation: Callable[[Evaluation, bool], None] | None = None,
) -> FitResult:
    """Minimise the provider's J over the [fit] parameters from ``initial`` (values by key),
    storing every evaluation in ``out_dir`` and replaying those already there (module docstring).
    A KeyboardInterrupt passes through with every finished evaluation on disk."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    scaling = Scaling.of(settings, initial)
    u0 = scaling.to_u(initial)
    path = out / EVALUATIONS_NAME
    stored = read_evaluations(path)
    if path.is_file() and path.read_text(encoding="utf-8") != "".join(ev.to_json() + "\n" for ev in stored):
        # a half-written last line (a kill): cut it off before new lines are appended
        atomic_write_text(path, "".join(ev.to_json() + "\n" for ev in stored))
    evaluator = _Evaluator(provider, scaling, path, stored)
    evaluator.on_evaluation = on_evaluation
    evaluator.initial, evaluator.u0 = {k: float(initial[k]) for k in scaling.keys}, tuple(float(x) for x in u0)
    rows: list[IterationRow] = []

    def row_at(u: np.ndarray, iteration: int) -> IterationRow:
        ev = evaluator.by_point.get(tuple(float(x) for x in u), evaluator.last)
        du = scaling.scale * np.array([ev.gradient[k] for k in scaling.keys])
        row = IterationRow(iteration, evaluator.calls, ev.objective, scaling.projected_gradient(np.asarray(u), du),
                           dict(ev.values), replayed=evaluator.calls <= len(evaluator.stored))
        rows.append(row)
        if on_iteration is not None:
            on_iteration(row)
        return row

    first = [True]

    def fun(u: np.ndarray) -> tuple[float, np.ndarray]:
        j, du = evaluator(u)
        if first[0]:  # iteration 0: the starting point
            first[0] = False
            row_at(u, 0)
        return j, du

    def callback(intermediate_result) -> None:
        row_at(intermediate_result.x, len(rows))

    opt = settings.optimizer
    res = minimize(fun, u0, jac=True, method="L-BFGS-B", bounds=scaling.bounds, callback=callback,
                   options={"maxiter": opt.maxiter, "ftol": opt.ftol, "gtol": opt.gtol, "maxcor": opt.maxcor})
    best = evaluator.by_point.get(tuple(float(x) for x in res.x))
    values = best.values if best is not None else scaling.to_values(res.x)
    objective = best.objective if best is not None else float(res.fun)
    message = res.message if isinstance(res.message, str) else str(res.message)
    return FitResult(values=values, objective=objective if math.isfinite(objective) else float("nan"), rows=rows,
                     evaluations=evaluator.calls, replayed=evaluator.replayed, converged=bool(res.success),
                     message=message)
