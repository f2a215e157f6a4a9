"""PETSc linear solvers for the FEniCSx engine's reduced Jacobian K_r = Pᵀ K P, by measurement.

    PYTHONPATH=$PWD python bench/bench_fenicsx_linear_solvers.py --cases tf,disc1 [--configs NAME,...]
    PYTHONPATH=$PWD python bench/bench_fenicsx_linear_solvers.py --cases disc16 --configs cg_gamg --step
    PYTHONPATH=$PWD python bench/bench_fenicsx_linear_solvers.py --cases side0.163 --configs engine_cg_gamg --step

``--configs engine_NAME`` (with ``--step``) runs the engine's own linear solver NAME (the scenario's
``run.fenicsx_linear_solver``), e.g. ``engine_cg_gamg``: CG + GAMG at rtol 1e-6 with the rigid-body
near-nullspace.

Cases: ``tf`` = TissueFolding's Exp48hr-noPeri_08.mesh (3576 nodes, 5440 prisms, 10.7k DOF);
``sideH`` = the gmsh 48 h half wing disc (84 x 46 µm half ellipse; basal ECM 0.5 µm x 1 row,
columnar 12.5 µm x 2, apical actin 0.5 µm x 1) at target side H µm: side1.12 23k DOF, side0.565
90k, side0.265 ~410k (``discN``: side 1.35/sqrt(N) µm, disc1 = 15.9k DOF). Materials and drag as morphogenesis_36h (E apical 100,
basal/mid 25 Pa, ν 0.29, η apical 16000, basal 10 Pa·s/µm), uniform in-plane growth 5 %/h,
Δt = 900 s: the matrix is the first Newton iteration's K_r of that step (SPD).

Each case runs in its own process (peak memory is that case's). For each configuration (a named
set of PETSc options, ``CONFIGS``) a fresh KSP on the same K_r:

* setup: the first ``PCSetUp`` (ordering + symbolic + numeric factorization, or the AMG
  hierarchy),
* refactor: ``PCSetUp`` after new values on the same nonzero pattern (K_r reassembled at another
  iterate, as the next Newton iteration does): PETSc keeps the symbolic factorization (MUMPS's
  analysis, CHOLMOD's symbolic) when the Mat's nonzero state is unchanged, which MatPtAP with
  MAT_REUSE_MATRIX guarantees; for GAMG it is a full re-setup unless ``pc_gamg_reuse_interpolation``,
* solve: one KSPSolve (for iterative configs: to relative residual 1e-10, with the iterations),
* peak MiB: RSS high-water mark during setup + solve minus the RSS before.

With ``--step`` the case instead times whole 900 s steps of the engine (``solve_substep``) with
that configuration's options: step time, Newton iterations, the engine's assembly /
factorization / solve split and the process's peak RSS (VmHWM) — the DOF vs time and memory table
of docs/performance.md. Results print as markdown rows.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
LAYERS = [("basal_ecm", 0.5, 1), ("columnar", 12.5, 2), ("apical_actin", 0.5, 1)]
BASE_SIDE_UM = 1.35
RESULTS = ROOT / "bench" / "results"

#: named PETSc option sets (the KSP/PC part; SNES options are the engine's)
CONFIGS = {
    "mumps_lu": {"ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": "mumps"},
    "mumps_lu_metis": {"ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": "mumps",
                       "mat_mumps_icntl_7": "5"},
    "mumps_lu_amd": {"ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": "mumps",
                     "mat_mumps_icntl_7": "0"},
    "mumps_lu_scotch": {"ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": "mumps",
                        "mat_mumps_icntl_7": "3"},
    "mumps_lu_pord": {"ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": "mumps",
                      "mat_mumps_icntl_7": "4"},
    "mumps_chol": {"ksp_type": "preonly", "pc_type": "cholesky", "pc_factor_mat_solver_type": "mumps"},
    "mumps_chol_metis": {"ksp_type": "preonly", "pc_type": "cholesky", "pc_factor_mat_solver_type": "mumps",
                         "mat_mumps_icntl_7": "5"},
    "mumps_chol_amd": {"ksp_type": "preonly", "pc_type": "cholesky", "pc_factor_mat_solver_type": "mumps",
                       "mat_mumps_icntl_7": "0"},
    "mumps_chol_scotch": {"ksp_type": "preonly", "pc_type": "cholesky", "pc_factor_mat_solver_type": "mumps",
                          "mat_mumps_icntl_7": "3"},
    "mumps_chol_pord": {"ksp_type": "preonly", "pc_type": "cholesky", "pc_factor_mat_solver_type": "mumps",
                        "mat_mumps_icntl_7": "4"},
    "cholmod": {"ksp_type": "preonly", "pc_type": "cholesky", "pc_factor_mat_solver_type": "cholmod"},
    "umfpack": {"ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": "umfpack"},
    "superlu": {"ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": "superlu"},
    "superlu_dist": {"ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": "superlu_dist"},
    "petsc_chol_nd": {"ksp_type": "preonly", "pc_type": "cholesky", "pc_factor_mat_ordering_type": "nd"},
    "cg_gamg": {"ksp_type": "cg", "pc_type": "gamg", "ksp_rtol": "1e-10", "ksp_atol": "0"},
    "cg_gamg_rtol6": {"ksp_type": "cg", "pc_type": "gamg", "ksp_rtol": "1e-6", "ksp_atol": "0"},
    "cg_gamg_reuse": {"ksp_type": "cg", "pc_type": "gamg", "ksp_rtol": "1e-10", "ksp_atol": "0",
                      "pc_gamg_reuse_interpolation": "true"},
    "cg_hypre": {"ksp_type": "cg", "pc_type": "hypre", "pc_hypre_type": "boomeramg", "ksp_rtol": "1e-10",
                 "ksp_atol": "0", "pc_hypre_boomeramg_strong_threshold": "0.5"},
    "gmres_gamg": {"ksp_type": "gmres", "pc_type": "gamg", "ksp_rtol": "1e-10", "ksp_atol": "0"},
    "cg_icc": {"ksp_type": "cg", "pc_type": "icc", "ksp_rtol": "1e-10", "ksp_atol": "0"},
}
DIRECT = ["mumps_lu", "mumps_lu_metis", "mumps_lu_amd", "mumps_lu_scotch", "mumps_lu_pord", "mumps_chol",
          "mumps_chol_metis", "mumps_chol_amd", "mumps_chol_scotch", "mumps_chol_pord", "cholmod", "umfpack",
          "superlu", "superlu_dist", "petsc_chol_nd"]
ITERATIVE = ["cg_gamg", "cg_gamg_reuse", "gmres_gamg", "cg_hypre", "cg_icc"]


def _rss_mib() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def _peak_mib() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def _reset_peak() -> None:
    Path("/proc/self/clear_refs").write_text("5")


def _blas() -> str:
    import re

    libs = set()
    for line in Path("/proc/self/maps").read_text().splitlines():
        m = re.search(r"(/\S*blas\S*\.so\S*)", line)
        if m:
            libs.add(Path(m.group(1)).resolve().name)
    return ",".join(sorted(libs))


def _save(row: dict) -> None:
    """Append a result to bench/results/fenicsx_linear_solvers.jsonl (git-ignored)."""
    RESULTS.mkdir(exist_ok=True)
    with open(RESULTS / "fenicsx_linear_solvers.jsonl", "a") as f:
        f.write(json.dumps(row) + "\n")


def _engine(case: str, petsc: dict | None = None, linear_solver: str = "auto"):
    from morphofold.fenicsx.engine import FenicsxEngine
    from morphofold.growth import UniformGrowth
    from morphofold.mesh.prism_mesh import ElementPlacement

    if case == "tf":
        from morphofold.mesh.tissuefolding import read_tissuefolding_mesh

        mesh = read_tissuefolding_mesh("tissuefolding/meshes/Exp48hr-noPeri_08.mesh", symmetric_y=True,
                                       data_dir="/work/shared/data")
    else:
        from morphofold.mesh import build_outline_mesh

        side = float(case.removeprefix("side")) if case.startswith("side") else \
            BASE_SIDE_UM / np.sqrt(float(case.removeprefix("disc")))
        mesh = build_outline_mesh("ellipse", length_x_um=84.0, width_y_um=46.0, target_side_um=side, layers=LAYERS,
                                  half_domain=True)
    E = np.where(mesh.element_placement == ElementPlacement.APICAL, 100.0, 25.0)
    growth = UniformGrowth((0.05, 0.05, 0.0), 0.0, 0.0, 1e12, np.ones(mesh.num_elements, bool))
    t = time.perf_counter()
    engine = FenicsxEngine(mesh, youngs_modulus_pa=E, poisson_ratio=0.29, apical_viscosity_pa_s_per_um=16000.0,
                           basal_viscosity_pa_s_per_um=10.0, growth_sources=[growth], petsc_options=petsc,
                           linear_solver=linear_solver)
    build_s = time.perf_counter() - t
    return mesh, engine, build_s


def _first_step_inputs(mesh, engine, dt_s=900.0):
    x0 = mesh.positions_um
    fg0 = np.broadcast_to(np.eye(3), (mesh.num_elements, 3, 3)).copy()
    fg = engine.grown(x0, fg0, 0.0, dt_s)
    return x0, fg, dt_s


def matrix_case(case: str, configs: list[str], repeats: int) -> list[dict]:
    from petsc4py import PETSc

    from morphofold.fenicsx.linear_solvers import rigid_body_modes, set_near_nullspace

    mesh, engine, build_s = _engine(case)
    x0, fg, dt = _first_step_inputs(mesh, engine)
    system = engine.substep_system(x0, fg, dt)
    rl = system.rl
    _, _, K_r, g_r = engine.solver_for(rl)
    x_r = rl.create_reduced_vector()
    rl.set_reduced_from_positions(x_r, x0)
    system.residual(None, x_r, g_r)
    system.jacobian(None, x_r, K_r, None)
    # a second iterate, for new values on the same pattern
    x_r2 = x_r.copy()
    dx = K_r.createVecRight()
    rng = np.random.default_rng(0)
    dx.array[:] = 1e-3 * rng.standard_normal(dx.getLocalSize())
    x_r2.axpy(1.0, dx)
    set_near_nullspace(K_r, rigid_body_modes(rl, mesh.positions_um))
    rows = []
    n = K_r.getSize()[0]
    info = K_r.getInfo()
    for name in configs:
        prefix = f"bench_{name}_"
        opts = PETSc.Options()
        for k, v in CONFIGS[name].items():
            opts[prefix + k] = v
        setups, refactors, solves, its, peaks, resid = [], [], [], [], [], []
        refactors_cpu, solves_cpu = [], []
        failed = ""
        for _ in range(repeats):
            system.jacobian(None, x_r, K_r, None)
            rss0 = _rss_mib()
            _reset_peak()
            ksp = PETSc.KSP().create(engine.comm)
            ksp.setOptionsPrefix(prefix)
            ksp.setOperators(K_r)
            ksp.setFromOptions()
            try:
                t = time.perf_counter()
                ksp.setUp()
                setups.append(time.perf_counter() - t)
                system.jacobian(None, x_r2, K_r, None)  # new values, same pattern
                t, c = time.perf_counter(), time.process_time()
                ksp.getPC().setUp()  # PCSetUp sees the Mat's new state: numeric factorization only
                refactors.append(time.perf_counter() - t)
                refactors_cpu.append(time.process_time() - c)
                sol = g_r.duplicate()
                t, c = time.perf_counter(), time.process_time()
                ksp.solve(g_r, sol)
                solves.append(time.perf_counter() - t)
                solves_cpu.append(time.process_time() - c)
                its.append(ksp.getIterationNumber())
                r = g_r.duplicate()
                K_r.mult(sol, r)
                r.axpy(-1.0, g_r)
                resid.append(r.norm() / g_r.norm())
                if ksp.getConvergedReason() < 0:
                    failed = f"KSP reason {ksp.getConvergedReason()}"
            except PETSc.Error as exc:
                failed = f"PETSc error {exc.ierr}"
            peaks.append(_peak_mib() - rss0)
            ksp.destroy()
            if failed:
                break
        def med(a):
            return statistics.median(a) if a else float("nan")

        rows.append(dict(case=case, dofs=3 * mesh.num_nodes, reduced=n, nnz=int(info["nz_used"]),
                         config=name, setup_s=med(setups), refactor_s=med(refactors), solve_s=med(solves),
                         iterations=int(med(its)) if its else -1, rel_residual=med(resid),
                         peak_mib=peaks[0] if peaks else float('nan'),  # first: later ones reuse freed memory

                         failed=failed, build_s=build_s, refactor_cpu_s=med(refactors_cpu), solve_cpu_s=med(solves_cpu),
                         blas=_blas()))
        print("ROW " + json.dumps(rows[-1]), flush=True)
        _save(rows[-1])
    return rows


def step_case(case: str, config: str, steps: int) -> dict:
    from morphofold.convergence import NewtonOptions

    # "engine_NAME": the engine's own named linear solver (run.fenicsx_linear_solver = NAME, with its
    # options of morphofold.fenicsx.linear_solvers), not a bench option set on top of "auto"
    engine_solver = config.removeprefix("engine_") if config.startswith("engine_") else "auto"
    petsc = CONFIGS.get(config) if config != "default" and engine_solver == "auto" else None
    _reset_peak()
    t = time.perf_counter()
    mesh, engine, build_s = _engine(case, petsc, engine_solver)
    mesh_s = time.perf_counter() - t - build_s
    x, fg, dt = _first_step_inputs(mesh, engine)
    fg = np.broadcast_to(np.eye(3), (mesh.num_elements, 3, 3)).copy()
    walls, cpus, reports = [], [], []
    t_sim = 0.0
    for _ in range(steps):
        fg = engine.grown(x, fg, t_sim, t_sim + dt)
        t, c = time.perf_counter(), time.process_time()
        result, _ = engine.solve_substep(x, fg, dt, None, options=NewtonOptions())
        walls.append(time.perf_counter() - t)
        cpus.append(time.process_time() - c)
        reports.append(result)
        if not result.converged:
            break
        x = result.positions_flat.reshape(-1, 3)
        t_sim += dt
    last = reports[-1]
    tm = last.timings_s
    row = dict(case=case, dofs=3 * mesh.num_nodes, reduced=int(engine.reduced.num_reduced), config=config,
               linear_solver=engine.linear_solver_name, mesh_s=mesh_s, build_s=build_s,
               step_s=statistics.median(walls[1:] if len(walls) > 1 else walls), first_step_s=walls[0],
               step_cpu_s=statistics.median(cpus[1:] if len(cpus) > 1 else cpus), first_step_cpu_s=cpus[0],
               iterations=last.iterations, converged=last.converged, reason=last.reason,
               assembly_s=tm.get("assembly", 0.0), factorization_s=tm.get("factorization", 0.0),
               solve_s=tm.get("solve", 0.0), linear_iterations=tm.get("linear_iterations", 0),
               peak_mib=_peak_mib(), blas=_blas())
    print("STEP " + json.dumps(row), flush=True)
    _save(row)
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cases", default="tf,disc1")
    ap.add_argument("--configs", default=",".join(DIRECT + ITERATIVE))
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--step", action="store_true", help="time whole engine steps instead of the matrix alone")
    ap.add_argument("--steps", type=int, default=3)
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    args = ap.parse_args()
    configs = args.configs.split(",")
    if args.worker:
        if args.step:
            step_case(args.worker, configs[0], args.steps)
        else:
            matrix_case(args.worker, configs, args.repeats)
        return
    for case in args.cases.split(","):
        for group in [[c] for c in configs]:  # one process per configuration: its own peak memory
            cmd = [sys.executable, __file__, "--worker", case, "--configs", ",".join(group),
                   "--repeats", str(args.repeats), "--steps", str(args.steps)] + (["--step"] if args.step else [])
            proc = subprocess.run(cmd, capture_output=True, text=True)
            for line in proc.stdout.splitlines():
                if line.startswith(("ROW ", "STEP ")):
                    r = json.loads(line.split(" ", 1)[1])
                    if args.step:
                        print(f"| {r['case']} | {r['dofs']} | {r['config']} ({r['linear_solver']}) | {r['build_s']:.1f} | "
                              f"{r['first_step_s']:.2f} | {r['step_s']:.2f} | {r['iterations']} | {r['assembly_s']:.2f} | "
                              f"{r['factorization_s']:.2f} | {r['solve_s']:.2f} | {r['linear_iterations']} | "
                              f"{r['peak_mib'] / 1024:.2f} | {r['converged']} |", flush=True)
                    else:
                        print(f"| {r['case']} | {r['dofs']} | {r['reduced']} | {r['config']} | {r['setup_s']:.3f} | "
                              f"{r['refactor_s']:.3f} | {r['solve_s']:.3f} | {r['iterations']} | "
                              f"{r['rel_residual']:.1e} | {r['peak_mib']:.0f} | {r['failed']} |", flush=True)
            if proc.returncode:
                print(f"case {case} {group} failed (rc {proc.returncode}):\n{proc.stderr[-1500:]}", file=sys.stderr)


if __name__ == "__main__":
    main()
