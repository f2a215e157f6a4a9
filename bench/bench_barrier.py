"""IPC barrier benchmark (issue 21): the contact cost of one Newton iteration with [contact.barrier]
on the 48 h half wing disc of demos/wing_disc_ecm.toml (5440 prisms), at a state where the folds
close, against the cost of one Newton iteration of the same run.

    PYTHONPATH=$PWD python bench/bench_barrier.py --run OUT [--time-h 64] [--repeats 5]

OUT is an output folder of ``morphofold run demos/wing_disc_ecm.toml`` (packing or barrier):
the checkpoint nearest to --time-h gives the positions and the bindings (adhesion, collapse),
the next checkpoint the direction of the update, summary.json the
wall time of a Newton iteration of that run (its steps' wall seconds over their iterations; for a
barrier run the contact share is of that iteration, for a packing run of the iteration plus the
barrier's cost).

Timed per Newton iteration (medians of --repeats):
- broad + narrow phase: ``NormalCollisions.build`` (the active set at d̂), once per iterate;
- barrier assembly: gradient (``residual``) and PSD-projected pair blocks (``tangent``);
- CCD: ``compute_collision_free_stepsize`` of an update, the checkpoint-to-checkpoint displacement
  scaled to the mean update of a Newton iteration of the run (|Δx| / iterations per frame);
- surface build (once per binding set, not per iteration).
Writes a markdown table to stdout and bench/results/barrier.md.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
from timing import median_time

ROOT = Path(__file__).resolve().parents[1]


def _checkpoints_at(out: Path, time_h: float):
    """(t0, x0, bindings at t0, t1, x1): the checkpoint nearest to ``time_h`` and the next one."""
    from morphofold.analysis.intersections import state_bindings
    from morphofold.io.checkpoint import list_checkpoints, load_checkpoint
    from morphofold.simulation.runner import EXTRA_PREFIX

    saved = [load_checkpoint(p) for _, p in list_checkpoints(out / "checkpoints")]
    times = [float(meta["time_s"]) for _, meta in saved]
    k = int(np.argmin([abs(t / 3600.0 - time_h) for t in times[:-1]]))
    arrays = saved[k][0]
    extras = {name[len(EXTRA_PREFIX):]: v for name, v in arrays.items() if name.startswith(EXTRA_PREFIX)}
    return times[k], arrays["positions_um"], state_bindings(extras), times[k + 1], saved[k + 1][0]["positions_um"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--run", type=Path, required=True, help="output folder of demos/wing_disc_ecm.toml")
    ap.add_argument("--time-h", type=float, default=64.0)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()

    from morphofold.config import load_scenario
    from morphofold.contact.barrier import BarrierSettings, BarrierTerm
    from morphofold.physics.terms import SubstepContext
    from morphofold.simulation.setup import build_mesh

    scenario = load_scenario(args.run / "scenario.toml")
    with_barrier = scenario.contact.barrier_on
    mesh = build_mesh(scenario)
    t0, x0, bindings, t1, x1 = _checkpoints_at(args.run, args.time_h)
    summary = json.loads((args.run / "summary.json").read_text())
    steps = [s for s in summary["steps"] if t0 < s["time_s"] <= t1]
    iterations = sum(s["newton_iterations"] for s in steps)
    iteration_s = sum(s["wall_s"] for s in steps) / max(iterations, 1)

    youngs = 100.0  # the demo's apical modulus (Pa): the barrier's "auto" nodal stiffness E h
    t = time.perf_counter()
    term = BarrierTerm(mesh.positions_um, mesh.elements, mesh.node_on_symmetry_line, BarrierSettings(),
                       nodal_stiffness_pn_per_um=youngs)
    surface_s = time.perf_counter() - t
    t = time.perf_counter()
    surface = term.surface(bindings)
    binding_surface_s = time.perf_counter() - t
    context = SubstepContext(x0, np.zeros((mesh.num_elements, 3, 3)), 900.0, {}, bindings, None)
    x = x0.reshape(-1)
    update = (x1 - x0).reshape(-1) / max(iterations, 1)  # the mean update of an iteration

    def active():
        part = term.prepare(context)
        part._active(x)
        return part

    def assembly():
        part = term.prepare(context)
        part.residual(x)
        part.tangent(x)

    part = active()
    pairs = part.active_pairs
    broad = median_time(active, args.repeats)[0]
    assemble = median_time(assembly, args.repeats)[0] - broad
    ccd = median_time(lambda: part.max_step_fraction(x, update), args.repeats)[0]
    alpha = part.max_step_fraction(x, update)
    per_iteration = broad + max(assemble, 0.0) + ccd
    rows = [
        ("mesh", f"{mesh.num_elements} prisms, {mesh.num_nodes} nodes; collision surface {surface.num_vertices} "
                 f"vertices, {surface.faces.shape[0]} triangles (mirror half included)"),
        ("state", f"checkpoint at {t0 / 3600:.4g} h, {bindings.shape[0]} bindings, {pairs} active pairs at d̂ = "
                  f"{term.activation_distance_um:.3g} µm"),
        ("surface build (once per binding set)", f"{surface_s:.3f} s (rest), {binding_surface_s:.3f} s (bindings)"),
        ("broad + narrow phase per iteration", f"{broad * 1e3:.1f} ms"),
        ("barrier gradient + Hessian blocks per iteration", f"{max(assemble, 0.0) * 1e3:.1f} ms"),
        ("CCD per iteration", f"{ccd * 1e3:.1f} ms (step fraction {alpha:.3g} of a mean update)"),
        ("contact per iteration", f"{per_iteration * 1e3:.1f} ms"),
        ("run's Newton iteration", f"{iteration_s * 1e3:.0f} ms ({iterations} iterations {t0 / 3600:.4g}-{t1 / 3600:.4g} h)"),
        # a barrier run's iterations already hold the contact cost; a packing run's do not
        ("contact share", f"{100 * per_iteration / (iteration_s if with_barrier else iteration_s + per_iteration):.1f} %"
                          f" of an iteration (target <= 30 %)"),
    ]
    text = "| quantity | value |\n|---|---|\n" + "\n".join(f"| {a} | {b} |" for a, b in rows) + "\n"
    print(text)
    results = ROOT / "bench" / "results"
    results.mkdir(exist_ok=True)
    (results / "barrier.md").write_text(f"bench/bench_barrier.py --run {args.run} --time-h {args.time_h}\n\n" + text)


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    main()
