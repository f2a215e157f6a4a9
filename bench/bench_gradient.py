"""One gradient (morphofold.sensitivity.gradient_of_run, the discrete adjoint) against the forward
run it differentiates: wall time and peak memory at 5440 prisms (demos/wing_disc_ecm.toml: the
experimental growth maps, the explicit ECM with remodelling, packing, adhesion and collapse),
cut to a few steps, with P parameters: a k × m control grid over the first growth map plus the
ECM's modulus and half-life and the drag coefficients.

    PYTHONPATH=. python bench/bench_gradient.py [--steps 3] [--grids 4x5,20x20] [--engine bespoke|fenicsx]

Each measurement runs in its own process (peak memory: the process's maximum resident set, which
includes JAX's compilation), once cold (the JIT compiles in the timed call, as in a run of
`morphofold run` or `morphofold gradient`) and once warm (the same call again in that process).
The targets of docs/fitting.md: gradient time <= 3x and peak memory <= 2x the forward run's.
``--engine`` picks the engine of both (default bespoke); the forward run is that of the same engine.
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

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "demos" / "wing_disc_ecm.toml"
#: parameters besides the control grid
OTHER_KEYS = ["ecm.youngs_modulus_pa", "ecm.remodelling_half_life_s", "drag.apical_pa_s_per_um",
              "drag.basal_pa_s_per_um"]


def controlled_scene(steps: int, grid: tuple[int, int]):
    """(the demo cut to ``steps`` steps with a flat k × m control grid over its first map, the
    grid's keys)."""
    from morphofold.config.loader import load_scenario
    from morphofold.config.schema import Scenario

    scene = load_scenario(SCENE)
    data = scene.model_dump(mode="python", exclude_none=True)
    k, m = grid
    data["growth"] = list(data["growth"])
    data["growth"][0] = {**data["growth"][0], "control": [[1.0] * m for _ in range(k)]}
    data["time"] = {**data["time"], "end_s": scene.time.start_s + steps * scene.time.step_s}
    return Scenario.model_validate(data), [f"growth[0].control[{a},{b}]" for a in range(k) for b in range(m)]


def scene_and_keys(steps: int, grid: tuple[int, int]):
    scene, keys = controlled_scene(steps, grid)
    k, m = grid
    return scene, keys[: k * m - len(OTHER_KEYS)] + OTHER_KEYS if k * m > len(OTHER_KEYS) else keys


def _cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def measure(mode: str, steps: int, grid: tuple[int, int], engine: str = "bespoke") -> dict:
    from morphofold.sensitivity import TargetPositions, gradient_of_run
    from morphofold.simulation.setup import build_mesh

    scene, keys = scene_and_keys(steps, grid)
    mesh = build_mesh(scene)
    target = mesh.positions_um + np.random.default_rng(0).normal(scale=0.5, size=mesh.positions_um.shape)
    objective = TargetPositions(target)
    use = keys if mode == "gradient" else []
    out = {"mode": mode, "engine": engine, "prisms": mesh.num_elements, "parameters": len(use), "steps": steps}
    for label in ("cold", "warm"):
        t, cpu = time.perf_counter(), _cpu_s()
        result = gradient_of_run(scene, use, objective, engine=engine)
        out[label + "_s"] = time.perf_counter() - t
        out[label + "_cpu_s"] = _cpu_s() - cpu  # all threads: less affected by a loaded machine than wall time
    out["peak_rss_mib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    out["objective"] = result.objective
    if use:
        out["largest_gradient"] = max(abs(v) for v in result.gradient.values())
    return out


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3)
    parser.add_argument("--grids", default="4x6,20x20", help="control grids k x m, comma-separated")
    parser.add_argument("--engine", default="bespoke", choices=("bespoke", "fenicsx"))
    parser.add_argument("--measure", help=argparse.SUPPRESS)  # mode:k:m (the child process)
    args = parser.parse_args(argv)
    if args.measure:
        mode, k, m = args.measure.split(":")
        print(json.dumps(measure(mode, args.steps, (int(k), int(m)), args.engine)))
        return
    rows = []
    for i, grid in enumerate(args.grids.split(",")):
        k, m = (int(v) for v in grid.split("x"))
        for mode in (["forward"] if i == 0 else []) + ["gradient"]:
            child = subprocess.run([sys.executable, __file__, "--steps", str(args.steps), "--engine", args.engine,
                                    "--measure", f"{mode}:{k}:{m}"],
                                   capture_output=True, text=True, check=True)
            rows.append(json.loads(child.stdout.strip().splitlines()[-1]))
            print(json.dumps(rows[-1]), flush=True)
    forward = rows[0]
    print(f"\n{'run':<10} {'P':>4} {'cold s':>8} {'warm s':>8} {'warm CPU s':>11} {'peak MiB':>9} "
          f"{'warm/fwd':>9} {'CPU/fwd':>8} {'mem/fwd':>8}")
    for r in rows:
        print(f"{r['mode']:<10} {r['parameters']:>4} {r['cold_s']:>8.1f} {r['warm_s']:>8.1f} {r['warm_cpu_s']:>11.1f} "
              f"{r['peak_rss_mib']:>9.0f} {r['warm_s'] / forward['warm_s']:>9.2f} "
              f"{r['warm_cpu_s'] / forward['warm_cpu_s']:>8.2f} {r['peak_rss_mib'] / forward['peak_rss_mib']:>8.2f}")

if __name__ == "__main__":
    main()
