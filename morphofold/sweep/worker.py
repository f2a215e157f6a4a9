"""What a dask worker does for one case: run (or resume) it in its folder, analyse it, and
return its row.

The function is sent to the workers by the sweep runner (``client.submit(run_case, ...)``), so
it and its arguments must pickle; the analysis is any picklable callable
``analyzer(case_dir, experimental_positions) -> dict | None`` (the ``RunAnalysis.to_dict()``
contract of ``morphofold.analysis.analyze_run``).
"""

from __future__ import annotations

import os
import re
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from distributed.diagnostics.plugin import WorkerPlugin

from morphofold.config.schema import Scenario

__all__ = [
    "THREAD_ENV",
    "CaseTask",
    "CaseOutcome",
    "Analyzer",
    "default_analyzer",
    "limit_threads",
    "pin_to_one_cpu",
    "PinWorkerCPU",
    "worker_cpu_index",
    "IgnoreSigint",
    "run_case",
    "case_is_complete",
]

#: Environment of a worker process: one thread for BLAS/OpenMP and for XLA's CPU backend, so that
#: N single-threaded workers on N cores do not oversubscribe them (dask's nanny sets the BLAS
#: ones by default; XLA reads its flags once, when JAX first creates its CPU client).
THREAD_ENV = {
    "OMP_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "VECLIB_MAXIMUM_THREADS": "1",
    "NUMEXPR_NUM_THREADS": "1",
    "XLA_FLAGS": "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1",
}

Analyzer = Callable[[Path, Sequence[float] | None], Mapping[str, Any] | None]

#: How often (s) a running case asks the client whether the sweep was interrupted.
_STOP_POLL_S = 0.5


@dataclass(frozen=True)
class CaseTask:
    """Everything a worker needs for one case (pickled to the worker)."""

    case: str
    folder: str  # absolute
    scenario: Scenario
    data_dir: str | None
    experimental_positions: tuple[float, ...] | None
    analyzer: Analyzer | None
    stop_event: str | None  # name of a distributed.Event set when the sweep is interrupted
    source: str


@dataclass(frozen=True)
class CaseOutcome:
    """What a worker sends back: the row's values (see morphofold.sweep.table.CaseRow)."""

    case: str
    status: str  # done, failed, pending (interrupted)
    wall_s: float | None
    steps: int | None
    newton_iterations_mean: float | None
    analysis: dict[str, Any] | None
    message: str
    analysis_note: str | None = None  # why the analysis columns are empty (logged once)
    pid: int = 0


def default_analyzer(case_dir: Path, experimental_positions: Sequence[float] | None) -> dict[str, Any]:
    """``morphofold.analysis.analyze_run(case_dir, experimental_positions=...).to_dict()``.

    Imported here, lazily, so that a sweep runs (with empty analysis columns) where the analysis
    package is not available; ImportError then tells the runner so.
    """
    from morphofold.analysis import analyze_run  # ImportError where the analysis is missing

    return analyze_run(case_dir, experimental_positions=None if experimental_positions is None
                       else list(experimental_positions)).to_dict()


def limit_threads() -> None:
    """Set :data:`THREAD_ENV` in this process where not set already (for workers of a cluster
    started elsewhere: effective for XLA if JAX has not started its backend in this process)."""
    for key, value in THREAD_ENV.items():
        os.environ.setdefault(key, value)


def pin_to_one_cpu(index: int) -> int | None:
    """Restrict every thread of this process to one CPU of those it may use now (the
    ``index``-th, wrapping around), and return it; None where the OS has no CPU affinity
    (macOS, Windows).

    Why: XLA's CPU backend ignores its thread flags in recent JAX and sizes its thread pool by
    the CPUs the process may run on (``sched_getaffinity``), so one CPU per worker process is
    what keeps N workers from running N x N compute threads. Threads created later inherit the
    affinity of their creator, so this must run before JAX starts its backend in the process.
    """
    if not hasattr(os, "sched_setaffinity"):
        return None
    cpus = sorted(os.sched_getaffinity(0))
    cpu = cpus[index % len(cpus)]
    try:
        tids = [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        tids = [0]
    for tid in tids:
        try:
            os.sched_setaffinity(tid, {cpu})
        except OSError:  # a thread that ended meanwhile
            pass
    return cpu


def worker_cpu_index(name: Any) -> int | None:
    """The worker's index among the worker processes of its machine or job, from its dask name:
    ``3`` (a LocalCluster), ``"SLURMCluster-12-3"`` / ``"node7-3"`` (``dask worker --nworkers``
    and dask-jobqueue append ``-<i>`` per process of a job); None for any other name."""
    if isinstance(name, int) and not isinstance(name, bool):
        return name
    m = re.search(r"-(\d+)$", name) if isinstance(name, str) else None
    return int(m.group(1)) if m else None


class PinWorkerCPU(WorkerPlugin):
    """Dask worker plugin (``client.register_plugin``): pins each single-threaded worker process
    to its own CPU of those its job may use (:func:`worker_cpu_index`), when it starts and when it
    is restarted. Multi-threaded workers and workers with other names are left alone."""

    name = "morphofold-pin-worker-cpu"
    idempotent = True

    def setup(self, worker) -> None:
        nthreads = getattr(getattr(worker, "state", None), "nthreads", None) or getattr(worker, "nthreads", None)
        index = worker_cpu_index(worker.name)
        if nthreads == 1 and index is not None:
            pin_to_one_cpu(index)

    def teardown(self, worker) -> None:
        return None


class IgnoreSigint(WorkerPlugin):
    """Dask worker plugin for the workers of our own LocalCluster: they share the terminal's
    process group, so Ctrl-C reaches them too; they ignore it and let the sweep (which gets it
    as well) stop their cases at a checkpoint instead of dying mid-step."""

    name = "morphofold-ignore-sigint"
    idempotent = True

    def setup(self, worker) -> None:
        import signal
        import threading

        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGINT, signal.SIG_IGN)

    def teardown(self, worker) -> None:
        return None


def case_is_complete(folder: Path, scenario_hash: str) -> bool:
    """The folder holds a completed run (summary.json status 'completed') of this scenario."""
    import json

    try:
        doc = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return isinstance(doc, dict) and doc.get("status") == "completed" and doc.get("scenario_hash") == scenario_hash


def _can_resume(folder: Path) -> bool:
    from morphofold.io.checkpoint import CHECKPOINTS_DIR, list_checkpoints

    if not ((folder / "scenario.toml").is_file() and (folder / "summary.json").is_file()):
        return False
    try:
        return bool(list_checkpoints(folder / CHECKPOINTS_DIR))
    except OSError:
        return False


class _StopWatcher:
    """Runner progress callback: raises KeyboardInterrupt in the case when the sweep's stop
    event is set, so the runner writes its checkpoint and an 'interrupted' summary."""

    def __init__(self, name: str | None):
        self.event = None
        self.last = 0.0
        if name is not None:
            try:
                from distributed import Event

                self.event = Event(name)
            except (ImportError, ValueError):  # not inside a dask worker (a direct call)
                self.event = None

    def stopped(self) -> bool:
        return self.event is not None and self.event.is_set()

    def __call__(self, progress) -> None:
        if self.event is None or progress.event == "end":
            return
        now = time.monotonic()
        if now - self.last < _STOP_POLL_S:
            return
        self.last = now
        try:
            stop = self.event.is_set()
        except Exception:  # the worker lost its scheduler (it is shutting down): stop cleanly
            stop = True
        if stop:
            raise KeyboardInterrupt


def _totals(folder: Path) -> tuple[float | None, int | None, float | None]:
    import json

    try:
        totals = json.loads((folder / "summary.json").read_text(encoding="utf-8"))["totals"]
    except (OSError, ValueError, KeyError, TypeError):
        return None, None, None
    steps = int(totals.get("steps") or 0)
    newton = totals.get("newton_iterations")
    mean = float(newton) / steps if steps and newton is not None else None
    return float(totals.get("wall_s") or 0.0), steps, mean


def run_case(task: CaseTask) -> CaseOutcome:
    """Run one case to its end in ``task.folder`` and analyse it.

    A folder with a checkpoint of this case is resumed (the run ends exactly as an uninterrupted
    one); a folder without one is started afresh. Expected failures (a step that does not
    converge, bad input, a folder of another scenario) come back as status 'failed' with the
    one-line message; anything else raises, so that dask retries the case (``retries``).
    """
    limit_threads()
    from morphofold.config.errors import ScenarioError
    from morphofold.io.atomic import OutputDirError
    from morphofold.io.checkpoint import CheckpointError
    from morphofold.mesh.errors import MeshInputError
    from morphofold.mesh.prism_mesh import InvertedElementError
    from morphofold.simulation.runner import run_to_directory
    from morphofold.simulation.stepper import StepFailedError

    folder = Path(task.folder)
    pid = os.getpid()
    resumable = _can_resume(folder)
    watcher = _StopWatcher(task.stop_event)
    if watcher.stopped():  # the sweep was interrupted before this case started
        return CaseOutcome(task.case, "pending", None, None, None, None, "not started: the sweep was interrupted", pid=pid)
    def run(resume: bool) -> None:
        run_to_directory(
            task.scenario, folder, resume=resume, overwrite=folder.exists() and not resume,
            progress=watcher, data_dir=task.data_dir, source=task.source,
        )

    try:
        try:
            run(resumable)
        except CheckpointError:
            if not resumable:
                raise
            run(False)  # no usable checkpoint in the case's own folder: start the case again
    except KeyboardInterrupt:
        wall, steps, mean = _totals(folder)
        return CaseOutcome(task.case, "pending", wall, steps, mean, None, "interrupted; resumes on the next run", pid=pid)
    except (StepFailedError, ScenarioError, OutputDirError, CheckpointError, MeshInputError, InvertedElementError,
            FileNotFoundError) as exc:
        wall, steps, mean = _totals(folder)
        return CaseOutcome(task.case, "failed", wall, steps, mean, None, " ".join(str(exc).split()), pid=pid)
    wall, steps, mean = _totals(folder)
    analysis, note = None, None
    if task.analyzer is not None:
        try:
            result = task.analyzer(folder, task.experimental_positions)
            analysis = None if result is None else dict(result)
        except ImportError as exc:
            note = f"analysis not available ({type(exc).__name__}: {exc}); analysis columns left empty"
        except Exception as exc:  # the run is done and kept; only its analysis failed: say so
            message = f"analysis failed: {type(exc).__name__}: {' '.join(str(exc).split())}"
            return CaseOutcome(task.case, "done", wall, steps, mean, None, message, pid=pid)
    return CaseOutcome(task.case, "done", wall, steps, mean, analysis, "", analysis_note=note, pid=pid)
