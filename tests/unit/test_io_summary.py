"""Run summary (summary.json) and run log (log.txt)."""

from __future__ import annotations

import io
import json
import re

import pytest

from morphofold.io.summary import RunLog, RunSummary, StepRecord, package_version, peak_memory_mib


def run_steps(summary, times_s, *, wall_s=0.25):
    t_prev = summary.records[-1].time_s if summary.records else 0.0
    for i, t in enumerate(times_s):
        summary.record_step(
            time_s=t, dt_s=t - t_prev, newton_iterations=3 + i % 2,
            final_residual=1e-11 * (i + 1), wall_s=wall_s, halvings=i % 3,
        )
        t_prev = t


def test_summary_round_trip(tmp_path):
    s = RunSummary(scenario_hash="sha256:1234")
    run_steps(s, [60.0, 120.0, 180.0 + 1e-9])
    s.finish("completed")
    path = s.to_json(tmp_path / "summary.json")
    doc = json.loads(path.read_text())
    assert doc["scenario_hash"] == "sha256:1234"
    assert doc["package_version"] == package_version() != ""
    assert doc["status"] == "completed"
    assert doc["totals"]["steps"] == 3
    assert doc["totals"]["newton_iterations"] == 3 + 4 + 3
    assert doc["totals"]["halvings"] == 0 + 1 + 2
    assert doc["totals"]["step_wall_s"] == pytest.approx(0.75)
    assert doc["totals"]["final_time_s"] == 180.0 + 1e-9
    assert doc["totals"]["peak_memory_mib"] > 1.0  # a Python process with NumPy: megabytes
    assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\+00:00", doc["started_at"])
    assert doc["ended_at"] >= doc["started_at"]
    assert doc["units"]["time_s"] == "s"
    assert doc["steps"][1] == {
        "step": 2, "time_s": 120.0, "dt_s": 60.0, "newton_iterations": 4,
        "final_residual": 2e-11, "wall_s": 0.25, "halvings": 1,
    }
    back = RunSummary.from_json(path)
    assert back.records == s.records and back.scenario_hash == s.scenario_hash
    assert back.to_dict()["totals"] == doc["totals"]  # reloading does not change history


def test_resume_truncates_records_and_extends(tmp_path):
    s = RunSummary(scenario_hash="h")
    run_steps(s, [100.0, 200.0, 300.0, 400.0])
    s.to_json(tmp_path / "summary.json")  # the run is killed after this; checkpoint at 200 s

    with pytest.raises(ValueError, match="same scenario"):
        RunSummary.from_json(tmp_path / "summary.json", scenario_hash="other")
    r = RunSummary.from_json(tmp_path / "summary.json", scenario_hash="h", resume_from_time_s=200.0)
    assert [rec.time_s for rec in r.records] == [100.0, 200.0]
    run_steps(r, [300.0, 400.0, 500.0])
    r.finish()
    doc = json.loads(r.to_json(tmp_path / "summary.json").read_text())
    assert [st["step"] for st in doc["steps"]] == [1, 2, 3, 4, 5]
    assert [st["time_s"] for st in doc["steps"]] == [100.0, 200.0, 300.0, 400.0, 500.0]
    assert len(doc["segments"]) == 2 and doc["totals"]["segments"] == 2
    assert doc["segments"][1]["resumed_from_time_s"] == 200.0
    assert doc["segments"][0]["ended_at"] is not None


def test_record_step_checks(tmp_path):
    s = RunSummary(scenario_hash="h")
    run_steps(s, [10.0])
    with pytest.raises(ValueError, match="truncate_after"):
        run_steps(s, [10.0])
    ok = {"time_s": 20.0, "dt_s": 10.0, "newton_iterations": 1, "wall_s": 0.1}
    with pytest.raises(ValueError, match="finite"):
        s.record_step(**ok, final_residual=float("nan"))
    with pytest.raises(ValueError, match="not after the last recorded step"):
        s.record_step(**ok, final_residual=0.0, step=1)
    rec = s.record_step(**ok, final_residual=0.0, step=7)
    assert rec == StepRecord(7, 20.0, 10.0, 1, 0.0, 0.1, 0)


def test_from_json_rejects_other_files(tmp_path):
    (tmp_path / "summary.json").write_text('{"hello": 1}')
    with pytest.raises(ValueError, match="not a morphofold run summary"):
        RunSummary.from_json(tmp_path / "summary.json")
    (tmp_path / "summary.json").write_text('{"format": ')
    with pytest.raises(ValueError, match="not valid JSON"):
        RunSummary.from_json(tmp_path / "summary.json")


def test_peak_memory_is_plausible():
    assert 1.0 < peak_memory_mib() < 1e6


def test_run_log_appends_and_flushes_each_line(tmp_path):
    path = tmp_path / "log.txt"
    echo = io.StringIO()
    log = RunLog(path, echo=echo)
    log.write("step 1 converged in 3 iterations")
    # Visible on disk before close: flushed per line.
    assert path.read_text().endswith("step 1 converged in 3 iterations\n")
    log.warning("dt halved\nto 30 s")
    log.close()
    with RunLog(path) as resumed:
        resumed.write("resumed from step 1")
    lines = path.read_text().splitlines()
    assert len(lines) == 4
    stamp = r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\+00:00 (INFO|WARNING) "
    assert all(re.match(stamp, ln) for ln in lines)
    assert lines[1].endswith("WARNING dt halved") and lines[2].endswith("WARNING to 30 s")
    assert lines[3].endswith("resumed from step 1")
    assert echo.getvalue().splitlines() == lines[:3]
    with pytest.raises(RuntimeError, match="closed"):
        resumed.write("too late")
