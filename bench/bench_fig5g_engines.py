# ruff: noqa: E501
"""Fig. 5G (demos/wing_disc_ecm.toml: TissueFolding's 48 h mesh, explicit ECM with remodelling,
actin, five pinned grid maps, packing, adhesion, node collapse) on both engines: wall time and
the midline folds at 64 and 72 h (and 84 h), in one table. A bench, not a timed test.

    python bench/bench_fig5g_engines.py --run bespoke fenicsx fenicsx-2 --out-root /tmp/fig5g
    python bench/bench_fig5g_engines.py --table bespoke=/tmp/fig5g/bespoke fenicsx=/tmp/fig5g/fenicsx ...

``--run`` runs each engine to 84 h (``fenicsx-2``: ``mpirun -n 2``) into OUT_ROOT/NAME and then
prints the table; ``--table`` prints it from existing output folders. The folds are those of
``morphofold analyze`` (spec section 3.1: regions of facing apical surfaces that reach the
midline), each with its current x (µm) and relative DV position; "how close" is the largest
difference of the relative positions to the first engine's at the same time, fold by fold.

The figures it gave are in docs/bench_measurements.md.
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "demos" / "wing_disc_ecm.toml"
TIMES_H = (64.0, 72.0, 84.0)


def _scene_for(engine: str, folder: Path) -> Path:
    """The demo with ``engine`` set in its own [solver] table (a second [solver] table would be
    a TOML error; the demo's table names no engine: the schema's default, FEniCSx)."""
    name = "fenicsx" if engine.startswith("fenicsx") else "bespoke"
    text = SCENE.read_text()
    if re.search(r"^\[solver\]", text, flags=re.M):
        text = re.sub(r"^\[solver\]\n", f'[solver]\nengine = "{name}"\n', text, count=1, flags=re.M)
    else:
        text += f'\n[solver]\nengine = "{name}"\n'
    path = folder / f"wing_disc_ecm_{engine}.toml"
    path.write_text(text)
    return path


def run(engine: str, out_root: Path) -> Path:
    out_root.mkdir(parents=True, exist_ok=True)
    out = out_root / engine
    cli = [sys.executable, "-c", "from morphofold.cli.main import app; app()", "run",
           str(_scene_for(engine, out_root)), "--out", str(out), "--overwrite", "-q"]
    from morphofold.mpi_launch import mpirun_command, mpirun_environment

    env = mpirun_environment()
    if engine == "fenicsx-2":
        cli = [*mpirun_command(2), *cli]
    subprocess.run(cli, check=True, env=env)
    return out


def folds(out: Path) -> dict[float, list[tuple[float, float]]]:
    """{time h: [(x µm, relative position), ...]} of the midline folds at TIMES_H reached."""
    from morphofold.analysis.run import analyze_run, open_run

    reached = [t for t in TIMES_H if t <= float(open_run(out).times_h[-1]) + 1e-9]
    analysis = analyze_run(out, times_h=reached)
    return {t.time_h: [(f.x_um, f.relative_position) for f in t.folds] for t in analysis.times}


def table(runs: dict[str, Path]) -> str:
    rows = []
    first = None
    for name, out in runs.items():
        doc = json.loads((out / "summary.json").read_text())
        totals = doc["totals"]
        found = folds(out)
        first = first or found
        cells = []
        for t in TIMES_H:
            if t not in found:
                cells.append("not reached")
                continue
            rel = [r for _, r in found[t]]
            text = f"{len(rel)}: " + ", ".join(f"{r:.3f}" for r in rel)
            ref = first.get(t, [])
            if found is not first and len(ref) == len(rel):
                dx = max((abs(a[0] - b[0]) for a, b in zip(found[t], ref)), default=0.0)
                text += f" (max Δx {dx:.2g} µm)"
            cells.append(text)
        last = doc["steps"][-1]["time_s"] / 3600 if doc["steps"] else float("nan")
        rows.append(f"| {name} | {doc['status']} ({last:g} h) | {totals.get('wall_s', float('nan')):.0f} | "
                    f"{totals.get('newton_iterations', '')} | " + " | ".join(cells) + " |")
    head = ("| engine | status (reached) | wall s | Newton iterations | folds at 64 h (relative DV positions) "
            "| at 72 h | at 84 h |\n|---|---|---|---|---|---|---|")
    return head + "\n" + "\n".join(rows)


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--run", nargs="*", default=[], choices=["bespoke", "fenicsx", "fenicsx-2"])
    p.add_argument("--out-root", type=Path, default=Path("outputs/bench_fig5g"))
    p.add_argument("--table", nargs="*", default=[], metavar="NAME=DIR", help="existing output folders")
    args = p.parse_args(argv)
    runs = {name: run(name, args.out_root) for name in args.run}
    runs.update({k: Path(v) for k, v in (item.split("=", 1) for item in args.table)})
    print(table(runs))


if __name__ == "__main__":
    main()
