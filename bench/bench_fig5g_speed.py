"""Fig. 5G (demos/wing_disc_ecm.toml, contact with the IPC barrier) on the FEniCSx engine (or,
``--engine bespoke``, the bespoke one) with and without the reuse options of ``[solver]
factorization_reuse`` / ``first_iterate``, back to back, optionally against a checkout of the
commit before the change: CPU and wall seconds, Newton iterations, MUMPS factorizations and
symbolic analyses (PETSc's event log; on the bespoke engine the sub-steps' factorization counts
and the linear solver's analyses), Krylov iterations, halvings, peak RSS, and the largest
difference of the final positions from the first case's. A bench, not a timed test.

    python bench/bench_fig5g_speed.py --steps 40 --repeats 1
    git worktree add --detach /tmp/base25 main
    python bench/bench_fig5g_speed.py --baseline /tmp/base25 --steps 40 --cases lagged/extrapolated
    python bench/bench_fig5g_speed.py --make-state /tmp/fig5g_70h --until-h 70      # once
    python bench/bench_fig5g_speed.py --baseline /tmp/base25 --state /tmp/fig5g_70h --steps 32
    python bench/bench_fig5g_speed.py --engine bespoke --steps 32 --cases off/extrapolated lagged/extrapolated

Each case runs in a fresh subprocess (its peak RSS is its own: ``resource.getrusage``),
``--steps`` steps of 900 s from 48 h, or from the checkpoint of ``--state`` (a folder written by
``--make-state``, the project's checkpoint format: positions, Fg, contact extras), no outputs
written. "baseline" is the ``--baseline`` tree's code on its own demo file; the other cases are
FACTORIZATION_REUSE/FIRST_ITERATE on this tree ("off/previous": the code's defaults). Medians of ``--repeats`` runs,
interleaved; each ratio against the first case. The development machine is shared: CPU seconds
(this process's user + system time) are the primary figure, wall seconds are upper bounds.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "demos" / "wing_disc_ecm.toml"

# argv: scene, steps, reuse ("-": the tree's defaults), first iterate, out stem, state folder ("-": 48 h), engine
_CHILD = r"""
import json, resource, sys, time
import numpy as np
engine = sys.argv[7]
if engine == "fenicsx":
    from petsc4py import PETSc
    PETSc.Log.begin()  # MUMPS's analyses and factorizations, counted by PETSc on either tree
import morphofold
from morphofold.io.checkpoint import CheckpointStore
from morphofold.simulation.checkpointing import restored_state
from morphofold.simulation.simulation import Simulation
scene, steps, reuse, first, out, state_dir = sys.argv[1:7]
scenario = morphofold.load_scenario(scene)
update = {"engine": engine}
if reuse != "-":
    update.update(factorization_reuse=reuse, first_iterate=first)
scenario = scenario.model_copy(update={"solver": scenario.solver.model_copy(update=update)})
sim = Simulation(scenario)
if state_dir != "-":
    path, arrays, meta = CheckpointStore(state_dir).load_latest()
    sim.state = restored_state(path, arrays, meta, sim.mesh, scenario_file=scene)
t0_h = sim.time_s / 3600
t, c = time.perf_counter(), time.process_time()
its = lin = halv = ext = fact = 0
analyses0 = getattr(sim.linear_solver, "analyses", 0)
for _ in range(int(steps)):
    if sim.finished:
        break
    r = sim.step()
    its += r.newton_iterations; halv += r.halvings
    lin += int(r.timings_s.get("linear_iterations", 0))
    ext += int(r.timings_s.get("extrapolated_start", 0))
    fact += int(r.timings_s.get("factorizations", 0))
wall, cpu = time.perf_counter() - t, time.process_time() - c
if engine == "fenicsx":
    fact = PETSc.Log.Event("MatCholFctrNum").getPerfInfo()["count"]
    analyses = PETSc.Log.Event("MatCholFctrSym").getPerfInfo()["count"]
else:  # the sub-steps' own counts (failed sub-steps' too), the direct solver's orderings
    analyses = getattr(sim.linear_solver, "analyses", 0) - analyses0
np.save(out + ".npy", sim.positions_um)
json.dump({"wall_s": wall, "cpu_s": cpu, "newton": its, "factorizations": fact, "analyses": analyses, "krylov": lin,
           "halvings": halv, "extrapolated": ext, "from_h": t0_h, "time_h": sim.time_s / 3600,
           "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}, open(out + ".json", "w"))
"""

# argv: scene, until h, folder: the default run on this tree to until h, its state as a checkpoint
_MAKE_STATE = r"""
import sys
import morphofold
from morphofold.io.checkpoint import CheckpointStore
from morphofold.simulation.checkpointing import mesh_hash, save_state
from morphofold.simulation.simulation import Simulation
scene, until_h, folder = sys.argv[1], float(sys.argv[2]), sys.argv[3]
scenario = morphofold.load_scenario(scene)
scenario = scenario.model_copy(update={"solver": scenario.solver.model_copy(update={"engine": "fenicsx"})})
sim = Simulation(scenario)
sim.run(until_s=until_h * 3600)
print(save_state(CheckpointStore(folder, keep=1), sim.state, scenario_hash="bench", mesh_digest=mesh_hash(sim.mesh)))
"""


def run_case(case: str, args, folder: Path, tag: str) -> dict:
    """One case in a fresh process."""
    tree, reuse, first = ROOT, "-", "-"
    if case == "baseline":
        tree = args.baseline
    else:
        reuse, first = case.split("/")
    out = str(folder / tag)
    env = {**os.environ, "PYTHONPATH": str(tree)}
    state = "-" if args.state is None else str(args.state)
    scene = tree / SCENE.relative_to(ROOT)  # the tree's own demo (the base may not know this tree's keys)
    subprocess.run([sys.executable, "-c", _CHILD, str(scene), str(args.steps), reuse, first, out, state, args.engine],
                   check=True, cwd=tree, env=env)
    result = json.loads(Path(out + ".json").read_text())
    result["positions"] = np.load(out + ".npy")
    return result


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=40, help="steps of 900 s from 48 h (or from --state)")
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--cases", nargs="+", default=["off/previous", "lagged/extrapolated"],
                    help="FACTORIZATION_REUSE/FIRST_ITERATE (or 'baseline'); the first is the reference")
    ap.add_argument("--baseline", type=Path, default=None,
                    help="a checkout of the commit before the change: adds the case 'baseline' first")
    ap.add_argument("--state", type=Path, default=None, help="start from this --make-state folder")
    ap.add_argument("--make-state", type=Path, default=None, help="write the state at --until-h here, then stop")
    ap.add_argument("--until-h", type=float, default=70.0)
    ap.add_argument("--engine", choices=("fenicsx", "bespoke"), default="fenicsx",
                    help="the engine of every case (--make-state always steps on the FEniCSx engine)")
    ap.add_argument("--keep", type=Path, default=None,
                    help="keep each case's final positions (.npy) and numbers (.json) in this folder")
    args = ap.parse_args()
    if args.make_state is not None:
        tree = args.baseline or ROOT
        subprocess.run([sys.executable, "-c", _MAKE_STATE, str(tree / SCENE.relative_to(ROOT)), str(args.until_h),
                        str(args.make_state)],
                       check=True, cwd=tree, env={**os.environ, "PYTHONPATH": str(tree)})
        return
    if args.baseline is not None and "baseline" not in args.cases:
        args.cases = ["baseline", *args.cases]
    keys = ("wall_s", "cpu_s", "newton", "factorizations", "analyses", "krylov", "halvings", "extrapolated", "peak_rss_mib")
    medians, reference = {}, None
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) if args.keep is None else args.keep
        folder.mkdir(parents=True, exist_ok=True)
        runs = {case: [] for case in args.cases}
        for r in range(args.repeats):  # interleaved, so that a change of load hits every case alike
            for i, case in enumerate(args.cases):
                runs[case].append(run_case(case, args, folder, f"{case.replace('/', '_')}_r{r}"))
                print(case, {k: runs[case][-1][k] for k in keys}, flush=True)
        for case in args.cases:
            medians[case] = {k: statistics.median(run[k] for run in runs[case]) for k in keys}
            positions = runs[case][0]["positions"]
            if reference is None:
                reference = positions
            medians[case]["max_dx_um"] = float(np.max(np.abs(positions - reference)))
            medians[case]["span_h"] = f"{runs[case][0]['from_h']:g}-{runs[case][0]['time_h']:g}"
    base = medians[args.cases[0]]
    print(f"{args.steps} steps, medians of {args.repeats} (CPU s primary: the machine is shared)")
    print("| case | h | CPU s | wall s | Newton its | factorizations | analyses | Krylov its | halvings | extrapolated starts "
          "| peak RSS MiB | CPU ratio | wall ratio | max |Δx| vs first (µm) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for case, m in medians.items():
        print(f"| {case} | {m['span_h']} | {m['cpu_s']:.1f} | {m['wall_s']:.1f} | {m['newton']:.0f} | "
              f"{m['factorizations']:.0f} | {m['analyses']:.0f} | {m['krylov']:.0f} | "
              f"{m['halvings']:.0f} | {m['extrapolated']:.0f} | "
              f"{m['peak_rss_mib']:.0f} | {m['cpu_s'] / base['cpu_s']:.2f} | {m['wall_s'] / base['wall_s']:.2f} | "
              f"{m['max_dx_um']:.2e} |")


if __name__ == "__main__":
    main()
