"""IPC barrier benchmark (issue 21): the contact cost of one Newton iteration with [contact.barrier]
against the cost of the whole iteration, on a run's state (5440 prisms) or on a squeezed disc
(5440 or ~48k prisms), and the binding admissibility check per candidate.

    PYTHONPATH=$PWD python bench/bench_barrier.py --run OUT [--time-h 64] [--repeats 5]
    PYTHONPATH=$PWD python bench/bench_barrier.py --squeezed tf,0.54 [--repeats 3]

--run OUT: an output folder of ``morphofold run demos/wing_disc_ecm.toml`` (packing or barrier):
the checkpoint nearest to --time-h gives the positions and the bindings (adhesion, collapse),
the next checkpoint the direction of the update, summary.json the
wall time of a Newton iteration of that run (its steps' wall seconds over their iterations; for a
barrier run the contact share is of that iteration, for a packing run of the iteration plus the
barrier's cost).

--squeezed: TissueFolding's 48 h half disc (``tf``, 5440 prisms) and the 84 x 46 µm half ellipse
of bench/bench_engine.py at a target side (µm; 0.54: ~48k prisms), their apical surfaces squeezed in-plane
in three discs (as bench/bench_contact.py squeezes them) so that barrier pairs exist; the update
is the squeeze's next increment. The iteration is timed on the bespoke engine with the barrier
on: one evaluation with the matrix (the parts' residuals, the active set, the pair blocks
scattered into K), the factorization and the solve of its default backend, plus the CCD.

Timed per Newton iteration (medians of --repeats):
- broad + narrow phase: ``NormalCollisions.build`` (the active set at d̂), once per iterate;
- barrier assembly: gradient (``residual``) and PSD-projected pair blocks (``tangent``);
- CCD: ``compute_collision_free_stepsize`` of an update (--run: the checkpoint-to-checkpoint
  displacement scaled to the mean update of a Newton iteration of the run, |Δx| / iterations);
- surface build (once per binding set, not per iteration);
- binding check per candidate (between steps, with the barrier on): the whole welded surface
  rebuilt and tested (before issue 21's follow-up) against ``BindingSurfaceCheck.admits`` (the
  faces the move touches), on pairs of surface nodes 0.5-2 µm apart moved to their mid-point.
Writes a markdown table to stdout and bench/results/barrier.md (barrier_squeezed.md).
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


def _binding_check_cost(mesh, x: np.ndarray, bindings: np.ndarray, count: int = 20):
    """(s per candidate rebuilding the whole welded surface, s per candidate with
    ``BindingSurfaceCheck.admits``, s for its set-up once per update, candidates, verdicts equal):
    pairs of free surface nodes 0.5-2 µm apart, each moved alone to its mid-point."""
    import ipctk

    from morphofold.contact.surface import BindingSurfaceCheck, CollisionSurface, surface_triangles

    sym = mesh.node_on_symmetry_line
    tri = surface_triangles(mesh.elements, sym)
    free = np.setdiff1d(np.unique(tri), bindings.ravel())
    rng = np.random.default_rng(0)
    candidates = []
    while len(candidates) < count:
        i = int(rng.choice(free))
        d = np.linalg.norm(x[free] - x[i], axis=1)
        near = free[(d > 0.5) & (d < 2.0)]
        if near.size:
            candidates.append((i, int(rng.choice(near))))
    t = time.perf_counter()
    held_surface = CollisionSurface(mesh.positions_um, mesh.elements, sym, bindings, triangles=tri)
    check = BindingSurfaceCheck(mesh.positions_um, mesh.elements, sym, bindings, x, triangles=tri,
                                held_surface=held_surface)
    clean = check.starts_clean  # the whole-surface test of the state before the update
    setup_s = time.perf_counter() - t
    whole_s = local_s = 0.0
    same = True
    for i, j in candidates:
        y = x.copy()
        y[i] = y[j] = 0.5 * (x[i] + x[j])
        t = time.perf_counter()
        s = CollisionSurface(mesh.positions_um, mesh.elements, sym, np.concatenate([bindings, [[i, j]]]))
        whole = not ipctk.has_intersections(s.mesh, s.vertices(y))
        whole_s += time.perf_counter() - t
        t = time.perf_counter()
        local = check.admits(y, [(i, j)])
        local_s += time.perf_counter() - t
        same &= whole == local
    n = len(candidates)
    return whole_s / n, local_s / n, setup_s, n, same, clean


def _binding_rows(mesh, x, bindings) -> list:
    whole, local, setup, n, same, clean = _binding_check_cost(mesh, x, bindings)
    return [("binding check per candidate (between steps)",
             f"{whole * 1e3:.0f} ms rebuilding the welded surface, {local * 1e3:.1f} ms on the faces the move "
             f"touches ({n} candidates, verdicts {'equal' if same else 'DIFFER'}; start clean: {clean}); "
             f"{setup * 1e3:.0f} ms once per update")]


def run_state(args) -> None:
    """The contact cost per iteration at a state of a run of demos/wing_disc_ecm.toml."""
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
    ] + _binding_rows(mesh, x0, bindings)
    text = "| quantity | value |\n|---|---|\n" + "\n".join(f"| {a} | {b} |" for a, b in rows) + "\n"
    print(text)
    results = ROOT / "bench" / "results"
    results.mkdir(exist_ok=True)
    (results / "barrier.md").write_text(f"bench/bench_barrier.py --run {args.run} --time-h {args.time_h}\n\n" + text)


def _squeeze(mesh, strength: float) -> np.ndarray:
    """The apical nodes squeezed radially in three discs of radius w = 6 µm (bench_contact.py's
    map r' = r - s w/pi sin(pi r/w): monotone, no element inverts, the surface stays flat and
    intersection-free while apical nodes come within d̂ of faces two or more rows away)."""
    from morphofold.mesh.prism_mesh import NodeSurface

    x = mesh.positions_um.copy()
    apical = mesh.node_surface == NodeSurface.APICAL
    lo, hi = x[:, :2].min(axis=0), x[:, :2].max(axis=0)
    w = 6.0
    for fx in (0.3, 0.5, 0.7):
        c = np.array([lo[0] + fx * (hi[0] - lo[0]), lo[1] + 0.3 * (hi[1] - lo[1])])
        d = x[:, :2] - c
        r = np.linalg.norm(d, axis=1)
        inside = apical & (r < w) & (r > 0)
        scale = 1.0 - strength * w / np.pi * np.sin(np.pi * r[inside] / w) / r[inside]
        x[inside, :2] = c + d[inside] * scale[:, None]
    return x


def _squeezed_case(kind: str, repeats: int) -> dict:
    """One Newton iteration on the squeezed disc with the barrier on, and its contact parts."""
    from dataclasses import replace

    import ipctk
    from bench_engine import LAYERS

    from morphofold.bespoke.engine import BespokeEngine
    from morphofold.bespoke.linear import make_solver
    from morphofold.config.schema.contact import ContactSection
    from morphofold.growth import UniformGrowth
    from morphofold.mesh import build_outline_mesh
    from morphofold.mesh.prism_mesh import ElementPlacement
    from morphofold.mesh.tissuefolding import read_tissuefolding_mesh

    if kind == "tf":
        mesh = read_tissuefolding_mesh("tissuefolding/meshes/Exp48hr-noPeri_08.mesh", symmetric_y=True)
    else:
        mesh = build_outline_mesh("ellipse", length_x_um=84.0, width_y_um=46.0, target_side_um=float(kind),
                                  layers=LAYERS, half_domain=True)
    E = np.where(mesh.element_placement == ElementPlacement.APICAL, 100.0, 25.0)  # the demo's moduli
    growth = UniformGrowth((0.05, 0.05, 0.0), 0.0, 0.0, 1e12, np.ones(mesh.num_elements, bool))
    model = BespokeEngine(mesh, youngs_modulus_pa=E, poisson_ratio=0.29, apical_viscosity_pa_s_per_um=16000.0,
                          basal_viscosity_pa_s_per_um=10.0, growth_sources=[growth],
                          contact=ContactSection(barrier=True))
    x0 = model.reduced.enforce(_squeeze(mesh, 0.96).reshape(-1)).reshape(-1, 3)
    x1 = model.reduced.enforce(_squeeze(mesh, 0.97).reshape(-1)).reshape(-1, 3)
    fg = model.grown(x0, np.tile(np.eye(3), (mesh.num_elements, 1, 1)), 0.0, 900.0)
    t = time.perf_counter()
    problem = model.substep_system(x0, fg, 900.0)  # prepares the barrier: its surface, the pairs at x0
    prepare_s = time.perf_counter() - t
    barrier = problem.prepared.term("barrier")
    surface = barrier.surface
    assert not ipctk.has_intersections(surface.mesh, surface.vertices(x0)), "the squeezed disc intersects"
    xf, update = x0.reshape(-1), (x1 - x0).reshape(-1)
    with_barrier = problem.prepared
    without = replace(with_barrier, terms=tuple(p for p in with_barrier.terms if p is not barrier),
                      names=tuple(n for n in with_barrier.names if n != "barrier"))

    def evaluate(prepared):
        problem.prepared = prepared
        barrier._key = None  # a new iterate: the active set is rebuilt
        return problem.evaluate(xf, with_matrix=True)

    evaluate(with_barrier)  # JIT compile, the block pattern
    evaluate(without)
    eval_s, ev = median_time(lambda: evaluate(with_barrier), repeats)
    plain_s, _ = median_time(lambda: evaluate(without), repeats)
    problem.prepared = with_barrier
    solver = make_solver("auto")
    solver.factorize(ev.matrix)
    factor_s, fac = median_time(lambda: solver.factorize(ev.matrix), repeats)
    solve_s, _ = median_time(lambda: fac.solve(ev.residual), repeats)

    def broad_phase():
        barrier._key = None
        barrier._active(xf)

    broad_s, _ = median_time(broad_phase, repeats)
    terms_s, _ = median_time(lambda: (barrier.residual(xf), barrier.tangent(xf)), repeats)  # active set cached
    ccd_s, alpha = median_time(lambda: barrier.max_step_fraction(xf, update), repeats)
    iteration_s = eval_s + factor_s + solve_s + ccd_s
    contact_s = (eval_s - plain_s) + ccd_s  # everything the barrier adds to an iteration
    whole, local, setup, n, same, clean = _binding_check_cost(mesh, x0, np.zeros((0, 2), np.int64))
    return {
        "case": "Exp48hr-noPeri_08" if kind == "tf" else f"half ellipse, side {kind} µm", "prisms": mesh.num_elements,
        "dofs": model.reduced.num_reduced, "surface_vertices": surface.num_vertices,
        "surface_triangles": int(surface.faces.shape[0]), "pairs": barrier.active_pairs,
        "dhat_um": barrier.term.activation_distance_um, "prepare_s": prepare_s, "broad_s": broad_s,
        "terms_s": terms_s, "scatter_s": max(eval_s - plain_s - broad_s - terms_s, 0.0), "ccd_s": ccd_s,
        "alpha": alpha, "evaluate_s": eval_s, "factorization_s": factor_s, "solve_s": solve_s,
        "backend": solver.name, "iteration_s": iteration_s, "contact_s": contact_s,
        "share_percent": 100.0 * contact_s / iteration_s, "binding_whole_s": whole, "binding_local_s": local,
        "binding_setup_s": setup, "binding_candidates": n, "binding_verdicts_equal": same,
    }


def squeezed(args) -> None:
    rows = [_squeezed_case(kind, args.repeats) for kind in args.squeezed.split(",")]
    head = ("| case | prisms | DOF | surface tri | pairs (d̂ µm) | broad+narrow ms | gradient+Hessian ms | "
            "block scatter ms | CCD ms | contact ms | iteration ms (eval + factor + solve + CCD) | contact share | "
            "binding check per candidate: whole / local ms |\n|" + "---|" * 13 + "\n")
    body = "".join(
        f"| {r['case']} | {r['prisms']} | {r['dofs']} | {r['surface_triangles']} | {r['pairs']} ({r['dhat_um']:.3g}) | "
        f"{r['broad_s'] * 1e3:.0f} | {r['terms_s'] * 1e3:.0f} | {r['scatter_s'] * 1e3:.0f} | {r['ccd_s'] * 1e3:.0f} | "
        f"{r['contact_s'] * 1e3:.0f} | {r['iteration_s'] * 1e3:.0f} ({r['evaluate_s'] * 1e3:.0f} + "
        f"{r['factorization_s'] * 1e3:.0f} + {r['solve_s'] * 1e3:.0f} + {r['ccd_s'] * 1e3:.0f}, {r['backend']}) | "
        f"{r['share_percent']:.1f} % | {r['binding_whole_s'] * 1e3:.0f} / {r['binding_local_s'] * 1e3:.1f} "
        f"({r['binding_candidates']}, {'equal' if r['binding_verdicts_equal'] else 'DIFFER'}) |\n"
        for r in rows)
    text = head + body
    print(text)
    print(json.dumps(rows, indent=1))
    results = ROOT / "bench" / "results"
    results.mkdir(exist_ok=True)
    (results / "barrier_squeezed.md").write_text(f"bench/bench_barrier.py --squeezed {args.squeezed}\n\n" + text)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--run", type=Path, help="output folder of demos/wing_disc_ecm.toml")
    ap.add_argument("--time-h", type=float, default=64.0)
    ap.add_argument("--squeezed", help="comma list of squeezed discs: tf (5440 prisms) or the half ellipse's "
                                       "target side in µm (0.54: ~48k prisms)")
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    if (args.run is None) == (args.squeezed is None):
        ap.error("give --run OUT or --squeezed tf,0.54")
    if args.run is not None:
        run_state(args)
    else:
        squeezed(args)


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    main()
