"""Where the FEniCSx run of Fig. 5G (demos/wing_disc_ecm.toml) keeps its memory, stage by stage
and step by step. A bench, not a timed test.

    python bench/bench_fenicsx_memory.py --steps 40
    python bench/bench_fenicsx_memory.py --state /tmp/fig5g_70h --steps 32 --every 4 --trace
    python bench/bench_fenicsx_memory.py --steps 16 --runs       # also morphofold run, pictures on/off

Stages (one process, in order): the imports; the Simulation (mesh, TissueProblem, FenicsxEngine:
DOLFINx mesh, forms JIT, cell kernels, P, K_r's pattern, the SNES); the first step (MUMPS's
analysis and factors: its own report INFOG(17)/(22) is printed beside the RSS); then every
``--every`` steps: RSS, peak RSS so far (``resource.getrusage``), the step's counts (bindings,
barrier pairs, rebuilds of the reduced layout), the PETSc objects Python dropped that wait on
petsc4py's garbage lists (``dolfinx_compat.petsc_garbage_count``: 0 while the engine collects
them at every sub-step), and with ``--trace`` the Python heap traced by
``tracemalloc`` (NumPy arrays included; PETSc's, MUMPS's and DOLFINx's C++ allocations are not:
they are RSS minus the heap) and its three largest files. ``--state``: start from a
``bench/bench_fig5g_speed.py --make-state`` checkpoint (the late contact steps). ``--reuse``:
the ``factorization_reuse/first_iterate`` pair (default: the scenario's).

``--runs``: the demo cut to ``--steps`` steps from 48 h run by ``morphofold run`` (outputs every
2 h) with ``[output] pictures`` on and off, in fresh processes: their peak RSS.
"""

from __future__ import annotations

import argparse
import re
import resource
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import psutil

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "demos" / "wing_disc_ecm.toml"
# the CLI, then its own peak RSS (KiB) on stderr's last line
_CLI_WITH_PEAK = ("import resource, sys\nfrom morphofold.cli.main import app\ntry:\n    app()\nfinally:\n"
                  "    print('peak_rss_kib', resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, file=sys.stderr)")


def _line(stage: str, extra: str = "") -> None:
    rss = psutil.Process().memory_info().rss / 2**20
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    heap = "" if not tracemalloc.is_tracing() else f"{tracemalloc.get_traced_memory()[0] / 2**20:.0f}"
    print(f"| {stage} | {rss:.0f} | {peak:.0f} | {heap} | {extra} |", flush=True)


def _heap_top() -> str:
    top = tracemalloc.take_snapshot().statistics("filename")[:3]
    return "; ".join(f"{Path(st.traceback[0].filename).name} {st.size / 2**20:.0f} MiB" for st in top)


def _garbage(engine) -> int:
    """Dropped PETSc objects waiting for ``garbage_cleanup`` on the engine's communicators (its
    own and the DOLFINx mesh's duplicate: PETSc keeps one list per communicator)."""
    from morphofold.fenicsx import dolfinx_compat as compat

    return sum(compat.petsc_garbage_count(c) for c in (engine.comm, engine.dolfinx_mesh.comm))


def _mumps(engine) -> str:
    """MUMPS's own report of the current layout's factorization (MB, 10^6 bytes)."""
    factor = engine.solver_for(engine._solver.layout).snes.getKSP().getPC().getFactorMatrix()
    return f"MUMPS INFOG(17) {factor.getMumpsInfog(17)} MB allocated, INFOG(22) {factor.getMumpsInfog(22)} MB used"


def stages(args) -> None:
    if args.trace:
        tracemalloc.start()
    print(f"FEniCSx engine, reuse {args.reuse or 'the scenario default'}, {args.steps} steps"
          f"{'' if args.state is None else ' from ' + str(args.state)}")
    print("| stage | RSS MiB | peak RSS MiB | Python heap MiB | notes |")
    print("|---|---|---|---|---|")
    _line("start (Python, psutil)")
    import morphofold
    from morphofold.fenicsx import dolfinx_compat  # noqa: F401  (DOLFINx and PETSc: counted in the imports line)
    from morphofold.io.checkpoint import CheckpointStore
    from morphofold.simulation.checkpointing import restored_state
    from morphofold.simulation.simulation import Simulation

    _line("imports (morphofold, DOLFINx, PETSc)")
    scenario = morphofold.load_scenario(SCENE)
    update = {"engine": "fenicsx"}
    if args.reuse:
        reuse, first = args.reuse.split("/")
        update.update(factorization_reuse=reuse, first_iterate=first)
    scenario = scenario.model_copy(update={"solver": scenario.solver.model_copy(update=update)})
    sim = Simulation(scenario)
    engine = sim.model
    K = engine.solver_for(engine.reduced_layout).jacobian
    _line("Simulation (mesh, problem, engine, K_r pattern, SNES)",
          f"{K.getSize()[0]} unknowns, {int(K.getInfo()['nz_allocated'])} nonzeros")
    if args.state is not None:
        path, arrays, meta = CheckpointStore(args.state).load_latest()
        sim.state = restored_state(path, arrays, meta, sim.mesh, scenario_file=SCENE)
    t = time.perf_counter()
    for i in range(args.steps):
        if sim.finished:
            break
        report = sim.step()
        if i == 0:
            _line(f"first step ({sim.time_s / 3600:g} h; MUMPS analysis + factors)", _mumps(engine))
        elif (i + 1) % args.every == 0 or i + 1 == args.steps:
            counts = {k: v for k, v in report.counts.items() if isinstance(v, (int, float))}
            extra = (f"{time.perf_counter() - t:.0f} s; {counts}; {len(engine.binding_rebuild_s)} layout rebuilds; "
                     f"{_garbage(engine)} PETSc objects on the garbage lists; {_mumps(engine)}"
                     + (f"; largest heap: {_heap_top()}" if args.trace else ""))
            _line(f"step {i + 1} ({sim.time_s / 3600:g} h)", extra)


def runs(steps: int) -> None:
    text = SCENE.read_text()
    end_h = 48.0 + steps * 0.25
    print(f"\nmorphofold run, 48 -> {end_h:g} h, outputs every 2 h: peak RSS of the process")
    print("| pictures | peak RSS MiB | wall s |")
    print("|---|---|---|")
    for pictures in ("true", "false"):
        with tempfile.TemporaryDirectory() as tmp:
            scene = Path(tmp) / "scene.toml"
            # [time] end_h only (the [[growth]] tables have end_h keys of their own)
            cut = re.sub(r"^(\[time\]\nstart_h = 48.0\n)end_h = .*$", rf"\g<1>end_h = {end_h}", text, count=1,
                         flags=re.M)
            if cut == text:
                raise SystemExit(f"{SCENE}: no [time] start_h = 48.0 / end_h line to cut")
            scene.write_text(cut.replace("[output]\n", f"[output]\npictures = {pictures}\n", 1))
            t = time.perf_counter()
            done = subprocess.run([sys.executable, "-c", _CLI_WITH_PEAK, "run", str(scene), "--out",
                                   str(Path(tmp) / "out"), "-q"], check=True, cwd=ROOT, capture_output=True, text=True)
            peak = float(done.stderr.strip().splitlines()[-1].split()[-1]) / 1024
            print(f"| {pictures} | {peak:.0f} | {time.perf_counter() - t:.0f} |", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=40)
    ap.add_argument("--every", type=int, default=8, help="a line every this many steps")
    ap.add_argument("--reuse", default="", help="FACTORIZATION_REUSE/FIRST_ITERATE (default: the scenario's)")
    ap.add_argument("--state", type=Path, default=None, help="a bench_fig5g_speed.py --make-state folder")
    ap.add_argument("--trace", action="store_true", help="trace the Python heap (tracemalloc: slower)")
    ap.add_argument("--runs", action="store_true")
    args = ap.parse_args()
    stages(args)
    if args.runs:
        runs(args.steps)


if __name__ == "__main__":
    main()
