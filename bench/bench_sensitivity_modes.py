"""Adjoint against forward sensitivities (morphofold.sensitivity.gradient_of_run, mode="adjoint" /
"forward") at 5440 prisms: demos/wing_disc_ecm.toml (the experimental growth maps at pinned
positions, the explicit ECM with remodelling, packing, adhesion and collapse) cut to a few steps,
a 4 × 5 control grid over the first growth map, and P = 1, 4, 24 parameters:

    P = 1   growth[0].control[1,2]
    P = 4   the ECM's modulus and half-life, the two drag coefficients
    P = 8   4 control values and those 4
    P = 24  the 20 control values and those 4

    PYTHONPATH=. python bench/bench_sensitivity_modes.py [--steps 3] [--parameters 1,4,8,24] [--repeats 3]

The same scene as bench/bench_gradient.py's, built here so the two scripts stay independent. Each
measurement runs in its own process: once cold (the JIT compiles in the timed call), then
``--repeats`` times warm, each warm gradient followed by the plain run (no parameters) in the same
process; the least of each counts, and their difference is the sweep's cost (the tangent-linear
or the adjoint pass over the recorded run). CPU times count all threads, which a loaded machine
disturbs less than wall time. Both modes give the same gradient (the largest relative
difference is printed).
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_gradient import OTHER_KEYS, controlled_scene  # noqa: E402  (the same scene)

GRID = (4, 5)


def scene_and_keys(steps: int, count: int):
    """The cut scene with the control grid, and its first ``count`` keys (1, 4 or 24)."""
    scene, control = controlled_scene(steps, GRID)
    keys = {0: [], 1: ["growth[0].control[1,2]"], 4: OTHER_KEYS, 8: control[5:9] + OTHER_KEYS, 24: control + OTHER_KEYS}
    if count not in keys:
        raise SystemExit(f"--parameters: {count} is not one of {sorted(keys)}")
    return scene, keys[count]


def _cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def measure(mode: str, steps: int, count: int, repeats: int) -> dict:
    from morphofold.sensitivity import TargetPositions, gradient_of_run
    from morphofold.simulation.setup import build_mesh

    scene, keys = scene_and_keys(steps, count)
    mesh = build_mesh(scene)
    target = mesh.positions_um + np.random.default_rng(0).normal(scale=0.5, size=mesh.positions_um.shape)
    objective = TargetPositions(target)
    out = {"mode": mode if keys else "run", "prisms": mesh.num_elements, "parameters": len(keys), "steps": steps}
    for label, use in [("cold", keys)] + [("warm", keys), ("run", [])] * repeats:
        t, cpu = time.perf_counter(), _cpu_s()
        result = gradient_of_run(scene, use, objective, mode=mode)
        wall, cpu = time.perf_counter() - t, _cpu_s() - cpu
        out[label + "_s"] = min(wall, out.get(label + "_s", wall))
        out[label + "_cpu_s"] = min(cpu, out.get(label + "_cpu_s", cpu))
        if use:
            gradient = result.gradient
    out["peak_rss_mib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    out["objective"] = result.objective
    out["gradient"] = gradient
    return out


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3)
    parser.add_argument("--parameters", default="1,4,8,24", help="the numbers of parameters, comma-separated")
    parser.add_argument("--repeats", type=int, default=3, help="warm calls per process (the least counts)")
    parser.add_argument("--measure", help=argparse.SUPPRESS)  # mode:P (the child process)
    args = parser.parse_args(argv)
    if args.measure:
        mode, count = args.measure.split(":")
        print(json.dumps(measure(mode, args.steps, int(count), args.repeats)))
        return
    jobs = [(mode, int(p)) for p in args.parameters.split(",") for mode in ("adjoint", "forward")]
    rows = []
    for mode, count in jobs:
        child = subprocess.run([sys.executable, __file__, "--steps", str(args.steps), "--repeats", str(args.repeats),
                                "--measure", f"{mode}:{count}"],
                               capture_output=True, text=True, check=True)
        rows.append(json.loads(child.stdout.strip().splitlines()[-1]))
        print(json.dumps({k: v for k, v in rows[-1].items() if k != "gradient"}), flush=True)
    print(f"\n{'mode':<8} {'P':>3} {'cold CPU s':>11} {'run CPU s':>10} {'warm CPU s':>11} {'sweep CPU s':>12} "
          f"{'warm s':>7} {'peak MiB':>9} {'max rel diff':>13}")
    for r in rows:
        other = next(o for o in rows if o["parameters"] == r["parameters"] and o["mode"] != r["mode"])
        diff = max(abs(v - other["gradient"][k]) / abs(v) for k, v in r["gradient"].items() if v)
        print(f"{r['mode']:<8} {r['parameters']:>3} {r['cold_cpu_s']:>11.1f} {r['run_cpu_s']:>10.2f} {r['warm_cpu_s']:>11.2f} "
              f"{r['warm_cpu_s'] - r['run_cpu_s']:>12.2f} {r['warm_s']:>7.1f} {r['peak_rss_mib']:>9.0f} {diff:>13.1e}")


if __name__ == "__main__":
    main()
