"""What the opt-in effects (issue 13) cost: a growth-and-drag scene against the code before the
change, and the share of contact in a contact-on step. A bench, not a timed test.

    python bench/bench_effects.py speed --before /work/main [--repeats 3] [--engine bespoke]
    python bench/bench_effects.py contact-share --checkpoint RUN/checkpoints/step_00000120.npz [--engine fenicsx]

``speed``: demos/uniform_disc.toml (mechanics, drag, uniform growth, symmetry line; the rim
condition named so both trees simulate the same thing) for its 20 steps, run by this tree and by
the tree given with ``--before`` (a checkout of the commit this change started from), each in a
fresh process, alternating, ``--repeats`` times; the minimum wall and CPU (process) time of the
steps (mesh and model built, one step of warm-up excluded) are reported: on a shared machine
the CPU time is the steadier of the two. The old tree switched packing,
adhesion and collapse on by default: it is timed as it ran such a scene before ("before,
defaults") and with the three switched off ("before, contact off", the same physics).

``contact-share``: from a checkpoint of demos/wing_disc_ecm.toml (e.g. 78 h, folds closing),
two steps with timers on every contact piece (adhesion/collapse binding between steps, the
packing search, the pair forces and blocks in each residual/Jacobian, the rebuild of the
reduced system for a new binding set), against the wall time of the steps.

The figures it gave are in docs/bench_measurements.md.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
WHOLE_K = "K assembled with the pair pattern (whole K, elastic part included; not counted)"

_SPEED_CHILD = r"""
import json, sys, time, tomllib
from morphofold.config import scenario_from_dict
from morphofold.simulation.simulation import Simulation
scene, engine, contact_off = sys.argv[1], sys.argv[2], sys.argv[3] == "1"
d = tomllib.loads(open(scene).read())
d.setdefault("boundary", {})["circumference_no_bending"] = True
d["solver"] = {"engine": engine}  # named either way: the default engine is fenicsx since issue 12
if contact_off:
    d["contact"] = {"packing": False, "adhesion": False, "collapse": False}
sim = Simulation(scenario_from_dict(d, scene, base_dir=sys.argv[4]))
sim.step()  # warm-up (JIT / form compilation)
t, c = time.perf_counter(), time.process_time()
reports = sim.run()
print(json.dumps({"wall_s": time.perf_counter() - t, "cpu_s": time.process_time() - c, "steps": len(reports),
                  "updaters": [type(u).__name__ for u in sim.model.state_updaters],
                  "contact": sim.model.contact is not None}))
"""


def _speed_once(tree: Path, engine: str, contact_off: bool) -> dict:
    scene = ROOT / "demos" / "uniform_disc.toml"
    env = {**os.environ, "PYTHONPATH": str(tree)}
    out = subprocess.run([sys.executable, "-c", _SPEED_CHILD, str(scene), engine, "1" if contact_off else "0",
                          str(scene.parent)], capture_output=True, text=True, env=env, check=True, cwd=tree)
    return json.loads(out.stdout.strip().splitlines()[-1])


def speed(before: Path, repeats: int, engine: str) -> str:
    variants = {"after (this tree)": (ROOT, False), "before, defaults": (before, False),
                "before, contact off": (before, True)}
    results: dict[str, list[dict]] = {k: [] for k in variants}
    for _ in range(repeats):
        for name, (tree, off) in variants.items():
            results[name].append(_speed_once(tree, engine, off))
    rows = ["| code | contact model built | state updaters | steps | min wall s | min CPU s | all wall s |",
            "|---|---|---|---|---|---|---|"]
    for name, runs in results.items():
        walls = [r["wall_s"] for r in runs]
        rows.append(f"| {name} | {runs[0]['contact']} | {', '.join(runs[0]['updaters']) or 'none'} | {runs[0]['steps']} | "
                    f"{min(walls):.2f} | {min(r['cpu_s'] for r in runs):.2f} | {', '.join(f'{w:.2f}' for w in walls)} |")
    return f"engine {engine}, demos/uniform_disc.toml\n" + "\n".join(rows)


def contact_share(checkpoint: Path, engine: str, steps: int) -> str:
    from morphofold.config import load_scenario
    from morphofold.contact import model as contact_model
    from morphofold.io.checkpoint import load_checkpoint
    from morphofold.simulation.runner import EXTRA_PREFIX
    from morphofold.simulation.simulation import Simulation
    from morphofold.state import TissueState

    spent: dict[str, float] = {}

    def timed(owner, name: str, label: str):
        original = getattr(owner, name)

        def wrapper(*a, **k):
            t = time.perf_counter()
            try:
                return original(*a, **k)
            finally:
                spent[label] = spent.get(label, 0.0) + time.perf_counter() - t
        setattr(owner, name, wrapper)

    timed(contact_model.ContactModel, "before_step", "adhesion + collapse between steps")
    timed(contact_model.ContactModel, "packing_terms", "packing search (per sub-step)")
    timed(contact_model.PackingTerms, "forces", "pair forces and blocks (per evaluation)")
    timed(contact_model.PackingTerms, "nodal_forces", "pair forces and blocks (per evaluation)")
    from morphofold import problem as tissue_problem

    timed(tissue_problem.TissueProblem, "reduced_for", "binding set: P and K_r rebuilt")
    if engine == "fenicsx":
        from morphofold.fenicsx import engine as fx
        from morphofold.fenicsx import step_matrix

        timed(fx.FenicsxEngine, "reduced_layout_for", "binding set: P and K_r rebuilt")
        timed(step_matrix.BlockEntries, "__init__", "pair pattern in K_r (per sub-step)")
        timed(step_matrix.BlockEntries, "summed", "pair forces and blocks (per evaluation)")
    else:
        from morphofold.bespoke import assembly
        from morphofold.bespoke import engine as bespoke_engine

        timed(bespoke_engine.BespokeEngine, "assembler_for", "binding set: P and K_r rebuilt")
        # the bespoke engine assembles the whole K through BlockScatter when there are pairs: shown,
        # but not counted as contact (the elastic scatter is most of it)
        timed(assembly.BlockScatter, "matrix", WHOLE_K)
    scene = load_scenario(checkpoint.parents[1] / "scenario.toml")
    solver = {**scene.solver.model_dump(), "engine": engine}
    scene = scene.model_copy(update={"solver": type(scene.solver)(**solver)})
    arrays, meta = load_checkpoint(checkpoint)
    extras = {k[len(EXTRA_PREFIX):]: v for k, v in arrays.items() if k.startswith(EXTRA_PREFIX)}
    sim = Simulation(scene)
    sim.state = TissueState(float(meta["time_s"]), int(meta["step_index"]), arrays["positions_um"],
                            arrays["growth_gradients"], extras)
    t = time.perf_counter()
    reports = [sim.step() for _ in range(steps)]
    wall = time.perf_counter() - t
    total = sum(v for k, v in spent.items() if k != WHOLE_K)
    rows = [f"engine {engine}, {steps} steps from t = {meta['time_s'] / 3600:g} h: {wall:.2f} s wall, "
            f"{sum(r.newton_iterations for r in reports)} Newton iterations, last counts {reports[-1].counts}",
            "| contact piece | s | share of the steps |", "|---|---|---|"]
    for label, s in sorted(spent.items(), key=lambda kv: -kv[1]):
        rows.append(f"| {label} | {s:.3f} | {100 * s / wall:.1f} % |")
    rows.append(f"| all contact | {total:.3f} | {100 * total / wall:.1f} % |")
    rebuilds = getattr(sim.model, "binding_rebuild_s", None)
    if rebuilds is not None:
        rows.append(f"FEniCSx rebuilds of P, K_r's PtAP pattern and the SNES for a new binding set: "
                    f"{len(rebuilds)}, " + ", ".join(f"{s:.3f} s" for s in rebuilds))
    return "\n".join(rows)


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="what", required=True)
    s = sub.add_parser("speed")
    s.add_argument("--before", type=Path, required=True, help="checkout of the commit before the change")
    s.add_argument("--repeats", type=int, default=3)
    s.add_argument("--engine", default="bespoke", choices=["bespoke", "fenicsx"])
    c = sub.add_parser("contact-share")
    c.add_argument("--checkpoint", type=Path, required=True)
    c.add_argument("--engine", default="bespoke", choices=["bespoke", "fenicsx"])
    c.add_argument("--steps", type=int, default=2)
    args = p.parse_args(argv)
    if args.what == "speed":
        print(speed(args.before, args.repeats, args.engine))
    else:
        print(contact_share(args.checkpoint, args.engine, args.steps))


if __name__ == "__main__":
    main()
