# ruff: noqa: E501
"""FEniCSx engine vs bespoke engine: one 900 s step on TissueFolding's Exp48hr-noPeri_08.mesh
(3576 nodes, 5440 prisms) with demos/wing_disc_ecm.toml's materials, drag, explicit ECM/actin,
growth maps and boundary conditions, without contact (not on the FEniCSx engine yet), both
engines built from the same scenario in the same run.

    PYTHONPATH=$PWD python bench/bench_fenicsx_engine.py [--repeats 3] [--data-dir /work/shared/data]
        [--linear-solver auto|mumps|mumps_lu|cholmod|cg_gamg] [--petsc KEY=VALUE ...] [--jit]

Each engine's step is timed ``--repeats`` times from the same start (median reported; the
machine is shared and noisy); per Newton iteration it splits assembly (elastic residual +
Jacobian, drag, PtAP for FEniCSx) from the linear solve: factorization (PETSc's PCSetUp, numeric
only after the first) and solve. The FEniCSx engine's build time includes its JIT compile or
cache load; ``--jit`` also builds it in two fresh processes with an empty DOLFINx cache
(XDG_CACHE_HOME): the first JIT compile, then a cached start. The BLAS that PETSc's solvers
call is printed (Debian's default is the reference netlib BLAS; OpenBLAS makes MUMPS's and
CHOLMOD's dense kernels 2-3x faster: see docs/performance.md).

The figures it gave are in docs/bench_measurements.md.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "demos" / "wing_disc_ecm.toml"


def _scenario(data_dir, engine: str, petsc: dict, linear_solver: str = "auto"):
    from morphofold.config.loader import load_scenario

    sc = load_scenario(SCENE, data_dir=data_dir)
    solver = sc.solver.model_copy(update={"engine": engine, "petsc_options": petsc,
                                          "fenicsx_linear_solver": linear_solver})
    contact = sc.contact.model_copy(update={"packing": False, "adhesion": False, "collapse": False})
    return sc.model_copy(update={"solver": solver, "contact": contact})


def _bench(engine_name: str, data_dir, repeats: int, petsc: dict, linear_solver: str = "auto"):
    from morphofold.bespoke.linear import make_solver
    from morphofold.convergence import NewtonOptions
    from morphofold.simulation.setup import build_engine, build_mesh
    from morphofold.simulation.stepper import advance
    from morphofold.state import TissueState

    sc = _scenario(data_dir, engine_name, petsc, linear_solver)
    mesh = build_mesh(sc, data_dir=data_dir)
    t = time.perf_counter()
    model = build_engine(sc, mesh)
    build_s = time.perf_counter() - t
    s = sc.solver
    options = NewtonOptions(update_tolerance_um=s.update_tolerance_um, residual_rtol=s.residual_tolerance,
                            max_iterations=s.max_newton_iterations, update_criterion=s.update_criterion,
                            inversion_backtracks=s.inversion_backtracks)
    linear = make_solver(s.linear_solver)
    start = TissueState.initial(mesh.positions_um, mesh.num_elements, sc.time.start_s)
    for updater in model.state_updaters:  # pin the growth maps as the run would
        start = updater.before_step(model, start, sc.time.step_s)
    runs, cpus = [], []
    for k in range(repeats + 1):  # the first run warms up (JAX compile, MUMPS first analysis)
        t, c = time.perf_counter(), time.process_time()
        state, report = advance(model, start, sc.time.step_s, linear_solver=linear, options=options)
        wall = time.perf_counter() - t
        if k:
            runs.append((wall, report))
            cpus.append(time.process_time() - c)
    wall = statistics.median(w for w, _ in runs)
    report = min(runs, key=lambda r: abs(r[0] - wall))[1]
    it = max(report.newton_iterations, 1)
    tm = report.timings_s
    linear_s = tm.get("factorization", 0.0) + tm.get("solve", 0.0)
    name = getattr(model, "linear_solver_name", s.linear_solver)
    # per Newton iteration, CPU s (FEniCSx engine only): medians over the repeats of each part
    cpu_parts = {}
    if all(f"{part}_cpu" in r.timings_s for _, r in runs for part in ("assembly", "factorization", "solve")):
        for part in ("assembly", "factorization", "solve"):
            cpu_parts[part] = statistics.median(r.timings_s[f"{part}_cpu"] / max(r.newton_iterations, 1) for _, r in runs)
    return dict(engine=f"{engine_name} ({name})", build_s=build_s, step_s=wall, iterations=report.newton_iterations,
                substeps=report.substeps, assembly_per_it=tm.get("assembly", 0.0) / it, linear_per_it=linear_s / it,
                factorization_per_it=tm.get("factorization", 0.0) / it, solve_per_it=tm.get("solve", 0.0) / it,
                cpu_parts=cpu_parts,
                steps=[w for w, _ in runs], cpu_s=statistics.median(cpus),
                dofs=mesh.num_dofs, free=int(model.reduced.num_reduced), positions=state.positions_um,
                fg=state.growth_gradients, reference=mesh.positions_um)


def petsc_blas() -> str:
    """The BLAS library mapped into this process (what PETSc, MUMPS and CHOLMOD call)."""
    import re

    libs = set()
    for line in Path("/proc/self/maps").read_text().splitlines():
        m = re.search(r"(/\S*(?:blas|blis|mkl)\S*\.so\S*)", line)
        if m:
            libs.add(Path(m.group(1)).resolve().name)
    return ", ".join(sorted(libs)) or "unknown"


def _jit_build_times(data_dir) -> tuple[float, float]:
    """Build time of the FEniCSx engine in a fresh process with an empty JIT cache, then again
    (cached), seconds."""
    import os
    import subprocess
    import sys
    import tempfile

    code = (f"import time, sys; sys.argv = ['x']; import bench_fenicsx_engine as b; "
            f"from morphofold.simulation.setup import build_engine, build_mesh; "
            f"sc = b._scenario({str(data_dir)!r}, 'fenicsx', {{}}); mesh = build_mesh(sc, data_dir={str(data_dir)!r}); "
            f"t = time.perf_counter(); build_engine(sc, mesh); print('BUILD', time.perf_counter() - t)")
    times = []
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "XDG_CACHE_HOME": cache,
               "PYTHONPATH": os.pathsep.join([str(ROOT), str(ROOT / "bench"), os.environ.get("PYTHONPATH", "")])}
        for _ in range(2):
            out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
            times.append(float(out.stdout.split("BUILD")[-1]))
    return times[0], times[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--data-dir", default="/work/shared/data")
    ap.add_argument("--petsc", nargs="*", default=[], help="PETSc options KEY=VALUE for the FEniCSx engine")
    ap.add_argument("--linear-solver", default="auto", help="[solver] fenicsx_linear_solver")
    ap.add_argument("--jit", action="store_true", help="also time the first JIT compile and a cached start")
    args = ap.parse_args()
    petsc = dict(kv.split("=", 1) for kv in args.petsc)
    results = [_bench("fenicsx", args.data_dir, args.repeats, petsc, args.linear_solver),
               _bench("bespoke", args.data_dir, args.repeats, {})]
    fx, bs = results
    print(f"Exp48hr-noPeri_08, one 900 s step, {fx['dofs']} DOFs ({fx['free']} free), median of {args.repeats}")
    print(f"PETSc options: {petsc or 'defaults'}; BLAS: {petsc_blas()}")
    print("| engine | build s | step s (each) | Newton it. | sub-steps | assembly s/it | factorization s/it | "
          "solve s/it | step / it. / linear solve | Newton it. / linear solve |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in results:
        per_it = r["step_s"] / max(r["iterations"], 1)
        each = ", ".join(f"{w:.2f}" for w in r["steps"])
        newton = (r["assembly_per_it"] + r["linear_per_it"]) / max(r["linear_per_it"], 1e-12)
        print(f"| {r['engine']} | {r['build_s']:.2f} | {r['step_s']:.3f} ({each}) | {r['iterations']} | {r['substeps']} | "
              f"{r['assembly_per_it']:.4f} | {r['factorization_per_it']:.4f} | {r['solve_per_it']:.4f} | "
              f"{per_it / max(r['linear_per_it'], 1e-12):.2f} | {newton:.2f} |")
    for r in results:
        c = r["cpu_parts"]
        if c:
            linear = c["factorization"] + c["solve"]
            print(f"{r['engine']} CPU s per Newton iteration (medians): assembly {c['assembly']:.4f}, factorization "
                  f"{c['factorization']:.4f}, solve {c['solve']:.4f}; Newton iteration / linear solve "
                  f"{(c['assembly'] + linear) / max(linear, 1e-12):.2f}")
    disp = np.abs(bs["positions"] - bs["reference"]).max()
    print(f"FEniCSx / bespoke step time: {fx['step_s'] / bs['step_s']:.2f} (wall, median), "
          f"CPU time {fx['cpu_s']:.3f} / {bs['cpu_s']:.3f} s = {fx['cpu_s'] / bs['cpu_s']:.2f}")
    print(f"agreement: max |x_fx - x_bespoke| = {np.abs(fx['positions'] - bs['positions']).max():.3g} µm "
          f"(displacement {disp:.3g} µm), max |Fg_fx - Fg_bespoke| = {np.abs(fx['fg'] - bs['fg']).max():.3g}")
    if args.jit:
        cold, cached = _jit_build_times(args.data_dir)
        print(f"FEniCSx engine build: first JIT compile {cold:.2f} s, cached start {cached:.2f} s")


if __name__ == "__main__":
    main()
