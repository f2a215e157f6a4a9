# ruff: noqa: E501
"""Fig. 5G (demos/wing_disc_ecm.toml, FEniCSx engine, serial) with the IPC barrier against the
packing run (the same demo with [contact.barrier] removed), one after the other: wall and CPU
time (user + sys of the child), Newton iterations, halvings, the frames that self-intersect and
the midline folds at 64, 72 and 84 h. A bench, not a timed test (issue 21's target: the barrier
run at most 1.5x the packing run's wall time).

    python bench/bench_barrier_vs_packing.py --out-root /tmp/barrier_vs_packing
    python bench/bench_barrier_vs_packing.py --out-root /tmp/barrier_vs_packing --table   # from existing runs

``--side-by-side`` starts both runs at once instead of one after the other (same load on both;
each then has at most one of the machine's cores). The load average during each run is
recorded, since on a shared machine the walls only compare under the same load.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "demos" / "wing_disc_ecm.toml"
TIMES_H = (64.0, 72.0, 84.0)
RUNS = ("packing", "barrier")


def scene_for(name: str, folder: Path) -> Path:
    """The demo on the FEniCSx engine; "packing": without its [contact.barrier] table."""
    text = SCENE.read_text()
    if name == "packing":
        text, n = re.subn(r"^\[contact\.barrier\]\n(?:[a-z_]+\s*=.*\n)*", "", text, flags=re.M)
        assert n == 1, "demos/wing_disc_ecm.toml: no [contact.barrier] table to remove"
    text, n = re.subn(r"^\[solver\]\n", '[solver]\nengine = "fenicsx"\n', text, count=1, flags=re.M)
    assert n == 1, "demos/wing_disc_ecm.toml: no [solver] table"
    path = folder / f"wing_disc_ecm_{name}.toml"
    path.write_text(text)
    return path


def _cli(name: str, out_root: Path) -> list[str]:
    return [sys.executable, "-c", "from morphofold.cli.main import app; app()", "run",
            str(scene_for(name, out_root)), "--out", str(out_root / name), "--overwrite", "-q"]


def _record(out_root: Path, name: str, wall_s: float, cpu_s: float, load: tuple[float, float]) -> None:
    (out_root / f"{name}.timing.json").write_text(json.dumps(
        {"wall_s": wall_s, "cpu_s": cpu_s, "load_start": load[0], "load_end": load[1]}))


def run_one_after_the_other(out_root: Path) -> None:
    for name in RUNS:
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        load0, t = os.getloadavg()[0], time.perf_counter()
        subprocess.run(_cli(name, out_root), check=True)
        wall = time.perf_counter() - t
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
        _record(out_root, name, wall, cpu, (load0, os.getloadavg()[0]))


def run_side_by_side(out_root: Path) -> None:
    load0, t = os.getloadavg()[0], time.perf_counter()
    procs = {subprocess.Popen(_cli(name, out_root)).pid: name for name in RUNS}
    while procs:
        pid, status, usage = os.wait4(-1, 0)
        name = procs.pop(pid, None)
        if name is None:
            continue
        if status != 0:
            raise SystemExit(f"the {name} run failed (wait status {status})")
        _record(out_root, name, time.perf_counter() - t, usage.ru_utime + usage.ru_stime, (load0, os.getloadavg()[0]))


def folds(out: Path) -> dict[float, int]:
    """{time h: number of midline folds (``morphofold analyze``, spec section 3.1)} at TIMES_H."""
    from morphofold.analysis.run import analyze_run

    return {t.time_h: len(t.folds) for t in analyze_run(out, times_h=list(TIMES_H)).times}


def table(out_root: Path) -> str:
    rows, walls, cpus = [], {}, {}
    for name in RUNS:
        out = out_root / name
        doc = json.loads((out / "summary.json").read_text())
        timing = json.loads((out_root / f"{name}.timing.json").read_text())
        walls[name], cpus[name] = timing["wall_s"], timing["cpu_s"]
        t = doc["totals"]
        n_folds = folds(out)
        frames = [round(s / 3600, 2) for s in doc.get("self_intersecting_frames", [])]
        rows.append(f"| {name} | {doc['status']} | {t['newton_iterations']} | {t['halvings']} | "
                    f"{timing['wall_s']:.0f} | {timing['cpu_s']:.0f} | {timing['load_start']:.1f}-{timing['load_end']:.1f} | "
                    f"{len(frames)} ({', '.join(f'{h:g}' for h in frames[:3])}{', ...' if len(frames) > 3 else ''}) | "
                    + " / ".join(str(n_folds.get(h, "-")) for h in TIMES_H) + " |")
    head = ("| run | status | Newton iterations | halvings | wall s | CPU s | load average | self-intersecting frames (h) "
            "| midline folds 64 / 72 / 84 h |\n|---|---|---|---|---|---|---|---|---|")
    ratio = (f"\nbarrier / packing: wall {walls['barrier'] / walls['packing']:.2f}x, "
             f"CPU {cpus['barrier'] / cpus['packing']:.2f}x")
    return head + "\n" + "\n".join(rows) + ratio


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out-root", type=Path, default=Path("outputs/bench_barrier_vs_packing"))
    p.add_argument("--table", action="store_true", help="only print the table of existing runs")
    p.add_argument("--side-by-side", action="store_true", help="start both runs at once")
    args = p.parse_args(argv)
    if not args.table:
        args.out_root.mkdir(parents=True, exist_ok=True)
        (run_side_by_side if args.side_by_side else run_one_after_the_other)(args.out_root)
    print(table(args.out_root))


if __name__ == "__main__":
    main()
