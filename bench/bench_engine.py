"""Engine benchmark (issue 2, Performance): assembly vs factorization, Newton iteration, time step,
peak memory and JIT compile time on the 48 h half wing disc at ~12k prisms and 4x / 16x finer,
plus one 900 s step on TissueFolding's Exp48hr-noPeri_08.mesh.

    python bench/bench_engine.py                  # all sizes, all installed backends
    python bench/bench_engine.py --sizes 1 --repeats 5
    python bench/bench_engine.py --tf-only

Each case runs in its own subprocess, so peak memory (ru_maxrss) and the JIT compile time are
those of a fresh process. Timings are medians over --repeats; the machine is shared and noisy.
Writes a markdown table to stdout and bench/results/engine.md.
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
from timing import median_time

ROOT = Path(__file__).resolve().parents[1]
LAYERS = [("basal_ecm", 0.5, 1), ("columnar", 12.5, 2), ("apical_actin", 0.5, 1)]
# target side lengths giving ~12k, ~48k, ~192k prisms on the 84 x 46 µm half ellipse
SIDES_UM = {1: 1.35, 4: 0.675, 16: 0.3375}


def _wing_disc_model(side_um):
    from morphofold.bespoke.engine import BespokeEngine
    from morphofold.growth import UniformGrowth
    from morphofold.mesh import build_outline_mesh
    from morphofold.mesh.prism_mesh import ElementPlacement

    mesh = build_outline_mesh("ellipse", length_x_um=84.0, width_y_um=46.0, target_side_um=side_um,
                              layers=LAYERS, half_domain=True)
    E = np.where(mesh.element_placement == ElementPlacement.APICAL, 100.0, 25.0)
    growth = UniformGrowth((0.05, 0.05, 0.0), 0.0, 0.0, 1e12, np.ones(mesh.num_elements, bool))
    return mesh, BespokeEngine(mesh, youngs_modulus_pa=E, poisson_ratio=0.29, apical_viscosity_pa_s_per_um=16000.0,
                             basal_viscosity_pa_s_per_um=10.0, growth_sources=[growth])


def _tf_model():
    from morphofold.bespoke.engine import BespokeEngine
    from morphofold.growth import UniformGrowth
    from morphofold.mesh.prism_mesh import ElementPlacement
    from morphofold.mesh.tissuefolding import read_tissuefolding_mesh

    mesh = read_tissuefolding_mesh("tissuefolding/meshes/Exp48hr-noPeri_08.mesh", symmetric_y=True)
    # morphogenesis_36h.modelinput: E apical 100, basal 25, mid 25 Pa; nu 0.29;
    # external viscosity apical 16000, basal 10 Pa s/µm; uniform growth instead of the grid maps
    E = np.where(mesh.element_placement == ElementPlacement.APICAL, 100.0, 25.0)
    growth = UniformGrowth((0.05, 0.05, 0.0), 0.0, 0.0, 1e12, np.ones(mesh.num_elements, bool))
    return mesh, BespokeEngine(mesh, youngs_modulus_pa=E, poisson_ratio=0.29, apical_viscosity_pa_s_per_um=16000.0,
                             basal_viscosity_pa_s_per_um=10.0, growth_sources=[growth])


def run_case(kind: str, size: int, backends: list[str], repeats: int) -> dict:
    """One case in this process (called in a subprocess by main)."""
    from morphofold.bespoke.linear import make_solver
    from morphofold.simulation.stepper import advance
    from morphofold.state import TissueState

    t0 = time.perf_counter()
    mesh, model = _tf_model() if kind == "tf" else _wing_disc_model(SIDES_UM[size])
    setup_s = time.perf_counter() - t0
    state = TissueState.initial(mesh.positions_um, mesh.num_elements)
    x = state.positions_um
    fg = model.grown(x, state.growth_gradients, 0.0, 900.0)
    problem = model.substep_system(x, fg, 900.0)
    xf = model.reduced.enforce(x.reshape(-1))
    t = time.perf_counter()
    problem.evaluate(xf, with_matrix=True)
    compile_s = time.perf_counter() - t  # first call: JIT compile + one evaluation
    problem.evaluate(xf, with_matrix=False)
    asm_s, ev = median_time(lambda: problem.evaluate(xf, with_matrix=True), repeats)
    kern_s, _ = median_time(lambda: model.elastic.residual_and_tangent(x, fg), repeats)
    res_s, _ = median_time(lambda: problem.evaluate(xf, with_matrix=False), repeats)
    out = {
        "case": "Exp48hr-noPeri_08.mesh" if kind == "tf" else f"wing disc x{size}",
        "prisms": mesh.num_elements, "nodes": mesh.num_nodes, "dofs": model.reduced.num_reduced,
        "nnz": model.assembler.nnz, "setup_s": setup_s, "compile_s": compile_s,
        "assembly_s": asm_s, "kernel_s": kern_s, "residual_only_s": res_s, "backends": {},
    }
    for name in backends:
        solver = make_solver(name)
        first_s, fac = median_time(lambda: solver.factorize(ev.matrix), 1)
        refac_s, fac = median_time(lambda: solver.factorize(ev.matrix), repeats)
        solve_s, dx = median_time(lambda: fac.solve(ev.residual), repeats)
        # one full time step (Newton from x_{n-1}); the first step of the run
        step_s, (new, report) = median_time(
            lambda: advance(model, state, 900.0, linear_solver=solver, options=__import__(
                "morphofold.convergence", fromlist=["NewtonOptions"]).NewtonOptions()), repeats)
        iters = report.newton_iterations
        out["backends"][name] = {
            "first_factorization_s": first_s, "factorization_s": refac_s, "solve_s": solve_s,
            "newton_iteration_s": asm_s + refac_s + solve_s, "step_s": step_s, "newton_iterations": iters,
            "assembly_over_factorization": asm_s / refac_s,
        }
    out["peak_rss_mib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="1,4,16", help="refinement factors of the ~12k prism wing disc")
    ap.add_argument("--backends", default="", help="comma list (default: all installed)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--tf-only", action="store_true")
    ap.add_argument("--case", help=argparse.SUPPRESS)  # internal: run one case, print JSON
    args = ap.parse_args()
    from morphofold.bespoke.linear import available_solvers

    backends = [b for b in args.backends.split(",") if b] or available_solvers()
    if args.case:
        kind, size = args.case.split(":")
        print("RESULT " + json.dumps(run_case(kind, int(size), backends, args.repeats)))
        return
    cases = [("tf", 1)] + ([] if args.tf_only else [("disc", int(s)) for s in args.sizes.split(",")])
    results = []
    for kind, size in cases:
        bk = backends
        if size >= 16:  # the other backends take minutes per factorization at ~400k DOF
            bk = backends[:1]
        elif size >= 4:
            bk = backends[:2]
        cmd = [sys.executable, __file__, "--case", f"{kind}:{size}", "--repeats", str(args.repeats),
               "--backends", ",".join(bk)]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        line = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
        if proc.returncode != 0 or not line:
            print(f"case {kind}:{size} failed:\n{proc.stderr[-2000:]}", file=sys.stderr)
            continue
        results.append(json.loads(line[0][7:]))
        print(f"done {kind}:{size}", file=sys.stderr)
    rows = ["| case | prisms | DOF | nnz | JIT compile (s) | assembly (s) | backend | factorization (s) | "
            "first factorization (s) | assembly / factorization | Newton iteration (s) | time step (s) | "
            "Newton its | peak RSS (MiB) |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        for name, b in r["backends"].items():
            rows.append(
                f"| {r['case']} | {r['prisms']} | {r['dofs']} | {r['nnz']} | {r['compile_s']:.2f} | {r['assembly_s']:.3f} | "
                f"{name} | {b['factorization_s']:.3f} | {b['first_factorization_s']:.3f} | "
                f"{b['assembly_over_factorization']:.2f} | "
                f"{b['newton_iteration_s']:.3f} | {b['step_s']:.3f} | {b['newton_iterations']} | {r['peak_rss_mib']:.0f} |")
    table = "\n".join(rows)
    print(table)
    out = ROOT / "bench" / "results"
    out.mkdir(parents=True, exist_ok=True)
    (out / "engine.md").write_text(table + "\n")
    (out / "engine.json").write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
