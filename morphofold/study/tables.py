"""The outputs of an accuracy study: study.csv, pareto.png (error against wall time), study.md,
study.json, and the cheapest settings for each accuracy target."""

from __future__ import annotations

import csv
import json
import math
from dataclasses import asdict
from pathlib import Path

import numpy as np

from morphofold.study.reference import StudyResult
from morphofold.study.richardson import PLAUSIBLE_ORDER_FACTOR

__all__ = ["TARGETS", "CSV_COLUMNS", "write_csv", "plot_pareto", "knob_efficiency", "cheapest", "markdown",
           "write_outputs"]

#: the three recommendation targets: relative error of the primary quantity (for fold positions:
#: absolute error in units of the disc length)
TARGETS = (("exploration", 0.05), ("figures", 0.01), ("publication-grade", 0.001))

CSV_COLUMNS = (
    "scene", "quantity", "knob", "key", "value", "size", "is_base", "engine", "mpi_ranks", "status", "wall_s",
    "step_wall_s", "steps", "newton_iterations", "halvings", "peak_rss_mib", "num_elements", "num_nodes",
    "primary", "reference", "reference_kind", "error", "knob_error", "message",
)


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
        ea, eb = (
            (a.knob_error, b.knob_error) if math.isfinite(a.knob_error) and math.isfinite(b.knob_error) else (a.error, b.error)
        )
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
