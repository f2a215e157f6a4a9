"""What the adaptive time step ([time.adaptive]) costs in accuracy: final positions against a
fine-step reference, and the wall time and Newton iterations, beside fixed steps.

    PYTHONPATH=$PWD python bench/accuracy/adaptive_step.py demos/default.toml
    PYTHONPATH=$PWD python bench/accuracy/adaptive_step.py demos/wing_disc_ecm.toml --hours 4

Runs (each a fresh process, so that its wall time and peak memory are its own), one after the
other: fixed steps of 900, 450 and 225 s, and the adaptive step from 900 s with the target
Newton iterations of ``--targets`` (``T`` or ``T/MAX``: also max_step_s = MAX s). The reference
is the Richardson limit of the two finest fixed steps, 2 x(225) - x(450) (backward Euler is
first order in the step: docs/accuracy.md); each run's error is the largest node distance from
it, and the RMS, in µm. ``--hours`` cuts the scene to its first HOURS (the Fig. 5G scene:
48 -> 52 h). Rows print as markdown and go to bench/results/adaptive_step/SCENE.jsonl (each
run's final positions and row to .npy / .json beside it; ``--reuse`` takes those instead of
running again).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "bench" / "results" / "adaptive_step"
FIXED_STEPS_S = (900.0, 450.0, 225.0)


def _adaptive_table(setting: str) -> dict:
    """"T" or "T/MAX": target T Newton iterations (and max_step_s MAX s)."""
    target, _, max_step = setting.partition("/")
    return {"target_newton_iterations": int(target), **({"max_step_s": float(max_step)} if max_step else {})}


def _scenario(scene: str, hours: float | None, engine: str, step_s: float, target: str | None):
    from morphofold.config.loader import load_scenario
    from morphofold.config.schema import Scenario

    raw = load_scenario(scene).model_dump(mode="json")
    t = raw["time"]
    if hours is not None:
        t["end_s"] = t["start_s"] + hours * 3600.0
    t["step_s"] = step_s
    t.pop("adaptive", None)
    if target is not None:
        t["adaptive"] = _adaptive_table(target)
    raw["solver"]["engine"] = engine
    raw["output"]["pictures"] = False
    return Scenario.model_validate(raw)


def worker(scene: str, hours: float | None, engine: str, step_s: float, target: str | None, out: Path) -> dict:
    from morphofold.simulation.simulation import Simulation

    scenario = _scenario(scene, hours, engine, step_s, target)
    sim = Simulation(scenario)
    t, c = time.perf_counter(), time.process_time()
    sim.run()
    wall, cpu = time.perf_counter() - t, time.process_time() - c
    np.save(out, sim.positions_um)
    dts = [r.dt_s for r in sim.reports]
    peak = next(int(line.split()[1]) / 1024 for line in Path("/proc/self/status").read_text().splitlines()
                if line.startswith("VmHWM:"))
    return dict(run="fixed" if target is None else f"adaptive {target}", step_s=step_s, target=target,
                steps=len(sim.reports), newton=sum(r.newton_iterations for r in sim.reports),
                halvings=sum(r.halvings for r in sim.reports), wall_s=wall, cpu_s=cpu, peak_mib=peak,
                dt_min_s=min(dts), dt_max_s=max(dts), positions=str(out), engine=engine)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scene")
    ap.add_argument("--hours", type=float, default=None, help="run only the first HOURS of the scene")
    ap.add_argument("--engine", default="fenicsx")
    ap.add_argument("--targets", default="5,8,12",
                    help="adaptive runs: target Newton iterations T, or T/MAX with max_step_s MAX s")
    ap.add_argument("--reuse", action="store_true", help="take runs already measured (their .json) instead of rerunning")
    ap.add_argument("--worker", nargs=2, metavar=("STEP_S", "TARGET"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    name = Path(args.scene).stem + (f"_{args.hours:g}h" if args.hours else "")
    RESULTS.mkdir(parents=True, exist_ok=True)
    if args.worker:
        step_s, target = float(args.worker[0]), None if args.worker[1] == "-" else args.worker[1]
        row = worker(args.scene, args.hours, args.engine, step_s, target, _run_file(name, args.engine, step_s, args.worker[1]))
        _run_file(name, args.engine, step_s, args.worker[1]).with_suffix(".json").write_text(json.dumps(row))
        print("ROW " + json.dumps(row), flush=True)
        return
    runs = [(s, "-") for s in FIXED_STEPS_S] + [(FIXED_STEPS_S[0], t) for t in args.targets.split(",")]
    rows = []
    for step_s, target in runs:
        done = _run_file(name, args.engine, step_s, target).with_suffix(".json")
        if args.reuse and done.exists():
            rows.append(json.loads(done.read_text()))
            continue
        cmd = [sys.executable, __file__, args.scene, "--engine", args.engine, "--worker", str(step_s), target]
        if args.hours:
            cmd += ["--hours", str(args.hours)]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        row = next((json.loads(line[4:]) for line in proc.stdout.splitlines() if line.startswith("ROW ")), None)
        if row is None:
            print(f"run {step_s} {target} failed (rc {proc.returncode}): {proc.stderr[-1500:]}", file=sys.stderr)
            continue
        rows.append(row)
        print(f"done: {row['run']} {row['step_s']:g} s: {row['steps']} steps, {row['newton']} Newton, "
              f"{row['wall_s']:.1f} s", flush=True)
    x = {(r["step_s"], r["target"]): np.load(r["positions"]) for r in rows}
    ref = 2.0 * x[(225.0, None)] - x[(450.0, None)]
    x0 = _initial_positions(args.scene)
    scale = float(np.max(np.linalg.norm(ref - x0, axis=1)))
    print(f"\n{name} ({args.engine}): reference 2 x(225 s) - x(450 s); largest displacement {scale:.4g} µm\n")
    print("| run | steps | dt min-max s | Newton | halvings | wall s | CPU s | max error µm | RMS error µm "
          "| max error / max displacement |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    with open(RESULTS / f"{name}.jsonl", "a") as f:
        for r in rows:
            d = np.linalg.norm(x[(r["step_s"], r["target"])] - ref, axis=1)
            r.update(max_error_um=float(d.max()), rms_error_um=float(np.sqrt(np.mean(d**2))),
                     relative_error=float(d.max() / scale), max_displacement_um=scale, scene=name)
            f.write(json.dumps(r) + "\n")
            label = f"fixed {r['step_s']:g} s" if r["target"] is None else \
                f"adaptive from 900 s, target {r['target'].replace('/', ', max_step_s ')}"
            print(f"| {label} | {r['steps']} | {r['dt_min_s']:.4g}-{r['dt_max_s']:.4g} | {r['newton']} | "
                  f"{r['halvings']} | {r['wall_s']:.1f} | {r['cpu_s']:.1f} | {r['max_error_um']:.3g} | "
                  f"{r['rms_error_um']:.3g} | {r['relative_error']:.2%} |")


def _run_file(name: str, engine: str, step_s: float, target: str) -> Path:
    return RESULTS / f"{name}_{engine}_{step_s:g}_{target.replace('/', 'max')}.npy"


def _initial_positions(scene: str) -> np.ndarray:
    from morphofold.simulation.setup import build_mesh

    return build_mesh(_scenario(scene, None, "bespoke", 900.0, None)).positions_um


if __name__ == "__main__":
    main()
