"""Contact benchmark (issue 5): contact detection + contact assembly vs one full time step on the
48 h half wing disc at ~12k prisms (built as bench/bench_engine.py does), with its apical surface
squeezed in a band across the disc so that packing pairs exist.

    PYTHONPATH=src python bench/bench_contact.py [--repeats 3] [--backend auto]

Measured (medians over --repeats; the machine is shared and noisy):
- detection: ``ContactModel.packing_terms`` (threshold grid, k-d tree search, shared-element
  filter, pair pattern extension) - once per step;
- bindings: ``ContactModel.before_step`` with adhesion and collapse on (their searches; the
  pairs found are not kept) - once per step; both include the side-length grid, which a real
  step computes once for both searches when adhesion moves no node;
- pair terms per Newton iteration: packing forces, their blocks and the extended-pattern matrix,
  minus the element-only assembly they replace (fastest of 5 x --repeats alternating runs);
- one full 900 s step (``advance``) with packing on, from the flat disc.
Contact share = (detection + bindings + iterations x pair terms) / step time, with the contact
parts timed on the squeezed disc and the step (and its Newton iterations) the first 900 s step
of the flat disc, as bench_engine.py times it. Target <= 10 %.
Writes a markdown table to stdout and bench/results/contact.md.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))

from bench_engine import LAYERS, SIDES_UM  # noqa: E402
from timing import median_time  # noqa: E402


def _squeezed_wing_disc(side_um: float, settings):
    from morphofold.bespoke.engine import BespokeEngine
    from morphofold.growth import UniformGrowth
    from morphofold.mesh import build_outline_mesh
    from morphofold.mesh.prism_mesh import ElementPlacement, NodeSurface

    mesh = build_outline_mesh("ellipse", length_x_um=84.0, width_y_um=46.0, target_side_um=side_um,
                              layers=LAYERS, half_domain=True)
    E = np.where(mesh.element_placement == ElementPlacement.APICAL, 100.0, 25.0)
    growth = UniformGrowth((0.05, 0.05, 0.0), 0.0, 0.0, 1e12, np.ones(mesh.num_elements, bool))
    model = BespokeEngine(mesh, youngs_modulus_pa=E, poisson_ratio=0.29, apical_viscosity_pa_s_per_um=16000.0,
                        basal_viscosity_pa_s_per_um=10.0, growth_sources=[growth], contact=settings)
    # squeeze the apical nodes radially in three discs of radius w around c:
    # r' = r - s w/pi sin(pi r/w), monotone (dr'/dr >= 1 - s > 0) and r'/r > 0, so no element
    # inverts; apical nodes two or more rows apart come within Δpack of each other
    x = mesh.positions_um.copy()
    apical = mesh.node_surface == NodeSurface.APICAL
    lo, hi = x[:, :2].min(axis=0), x[:, :2].max(axis=0)
    w, s = 6.0, 0.9
    for fx in (0.3, 0.5, 0.7):
        c = np.array([lo[0] + fx * (hi[0] - lo[0]), lo[1] + 0.3 * (hi[1] - lo[1])])
        d = x[:, :2] - c
        r = np.linalg.norm(d, axis=1)
        inside = apical & (r < w) & (r > 0)
        scale = 1.0 - s * w / np.pi * np.sin(np.pi * r[inside] / w) / r[inside]
        x[inside, :2] = c + d[inside] * scale[:, None]
    return mesh, model, model.reduced.enforce(x.reshape(-1)).reshape(-1, 3)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--backend", default="auto")
    args = ap.parse_args()
    from morphofold.bespoke.linear import make_solver
    from morphofold.config.schema.contact import ContactSection
    from morphofold.simulation.stepper import advance
    from morphofold.state import TissueState

    packing_only = ContactSection(packing=True, adhesion=False, collapse=False)
    mesh, model, x = _squeezed_wing_disc(SIDES_UM[1], packing_only)
    state = TissueState.initial(x, mesh.num_elements)
    fg = model.grown(x, state.growth_gradients, 0.0, 900.0)
    no_bindings = np.zeros((0, 2), np.int64)
    contact = model.contact

    def detect():
        contact._side_cache = None  # time the side-length grid too (it is cached per positions)
        return contact.packing_terms(x, fg, no_bindings)

    detect_s, terms = median_time(detect, args.repeats)
    assert terms is not None and terms.num_pairs > 0, "the squeezed disc should have packing pairs"

    binder = ContactSection(packing=False, adhesion=True, collapse=True)
    from morphofold.contact.model import ContactModel

    bind_model = ContactModel(mesh, binder, model.reduced, model.elastic.geometry.shape_gradients_ref,
                              model.elastic.geometry.element_volumes_um3)
    def bind():
        bind_model._side_cache = None  # its own grid: counted twice here, once in a real step
        return bind_model.before_step(model, state, 900.0)

    bind_s, bound = median_time(bind, args.repeats)

    problem = model.substep_system(x, fg, 900.0)
    xf = x.reshape(-1)
    problem.evaluate(xf, with_matrix=True)  # JIT compile
    g_e, K_e, _ = model.elastic.residual_and_tangent(x, fg)

    from morphofold.bespoke.assembly import BlockScatter, pair_dofs

    scatter = BlockScatter(model.assembler, [pair_dofs(terms.pairs)])  # once per pair set, as in a step

    def with_pairs():
        f_i, B = terms.forces(x)
        terms.nodal_forces(x, f_i)
        return scatter.matrix(K_e, problem.drag_diagonal_full, [terms.residual_blocks(B)])

    def without_pairs():
        return model.assembler.matrix(K_e, problem.drag_diagonal_full)

    # a difference of two ~30 ms timings of which ~2 ms differ: run them alternately and take the
    # fastest of each (the least disturbed by the other processes on the machine)
    times = {with_pairs: [], without_pairs: []}
    for _ in range(5 * args.repeats):
        for fn in times:
            t = time.perf_counter()
            fn()
            times[fn].append(time.perf_counter() - t)
    pair_s, plain_s = min(times[with_pairs]), min(times[without_pairs])
    pair_extra_s = pair_s - plain_s

    # one full step as bench_engine.py times it: the first 900 s step of the flat disc (packing on,
    # its detection included; the squeezed state is far from equilibrium and would need many
    # more Newton iterations, which is not a typical step)
    solver = make_solver(args.backend)
    flat = TissueState.initial(mesh.positions_um, mesh.num_elements)
    advance(model, flat, 900.0, linear_solver=solver)  # warm-up (symbolic analysis, caches)
    step_s, (_, report) = median_time(lambda: advance(model, flat, 900.0, linear_solver=solver), args.repeats)
    iters = report.newton_iterations
    contact_s = detect_s + bind_s + iters * pair_extra_s
    row = {
        "prisms": mesh.num_elements, "nodes": mesh.num_nodes, "packing_pairs": terms.num_pairs,
        "adhesion_and_collapse_found": int(bound.extras["contact.adhesion_pairs"].shape[0]
                                           + bound.extras["contact.collapse_pairs"].shape[0]),
        "detection_s": detect_s, "bindings_s": bind_s, "pair_terms_per_iteration_s": pair_extra_s,
        "element_assembly_s": plain_s, "step_s": step_s, "newton_iterations": iters,
        "backend": solver.name, "contact_share_percent": 100.0 * contact_s / step_s,
        "counts": report.counts,
    }
    table = "\n".join([
        "| prisms | packing pairs | detection (s) | adhesion+collapse search (s) | pair terms / iteration (s) | "
        "element assembly (s) | Newton its | step (s) | backend | contact share |",
        "|---|---|---|---|---|---|---|---|---|---|",
        f"| {row['prisms']} | {row['packing_pairs']} | {detect_s:.4f} | {bind_s:.4f} | {pair_extra_s:.5f} | "
        f"{plain_s:.4f} | {iters} | {step_s:.3f} | {row['backend']} | {row['contact_share_percent']:.1f} % |",
    ])
    import os

    print(table)
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    out = ROOT / "bench" / "results"
    out.mkdir(parents=True, exist_ok=True)
    (out / "contact.md").write_text(table + "\n")
    (out / "contact.json").write_text(json.dumps(row, indent=1))


if __name__ == "__main__":
    main()
