"""Sweeps on a dask LocalCluster (2 worker processes, shared by the module): results equal to
direct runs, a killed worker, an interrupted and restarted sweep, failed cases.

Every case is the tiny scenario of tests/tiny_scenario.py (a 20 µm disc, ~60 prisms).
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import threading
import time
import tomllib
from pathlib import Path

import cloudpickle
import numpy as np
import pytest
from typer.testing import CliRunner

from morphofold.cli.main import app
from morphofold.config.loader import format_toml
from morphofold.io.vtk import read_vtu
from morphofold.simulation.runner import run_to_directory
from morphofold.sweep import THREAD_ENV, load_sweep, run_sweep, start_local_cluster
from morphofold.sweep.table import columns

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import sweep_analysis  # noqa: E402
from sweep_analysis import apical_height_analysis, missing_analysis, xla_work_threads  # noqa: E402
from tiny_scenario import tiny_scenario_toml  # noqa: E402

# The workers do not have tests/ on their path: send the test analysis by value.
cloudpickle.register_pickle_by_value(sweep_analysis)


@pytest.fixture(scope="module")
def client():
    cluster, client = start_local_cluster(2)
    yield client
    client.close()
    cluster.close()


def write_sweep(folder: Path, *, steps: int = 4, sweep: dict | None = None, grid=None, cases=None,
                base: dict | None = None, rate_per_h: float | None = None) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    raw = tomllib.loads(tiny_scenario_toml(end_s=steps * 900.0, interval_s=1800.0, checkpoint_every=2))
    if rate_per_h is not None:
        raw["growth"][0]["rates_per_h"] = [rate_per_h, rate_per_h, 0.0]
    for section, values in (base or {}).items():
        raw.setdefault(section, {}).update(values)
    (folder / "base.toml").write_text(format_toml(raw))
    doc: dict = {"sweep": {"name": "test", "base": "base.toml", **(sweep or {})}}
    if grid is not None:
        doc["grid"] = grid
    if cases is not None:
        doc["cases"] = cases
    (folder / "sweep.toml").write_text(format_toml(doc))
    return folder / "sweep.toml"


def read_rows(out: Path) -> list[dict[str, str]]:
    with open(out / "cases.csv", newline="") as f:
        return list(csv.DictReader(f))


GRID = {"growth.0.rates_per_h": [[0.05, 0.05, 0.0], [0.08, 0.08, 0.0]], "drag.apical_pa_s_per_um": [8000.0, 16000.0]}


def test_workers_run_single_threaded(client):
    """Each worker process has the one-thread environment (BLAS, OpenMP, XLA) and one thread."""
    envs = client.run(lambda: {k: os.environ.get(k) for k in THREAD_ENV})
    assert len(envs) == 2
    for env in envs.values():
        assert env == THREAD_ENV
    assert set(client.nthreads().values()) == {1}


def test_each_worker_computes_on_one_cpu(client):
    """XLA sizes its pool by the CPUs a process may use: a worker pinned to one CPU does a jitted
    product on one thread (unpinned, this machine's JAX spreads it over several)."""
    results = [client.submit(xla_work_threads, workers=[w], pure=False).result() for w in sorted(client.nthreads())]
    assert [threads for threads, _ in results] == [1, 1]
    cpus = [tuple(c) for _, c in results]
    assert all(len(c) == 1 for c in cpus)
    if len(os.sched_getaffinity(0)) >= 2:
        assert cpus[0] != cpus[1]  # one worker per core
        # the control: the same measurement in an unpinned process uses several threads
        code = "import sys; sys.path.insert(0, sys.argv[1]); import sweep_analysis; print(sweep_analysis.xla_work_threads()[0])"
        env = {**os.environ, **THREAD_ENV}  # the XLA flags alone do not limit it
        out = subprocess.run([sys.executable, "-c", code, str(Path(__file__).resolve().parents[1])], env=env,
                             capture_output=True, text=True, check=True)
        assert int(out.stdout.split()[-1]) >= 2


def test_grid_sweep_matches_direct_runs(client, tmp_path):
    file = write_sweep(tmp_path, grid=GRID, sweep={"experimental_positions": [0.5]})
    spec = load_sweep(file)
    out = tmp_path / "out"
    result = run_sweep(spec, out, client=client, analyzer=apical_height_analysis)
    assert result.counts == {"done": 4, "failed": 0, "running": 0, "pending": 0}

    rows = read_rows(out)
    assert list(rows[0]) == columns(spec.parameters)
    assert [r["case"] for r in rows] == [c.id for c in spec.cases] and len({r["case"] for r in rows}) == 4
    expected_params = [("0.05;0.05;0.0", "8000.0"), ("0.05;0.05;0.0", "16000.0"), ("0.08;0.08;0.0", "8000.0"),
                       ("0.08;0.08;0.0", "16000.0")]
    assert [(r["growth.0.rates_per_h"], r["drag.apical_pa_s_per_um"]) for r in rows] == expected_params
    for case, row in zip(spec.cases, rows):
        direct = tmp_path / "direct" / case.id
        ref = run_to_directory(case.scenario, direct)
        case_dir = out / case.folder
        swept, _, _, _ = read_vtu(case_dir / "final.vtu")
        # The same run in a process with the workers' one-thread settings is bit-identical; this
        # process may use a multithreaded BLAS (Debian's OpenBLAS), whose other summation order
        # changes the last bits only (measured 2e-15 µm).
        cli = subprocess.run([sys.executable, "-m", "morphofold.cli.main", "run", str(case_dir / "scenario.toml"),
                              "--out", str(tmp_path / "cli" / case.id), "--quiet"],
                             env={**os.environ, **THREAD_ENV}, capture_output=True, text=True)
        assert cli.returncode == 0, cli.stderr
        np.testing.assert_array_equal(swept, read_vtu(tmp_path / "cli" / case.id / "final.vtu")[0])  # bit-identical
        np.testing.assert_allclose(swept, read_vtu(direct / "final.vtu")[0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(swept, ref.positions_um, rtol=0, atol=1e-12)
        summary = json.loads((direct / "summary.json").read_text())["totals"]
        analysis = apical_height_analysis(tmp_path / "cli" / case.id, [0.5])["final"]  # the bit-identical run's
        assert row["status"] == "done" and row["message"] == ""
        assert int(row["steps"]) == summary["steps"] == 4
        assert float(row["newton_iterations_mean"]) == summary["newton_iterations"] / 4
        assert int(row["fold_count"]) == analysis["fold_count"] > 0
        assert [float(x) for x in row["fold_relative_positions"].split(";")] == analysis["fold_relative_positions"]
        assert float(row["score_percent"]) == analysis["score_percent"]
        assert float(row["wall_s"]) > 0
    # faster growth lifts the tissue higher: the analysis columns differ between the cases
    assert float(rows[2]["score_percent"]) != float(rows[0]["score_percent"])

    doc = json.loads((out / "sweep.json").read_text())
    assert doc["parameters"] == ["growth.0.rates_per_h", "drag.apical_pa_s_per_um"]
    assert doc["base"] == str((tmp_path / "base.toml").resolve())
    assert doc["counts"]["done"] == 4 and [c["folder"] for c in doc["cases"]] == [c.folder for c in spec.cases]
    import pyarrow.parquet as pq

    table = pq.read_table(out / "cases.parquet").to_pylist()
    assert [t["case"] for t in table] == [r["case"] for r in rows]
    assert [t["score_percent"] for t in table] == [float(r["score_percent"]) for r in rows]


def _worker_pids(client) -> dict[str, int]:
    return client.run(os.getpid)


def test_killed_worker_has_its_case_resumed_elsewhere(client, tmp_path):
    """SIGKILL of the worker running a case: the case is rescheduled, resumes from its checkpoint,
    and the sweep ends with every row exactly once, equal to a direct run."""
    client.wait_for_workers(2)
    # Slow growth so that the steps stay easy; 200 of them (~2.5 s a case on FEniCSx) leave time
    # to kill a worker between a case's step-6 checkpoint and its end (40 steps took 0.5 s)
    steps = 200
    file = write_sweep(tmp_path, steps=steps, grid={"drag.apical_pa_s_per_um": [8000.0, 12000.0, 16000.0, 20000.0]},
                       rate_per_h=0.01)
    spec = load_sweep(file)
    out = tmp_path / "out"
    box: dict = {}
    running_seen: list[int] = []

    def progress(p):
        running_seen.append(p.running)

    thread = threading.Thread(target=lambda: box.setdefault("result", run_sweep(
        spec, out, client=client, analyzer=apical_height_analysis, progress=progress)))
    thread.start()
    victim = None
    try:
        deadline = time.monotonic() + 120
        while victim is None:
            assert thread.is_alive(), "the sweep ended before a worker could be killed"
            assert time.monotonic() < deadline, "no case reached its second checkpoint"
            for case in spec.cases:
                folder = out / case.folder
                if (folder / "checkpoints" / "step_00000006.npz").exists() and not (folder / "final.vtu").exists():
                    owner = [w for w, keys in client.processing().items() if any(case.id in str(k) for k in keys)]
                    if owner:
                        victim = case
                        pid = _worker_pids(client)[owner[0]]
                        os.kill(pid, signal.SIGKILL)
                        break
            time.sleep(0.005)
    finally:
        thread.join(timeout=300)
    assert not thread.is_alive()
    result = box["result"]
    assert result.counts["done"] == 4
    assert 1 <= max(running_seen) <= 2  # cases executing, never more than the 2 worker threads
    rows = read_rows(out)
    assert sorted(r["case"] for r in rows) == sorted(c.id for c in spec.cases)  # none lost, none twice
    assert all(r["status"] == "done" and int(r["steps"]) == steps for r in rows)
    log = (out / victim.folder / "log.txt").read_text()
    assert "resumed from step_" in log  # continued, not restarted
    ref = run_to_directory(victim.scenario, tmp_path / "direct")
    np.testing.assert_allclose(read_vtu(out / victim.folder / "final.vtu")[0], ref.positions_um, rtol=0, atol=1e-10)
    doc = json.loads((out / victim.folder / "summary.json").read_text())
    assert [s["step"] for s in doc["steps"]] == list(range(1, steps + 1)) and len(doc["segments"]) == 2
    client.wait_for_workers(2)


def test_interrupted_sweep_restarts_without_rerunning_finished_cases(client, tmp_path):
    # One short case, three long ones: when the short one is done, the others are running or
    # queued. A long case is 600 steps (~7 s on FEniCSx; 60 steps took 0.7 s and could end
    # before the stop reached it), and the interrupt waits until one has entered its time loop
    # (its summary.json is written at step 0): a worker restarted by the test before this one
    # imports the stack for seconds, and the short case can be done before the long one starts.
    long_steps = 600
    cases = [{"time.end_s": 4 * 900.0, "drag.apical_pa_s_per_um": 16000.0}] + [
        {"time.end_s": long_steps * 900.0, "drag.apical_pa_s_per_um": d} for d in (8000.0, 12000.0, 16000.0)
    ]
    file = write_sweep(tmp_path, cases=cases, rate_per_h=0.002)
    spec = load_sweep(file)
    out = tmp_path / "out"

    def a_long_case_is_in_its_time_loop() -> bool:
        return any((out / c.folder / "summary.json").exists() for c in spec.cases[1:])

    def interrupt(p):
        if p.event == "case" and p.done >= 1:
            deadline = time.monotonic() + 120.0
            while not a_long_case_is_in_its_time_loop() and time.monotonic() < deadline:
                time.sleep(0.05)
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(spec, out, client=client, analyzer=apical_height_analysis, progress=interrupt)
    rows = {r["case"]: r for r in read_rows(out)}
    done = [c for c in spec.cases if rows[c.id]["status"] == "done"]
    assert done and len(done) < 4
    assert {rows[c.id]["status"] for c in spec.cases if c not in done} == {"pending"}
    stopped = [c for c in spec.cases if (out / c.folder / "summary.json").exists() and c not in done]
    assert stopped, "no long case was running when the sweep was interrupted"
    for c in stopped:  # stopped at a checkpoint, not killed
        assert json.loads((out / c.folder / "summary.json").read_text())["status"] == "interrupted"
    stamps = {c.id: [(out / c.folder / n).stat().st_mtime_ns for n in ("final.vtu", "summary.json")] for c in done}

    result = run_sweep(spec, out, client=client, analyzer=apical_height_analysis)
    assert result.counts["done"] == 4 and result.skipped == len(done)
    for c in done:  # not run again
        assert [(out / c.folder / n).stat().st_mtime_ns for n in ("final.vtu", "summary.json")] == stamps[c.id]
    for c in stopped:
        assert "resumed from step_" in (out / c.folder / "log.txt").read_text()
    rows = read_rows(out)
    assert [r["case"] for r in rows] == [c.id for c in spec.cases]
    assert [int(r["steps"]) for r in rows] == [4, long_steps, long_steps, long_steps]
    assert [float(r["time.end_s"]) for r in rows] == [3600.0] + [long_steps * 900.0] * 3


def test_failed_cases_are_reported_and_the_others_finish(client, tmp_path):
    cases = [
        {"drag.apical_pa_s_per_um": 16000.0},
        {"drag.apical_pa_s_per_um": -1.0},  # invalid: drag >= 0
        {"solver.max_newton_iterations": 1},  # diverges: one Newton iteration is not enough
    ]
    file = write_sweep(tmp_path, cases=cases, base={"solver": {"max_step_halvings": 0}})
    spec = load_sweep(file)
    assert spec.cases[1].scenario is None and "must be >= 0 (got -1.0)" in spec.cases[1].error
    out = tmp_path / "out"
    result = run_sweep(spec, out, client=client, analyzer=apical_height_analysis)
    rows = read_rows(out)
    assert [r["status"] for r in rows] == ["done", "failed", "failed"]
    assert rows[1]["message"] == f"{file} case {spec.cases[1].id}: key 'drag.apical_pa_s_per_um': must be >= 0 (got -1.0)"
    assert "step 1 failed" in rows[2]["message"] and rows[2]["fold_count"] == ""
    assert rows[2]["drag.apical_pa_s_per_um"] == "" and rows[2]["solver.max_newton_iterations"] == "1"
    assert int(rows[0]["steps"]) == 4 and rows[0]["score_percent"] != ""
    assert not (out / spec.cases[1].folder).exists()  # never started
    assert result.counts == {"done": 1, "failed": 2, "running": 0, "pending": 0}
    assert "ERROR" in (out / "log.txt").read_text()


def test_a_missing_analysis_leaves_its_columns_empty_and_is_logged_once(client, tmp_path):
    file = write_sweep(tmp_path, grid={"drag.apical_pa_s_per_um": [8000.0, 16000.0]})
    result = run_sweep(load_sweep(file), tmp_path / "out", client=client, analyzer=missing_analysis)
    rows = read_rows(tmp_path / "out")
    assert [r["status"] for r in rows] == ["done", "done"] and all(int(r["steps"]) == 4 for r in rows)
    assert all(r[k] == "" for r in rows for k in ("fold_count", "fold_relative_positions", "score_percent"))
    log = (tmp_path / "out" / "log.txt").read_text()
    assert log.count("analysis not available (ImportError") == 1
    assert len(result.warnings) == 1 and "analysis columns left empty" in result.warnings[0]


def test_cli_sweep_on_an_existing_scheduler(client, tmp_path):
    file = write_sweep(tmp_path, grid={"drag.apical_pa_s_per_um": [8000.0, 16000.0]})
    out = tmp_path / "out"
    args = ["sweep", str(file), "--out", str(out), "--scheduler", client.scheduler.address, "--quiet"]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    assert [r["status"] for r in read_rows(out)] == ["done", "done"]
    # again: nothing to do, same rows
    before = (out / "cases.csv").read_text()
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    assert [r["status"] for r in read_rows(out)] == ["done", "done"]
    assert [r["wall_s"] for r in read_rows(out)] == [line.split(",")[3] for line in before.splitlines()[1:]]
    # a case that fails: exit code 1
    file = write_sweep(tmp_path / "bad", cases=[{"drag.apical_pa_s_per_um": -2.0}])
    res = CliRunner().invoke(app, ["sweep", str(file), "--out", str(tmp_path / "bad" / "out"), "--scheduler",
                                   client.scheduler.address, "--quiet"])
    assert res.exit_code == 1 and "1 of 1 cases failed" in res.output


def test_ctrl_c_in_a_terminal_stops_the_cases_at_a_checkpoint(tmp_path):
    """Ctrl-C reaches the whole process group, the LocalCluster's workers included: they ignore
    it, the sweep stops their cases at a checkpoint ('interrupted', not 'failed'), exit 130."""
    file = write_sweep(tmp_path, steps=400, grid={"drag.apical_pa_s_per_um": [8000.0, 16000.0]}, rate_per_h=0.002)
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "morphofold.cli.main", "sweep", str(file), "--out", str(out), "--workers", "1", "--quiet"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 180
        while not list(out.glob("case-*/checkpoints/step_00000004.npz")):
            assert proc.poll() is None, proc.stderr.read()
            assert time.monotonic() < deadline, "no case reached step 4"
            time.sleep(0.02)
        os.killpg(proc.pid, signal.SIGINT)  # what the terminal does on Ctrl-C
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130, err
    assert "interrupted; the running cases stopped at a checkpoint" in err
    rows = read_rows(out)
    assert [r["status"] for r in rows] == ["pending", "pending"]
    doc = json.loads((out / f"case-{rows[0]['case']}" / "summary.json").read_text())
    assert doc["status"] == "interrupted" and 4 <= len(doc["steps"]) < 400


def test_a_case_with_unreadable_checkpoints_starts_again_and_a_changed_base_fails(client, tmp_path):
    file = write_sweep(tmp_path, grid={"drag.apical_pa_s_per_um": [8000.0, 16000.0]})
    spec = load_sweep(file)
    out = tmp_path / "out"
    run_sweep(spec, out, client=client, analyzer=None)
    first = read_vtu(out / spec.cases[0].folder / "final.vtu")[0]
    for p in (out / spec.cases[0].folder / "checkpoints").iterdir():
        p.write_bytes(b"not a checkpoint")
    (out / "cases.csv").write_text((out / "cases.csv").read_text().replace(f"{spec.cases[0].id},done",
                                                                           f"{spec.cases[0].id},running"))
    result = run_sweep(spec, out, client=client, analyzer=None)
    assert result.counts["done"] == 2 and result.skipped == 1
    np.testing.assert_array_equal(read_vtu(out / spec.cases[0].folder / "final.vtu")[0], first)
    assert "resumed" not in (out / spec.cases[0].folder / "log.txt").read_text()  # started afresh

    # the base changes (longer): the folders hold runs of the old scenario and are not mixed up
    text = (tmp_path / "base.toml").read_text().replace("end_s = 3600.0", "end_s = 4500.0")
    (tmp_path / "base.toml").write_text(text)
    result = run_sweep(load_sweep(file), out, client=client, analyzer=None)
    assert result.counts["failed"] == 2
    assert all("holds a run of another scenario" in r.message for r in result.rows)


def test_sweep_rows_carry_the_real_fold_analysis_and_plot_draws_the_score_map(client, tmp_path):
    """With the default analyzer (morphofold.analysis.analyze_run) the row holds what analyze_run
    gives on the case folder, and `morphofold plot` on the sweep folder draws the score map."""
    from morphofold.analysis import analyze_run

    file = write_sweep(tmp_path, grid={"drag.apical_pa_s_per_um": [8000.0, 16000.0], "drag.basal_pa_s_per_um": [5.0, 10.0]},
                       sweep={"experimental_positions": [0.3, 0.7]})
    spec = load_sweep(file)
    out = tmp_path / "out"
    result = run_sweep(spec, out, client=client)
    assert result.counts["done"] == 4 and not result.warnings
    for case, row in zip(spec.cases, read_rows(out)):
        final = analyze_run(out / case.folder, experimental_positions=[0.3, 0.7]).to_dict()["final"]
        assert int(row["fold_count"]) == final["fold_count"]
        # the flat tiny disc has no fold: both experimental folds are missing, 100 % each
        assert float(row["score_percent"]) == final["score_percent"] == 200.0
    done = CliRunner().invoke(app, ["plot", str(out)])
    assert done.exit_code == 0, done.output
    picture = out / "pictures" / "score_map.png"
    assert picture.is_file() and picture.stat().st_size > 10_000
