"""What accuracy costs in time: one scene run over a ladder of settings (``morphofold study accuracy``).

A *ladder* (TOML, bench/accuracy/*.toml) names a scene, a quantity of interest
(``morphofold.study.quantities``), overrides applied to every run (``[set]``), and knobs::

    scene = "../../demos/uniform_disc.toml"     # relative to the ladder file
    quantity = "disc_area"
    [set]
    "time.end_h" = 2.0
    [[knob]]
    name = "mesh side"                 # the label of the plot's markers
    key = "mesh.target_side_um"        # a dotted scene key; list items by index (mesh.layers.1.rows)
    values = [8.0, 5.6, 4.0]           # coarse to fine; the base scene's value is the last one
    size = "value"                     # the size h of the convergence order: "value", "inverse"
                                       # (rows: h ~ 1/rows) or "none" (a choice: engine, solver, ranks)
    expected_order = 2                 # used for a Richardson limit from two runs only
    set = { "solver.engine" = "fenicsx" }   # optional extra overrides for this knob's runs

Special key: ``mpi_ranks`` (mpirun -n k, FEniCSx engine). The quadrature is a scene key
(``solver.quadrature_degree``, ``solver.volumetric_integration``; FEniCSx engine only).

Each knob is varied alone from the base scene (the others at the base). Every run is measured:
wall time (s; building the mesh and the model included), Newton iterations, step halvings, peak
memory (MiB, the run's own process: every run is a fresh process unless ``in_process``), the
quantity. The reference is the analytic value where one exists; otherwise each refinement knob's
ladder gives a Richardson estimate of its limit (order fitted to its three finest runs, else its
``expected_order``), and the reference is the base value plus the sum of the knobs' corrections
(errors of independent discretisation parameters add to leading order). Errors against that
reference therefore include the base's error in the other knobs: a knob's curve flattens where
another knob's error dominates, which is what a user choosing settings needs to see.

Outputs in the study folder: ``study.csv`` (one row per run), ``pareto.png`` (error against wall
time, log-log, one marker per knob), ``study.md`` (the runs, the observed orders, the cost of
each knob, the cheapest settings for 5 %, 1 % and 0.1 %), ``study.json``.
"""

from __future__ import annotations

import copy
import csv
import json
import math
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from morphofold.mpi_launch import mpirun_command, mpirun_environment

__all__ = [
    "Knob", "Ladder", "RunRecord", "StudyResult", "load_ladder", "default_ladder", "run_study",
    "apply_overrides", "richardson_limit", "solved_order", "fitted_order", "TARGETS", "regenerate_docs",
]

#: the three recommendation targets: relative error of the primary quantity (for fold positions:
#: absolute error in units of the disc length)
TARGETS = (("exploration", 0.05), ("figures", 0.01), ("publication-grade", 0.001))

CSV_COLUMNS = (
    "scene", "quantity", "knob", "key", "value", "size", "is_base", "engine", "mpi_ranks", "status", "wall_s",
    "step_wall_s", "steps", "newton_iterations", "halvings", "peak_rss_mib", "num_elements", "num_nodes",
    "primary", "reference", "reference_kind", "error", "knob_error", "message",
)


# ---------------------------------------------------------------------------------------------
# Ladders


@dataclass(frozen=True)
class Knob:
    name: str
    key: str
    values: tuple[Any, ...]
    size: str = "value"  # "value" | "inverse" | "none"
    expected_order: float = 1.0
    set: dict = field(default_factory=dict)

    @property
    def refines(self) -> bool:
        return self.size != "none"

    def h(self, value) -> float:
        """The size parameter of a value (the x of the convergence order)."""
        return float(value) if self.size == "value" else 1.0 / float(value)


@dataclass(frozen=True)
class Ladder:
    scene: Path
    quantity: str
    knobs: tuple[Knob, ...]
    set: dict = field(default_factory=dict)
    source: str = "<ladder>"


class LadderError(ValueError):
    """A ladder file that cannot be used (one line, naming the file and the key)."""


def _check_knob(raw: Any, where: str) -> Knob:
    if not isinstance(raw, dict):
        raise LadderError(f"{where}: a knob is a table")
    unknown = set(raw) - {"name", "key", "values", "size", "expected_order", "set"}
    if unknown:
        raise LadderError(f"{where}: unknown key {sorted(unknown)[0]!r}")
    for k in ("name", "key", "values"):
        if k not in raw:
            raise LadderError(f"{where}: missing key {k!r}")
    values = raw["values"]
    if not isinstance(values, list) or not values:
        raise LadderError(f"{where}.values: a non-empty list")
    size = raw.get("size", "value")
    if size not in ("value", "inverse", "none"):
        raise LadderError(f"{where}.size: one of 'value', 'inverse', 'none' (got {size!r})")
    if size != "none" and not all(isinstance(v, (int, float)) and v > 0 for v in values):
        raise LadderError(f"{where}.values: positive numbers for a refinement knob (size {size!r})")
    return Knob(name=str(raw["name"]), key=str(raw["key"]), values=tuple(values), size=size,
                expected_order=float(raw.get("expected_order", 1.0)), set=dict(raw.get("set", {})))


def load_ladder(path: str | os.PathLike[str], scene: str | os.PathLike[str] | None = None) -> Ladder:
    """Read a ladder file; ``scene`` (the CLI's SCENE) overrides its ``scene`` key."""
    from morphofold.config.toml_io import read_toml_file

    path = Path(path)
    raw = read_toml_file(path, what="ladder file", error=_ladder_error_type())
    from morphofold.study.quantities import QUANTITIES

    unknown = set(raw) - {"scene", "quantity", "set", "knob"}
    if unknown:
        raise LadderError(f"{path}: unknown key {sorted(unknown)[0]!r}")
    if scene is None and "scene" not in raw:
        raise LadderError(f"{path}: missing key 'scene' (or pass SCENE)")
    scene_path = Path(scene) if scene is not None else (path.parent / raw["scene"])
    quantity = raw.get("quantity", "displacement_rms")
    if quantity not in QUANTITIES:
        raise LadderError(f"{path}: quantity: one of {', '.join(QUANTITIES)} (got {quantity!r})")
    knobs = tuple(_check_knob(k, f"{path}: knob[{i}]") for i, k in enumerate(raw.get("knob", [])))
    if not knobs:
        raise LadderError(f"{path}: no [[knob]]")
    return Ladder(scene=scene_path, quantity=quantity, knobs=knobs, set=dict(raw.get("set", {})), source=str(path))


def _ladder_error_type():
    from morphofold.config.errors import ScenarioError

    return ScenarioError


def default_ladder(scene: str | os.PathLike[str]) -> Ladder:
    """The ladder of a scene given without --ladder: the displacement RMS over the time step
    (the scene's, /2, /4), the Newton tolerance (1e-4 .. 1e-8 µm) and the engine, contact off."""
    from morphofold.config.toml_io import read_toml_file

    raw = read_toml_file(scene, what="scenario file")
    t = raw.get("time", {})
    step = float(t["step_s"]) if "step_s" in t else 3600.0 * float(t.get("step_h", 0.25))
    knobs = [
        Knob("time step", "time.step_s", (step, step / 2, step / 4), "value", 1.0),
        Knob("Newton tolerance", "solver.update_tolerance_um", (1e-4, 1e-6, 1e-8), "value", 1.0),
        Knob("engine", "solver.engine", ("bespoke", "fenicsx"), "none"),
    ]
    return Ladder(scene=Path(scene), quantity="displacement_rms", knobs=tuple(knobs),
                  set={"contact.packing": False, "contact.adhesion": False, "contact.collapse": False},
                  source="<default ladder>")


def apply_overrides(scene: dict, overrides: dict, source: str = "ladder") -> dict:
    """A copy of the scene dict with dotted keys set (``mesh.layers.1.rows``; a ``*_s`` key
    replaces its ``*_h`` sibling and the other way round: the sweeps' rules,
    ``morphofold.sweep.spec.assign_dotted``). The special key mpi_ranks is left out."""
    from morphofold.sweep.spec import assign_dotted

    out = copy.deepcopy(scene)
    for dotted, value in overrides.items():
        if dotted != "mpi_ranks":
            assign_dotted(out, dotted, value, source)
    return out


# ---------------------------------------------------------------------------------------------
# One run


@dataclass
class RunRecord:
    knob: str
    key: str
    value: Any
    is_base: bool = False
    engine: str = "fenicsx"
    mpi_ranks: int = 1
    status: str = "ok"
    wall_s: float = math.nan
    step_wall_s: float = math.nan
    steps: int = 0
    newton_iterations: int = 0
    halvings: int = 0
    peak_rss_mib: float = math.nan
    num_elements: int = 0
    num_nodes: int = 0
    quantity: dict = field(default_factory=dict)
    message: str = ""
    # filled by the analysis
    error: float = math.nan
    reference: float = math.nan
    knob_error: float = math.nan  # against this knob's own Richardson limit (its share of the error)


def _peak_rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # Linux: KiB


def run_one(scene_dict: dict, overrides: dict, quantity: str, *, source: str, base_dir: str) -> dict:
    """Run the scene with the overrides in this process; the measured numbers as a dict."""

    from morphofold.config.loader import scenario_from_dict
    from morphofold.simulation.simulation import Simulation
    from morphofold.simulation.stepper import StepFailedError
    from morphofold.study.quantities import QUANTITIES

    t0 = time.perf_counter()
    scenario = scenario_from_dict(apply_overrides(scene_dict, overrides), source, base_dir=base_dir)
    sim = Simulation(scenario, source=source)
    out: dict[str, Any] = {"engine": scenario.solver.engine, "num_elements": int(sim.mesh.num_elements),
                           "num_nodes": int(sim.mesh.num_nodes), "status": "ok", "message": ""}
    t_steps = time.perf_counter()
    try:
        sim.run()
    except StepFailedError as exc:
        out.update(status="failed", message=" ".join(str(exc).split()))
    t1 = time.perf_counter()
    reports = sim.reports
    out.update(
        wall_s=t1 - t0, step_wall_s=t1 - t_steps, steps=len(reports),
        newton_iterations=int(sum(r.newton_iterations for r in reports)),
        halvings=int(sum(r.halvings for r in reports)), peak_rss_mib=_peak_rss_mib(),
        quantity=QUANTITIES[quantity](scenario, sim.mesh, sim.positions_um) if out["status"] == "ok" else {},
    )
    return out


def run_isolated(scene_dict: dict, overrides: dict, quantity: str, *, source: str, base_dir: str,
                 timeout_s: float | None = None) -> dict:
    """``run_one`` in a fresh Python process (its own peak memory; mpirun -n k for mpi_ranks)."""
    ranks = int(overrides.get("mpi_ranks", 1))
    with tempfile.TemporaryDirectory(prefix="morphofold-study-") as tmp:
        job = Path(tmp) / "job.json"
        result = Path(tmp) / "result.json"
        job.write_text(json.dumps({"scene": scene_dict, "overrides": overrides, "quantity": quantity,
                                   "source": source, "base_dir": base_dir}), encoding="utf-8")
        cmd = [sys.executable, "-m", "morphofold.study.accuracy", "--run-one", str(job), "--result", str(result)]
        if ranks > 1:
            try:
                cmd = [*mpirun_command(ranks), *cmd]
            except RuntimeError as exc:
                raise LadderError(f"mpi_ranks: {exc}") from None
        env = mpirun_environment()
        proc = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=timeout_s)
        if proc.returncode != 0 or not result.is_file():
            tail = " ".join((proc.stderr or proc.stdout).strip().splitlines()[-3:])
            return {"status": "error", "message": f"exit {proc.returncode}: {tail}"[:400]}
        return json.loads(result.read_text(encoding="utf-8"))


def _run_one_main(job_path: str, result_path: str) -> None:
    """Entry of the subprocess: rank 0 writes the result (every rank runs the replicated loop)."""
    job = json.loads(Path(job_path).read_text(encoding="utf-8"))
    out = run_one(job["scene"], job["overrides"], job["quantity"], source=job["source"], base_dir=job["base_dir"])
    rank = int(os.environ.get("OMPI_COMM_WORLD_RANK", os.environ.get("PMI_RANK", "0")))
    if rank == 0:
        if out["engine"] == "fenicsx":
            from mpi4py import MPI

            # peak memory of the whole job: the sum over ranks
            out["peak_rss_mib"] = float(MPI.COMM_WORLD.allreduce(out["peak_rss_mib"]))
        Path(result_path).write_text(json.dumps(out), encoding="utf-8")
    elif out["engine"] == "fenicsx":
        from mpi4py import MPI

        MPI.COMM_WORLD.allreduce(out["peak_rss_mib"])


# ---------------------------------------------------------------------------------------------
# References, errors, orders


#: A Richardson order solved from three runs is trusted within this factor of the knob's expected
#: order; outside it the runs are not yet in the asymptotic range (or the quantity jumps between
#: meshes, as a fold depth does when the fold's elements change), and the expected order is used.
PLAUSIBLE_ORDER_FACTOR = 2.0


def solved_order(h: np.ndarray, q: np.ndarray) -> float:
    """The order p of q(h) = q_inf + C h^p through the three finest runs (h decreasing):
    (q1 - q2)/(q2 - q3) = (h1^p - h2^p)/(h2^p - h3^p), searched in [0.05, 8]; NaN with fewer than
    three runs, when they are not monotone, or when no p in the range fits."""
    h, q = np.asarray(h, float), np.asarray(q, float)
    if h.size < 3:
        return math.nan
    (h1, h2, h3), (q1, q2, q3) = h[-3:], q[-3:]
    ratio = (q1 - q2) / (q2 - q3) if q2 != q3 else math.inf
    if not (ratio > 0 and math.isfinite(ratio)):
        return math.nan

    def f(pp):
        return (h1**pp - h2**pp) / (h2**pp - h3**pp) - ratio

    from scipy.optimize import brentq

    lo, hi = 0.05, 8.0
    if f(lo) * f(hi) >= 0:
        return math.nan
    return float(brentq(f, lo, hi, xtol=1e-12))


def richardson_limit(h: np.ndarray, q: np.ndarray, expected_order: float) -> tuple[float, float]:
    """(limit, order) of q(h) = q_inf + C h^p from the runs (h decreasing), extrapolated from the
    two finest with the order :func:`solved_order` gives when it lies within
    :data:`PLAUSIBLE_ORDER_FACTOR` of ``expected_order``, else with ``expected_order`` (two runs;
    runs not monotone; an order such as 5.8 for linear prisms, whose error is O(h^2), would
    shrink the error bar to nothing); one run: itself, NaN."""
    h, q = np.asarray(h, float), np.asarray(q, float)
    if h.size == 1:
        return float(q[-1]), math.nan
    p = solved_order(h, q)
    if not (expected_order / PLAUSIBLE_ORDER_FACTOR <= p <= expected_order * PLAUSIBLE_ORDER_FACTOR):
        p = expected_order
    h2, h3 = h[-2], h[-1]
    q2, q3 = q[-2], q[-1]
    limit = q3 - (q2 - q3) * h3**p / (h2**p - h3**p)
    return float(limit), float(p)


def fitted_order(h, err) -> float:
    """Least-squares slope of log|err| against log h (NaN with fewer than two usable points)."""
    h, err = np.asarray(h, float), np.abs(np.asarray(err, float))
    ok = np.isfinite(err) & (err > 0)
    if ok.sum() < 2:
        return math.nan
    return float(np.polyfit(np.log(h[ok]), np.log(err[ok]), 1)[0])


def _primary_error(kind: str, q: dict, ref: dict, primary: str) -> float:
    if not q:
        return math.nan
    if kind == "relative":
        return abs(q[primary] / ref[primary] - 1.0) if ref[primary] != 0 else abs(q[primary])
    keys = [k for k in ref if k != "folds"]
    if q.get("folds") != ref.get("folds") or set(q) != set(ref):
        return math.nan
    return max((abs(q[k] - ref[k]) for k in keys), default=0.0)


@dataclass
class StudyResult:
    ladder: Ladder
    records: list[RunRecord]
    reference: dict  # name -> value
    reference_kind: str  # "analytic" | "richardson"
    orders: dict  # knob name -> {"observed": p from the errors, "richardson": p used, "solved": p the runs give}
    out_dir: Path | None = None

    @property
    def primary(self) -> str:
        for r in self.records:
            if r.quantity:
                return next(iter(r.quantity))
        return ""


def _analyse(ladder: Ladder, records: list[RunRecord], scenario) -> tuple[dict, str, dict]:
    from morphofold.study.quantities import ANALYTIC, ERROR_KIND

    base = next((r for r in records if r.is_base and r.quantity), None)
    if base is None:
        raise RuntimeError("the base run failed; no reference")
    primary = next(iter(base.quantity))
    kind = ERROR_KIND[ladder.quantity]
    orders: dict[str, dict] = {}
    knob_limits: dict[str, float] = {}
    if ladder.quantity in ANALYTIC:
        reference = dict(base.quantity)
        reference[primary] = ANALYTIC[ladder.quantity](scenario)
        ref_kind = "analytic"
    else:
        reference = dict(base.quantity)
        ref_kind = "richardson"
        for knob in ladder.knobs:
            runs = [r for r in records if r.knob == knob.name and r.quantity]
            if not knob.refines or len(runs) < 2:
                continue
            if any(set(r.quantity) != set(base.quantity) for r in runs):
                continue  # fold counts differ along the ladder: no limit from it
            hs = np.array([knob.h(r.value) for r in runs])
            order = np.argsort(-hs)
            for name in base.quantity:
                if name == "folds":
                    continue
                qs = np.array([r.quantity[name] for r in runs])[order]
                limit, p = richardson_limit(hs[order], qs, knob.expected_order)
                reference[name] += limit - base.quantity[name]
                if name == primary:
                    orders.setdefault(knob.name, {}).update(richardson=p, solved=solved_order(hs[order], qs))
                    knob_limits[knob.name] = limit
    for r in records:
        r.error = _primary_error(kind, r.quantity, reference, primary)
        r.reference = reference[primary]
        if r.knob in knob_limits and r.quantity:
            own = {**reference, primary: knob_limits[r.knob]}
            r.knob_error = _primary_error("relative" if kind == "relative" else "max_abs",
                                          {primary: r.quantity[primary]}, {primary: own[primary]}, primary)
    for knob in ladder.knobs:
        runs = [r for r in records if r.knob == knob.name and r.quantity]
        if knob.refines and len(runs) >= 2:
            own = [r.knob_error if math.isfinite(r.knob_error) else r.error for r in runs]
            orders.setdefault(knob.name, {})["observed"] = fitted_order([knob.h(r.value) for r in runs], own)
    return reference, ref_kind, orders


# ---------------------------------------------------------------------------------------------
# The study


def _runs_of(ladder: Ladder, quick: bool) -> list[tuple[Knob, Any, dict]]:
    runs = []
    for knob in ladder.knobs:
        values = knob.values
        if quick and knob.refines and len(values) > 3:
            values = values[-3:]
        for v in values:
            runs.append((knob, v, {**ladder.set, **knob.set, knob.key: v}))
    return runs


def _key(overrides: dict) -> str:
    return json.dumps(overrides, sort_keys=True, default=str)


def run_study(ladder: Ladder, out_dir: str | os.PathLike[str] | None = None, *, quick: bool = False,
              in_process: bool = False, progress=None, data_dir: str | None = None) -> StudyResult:
    """Run every rung of the ladder (a run shared by several knobs, such as the base, once) and
    write the outputs into ``out_dir`` (study.csv, pareto.png, study.md, study.json)."""
    from morphofold.config.loader import dump_scenario_toml, scenario_from_dict
    from morphofold.config.toml_io import read_toml_file

    scene_dict = read_toml_file(ladder.scene, what="scenario file")
    if data_dir is not None:
        scene_dict.setdefault("scenario", {})["data_dir"] = str(data_dir)
    base_dir = str(Path(ladder.scene).resolve().parent)
    source = str(ladder.scene)
    base_scene = scenario_from_dict(apply_overrides(scene_dict, ladder.set), source, base_dir=base_dir)
    # the base run is the rung of each knob whose value is the scene's own (after [set])
    cache: dict[str, dict] = {}
    records: list[RunRecord] = []
    plan = _runs_of(ladder, quick)

    def canonical(overrides: dict) -> str:
        """The resolved scenario (defaults filled in) and the special keys: equal runs, equal keys."""
        resolved = scenario_from_dict(apply_overrides(scene_dict, overrides), source, base_dir=base_dir,
                                      check_files=False)
        return _key({"scene": dump_scenario_toml(resolved),
                     "special": {"mpi_ranks": overrides.get("mpi_ranks")}})

    def measured(overrides: dict) -> dict:
        k = canonical(overrides)
        if k not in cache:
            if in_process and int(overrides.get("mpi_ranks", 1)) == 1:
                try:
                    cache[k] = run_one(scene_dict, overrides, ladder.quantity, source=source, base_dir=base_dir)
                except Exception as exc:  # a run that cannot be built is a row, not the end of the study
                    if isinstance(exc, LadderError):
                        raise
                    cache[k] = {"status": "error", "message": f"{type(exc).__name__}: {exc}"[:400]}
            else:
                cache[k] = run_isolated(scene_dict, overrides, ladder.quantity, source=source, base_dir=base_dir)
        return cache[k]

    base_canonical = canonical(dict(ladder.set))
    for i, (knob, value, overrides) in enumerate(plan):
        if progress is not None:
            progress(f"[{i + 1}/{len(plan)}] {knob.name} = {value}")
        m = measured(overrides)
        rec = RunRecord(knob=knob.name, key=knob.key, value=value, is_base=canonical(overrides) == base_canonical,
                        mpi_ranks=int(overrides.get("mpi_ranks", 1)))
        for f in ("engine", "status", "wall_s", "step_wall_s", "steps", "newton_iterations", "halvings",
                  "peak_rss_mib", "num_elements", "num_nodes", "quantity", "message"):
            if f in m:
                setattr(rec, f, m[f])
        records.append(rec)
        if progress is not None:
            progress(f"    {rec.status} wall {rec.wall_s:.1f} s, {rec.newton_iterations} Newton, "
                     f"{rec.quantity}")
    if not any(r.is_base for r in records):
        m = measured(dict(ladder.set))
        rec = RunRecord(knob="base", key="", value="", is_base=True)
        for f, v in m.items():
            if hasattr(rec, f):
                setattr(rec, f, v)
        records.append(rec)
    reference, ref_kind, orders = _analyse(ladder, records, base_scene)
    result = StudyResult(ladder, records, reference, ref_kind, orders)
    if out_dir is not None:
        result.out_dir = Path(out_dir)
        write_outputs(result, Path(out_dir))
    return result


# ---------------------------------------------------------------------------------------------
# Outputs


def _fmt(v, digits=3) -> str:
    if isinstance(v, float):
        if not math.isfinite(v):
            return "-"
        return f"{v:.{digits}g}"
    return str(v)


def write_csv(result: StudyResult, path: Path) -> None:
    primary = result.primary
    names = list(result.reference)
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow([*CSV_COLUMNS, *(f"q_{n}" for n in names)])
        for r in result.records:
            knob = next((k for k in result.ladder.knobs if k.name == r.knob), None)
            w.writerow([
                result.ladder.scene.stem, result.ladder.quantity, r.knob, r.key, r.value,
                "" if knob is None or not knob.refines else knob.h(r.value), int(r.is_base), r.engine, r.mpi_ranks,
                r.status, _num(r.wall_s), _num(r.step_wall_s), r.steps, r.newton_iterations, r.halvings,
                _num(r.peak_rss_mib), r.num_elements, r.num_nodes, primary, _num(r.reference), result.reference_kind,
                _num(r.error), _num(r.knob_error), r.message, *(_num(r.quantity.get(n, math.nan)) for n in names),
            ])


def _num(v) -> str:
    return "" if v is None or (isinstance(v, float) and not math.isfinite(v)) else repr(float(v))


MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*", "<", ">")


def plot_pareto(result: StudyResult, path: Path) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.0, 5.0))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    floor = 1e-16
    for i, knob in enumerate(result.ladder.knobs):
        runs = [r for r in result.records if r.knob == knob.name and math.isfinite(r.error) and math.isfinite(r.wall_s)]
        if not runs:
            continue
        t = np.array([r.wall_s for r in runs])
        # against a Richardson reference each knob's curve is its own error (against its own
        # limit): the share of the error that knob controls, and what refining it buys
        own = all(math.isfinite(r.knob_error) for r in runs)
        e = np.maximum(np.array([r.knob_error if own else r.error for r in runs]), floor)
        ax.plot(t, e, marker=MARKERS[i % len(MARKERS)], linestyle="-" if knob.refines else "none",
                label=f"{knob.name} ({knob.key})", markersize=7, alpha=0.85)
        for r, ti, ei in zip(runs, t, e):
            ax.annotate(_fmt(r.value, 2), (ti, ei), textcoords="offset points", xytext=(4, 3), fontsize=7)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("wall time per run (s)")
    what = "absolute" if result.ladder.quantity == "fold_positions" else "relative"
    against = ("analytic value" if result.reference_kind == "analytic"
               else "the knob's Richardson limit (choices: the combined limit)")
    ax.set_ylabel(f"{what} error of {result.primary}\nagainst {against}", fontsize=8)
    ax.set_title(f"{result.ladder.scene.stem}: accuracy against wall time", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def knob_efficiency(result: StudyResult) -> list[dict]:
    """Per refinement knob: error (the knob's own, against its Richardson limit, where there is
    one) and time at its coarsest and finest rung, and the slope -d log(error) / d log(time)
    (accuracy bought per second: larger is better)."""
    rows = []
    for knob in result.ladder.knobs:
        runs = [r for r in result.records if r.knob == knob.name and math.isfinite(r.error) and math.isfinite(r.wall_s)]
        if len(runs) < 2:
            continue
        a, b = runs[0], runs[-1]
        ea, eb = (a.knob_error, b.knob_error) if math.isfinite(a.knob_error) and math.isfinite(b.knob_error) else (a.error, b.error)
        slope = math.nan
        if ea > 0 and eb > 0 and b.wall_s != a.wall_s:
            slope = -math.log(eb / ea) / math.log(b.wall_s / a.wall_s)
        rows.append({"knob": knob.name, "from": a.value, "to": b.value, "error_from": ea, "error_to": eb,
                     "wall_from_s": a.wall_s, "wall_to_s": b.wall_s, "slope": slope})
    return rows


def cheapest(result: StudyResult) -> list[dict]:
    """For each target, the cheapest run whose error is below it (or none)."""
    out = []
    ok = [r for r in result.records if math.isfinite(r.error) and math.isfinite(r.wall_s)]
    for label, target in TARGETS:
        good = [r for r in ok if r.error <= target]
        best = min(good, key=lambda r: r.wall_s) if good else None
        out.append({"target": label, "error_below": target, "run": best})
    return out


def _shown_path(path: str) -> str:
    """A ladder inside this repository as a path from its root (the tables go into docs/, where
    a path of one machine means nothing); others as given."""
    root = Path(__file__).resolve().parents[2]
    try:
        return Path(path).resolve().relative_to(root).as_posix()
    except (ValueError, OSError):
        return path


def markdown(result: StudyResult) -> str:
    lines = [f"### {result.ladder.scene.stem} ({result.ladder.quantity})", ""]
    ref = ", ".join(f"{k} = {_fmt(v, 6)}" for k, v in result.reference.items())
    lines += [f"Reference ({result.reference_kind}): {ref}. Ladder: `{_shown_path(result.ladder.source)}`.", ""]
    lines += ["| knob | value | engine | ranks | status | wall s | Newton | halvings | peak MiB | elements | "
              f"{result.primary} | error | knob's own error |", "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in result.records:
        lines.append(f"| {r.knob}{' (base)' if r.is_base else ''} | {r.value} | {r.engine} | {r.mpi_ranks} | {r.status} | "
                     f"{_fmt(r.wall_s)} | {r.newton_iterations} | {r.halvings} | {_fmt(r.peak_rss_mib, 4)} | "
                     f"{r.num_elements} | {_fmt(r.quantity.get(result.primary, math.nan), 6)} | {_fmt(r.error)} | "
                     f"{_fmt(r.knob_error)} |")
    lines += ["", "| knob | observed order (its errors) | Richardson order (runs) | its error coarse → fine | "
              "wall s coarse → fine | accuracy per time, -dlog e/dlog t |", "|---|---|---|---|---|---|"]
    eff = {e["knob"]: e for e in knob_efficiency(result)}
    for knob in result.ladder.knobs:
        if not knob.refines or knob.name not in eff:
            continue
        o, e = result.orders.get(knob.name, {}), eff[knob.name]
        used, solved = o.get("richardson", math.nan), o.get("solved", math.nan)
        richardson = _fmt(used)
        if math.isfinite(used) and math.isfinite(solved) and abs(solved - used) > 1e-9:
            richardson += (f" (solved {_fmt(solved)}: outside {_fmt(knob.expected_order / PLAUSIBLE_ORDER_FACTOR)}-"
                           f"{_fmt(knob.expected_order * PLAUSIBLE_ORDER_FACTOR)}, the expected order used)")
        lines.append(f"| {knob.name} | {_fmt(o.get('observed', math.nan))} | {richardson} | "
                     f"{_fmt(e['error_from'])} → {_fmt(e['error_to'])} | {_fmt(e['wall_from_s'])} → "
                     f"{_fmt(e['wall_to_s'])} | {_fmt(e['slope'], 2)} |")
    lines += ["", "| target (error ≤) | cheapest run measured | error | wall s |", "|---|---|---|---|"]
    for c in cheapest(result):
        r = c["run"]
        what = "none of the ladder" if r is None else f"{r.knob} = {r.value}"
        lines.append(f"| {c['target']} ({c['error_below']:g}) | {what} | {'-' if r is None else _fmt(r.error)} | "
                     f"{'-' if r is None else _fmt(r.wall_s)} |")
    failed = [r for r in result.records if r.status != "ok"]
    if failed:
        lines += ["", "Runs that did not finish: " + "; ".join(f"{r.knob} = {r.value}: {r.message}" for r in failed)]
    return "\n".join(lines) + "\n"


def write_outputs(result: StudyResult, out_dir: Path) -> None:
    out_dir.mkdir(parents=True, exist_ok=True)
    write_csv(result, out_dir / "study.csv")
    plot_pareto(result, out_dir / "pareto.png")
    (out_dir / "study.md").write_text(markdown(result), encoding="utf-8")
    (out_dir / "study.json").write_text(json.dumps({
        "scene": str(result.ladder.scene), "ladder": result.ladder.source, "quantity": result.ladder.quantity,
        "reference": result.reference, "reference_kind": result.reference_kind, "orders": result.orders,
        "records": [asdict(r) for r in result.records],
    }, indent=1, default=str), encoding="utf-8")


def reanalyse(study_dir: str | os.PathLike[str], *, ladder_path: str | os.PathLike[str] | None = None) -> StudyResult:
    """Recompute references, errors and orders from a study's ``study.json`` (the measured runs)
    with the current analysis, and rewrite its outputs: no run is repeated."""
    from morphofold.config.loader import scenario_from_dict
    from morphofold.config.toml_io import read_toml_file

    study_dir = Path(study_dir)
    doc = json.loads((study_dir / "study.json").read_text(encoding="utf-8"))
    ladder = load_ladder(ladder_path or doc["ladder"])
    records = [RunRecord(**{k: v for k, v in r.items() if k in RunRecord.__dataclass_fields__}) for r in doc["records"]]
    scene_dict = read_toml_file(ladder.scene, what="scenario file")
    base = scenario_from_dict(apply_overrides(scene_dict, ladder.set), str(ladder.scene),
                              base_dir=str(Path(ladder.scene).resolve().parent), check_files=False)
    reference, ref_kind, orders = _analyse(ladder, records, base)
    result = StudyResult(ladder, records, reference, ref_kind, orders, out_dir=study_dir)
    write_outputs(result, study_dir)
    return result


# ---------------------------------------------------------------------------------------------
# docs/accuracy.md


DOCS_BEGIN = "<!-- BEGIN measured (python -m morphofold.study.accuracy --regenerate-docs) -->"
DOCS_END = "<!-- END measured -->"


def regenerate_docs(results_dir: str | os.PathLike[str], docs_path: str | os.PathLike[str],
                    images_dir: str | os.PathLike[str] | None = None) -> Path:
    """Replace the measured part of docs/accuracy.md with the study.md of every study under
    ``results_dir`` (bench/results/accuracy/*), copying their pareto.png into ``images_dir``."""
    results_dir, docs_path = Path(results_dir), Path(docs_path)
    if not sorted(results_dir.glob("*/study.json")):
        raise LadderError(f"{results_dir}: no study (*/study.json) to put into {docs_path}; run "
                          "python bench/accuracy/run_all.py first (bench/results/ is not in git)")
    images = Path(images_dir) if images_dir is not None else docs_path.parent / "images" / "accuracy"
    images.mkdir(parents=True, exist_ok=True)
    parts = [DOCS_BEGIN, ""]
    for doc in sorted(results_dir.glob("*/study.json")):
        reanalyse(doc.parent)  # the tables from the measured runs with the current analysis
    for study in sorted(results_dir.glob("*/study.md")):
        name = study.parent.name
        parts.append(study.read_text(encoding="utf-8").strip())
        png = study.parent / "pareto.png"
        if png.is_file():
            shutil.copyfile(png, images / f"{name}.png")
            rel = os.path.relpath(images / f"{name}.png", docs_path.parent)
            parts += ["", f"![{name}: error against wall time]({rel})"]
        parts.append("")
    parts.append(DOCS_END)
    text = docs_path.read_text(encoding="utf-8") if docs_path.is_file() else f"# Accuracy\n\n{DOCS_BEGIN}\n{DOCS_END}\n"
    if DOCS_BEGIN in text and DOCS_END in text:
        head, rest = text.split(DOCS_BEGIN, 1)
        tail = rest.split(DOCS_END, 1)[1]
        text = head + "\n".join(parts) + tail
    else:
        text = text.rstrip() + "\n\n" + "\n".join(parts) + "\n"
    docs_path.write_text(text, encoding="utf-8")
    return docs_path


def main(argv: list[str] | None = None) -> None:
    import argparse

    ap = argparse.ArgumentParser(prog="python -m morphofold.study.accuracy", description=__doc__.split("\n")[0])
    ap.add_argument("--run-one", help=argparse.SUPPRESS)
    ap.add_argument("--result", help=argparse.SUPPRESS)
    ap.add_argument("--regenerate-docs", action="store_true",
                    help="rewrite the measured part of docs/accuracy.md from bench/results/accuracy/*/")
    ap.add_argument("--results", default="bench/results/accuracy", help="study folders (for --regenerate-docs)")
    ap.add_argument("--docs", default="docs/accuracy.md")
    a = ap.parse_args(argv)
    if a.run_one:
        _run_one_main(a.run_one, a.result)
        return
    if a.regenerate_docs:
        try:
            print(regenerate_docs(a.results, a.docs))
        except LadderError as exc:
            print(f"error: {exc}", file=sys.stderr)
            raise SystemExit(2) from None
        return
    ap.print_help()


if __name__ == "__main__":
    main()
