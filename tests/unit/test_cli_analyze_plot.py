"""``morphofold analyze DIR`` and ``morphofold plot DIR`` on a real tiny run, a synthetic folded run
and a sweep folder; bad input exits 2 with one line."""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from morphofold.cli.main import app

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))
from folded_sheet import write_fake_run  # noqa: E402
from test_analysis_plots import make_sweep  # noqa: E402
from tiny_scenario import tiny_scenario_toml  # noqa: E402

runner = CliRunner()


def invoke(*args: str):
    return runner.invoke(app, list(args))


def one_error_line(result) -> str:
    assert result.exit_code == 2, (result.stdout, result.stderr)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert "Traceback" not in result.stderr and lines[0].startswith("error: ")
    return lines[0]


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("tiny")
    scenario = folder / "tiny.toml"
    scenario.write_text(tiny_scenario_toml(end_s=1800.0, interval_s=900.0, checkpoint_every=1))
    result = invoke("run", str(scenario), "--out", str(folder / "out"), "--quiet")
    assert result.exit_code == 0, result.stderr
    return folder / "out"


def test_analyze_a_real_tiny_run(tiny_run):
    result = invoke("analyze", str(tiny_run), "--experimental", "0.3,0.5,0.7", "--times", "0,0.5")
    assert result.exit_code == 0, result.stderr
    assert "t =    0.50 h: 0 fold region(s), 0 at the midline" in result.stdout
    assert "score 300.0 %" in result.stdout  # a flat growing disc: three missing folds
    doc = json.loads((tiny_run / "summary.json").read_text())
    assert doc["status"] == "completed" and doc["totals"]["steps"] == 2  # the run's record is kept
    final = doc["analysis"]["final"]
    assert final == {**final, "time_h": 0.5, "fold_count": 0, "fold_relative_positions": [], "score_percent": 300.0}
    rows = list(csv.reader(open(tiny_run / "folds.csv")))
    assert rows == [["time_h", "fold_id", "x_um", "relative_position", "depth_um", "track_id", "detection",
                     "experimental_fold", "deviation_percent"]]
    assert doc["analysis"]["fold_tracks"]["tracks"] == [] and "; 0 tracked" in result.stdout


def test_plot_a_real_tiny_run(tiny_run, tmp_path):
    result = invoke("plot", str(tiny_run), "--out", str(tmp_path / "pics"))
    assert result.exit_code == 0, result.stderr
    names = sorted(p.name for p in (tmp_path / "pics").iterdir())
    # first, middle and last frames (0, 0.25, 0.5 h); the tiny run writes elastic_strain
    for stamp in ("0.00h", "0.25h", "0.50h"):
        for kind in ("tissue", "indentation", "strain"):
            assert f"{kind}_at_{stamp}.png" in names
    assert "kymograph.png" in names and "summary.png" in names
    assert len(result.stdout.strip().splitlines()) == len(names)


def test_plot_3d_pictures_field_and_animation(tiny_run, tmp_path):
    from PIL import Image

    gif = tmp_path / "apical.gif"
    result = invoke("plot", str(tiny_run), "--out", str(tmp_path / "pics"), "--times", "0.5", "--field", "von_mises",
                    "--animation", str(gif))
    assert result.exit_code == 0, result.stderr
    assert str(gif) in result.stdout.splitlines()
    with Image.open(tmp_path / "pics" / "tissue_at_0.50h.png") as img:
        assert img.size == (2 * 960, 2 * 600)  # apical, section, basal, folds: two per row
    with Image.open(gif) as img:
        assert img.n_frames == 3  # every frame of the run: 0, 0.25, 0.5 h
    assert "unknown picture field 'speed'" in one_error_line(invoke("plot", str(tiny_run), "--field", "speed"))
    assert "GIF" in one_error_line(invoke("plot", str(tiny_run), "--animation", str(tmp_path / "a.mp4")))


def test_analyze_and_plot_a_folding_run_still_running(tmp_path):
    out = tmp_path / "run"
    write_fake_run(out, 3)  # summary.json says "running"
    result = invoke("analyze", str(out), "--experimental", "0.2,0.5,0.8")
    assert result.exit_code == 0, result.stderr
    assert "3 fold region(s), 3 at the midline (relative DV positions 0.216, 0.499, 0.784); score 3.3 %" in result.stdout
    rows = list(csv.DictReader(open(out / "folds.csv")))
    assert [int(r["fold_id"]) for r in rows if r["time_h"] == "3"] == [0, 1, 2]
    analysis = json.loads((out / "summary.json").read_text())["analysis"]
    assert analysis["final"]["score_percent"] == pytest.approx(3.3, abs=0.05)
    # frame k has the first k folds: track k is born at k + 1 h and keeps its id; the score
    # can be read per track (its experimental fold and deviation, in folds.csv at every time)
    tracks = analysis["fold_tracks"]["tracks"]
    assert [(t["id"], t["birth_h"], t["end_h"], t["merged_into"], t["experimental_fold"]) for t in tracks] == [
        (0, 1.0, 3.0, None, 0), (1, 2.0, 3.0, None, 1), (2, 3.0, 3.0, None, 2)]
    assert [(r["time_h"], r["track_id"]) for r in rows] == [("1", "0"), ("2", "0"), ("2", "1"), ("3", "0"), ("3", "1"),
                                                            ("3", "2")]
    final = [r for r in rows if r["time_h"] == "3"]
    deviations = [100 * abs(float(r["relative_position"]) - e) for r, e in zip(final, (0.2, 0.5, 0.8))]
    assert [float(r["deviation_percent"]) for r in final] == pytest.approx(deviations, abs=1e-4)
    assert sum(deviations) == pytest.approx(analysis["final"]["score_percent"], abs=1e-4)
    assert [t["deviation_percent"] for t in tracks] == pytest.approx(deviations, abs=1e-4)
    assert analysis["per_time"][-1]["matched_track_ids"] == [0, 1, 2]
    assert "fold track 1: 2-3 h at r = " in result.stdout
    result = invoke("plot", str(out), "--times", "3", "--experimental", "0.2,0.5,0.8")
    assert result.exit_code == 0, result.stderr
    assert (out / "pictures" / "indentation_at_3.00h.png").is_file()


def test_plot_a_sweep_folder(tmp_path):
    sweep = make_sweep(tmp_path / "sweep", runs=False)
    result = invoke("plot", str(sweep))
    assert result.exit_code == 0, result.stderr
    assert result.stdout.strip() == str(sweep / "pictures" / "score_map.png")


def test_bad_input_exits_2_with_one_line(tiny_run, tmp_path):
    assert "no such output folder" in one_error_line(invoke("analyze", str(tmp_path / "nope")))
    assert "not a morphofold output folder" in one_error_line(invoke("analyze", str(tmp_path)))
    assert "'x' is not a number" in one_error_line(invoke("analyze", str(tiny_run), "--experimental", "0.3,x"))
    assert "[0, 1]" in one_error_line(invoke("analyze", str(tiny_run), "--experimental", "0.3,1.5"))
    assert "no frame at t = 9 h" in one_error_line(invoke("analyze", str(tiny_run), "--times", "9"))
    assert "positive distance" in one_error_line(invoke("analyze", str(tiny_run), "--threshold-um", "-1"))
    assert "not a morphofold output folder" in one_error_line(invoke("plot", str(tmp_path)))
    (tmp_path / "sweep.json").write_text("{")
    assert "sweep.json: not valid JSON" in one_error_line(invoke("plot", str(tmp_path)))


def test_help_lists_analyze_and_plot():
    out = invoke("--help").stdout
    assert "analyze" in out and "plot" in out
    assert "--experimental" in invoke("analyze", "--help").stdout
