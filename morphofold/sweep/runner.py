"""Run the cases of a sweep on dask.distributed and keep the sweep folder up to date.

The sweep folder (``morphofold sweep FILE --out DIR``)::

    sweep.json        what was swept (parameters, base, cases and their status), updated
    cases.csv         one row per case (columns in morphofold.sweep.table), rewritten atomically
                      whenever a case finishes; cases.parquet too when pyarrow is importable
    log.txt           one line per event (start, each case's end, warnings)
    case-<id>/        each case's normal run folder (scenario.toml, frames, summary.json, ...)

Scheduling is dask's: every case is one future (``client.submit`` with ``retries``), collected
with ``as_completed``. A worker that dies (``kill -9``, out of memory, a lost node) has its
case rescheduled by the scheduler on another worker; the case's own checkpoints make the new
attempt continue where the old one stopped (``run_to_directory(resume=True)``). Running the same
sweep again skips the cases that are done and resumes the others. Ctrl-C asks the running
cases to stop at their next step (they write a checkpoint), marks them pending and re-raises.
"""

from __future__ import annotations

import os
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from morphofold.config.loader import scenario_hash
from morphofold.io.atomic import OutputDirError
from morphofold.io.summary import LOG_NAME, RunLog
from morphofold.sweep.spec import SweepSpec
from morphofold.sweep.table import CASES_CSV, SWEEP_JSON, CaseRow, read_cases_csv, write_tables
from morphofold.sweep.worker import (
    THREAD_ENV,
    Analyzer,
    CaseOutcome,
    CaseTask,
    IgnoreSigint,
    PinWorkerCPU,
    case_is_complete,
    default_analyzer,
    run_case,
)

__all__ = ["SweepProgress", "SweepResult", "run_sweep", "start_local_cluster", "DEFAULT_RETRIES"]

#: Attempts after the first when a case raises an unexpected error (``client.submit(retries=)``);
#: a worker dying under a case is counted by the scheduler (``distributed.scheduler.allowed-failures``).
DEFAULT_RETRIES = 2
#: After Ctrl-C, how long (s) to wait for running cases to write their checkpoint and stop.
STOP_WAIT_S = 60.0
_POLL_S = 0.25


@dataclass(frozen=True)
class SweepProgress:
    """Sent to the progress callback at the start, whenever a case starts or ends, and at the end
    (``event``: "start", "update", "case", "end"; ``case``: the case that ended, for "case")."""

    event: str
    total: int
    done: int
    failed: int
    running: int
    pending: int
    skipped: int  # done before this run started
    case: str | None = None


@dataclass(frozen=True)
class SweepResult:
    out_dir: Path
    rows: tuple[CaseRow, ...]
    skipped: int  # cases found done and not run again
    warnings: tuple[str, ...]

    @property
    def counts(self) -> dict[str, int]:
        return {s: sum(r.status == s for r in self.rows) for s in ("done", "failed", "running", "pending")}


def start_local_cluster(workers: int | None = None):
    """A LocalCluster of ``workers`` processes (default one per core) with one thread each,
    :data:`~morphofold.sweep.worker.THREAD_ENV` in their environment and each pinned to its own CPU
    (:class:`~morphofold.sweep.worker.PinWorkerCPU`). Returns (cluster, client)."""
    from distributed import Client, LocalCluster

    n = workers if workers is not None else len(_usable_cpus())
    if n < 1:
        raise ValueError(f"a sweep needs at least one worker (got workers = {n})")
    cluster = LocalCluster(
        n_workers=n, threads_per_worker=1, processes=True, env=dict(THREAD_ENV),
        dashboard_address=None, silence_logs=50,
    )
    client = Client(cluster)
    try:
        client.register_plugin(PinWorkerCPU())
        client.register_plugin(IgnoreSigint())
    except BaseException:
        client.close()
        cluster.close()
        raise
    return cluster, client


def _usable_cpus() -> set[int] | range:
    # the CPUs this process may use (a job's share of a node), not all of the node's
    return os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else range(os.cpu_count() or 1)


def _now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


def _check_out_dir(out: Path, spec: SweepSpec) -> dict[str, Any] | None:
    """The existing sweep.json (to continue), None for a new folder; refuse anything else."""
    import json

    if out.exists() and not out.is_dir():
        raise OutputDirError(f"output path {out} exists and is not a folder; choose another --out")
    if not out.exists() or not any(out.iterdir()):
        return None
    try:
        doc = json.loads((out / SWEEP_JSON).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        raise OutputDirError(f"output folder {out} is not empty and holds no {SWEEP_JSON}; choose another --out") from None
    if not isinstance(doc, dict) or list(doc.get("parameters", [])) != list(spec.parameters):
        raise OutputDirError(
            f"{out} holds another sweep (parameters {doc.get('parameters') if isinstance(doc, dict) else '?'}, "
            f"this one {list(spec.parameters)}); choose another --out"
        )
    return doc


def _row_from_outcome(case, outcome: CaseOutcome) -> CaseRow:
    final = (outcome.analysis or {}).get("final") or {}
    positions = final.get("fold_relative_positions")
    count = final.get("fold_count")
    score = final.get("score_percent")
    return CaseRow(
        case=case.id, status=outcome.status, parameters=case.parameters, wall_s=outcome.wall_s,
        steps=outcome.steps, newton_iterations_mean=outcome.newton_iterations_mean,
        fold_count=None if count is None else int(count),
        fold_relative_positions=None if positions is None else [float(x) for x in positions],
        score_percent=None if score is None else float(score), message=outcome.message,
    )


def run_sweep(
    spec: SweepSpec,
    out_dir: str | os.PathLike[str],
    *,
    client=None,
    scheduler: str | None = None,
    workers: int | None = None,
    analyzer: Analyzer | None = default_analyzer,
    progress: Callable[[SweepProgress], None] | None = None,
    retries: int = DEFAULT_RETRIES,
) -> SweepResult:
    """Run every case of ``spec`` that is not done yet, each in ``out_dir/case-<id>``.

    Parameters
    ----------
    client:
        A ``distributed.Client`` to use (left open); else ``scheduler`` (address of a running
        scheduler, ``tcp://HOST:PORT``); else a LocalCluster of ``workers`` processes (default
        one per core), closed at the end.
    analyzer:
        ``analyzer(case_dir, experimental_positions) -> dict`` run on the worker after each
        completed case (default: ``morphofold.analysis.analyze_run(...).to_dict()``); None: no
        analysis columns.
    progress:
        Called with a :class:`SweepProgress` at the start, as cases start and end, and at the end.

    Returns
    -------
    SweepResult
        Every row; a failed case is a row with status 'failed' and its message, not an error.

    Raises
    ------
    OutputDirError
        ``out_dir`` is not empty and holds no sweep, or another sweep.
    KeyboardInterrupt
        After the running cases stopped at a checkpoint (or :data:`STOP_WAIT_S` passed) and the
        tables marked them pending.
    """
    out = Path(out_dir).expanduser().absolute()
    previous = _check_out_dir(out, spec)
    out.mkdir(parents=True, exist_ok=True)
    old_rows = read_cases_csv(out / CASES_CSV, spec.parameters)
    doc = {
        "name": spec.name,
        "description": spec.description,
        "sweep_file": str(Path(spec.source).resolve()) if not spec.source.startswith("<") else spec.source,
        "base": spec.base,
        "mode": spec.mode,
        "parameters": list(spec.parameters),
        "experimental_positions": None if spec.experimental_positions is None else list(spec.experimental_positions),
        "created_at": (previous or {}).get("created_at") or _now(),
        "case_folder": "case-<id>",
    }
    if spec.base == "<inline>":
        from morphofold.config.loader import format_toml
        from morphofold.io.atomic import atomic_write_text

        atomic_write_text(out / "base.toml", format_toml(spec.base_raw, comment=f"The [base] table of {spec.source}."))
        doc["base"] = str(out / "base.toml")

    rows: dict[str, CaseRow] = {}
    todo = []
    skipped = 0
    for case in spec.cases:
        folder = out / case.folder
        if case.error is not None:
            rows[case.id] = CaseRow(case=case.id, status="failed", parameters=case.parameters, message=case.error)
            continue
        old = old_rows.get(case.id)
        if old is not None and old.status == "done" and case_is_complete(folder, scenario_hash(case.scenario)):
            old.parameters = case.parameters
            rows[case.id] = old
            skipped += 1
            continue
        rows[case.id] = CaseRow(case=case.id, status="pending", parameters=case.parameters)
        todo.append(case)
    ordered = [c.id for c in spec.cases]
    warnings: list[str] = []

    def save() -> None:
        write_tables(out, doc, spec.parameters, [rows[i] for i in ordered])

    def notify(event: str, case: str | None = None) -> None:
        if progress is None:
            return
        values = list(rows.values())
        progress(SweepProgress(
            event=event, total=len(values), done=sum(r.status == "done" for r in values),
            failed=sum(r.status == "failed" for r in values), running=sum(r.status == "running" for r in values),
            pending=sum(r.status == "pending" for r in values), skipped=skipped, case=case,
        ))

    with RunLog(out / LOG_NAME) as log:
        log.write(
            f"sweep {spec.name!r} ({spec.source}): {len(spec.cases)} cases over {', '.join(spec.parameters)}; "
            f"{skipped} done before, {len(todo)} to run, "
            f"{sum(c.error is not None for c in spec.cases)} with invalid parameters"
        )
        for case in spec.cases:
            if case.error is not None:
                log.write(f"case {case.id} failed: {case.error}", level="ERROR")
        save()
        notify("start")
        if todo:
            _run_cases(spec, out, todo, rows, save, notify, log, warnings, client=client, scheduler=scheduler,
                       workers=workers, analyzer=analyzer, retries=retries)
        counts = {s: sum(r.status == s for r in rows.values()) for s in ("done", "failed")}
        log.write(f"sweep ended: {counts['done']} done, {counts['failed']} failed of {len(rows)}")
    notify("end")
    return SweepResult(out_dir=out, rows=tuple(rows[i] for i in ordered), skipped=skipped, warnings=tuple(warnings))


def _run_cases(spec, out, todo, rows, save, notify, log, warnings, *, client, scheduler, workers, analyzer, retries):
    from distributed import Client, Event, as_completed
    from distributed.scheduler import KilledWorker

    own_cluster = None
    own_client = None
    if client is None:
        if scheduler is not None:
            own_client = client = Client(scheduler)
        else:
            own_cluster, own_client = start_local_cluster(workers)
            client = own_client
    if own_cluster is None:  # a cluster started elsewhere: one CPU per single-threaded worker too
        client.register_plugin(PinWorkerCPU())
    token = uuid.uuid4().hex[:12]
    stop_name = f"morphofold-sweep-stop-{token}"
    stop = Event(stop_name, client=client)
    by_key: dict[str, Any] = {}
    futures = []
    try:
        log.write(f"scheduler {client.scheduler.address}, {len(client.nthreads())} worker(s)")
        for case in todo:
            task = CaseTask(
                case=case.id, folder=str(out / case.folder), scenario=case.scenario, data_dir=spec.data_dir,
                experimental_positions=spec.experimental_positions, analyzer=analyzer, stop_event=stop_name,
                source=f"{spec.source} case {case.id}",
            )
            key = f"morphofold-case-{case.id}-{token}"
            future = client.submit(run_case, task, key=key, pure=False, retries=retries)
            by_key[key] = case
            futures.append(future)
        pending = as_completed(futures)
        analysis_noted = False
        last_poll = 0.0
        try:
            while not pending.is_empty():
                if not pending.has_ready():
                    now = time.monotonic()
                    if now - last_poll >= 4 * _POLL_S:
                        last_poll = now
                        if _mark_running(client, by_key, rows):
                            save()
                            notify("update")
                    time.sleep(_POLL_S)
                    continue
                for future in pending.next_batch(block=False):
                    case = by_key[future.key]
                    outcome = _outcome(future, case, KilledWorker)
                    rows[case.id] = _row_from_outcome(case, outcome)
                    if outcome.analysis_note and not analysis_noted:
                        analysis_noted = True
                        warnings.append(outcome.analysis_note)
                        log.warning(outcome.analysis_note)
                    r = rows[case.id]
                    wall = "?" if r.wall_s is None else f"{r.wall_s:.1f} s"
                    log.write(f"case {case.id} {r.status}: {r.steps} steps, wall {wall}"
                              + (f": {r.message}" if r.message else ""),
                              level="ERROR" if r.status == "failed" else "INFO")
                    save()
                    notify("case", case.id)
        except KeyboardInterrupt:
            _stop(client, stop, futures, by_key, rows, log)
            save()
            raise
    finally:
        if own_client is not None:
            own_client.close()
        if own_cluster is not None:
            own_cluster.close()


def _outcome(future, case, killed_worker_type) -> CaseOutcome:
    try:
        return future.result()
    except killed_worker_type as exc:
        return CaseOutcome(case.id, "failed", None, None, None, None,
                           f"its worker died on every attempt ({' '.join(str(exc).split())}); "
                           "run the sweep again to resume it from its checkpoint")
    except Exception as exc:  # raised in run_case after dask's retries: a bug or the machine
        return CaseOutcome(case.id, "failed", None, None, None, None, f"{type(exc).__name__}: {' '.join(str(exc).split())}")


def _executing(dask_worker) -> list[str]:
    return [str(ts.key) for ts in dask_worker.state.executing]


def _mark_running(client, by_key, rows) -> bool:
    """Rows of cases a worker is processing now become 'running' (True if any row changed)."""
    try:
        # what each worker is executing now (client.processing() also lists the tasks queued on
        # a worker behind the running one)
        executing = client.run(_executing, on_error="return")
    except Exception:  # the scheduler is busy or restarting: try at the next poll
        return False
    now_running = {k for keys in executing.values() if isinstance(keys, list) for k in keys}
    changed = False
    for key, case in by_key.items():
        row = rows[case.id]
        if row.status in ("pending", "running"):
            status = "running" if key in now_running else "pending"
            if status != row.status:
                row.status = status
                changed = True
    return changed


def _stop(client, stop, futures, by_key, rows, log) -> None:
    """Ctrl-C: ask every case to stop, wait until they have. A running case stops at its next
    step with a checkpoint; a queued one returns at once when it starts (run_case checks the
    event first), so no case goes on writing into its folder behind a restarted sweep's back
    (dask cannot stop a running task from outside: cancelling only forgets its result)."""
    from distributed import wait

    log.write("interrupted: stopping the running cases at their next step")
    try:
        stop.set()
        wait([f for f in futures if not f.done()], timeout=STOP_WAIT_S)
    except KeyboardInterrupt:  # a second Ctrl-C: stop waiting, still mark the tables
        log.warning("while stopping: interrupted again; not waiting for the running cases")
    except Exception as exc:  # still mark the tables; the checkpoints are there
        log.warning(f"while stopping: {type(exc).__name__}: {exc}")
    for f in futures:
        case = by_key[f.key]
        if f.status == "finished":
            try:
                outcome = f.result(timeout=1)
            except Exception:
                continue
            rows[case.id] = _row_from_outcome(case, outcome)
        elif rows[case.id].status in ("running", "pending"):
            rows[case.id].status = "pending"
    client.cancel([f for f in futures if not f.done()])
