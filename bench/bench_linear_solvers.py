"""Benchmark morphofold's sparse direct solver backends on prism-sheet FE tangents.

For every matrix and backend configuration, in a fresh subprocess per case (so that the peak
memory is that case's alone):

* factor: first ``factorize`` of a new solver object (ordering + symbolic + numeric),
* refactor: ``factorize`` of new values on the same pattern (numeric only where the backend
  can; cholespy cannot),
* solve: one right-hand side, including morphofold's residual check (one SpMV),
* peak RSS: the process's RSS high-water mark during the case (one factorisation held at a
  time; VmHWM, reset after loading; ``getrusage`` max RSS where that is impossible) minus the
  RSS after the matrix was loaded,

each the median of ``--repeats`` repeats. Results are printed as a markdown table and written to
``bench/results/linear_solvers.md`` (git-ignored; the curated table is docs/linear_solvers.md).

Examples
--------
::

    python bench/bench_linear_solvers.py --sizes 25k,100k
    python bench/bench_linear_solvers.py --sizes 400k --variants spd --configs pardiso,superlu
    python bench/bench_linear_solvers.py --matrix tangent.npz --configs pardiso,superlu

Configurations are ``backend[:key=value;key=value]`` with ``make_solver`` keyword options, e.g.
``pardiso:mtype=11`` or ``superlu:permc_spec=COLAMD;symmetric_mode=False;diag_pivot_thresh=1``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"

DEFAULT_CONFIGS = (
    "pardiso",
    "pardiso:mtype=11",
    "cholespy",
    "superlu",
    "superlu:reuse_ordering=False",
    "superlu:permc_spec=COLAMD;symmetric_mode=False;diag_pivot_thresh=1.0",
    "qdldl",
)


def _parse_config(config: str) -> tuple[str, dict]:
    name, _, rest = config.partition(":")
    options: dict = {}
    for item in filter(None, rest.split(";")):
        key, _, value = item.partition("=")
        try:
            options[key] = json.loads(value.lower() if value in ("True", "False") else value)
        except json.JSONDecodeError:
            options[key] = value
    return name, options


# --------------------------------------------------------------------------------------------
# Worker: one case in its own process.


def _rss_bytes() -> int:
    import psutil

    return psutil.Process().memory_info().rss


def _reset_peak_rss() -> bool:
    """Reset Linux's per-process RSS high-water mark (VmHWM); False where that is impossible.

    ``getrusage`` max RSS alone is not enough: Linux carries the parent's size over ``exec``,
    so a child of a big driver process would report the driver's peak.
    """
    try:
        Path("/proc/self/clear_refs").write_text("5")
        return True
    except OSError:
        return False


def _peak_rss_bytes(resettable: bool) -> int:
    if resettable:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) * 1024
    # Linux reports kilobytes, macOS bytes.
    scale = 1 if sys.platform == "darwin" else 1024
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * scale


def worker(matrix_file: str, config: str, repeats: int) -> dict:
    from morphofold.bespoke.linear import make_solver

    name, options = _parse_config(config)
    a = sp.csr_array(sp.load_npz(matrix_file))
    a.sort_indices()
    # New values on the same pattern for the refactorisation, as a Newton step would give.
    a_new = sp.csr_array((a.data * 1.01, a.indices, a.indptr), shape=a.shape)
    rng = np.random.default_rng(0)
    b = rng.standard_normal(a.shape[0])

    # Warm-up on a small matrix: library loading and thread-pool start are not the factor cost.
    small = sp.csr_array(
        sp.diags_array([-np.ones(99), 4 * np.ones(100), -np.ones(99)], offsets=[-1, 0, 1])
    )
    make_solver(name, **options).factorize(small).solve(np.ones(100))

    rss0 = _rss_bytes()
    resettable = _reset_peak_rss()
    t_fact, t_refact, t_solve, residual, answered = [], [], [], [], set()
    for _ in range(repeats):
        solver = make_solver(name, **options)
        t = time.perf_counter()
        f = solver.factorize(a)
        t_fact.append(time.perf_counter() - t)
        # Drop the first factors before the second factorisation, so that the peak is one
        # factorisation's for every backend (pardiso and qdldl overwrite theirs in place).
        del f
        t = time.perf_counter()
        f = solver.factorize(a_new)
        t_refact.append(time.perf_counter() - t)
        solves = []
        for _ in range(3):
            t = time.perf_counter()
            x = f.solve(b)
            solves.append(time.perf_counter() - t)
        t_solve.append(float(np.median(solves)))
        residual.append(float(np.linalg.norm(a_new @ x - b) / np.linalg.norm(b)))
        answered.add(f.backend)
        del f, solver
    return {
        "factor": float(np.median(t_fact)),
        "factor_all": t_fact,
        "refactor": float(np.median(t_refact)),
        "refactor_all": t_refact,
        "solve": float(np.median(t_solve)),
        "peak_mib": (_peak_rss_bytes(resettable) - rss0) / 2**20,
        "residual": max(residual),
        "answered_by": sorted(answered),
    }


# --------------------------------------------------------------------------------------------
# Matrices


def _shift_invert(matrix):
    from morphofold.bespoke.linear import make_solver

    return make_solver("auto").factorize(matrix).solve


def matrix_file(size: str, variant: str, cache: Path) -> Path:
    """Build (or reuse) the cached ``.npz`` of a named size and variant."""
    sys.path.insert(0, str(HERE))
    from fe_matrices import sheet_matrix_for_dofs

    cache.mkdir(parents=True, exist_ok=True)
    path = cache / f"sheet_{size}_{variant}.npz"
    if not path.exists():
        t = time.perf_counter()
        sm = sheet_matrix_for_dofs(
            size if not size.isdigit() else int(size),
            indefinite=variant == "indefinite",
            shift_invert=_shift_invert,
        )
        sp.save_npz(path, sp.csr_matrix(sm.matrix))
        print(
            f"built {path.name}: {sm.ndof} DOF, nnz {sm.matrix.nnz}, "
            f"{sm.num_negative} negative eigenvalues, {time.perf_counter() - t:.0f} s",
            flush=True,
        )
    return path


# --------------------------------------------------------------------------------------------
# Driver


def _fmt_time(t: float) -> str:
    return f"{t:.3f}" if t < 10 else f"{t:.1f}"


def run_case(path: Path, config: str, repeats: int, timeout: float) -> dict:
    cmd = [sys.executable, __file__, "--worker", str(path), "--config", config,
           "--repeats", str(repeats)]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return {"error": f"timeout > {timeout:.0f} s"}
    if proc.returncode != 0:
        tail = (proc.stderr.strip().splitlines() or ["?"])[-1]
        return {"error": f"failed (rc {proc.returncode}): {tail[:120]}"}
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default=None,
                        help="comma list of named sizes (3k,10k,25k,100k,400k) or DOF counts "
                        "(default 25k,100k unless --matrix is given)")
    parser.add_argument("--variants", default="spd,indefinite", help="spd and/or indefinite")
    parser.add_argument("--matrix", action="append", default=[],
                        help="a scipy.sparse.save_npz file to benchmark (repeatable)")
    parser.add_argument("--configs", default=None,
                        help=f"comma list (default: installed of {','.join(DEFAULT_CONFIGS)})")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--timeout", type=float, default=900.0, help="seconds per case")
    parser.add_argument("--cache", type=Path, default=RESULTS / "matrices")
    parser.add_argument("--out", type=Path, default=RESULTS / "linear_solvers.md")
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    parser.add_argument("--config", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)

    if args.worker:
        print(json.dumps(worker(args.worker, args.config, args.repeats)))
        return 0

    from morphofold.bespoke.linear import available_solvers

    installed = set(available_solvers())
    configs = args.configs.split(",") if args.configs else list(DEFAULT_CONFIGS)
    configs = [c for c in configs if _parse_config(c)[0] in installed]

    matrices: list[tuple[str, Path]] = [(Path(m).name, Path(m)) for m in args.matrix]
    sizes = args.sizes if args.sizes is not None else ("" if args.matrix else "25k,100k")
    for size in filter(None, sizes.split(",")):
        for variant in filter(None, args.variants.split(",")):
            matrices.append((f"{size} {variant}", matrix_file(size, variant, args.cache)))

    header = (
        "| matrix | DOF | nnz | backend | factor (s) | refactor (s) | solve (s) "
        "| peak RSS (MiB) | residual | answered by |\n"
        "|---|---:|---:|---|---:|---:|---:|---:|---:|---|"
    )
    rows = []
    load_start = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(header, flush=True)
    for label, path in matrices:
        a = sp.load_npz(path)
        for config in configs:
            r = run_case(path, config, args.repeats, args.timeout)
            if "error" in r:
                row = (f"| {label} | {a.shape[0]} | {a.nnz} | {config} | {r['error']} "
                       "| | | | | |")
            else:
                row = (
                    f"| {label} | {a.shape[0]} | {a.nnz} | {config} | {_fmt_time(r['factor'])} "
                    f"| {_fmt_time(r['refactor'])} | {r['solve']:.4f} | {r['peak_mib']:.0f} "
                    f"| {r['residual']:.1e} | {', '.join(r['answered_by'])} |"
                )
            rows.append(row)
            print(row, flush=True)

    args.out.parent.mkdir(parents=True, exist_ok=True)
    cpu = platform.processor() or platform.machine()
    command = " ".join(sys.argv[1:] if argv is None else argv)
    load_end = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    note = (
        f"Median of {args.repeats} repeats; {os.cpu_count()} CPUs ({cpu}), Python "
        f"{platform.python_version()}, {time.strftime('%Y-%m-%d')}; 1-min load average "
        f"{load_start:.1f} at the start, {load_end:.1f} at the end.\n"
        f"Command: `python bench/bench_linear_solvers.py {command}`\n"
    )
    args.out.write_text(note + "\n" + header + "\n" + "\n".join(rows) + "\n")
    print(f"\nwritten to {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
