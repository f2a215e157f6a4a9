"""The whole Fig. 5G demo (``morphofold run demos/wing_disc_ecm.toml``, FEniCSx engine, serial)
from two source trees one after the other, alternating, under ``/usr/bin/time -v``: wall and CPU
(user + system) seconds, peak RSS, Newton iterations and halvings (the run's summary.json), the
load average before each run, and the largest difference of the final positions (the last
checkpoint) from the first tree's first run. A bench, not a timed test.

    git worktree add --detach /work/wt/base_cfe24a8 cfe24a8
    python bench/bench_fig5g_whole.py --trees /work/wt/base_cfe24a8 . --repeats 2 --out /tmp/whole

Each run imports the package of its own tree (PYTHONPATH) and runs that tree's demo file. Medians
of ``--repeats``; the ratios are against the first tree.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
from pathlib import Path

import numpy as np

SCENE = Path("demos") / "wing_disc_ecm.toml"


def time_v_field(text: str, label: str) -> str:
    """One field of GNU time's ``-v`` report."""
    match = re.search(rf"^\s*{re.escape(label)}: (.*)$", text, flags=re.M)
    if match is None:
        raise RuntimeError(f"/usr/bin/time -v printed no '{label}'")
    return match.group(1).strip()


def wall_seconds(text: str) -> float:
    """GNU time's 'h:mm:ss' or 'm:ss.ss' elapsed time in seconds."""
    parts = [float(p) for p in time_v_field(text, "Elapsed (wall clock) time (h:mm:ss or m:ss)").split(":")]
    return sum(p * 60 ** i for i, p in enumerate(reversed(parts)))


def final_positions_um(run_dir: Path) -> np.ndarray:
    """Positions (µm) of the run's last checkpoint."""
    last = sorted((run_dir / "checkpoints").glob("step_*.npz"))[-1]
    with np.load(last, allow_pickle=False) as data:
        return np.array(data["positions_um"])


def run_tree(tree: Path, out: Path) -> dict:
    """One whole run of the tree's demo in a fresh process."""
    load = os.getloadavg()
    cmd = ["/usr/bin/time", "-v", sys.executable, "-m", "morphofold.cli.main", "run", str(SCENE), "--out", str(out),
           "-q", "--overwrite"]
    proc = subprocess.run(cmd, cwd=tree, env={**os.environ, "PYTHONPATH": str(tree)}, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"{tree}: the run failed:\n{proc.stderr[-3000:]}")
    summary = json.loads((out / "summary.json").read_text())
    totals = summary["totals"]
    return {"wall_s": wall_seconds(proc.stderr),
            "cpu_s": float(time_v_field(proc.stderr, "User time (seconds)"))
            + float(time_v_field(proc.stderr, "System time (seconds)")),
            "peak_rss_mib": float(time_v_field(proc.stderr, "Maximum resident set size (kbytes)")) / 1024,
            "newton": totals["newton_iterations"], "halvings": totals["halvings"],
            "load_1min": load[0], "positions": final_positions_um(out)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--trees", type=Path, nargs="+", required=True, help="source trees; the first is the reference")
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--out", type=Path, required=True, help="folder for the runs' outputs and runs.json")
    args = ap.parse_args()
    trees = [t.resolve() for t in args.trees]
    runs: dict[str, list[dict]] = {str(t): [] for t in trees}
    reference = None
    for r in range(args.repeats):  # alternating, so that a change of load hits every tree alike
        for i, tree in enumerate(trees):
            result = run_tree(tree, args.out / f"tree{i}_r{r}")
            if reference is None:
                reference = result["positions"]
            result["max_dx_um"] = float(np.max(np.abs(result.pop("positions") - reference)))
            runs[str(tree)].append(result)
            print(tree, result, flush=True)
            (args.out / "runs.json").write_text(json.dumps(runs, indent=1))
    base = None
    print(f"medians of {args.repeats}")
    print("| tree | wall s | CPU s | Newton its | halvings | peak RSS MiB | load | wall ratio | CPU ratio | max |Δx| µm |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for tree, results in runs.items():
        m = {k: statistics.median(x[k] for x in results) for k in results[0]}
        base = base or m
        print(f"| {tree} | {m['wall_s']:.0f} | {m['cpu_s']:.0f} | {m['newton']:.0f} | {m['halvings']:.0f} | "
              f"{m['peak_rss_mib']:.0f} | {m['load_1min']:.1f} | {m['wall_s'] / base['wall_s']:.2f} | "
              f"{m['cpu_s'] / base['cpu_s']:.2f} | {m['max_dx_um']:.1e} |")


if __name__ == "__main__":
    main()
