"""Sweep files: expansion into cases, case ids, key syntax, one-line errors (no cluster needed)."""

from __future__ import annotations

import hashlib
import json
import sys
import tomllib
from pathlib import Path

import pytest
from typer.testing import CliRunner

from morphofold.cli.main import app
from morphofold.sweep import SweepError, case_id, load_sweep, sweep_from_dict
from morphofold.sweep.spec import normalize_key
from morphofold.sweep.table import CaseRow, format_cell, read_cases_csv, write_tables

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tiny_scenario import tiny_scenario_toml  # noqa: E402

BASE = tiny_scenario_toml(end_s=3600.0, interval_s=1800.0, checkpoint_every=2)


@pytest.fixture
def folder(tmp_path):
    (tmp_path / "base.toml").write_text(BASE)
    return tmp_path


def sweep_file(folder: Path, text: str) -> Path:
    path = folder / "s.toml"
    path.write_text(text)
    return path


def test_grid_is_the_cartesian_product_in_file_order(folder):
    f = sweep_file(folder, """
[sweep]
base = "base.toml"
[grid]
"drag.apical_pa_s_per_um" = [8000.0, 16000.0, 32000.0]
growth.0.rates_per_h = [[0.05, 0.05, 0.0], [0.08, 0.08, 0.0]]
""")
    spec = load_sweep(f)
    assert spec.mode == "grid" and spec.parameters == ("drag.apical_pa_s_per_um", "growth.0.rates_per_h")
    assert len(spec.cases) == 6
    got = [(c.parameters["drag.apical_pa_s_per_um"], c.parameters["growth.0.rates_per_h"][0]) for c in spec.cases]
    assert got == [(8000.0, 0.05), (8000.0, 0.08), (16000.0, 0.05), (16000.0, 0.08), (32000.0, 0.05), (32000.0, 0.08)]
    for c in spec.cases:  # the resolved scenario carries the case's values, the rest is the base's
        assert c.scenario.drag.apical_pa_s_per_um == c.parameters["drag.apical_pa_s_per_um"]
        assert c.scenario.growth[0].rates_per_h == tuple(c.parameters["growth.0.rates_per_h"])
        assert c.scenario.drag.basal_pa_s_per_um == 10.0 and c.scenario.time.end_s == 3600.0
    assert spec.base == str((folder / "base.toml").resolve())


def test_case_id_is_index_and_parameter_hash():
    params = {"drag.apical_pa_s_per_um": 8000, "growth.0.rates_per_h": [0.05, 0.05, 0]}
    text = '{"drag.apical_pa_s_per_um":8000.0,"growth.0.rates_per_h":[0.05,0.05,0.0]}'
    assert case_id(7, params) == "007-" + hashlib.sha256(text.encode()).hexdigest()[:8]
    # key order and int/float spelling do not change the id; the value does
    assert case_id(7, dict(reversed(list(params.items())))) == case_id(7, params)
    assert case_id(7, {**params, "drag.apical_pa_s_per_um": 8000.0}) == case_id(7, params)
    assert case_id(7, {**params, "drag.apical_pa_s_per_um": 8001.0}) != case_id(7, params)
    assert case_id(12, params, width=4).startswith("0012-")


def test_key_syntax():
    assert normalize_key("growth.0.rates_per_h") == ["growth", 0, "rates_per_h"]
    assert normalize_key("growth[0].rates_per_h") == ["growth", 0, "rates_per_h"]
    assert normalize_key("mesh.layers[1].thickness_um") == ["mesh", "layers", 1, "thickness_um"]
    for bad in ("", "drag..x", "0.drag", "drag.a b", "drag.[0]"):
        with pytest.raises(ValueError):
            normalize_key(bad)


def test_hours_replace_seconds_and_cases_may_leave_keys_out(folder):
    f = sweep_file(folder, """
[sweep]
base = "base.toml"
[[cases]]
"time.end_h" = 2.0
[[cases]]
"drag.apical_pa_s_per_um" = 100.0
""")
    spec = load_sweep(f)
    assert spec.mode == "cases" and spec.parameters == ("time.end_h", "drag.apical_pa_s_per_um")
    assert spec.cases[0].scenario.time.end_s == 7200.0  # base end_s replaced by the swept end_h
    assert spec.cases[1].scenario.time.end_s == 3600.0 and spec.cases[1].parameters == {"drag.apical_pa_s_per_um": 100.0}


def test_inline_base_and_experimental_positions(folder):
    raw = {"sweep": {"experimental_positions": [0.25, 0.5]}, "base": tomllib.loads(BASE),
           "grid": {"drag.basal_pa_s_per_um": [1.0, 2.0]}}
    spec = sweep_from_dict(raw, "inline.toml", base_dir=folder)
    assert spec.base == "<inline>" and spec.experimental_positions == (0.25, 0.5)
    assert [c.scenario.drag.basal_pa_s_per_um for c in spec.cases] == [1.0, 2.0]


def test_an_invalid_case_is_kept_with_its_message(folder):
    f = sweep_file(folder, '[sweep]\nbase = "base.toml"\n[grid]\n"mesh.layers.0.thickness_um" = [4.0, -1.0]\n')
    spec = load_sweep(f)
    assert spec.cases[0].error is None and spec.cases[0].scenario.mesh.layers[0].thickness_um == 4.0
    assert spec.cases[1].scenario is None
    assert spec.cases[1].error == f"{f} case {spec.cases[1].id}: key 'mesh.layers[0].thickness_um': must be > 0 (got -1.0)"


BAD = [
    ("[grid]\nx = 1", "key 'sweep.base': required key is missing"),
    ('[sweep]\nbase = "nope.toml"\n[grid]\n"drag.apical_pa_s_per_um" = [1.0]',
     "key 'sweep.base': base scenario 'nope.toml': file not found"),
    ('[sweep]\nbase = "base.toml"\n', "key 'grid': nothing to sweep"),
    ('[sweep]\nbase = "base.toml"\n[grid]\n"drag.apical_pa_s_per_um" = 3.0',
     "key 'grid.\"drag.apical_pa_s_per_um\"': must be a non-empty array"),
    ('[sweep]\nbase = "base.toml"\n[grid]\n"drag.apical_pa_s_per_um" = []', "must be a non-empty array of values (got [])"),
    ('[sweep]\nbase = "base.toml"\n[grid]\n"drag.apical_pa_s_per_um" = [1.0]\n[[cases]]\nx = 1',
     "key 'cases': give either a [grid] or [[cases]], not both"),
    ('[sweep]\nbase = "base.toml"\nbse = 1\n[grid]\n"drag.apical_pa_s_per_um" = [1.0]', "unknown key 'sweep.bse'"),
    ('[sweeps]\nbase = "base.toml"', "unknown key 'sweeps'"),
    ('[sweep]\nbase = "base.toml"\n[grid]\n"drag.apical_pa_s_per_umm" = [1.0, 2.0]',
     ("key 'grid.\"drag.apical_pa_s_per_umm\"': not a scenario key: "
      "unknown key 'drag.apical_pa_s_per_umm' (did you mean 'apical_pa_s_per_um'?)")),
    ('[sweep]\nbase = "base.toml"\n[grid]\n"growth.3.rates_per_h" = [[0.1, 0.1, 0.0]]',
     "index 3 is not in the base scenario's array 'growth' (1 entries)"),
    ('[sweep]\nbase = "base.toml"\n[grid]\n"materials.0.poisson_ratio" = [0.3]',
     "the base scenario has no array 'materials' to index"),
    ('[sweep]\nbase = "base.toml"\n[grid]\n"drag.a b" = [1.0]', "key 'grid.\"drag.a b\"': not a dotted scenario key"),
    ('[sweep]\nbase = "base.toml"\n[grid]\n"drag.apical_pa_s_per_um" = [1.0, 1]', "key 'grid[1]': the same parameters as case 0"),
    ('[sweep]\nbase = "base.toml"\nexperimental_positions = [0.5, 2.0]\n[grid]\n"drag.apical_pa_s_per_um" = [1.0]',
     "key 'sweep.experimental_positions': must be an array of relative positions in [0, 1]"),
    ('[sweep]\nbase = "base.toml"\n[grid\n', "TOML syntax error at line 3"),
    ('[sweep]\nbase = "broken.toml"\n[grid]\n"drag.apical_pa_s_per_um" = [1.0]',
     "key 'sweep.base': the base scenario does not load:"),
    ('[sweep]\nbase = "base.toml"\n[[cases]]\n', "key 'cases[0]': an empty case"),
]


@pytest.mark.parametrize("text,expected", BAD)
def test_sweep_file_errors_are_one_line_naming_file_and_key(folder, text, expected):
    (folder / "broken.toml").write_text(BASE.replace("rows = 2", "rows = 0"))
    f = sweep_file(folder, text)
    with pytest.raises(SweepError) as info:
        load_sweep(f)
    message = str(info.value)
    assert "\n" not in message and message.startswith(f"{f}: ")
    assert expected in message, message


def test_cli_reports_a_bad_sweep_file_in_one_line_and_exits_2(folder):
    f = sweep_file(folder, '[sweep]\nbase = "base.toml"\n[grid]\n"drag.apical_pa_s_per_um" = 3.0\n')
    res = CliRunner().invoke(app, ["sweep", str(f), "--out", str(folder / "out")])
    assert res.exit_code == 2
    lines = res.output.strip().splitlines()
    assert lines == [f"error: {f}: key 'grid.\"drag.apical_pa_s_per_um\"': must be a non-empty array of values (got 3.0)"]
    assert not (folder / "out").exists()
    res = CliRunner().invoke(app, ["sweep", str(folder / "missing.toml"), "--out", str(folder / "out")])
    assert res.exit_code == 2 and res.output.strip() == f"error: {folder / 'missing.toml'}: sweep file not found"


def test_cli_refuses_a_folder_of_something_else(folder):
    f = sweep_file(folder, '[sweep]\nbase = "base.toml"\n[grid]\n"drag.apical_pa_s_per_um" = [1.0]\n')
    (folder / "out").mkdir()
    (folder / "out" / "notes.txt").write_text("mine")
    res = CliRunner().invoke(app, ["sweep", str(f), "--out", str(folder / "out"), "--quiet"])
    assert res.exit_code == 2 and "holds no sweep.json" in res.output
    assert (folder / "out" / "notes.txt").read_text() == "mine"


def test_tables_round_trip(tmp_path):
    params = ("a.b", "c.0.d")
    rows = [
        CaseRow(case="000-x", status="done", parameters={"a.b": 1.5, "c.0.d": [0.1, 0.2, 0.0]}, wall_s=2.25, steps=4,
                newton_iterations_mean=3.25, fold_count=2, fold_relative_positions=[0.3, 0.7], score_percent=81.5),
        CaseRow(case="001-y", status="failed", parameters={"a.b": 2.0}, message="x: key 'a.b': bad,\nvery"),
    ]
    write_tables(tmp_path, {"parameters": list(params), "base": "b.toml"}, params, rows)
    back = read_cases_csv(tmp_path / "cases.csv", params)
    assert back["000-x"].results() == rows[0].results()
    assert back["001-y"].status == "failed" and back["001-y"].message == "x: key 'a.b': bad, very"
    assert back["000-x"].parameters == {"a.b": "1.5", "c.0.d": "0.1;0.2;0.0"}
    doc = json.loads((tmp_path / "sweep.json").read_text())
    assert doc["counts"] == {"done": 1, "failed": 1, "running": 0, "pending": 0} and doc["base"] == "b.toml"
    assert read_cases_csv(tmp_path / "cases.csv", ("other",)) == {}  # another sweep's table is not used
    assert format_cell(True) == "true" and format_cell(0.1) == "0.1" and format_cell(None) == ""


def test_the_example_sweep_loads():
    root = Path(__file__).resolve().parents[2]
    spec = load_sweep(root / "demos" / "sweeps" / "ecm_stiffness_drag.toml")
    assert len(spec.cases) == 8 and all(c.error is None for c in spec.cases)
    ecm = [c.scenario.materials[1] for c in spec.cases]
    assert all(m.layers == ("basal_ecm",) for m in ecm)
    assert [m.youngs_modulus_pa for m in ecm[::2]] == [400.0, 800.0, 1600.0, 3200.0]
    assert spec.base == str((root / "demos" / "default.toml").resolve())


def test_worker_cpu_index_from_dask_worker_names():
    from morphofold.sweep.worker import worker_cpu_index

    assert worker_cpu_index(3) == 3
    assert worker_cpu_index("SLURMCluster-12-5") == 5 and worker_cpu_index("node7-0") == 0
    assert worker_cpu_index("tcp://10.0.0.1:4000") is None and worker_cpu_index("alpha") is None
    assert worker_cpu_index(True) is None


def test_the_progress_bar_counts_cases_and_estimates_the_time_left(monkeypatch):
    from morphofold.sweep import SweepProgress
    from morphofold.sweep import cli as sweep_cli

    clock = [100.0]
    monkeypatch.setattr(sweep_cli.time, "monotonic", lambda: clock[0])
    bar = sweep_cli.SweepBar("test")
    task = bar.progress.tasks[0]
    bar(SweepProgress(event="start", total=10, done=2, failed=0, running=0, pending=8, skipped=2))
    assert task.completed == 2 and task.fields["eta"] == "-"  # nothing finished in this run yet
    clock[0] = 160.0  # 3 more cases (2 done, 1 failed) in 60 s: 20 s per case, 5 left
    bar(SweepProgress(event="case", total=10, done=4, failed=1, running=2, pending=3, skipped=2, case="x"))
    assert task.completed == 5 and task.fields["eta"] == "0:01:40"
    assert "4 done" in task.fields["states"] and "1 failed" in task.fields["states"] and "2 running" in task.fields["states"]
    bar(SweepProgress(event="end", total=10, done=9, failed=1, running=0, pending=0, skipped=2))
    assert task.completed == 10 and task.fields["eta"] == "0:00:00"
    bar.close(keep=False)


def test_cli_refuses_workers_with_a_scheduler(folder):
    f = sweep_file(folder, '[sweep]\nbase = "base.toml"\n[grid]\n"drag.apical_pa_s_per_um" = [1.0]\n')
    res = CliRunner().invoke(app, ["sweep", str(f), "--out", str(folder / "o"), "--scheduler", "tcp://h:1", "--workers", "2"])
    assert res.exit_code == 2 and res.output.strip().startswith("error: --workers is for the local cluster")


def test_the_ecm_sweep_example_resolves_its_half_life_in_seconds(data_dir):
    """The Fig. S5-layout example: a swept ..._h key replaces the base's, and every case is the
    Fig. 5G scenario with only the swept ECM keys changed."""
    root = Path(__file__).resolve().parents[2]
    spec = load_sweep(root / "demos" / "sweeps" / "ecm_stiffness_half_life.toml", data_dir=data_dir)
    assert len(spec.cases) == 4 and all(c.error is None for c in spec.cases)
    got = [(c.scenario.ecm.youngs_modulus_pa, c.scenario.ecm.remodelling_half_life_s) for c in spec.cases]
    assert got == [(800.0, 4 * 3600.0), (800.0, 8 * 3600.0), (1600.0, 4 * 3600.0), (1600.0, 8 * 3600.0)]
    assert all(c.scenario.contact.adhesion and len(c.scenario.growth) == 5 for c in spec.cases)
