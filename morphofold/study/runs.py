"""One run of an accuracy study, measured: in this process or in a fresh one (mpirun -n k).

Every run records its wall time (s; building the mesh and the model included), Newton iterations,
step halvings, peak memory (MiB, the run's own process) and the study's quantity. A fresh process
is started as ``python -m morphofold.study.runs --run-one JOB --result RESULT``.
"""

from __future__ import annotations

import json
import math
import os
import resource
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from morphofold.mpi_launch import mpirun_command, mpirun_environment
from morphofold.study.ladder import LadderError, apply_overrides

__all__ = ["RunRecord", "run_one", "run_isolated"]


@dataclass
class RunRecord:
    knob: str
    key: str
    value: Any
    is_base: bool = False
    engine: str = "fenicsx"
    mpi_ranks: int = 1
    status: str = "ok"
    wall_s: float = math.nan
    step_wall_s: float = math.nan
    steps: int = 0
    newton_iterations: int = 0
    halvings: int = 0
    peak_rss_mib: float = math.nan
    num_elements: int = 0
    num_nodes: int = 0
    quantity: dict = field(default_factory=dict)
    message: str = ""
    # filled by the analysis
    error: float = math.nan
    reference: float = math.nan
    knob_error: float = math.nan  # against this knob's own Richardson limit (its share of the error)


def _peak_rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # Linux: KiB


def run_one(scene_dict: dict, overrides: dict, quantity: str, *, source: str, base_dir: str) -> dict:
    """Run the scene with the overrides in this process; the measured numbers as a dict."""

    from morphofold.config.loader import scenario_from_dict
    from morphofold.simulation.simulation import Simulation
    from morphofold.simulation.stepper import StepFailedError
    from morphofold.study.quantities import QUANTITIES

    t0 = time.perf_counter()
    scenario = scenario_from_dict(apply_overrides(scene_dict, overrides), source, base_dir=base_dir)
    sim = Simulation(scenario, source=source)
    out: dict[str, Any] = {"engine": scenario.solver.engine, "num_elements": int(sim.mesh.num_elements),
                           "num_nodes": int(sim.mesh.num_nodes), "status": "ok", "message": ""}
    t_steps = time.perf_counter()
    try:
        sim.run()
    except StepFailedError as exc:
        out.update(status="failed", message=" ".join(str(exc).split()))
    t1 = time.perf_counter()
    reports = sim.reports
    out.update(
        wall_s=t1 - t0, step_wall_s=t1 - t_steps, steps=len(reports),
        newton_iterations=int(sum(r.newton_iterations for r in reports)),
        halvings=int(sum(r.halvings for r in reports)), peak_rss_mib=_peak_rss_mib(),
        quantity=QUANTITIES[quantity](scenario, sim.mesh, sim.positions_um) if out["status"] == "ok" else {},
    )
    return out


def run_isolated(scene_dict: dict, overrides: dict, quantity: str, *, source: str, base_dir: str,
                 timeout_s: float | None = None) -> dict:
    """``run_one`` in a fresh Python process (its own peak memory; mpirun -n k for mpi_ranks)."""
    ranks = int(overrides.get("mpi_ranks", 1))
    with tempfile.TemporaryDirectory(prefix="morphofold-study-") as tmp:
        job = Path(tmp) / "job.json"
        result = Path(tmp) / "result.json"
        job.write_text(json.dumps({"scene": scene_dict, "overrides": overrides, "quantity": quantity,
                                   "source": source, "base_dir": base_dir}), encoding="utf-8")
        cmd = [sys.executable, "-m", "morphofold.study.runs", "--run-one", str(job), "--result", str(result)]
        if ranks > 1:
            try:
                cmd = [*mpirun_command(ranks), *cmd]
            except RuntimeError as exc:
                raise LadderError(f"mpi_ranks: {exc}") from None
        env = mpirun_environment()
        proc = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=timeout_s)
        if proc.returncode != 0 or not result.is_file():
            tail = " ".join((proc.stderr or proc.stdout).strip().splitlines()[-3:])
            return {"status": "error", "message": f"exit {proc.returncode}: {tail}"[:400]}
        return json.loads(result.read_text(encoding="utf-8"))


def _run_one_main(job_path: str, result_path: str) -> None:
    """Entry of the subprocess: rank 0 writes the result (every rank runs the replicated loop)."""
    job = json.loads(Path(job_path).read_text(encoding="utf-8"))
    out = run_one(job["scene"], job["overrides"], job["quantity"], source=job["source"], base_dir=job["base_dir"])
    rank = int(os.environ.get("OMPI_COMM_WORLD_RANK", os.environ.get("PMI_RANK", "0")))
    if rank == 0:
        if out["engine"] == "fenicsx":
            from mpi4py import MPI

            # peak memory of the whole job: the sum over ranks
            out["peak_rss_mib"] = float(MPI.COMM_WORLD.allreduce(out["peak_rss_mib"]))
        Path(result_path).write_text(json.dumps(out), encoding="utf-8")
    elif out["engine"] == "fenicsx":
        from mpi4py import MPI

        MPI.COMM_WORLD.allreduce(out["peak_rss_mib"])


def main(argv: list[str] | None = None) -> None:
    import argparse

    ap = argparse.ArgumentParser(prog="python -m morphofold.study.runs", description=__doc__.split("\n")[0])
    ap.add_argument("--run-one", required=True, help="the job (JSON: scene, overrides, quantity, source, base_dir)")
    ap.add_argument("--result", required=True, help="where rank 0 writes the measured numbers (JSON)")
    a = ap.parse_args(argv)
    _run_one_main(a.run_one, a.result)


if __name__ == "__main__":
    main()
