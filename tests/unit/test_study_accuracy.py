"""``morphofold study accuracy``: a tiny ladder of the bilayer (seconds), the outputs it writes,
and the Richardson estimate on a known sequence."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from morphofold.cli.main import app
from morphofold.study.accuracy import CSV_COLUMNS, fitted_order, richardson_limit, solved_order

ROOT = Path(__file__).resolve().parents[2]

TINY_LADDER = f"""
scene = "{ROOT / 'demos' / 'accuracy_study.toml'}"
quantity = "bilayer_curvature"

[[knob]]
name = "mesh side"
key = "mesh.target_side_um"
values = [2.0, 1.41, 1.0]
expected_order = 2

[[knob]]
name = "Newton tolerance"
key = "solver.update_tolerance_um"
values = [1e-3, 1e-10]
"""


def test_richardson_recovers_limit_and_order_of_a_known_sequence():
    h = np.array([0.4, 0.2, 0.1])
    limit, p = richardson_limit(h, 3.0 + 0.7 * h**2, expected_order=1.5)
    assert limit == pytest.approx(3.0, rel=1e-10) and p == pytest.approx(2.0, rel=1e-6)
    h = np.array([0.5, 0.3, 0.2])  # unequal ratios
    limit, p = richardson_limit(h, 1.0 - 0.2 * h**1.5, expected_order=2.0)
    assert limit == pytest.approx(1.0, rel=1e-8) and p == pytest.approx(1.5, rel=1e-6)
    limit, p = richardson_limit(h[:2], (1.0 + h**2)[:2], expected_order=2.0)  # two runs: the given order
    assert limit == pytest.approx(1.0) and p == 2.0
    assert fitted_order(h, 0.3 * h**2) == pytest.approx(2.0)


def test_an_implausible_solved_order_gives_way_to_the_expected_one():
    # the wing-disc fold depth on gmsh meshes of side 4, 2.83, 2 µm: 6.79496, 7.39271, 7.47297 µm
    # solve to order 5.81, where linear prisms converge at order 2
    h, q = np.array([4.0, 2.83, 2.0]), np.array([6.79496, 7.39271, 7.47297])
    assert solved_order(h, q) == pytest.approx(5.81, abs=0.01)
    limit, p = richardson_limit(h, q, expected_order=2.0)
    assert p == 2.0 and limit == pytest.approx(7.47297 + (7.47297 - 7.39271) * 4.0 / (2.83**2 - 4.0), rel=1e-12)
    # within a factor 2 of the expected order the solved one is kept (true order 3, expected 2)
    h = np.array([0.4, 0.2, 0.1])
    assert richardson_limit(h, 1.0 + h**3, expected_order=2.0) == pytest.approx((1.0, 3.0), rel=1e-6)
    assert math.isnan(solved_order(h, np.array([1.0, 2.0, 1.5])))  # not monotone


def test_tiny_bilayer_ladder_writes_csv_plot_and_converges_at_second_order(tmp_path):
    ladder = tmp_path / "tiny.toml"
    ladder.write_text(TINY_LADDER, encoding="utf-8")
    out = tmp_path / "study"
    result = CliRunner().invoke(app, ["study", "accuracy", str(ROOT / "demos" / "accuracy_study.toml"),
                                      "--ladder", str(ladder), "--out", str(out), "--quick"])
    assert result.exit_code == 0, result.output
    with (out / "study.csv").open(encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    assert tuple(rows[0])[: len(CSV_COLUMNS)] == CSV_COLUMNS and "q_curvature_per_um" in rows[0]
    assert len(rows) == 5 and all(r["status"] == "ok" for r in rows)
    assert all(r["reference_kind"] == "analytic" for r in rows)
    assert sum(int(r["is_base"]) for r in rows) == 2  # side 1.0 and tolerance 1e-10 are the base run
    mesh = [r for r in rows if r["knob"] == "mesh side"]
    h = np.array([float(r["size"]) for r in mesh])
    err = np.array([float(r["error"]) for r in mesh])
    assert np.all(np.diff(err) < 0)  # errors fall with refinement (measured 15.2 %, 9.3 %, 4.4 %)
    # shear locking of linear prisms: second order in the side length; on these unstructured
    # gmsh meshes the fitted order of the three coarsest is 1.79 (1.89 down to 0.5 µm; 1.76 and
    # 1.98 on Triangle's meshes before issue 12)
    assert 1.5 < fitted_order(h, err) < 2.3
    assert err[-1] == pytest.approx(0.0440, abs=0.003)  # 0.0449 on Triangle's 1 µm mesh
    for r in rows:
        assert float(r["wall_s"]) > 0 and int(r["newton_iterations"]) > 0 and float(r["peak_rss_mib"]) > 0
    assert (out / "pareto.png").stat().st_size > 10_000
    text = (out / "study.md").read_text(encoding="utf-8")
    assert "observed order" in text and "| mesh side |" in text and "exploration" in text


def test_a_bad_ladder_is_one_line_and_exit_code_2(tmp_path):
    ladder = tmp_path / "bad.toml"
    ladder.write_text('quantity = "bilayer_curvature"\n[[knob]]\nname = "x"\nkey = "mesh.target_side_um"\nvalues = [0]\n',
                      encoding="utf-8")
    result = CliRunner().invoke(app, ["study", "accuracy", str(ROOT / "demos" / "accuracy_study.toml"),
                                      "--ladder", str(ladder), "--out", str(tmp_path / "o")])
    assert result.exit_code == 2
    assert "knob[0].values: positive numbers" in result.output and len(result.output.strip().splitlines()) == 1
