"""``morphofold compare-tissuefolding``: per-step errors after rigid alignment, exit codes, plot."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from typer.testing import CliRunner

from morphofold.analysis.tissuefolding_compare import compare_run_with_reference, kabsch_align
from morphofold.cli.main import app
from morphofold.io.series import InputNumbering, SeriesWriter

runner = CliRunner()

# two prisms (6 + 2 nodes), TissueFolding-like positions over three steps
NODES = np.array([[0, 0, 0], [10, 0, 0], [5, 8, 0], [0, 0, 10], [10, 0, 10], [5, 8, 10], [12, 8, 0], [12, 8, 10]], float)
ELEMENTS = np.array([[0, 1, 2, 3, 4, 5], [1, 6, 2, 4, 7, 5]])
TIMES = [0.0, 1800.0, 3600.0]


def tf_positions(k: int) -> np.ndarray:
    return NODES * np.array([1.0 + 0.05 * k, 1.0 + 0.02 * k, 1.0 + 0.01 * k])


def write_reference(folder: Path) -> Path:
    folder.mkdir()
    lines = ["step,time_s,node_id,x,y,z"]
    for k, t in enumerate(TIMES):
        for i, (x, y, z) in enumerate(tf_positions(k)):
            lines.append(f"{k},{t:g},{i},{x!r},{y!r},{z!r}")
    (folder / "positions.csv").write_text("\n".join(lines) + "\n")
    return folder


def write_run(folder: Path, *, perturb_um: float = 0.0) -> Path:
    """A run folder whose frames hold TF's positions turned rigidly, with nodes renumbered (the
    input_node_id map undoes it), and one node moved by perturb_um in the last frame."""
    folder.mkdir()
    order = np.array([3, 0, 7, 1, 5, 2, 6, 4])  # written node k is input node order[k]
    inverse = np.argsort(order)
    turn = Rotation.from_euler("xyz", [10, -20, 35], degrees=True)
    with SeriesWriter(folder, resume=False) as series:
        for k, t in enumerate(TIMES):
            x = turn.apply(tf_positions(k)) + np.array([3.0, -1.0, 2.0])
            if k == len(TIMES) - 1:
                x[5] += perturb_um * np.array([0.0, 0.0, 1.0])
            series.write_frame(t, x[order], inverse[ELEMENTS], input_numbering=InputNumbering(order, np.arange(2)))
    return folder


def test_kabsch_alignment_undoes_a_rigid_motion():
    turn = Rotation.from_euler("zyx", [50, 10, -30], degrees=True)
    moved = turn.apply(NODES) + 7.0
    np.testing.assert_allclose(kabsch_align(moved, NODES), NODES, atol=1e-12)


def test_identical_shapes_pass(tmp_path):
    ref = write_reference(tmp_path / "tf")
    run = write_run(tmp_path / "run")
    cmp = compare_run_with_reference(run, ref)
    assert [r.step for r in cmp.rows] == [0, 1, 2] and cmp.passed
    assert max(r.max_error_um for r in cmp.rows) < 1e-12
    # TF's own shape change: the largest node distance from the initial shape after alignment
    assert cmp.rows[0].shape_change_um == 0.0 and cmp.rows[2].shape_change_um > 0.5
    result = runner.invoke(app, ["compare-tissuefolding", str(run), str(ref), "--plot", str(tmp_path / "e.png")])
    assert result.exit_code == 0, result.output
    assert "within the tolerance" in result.stdout and "max error" in result.stdout
    assert (tmp_path / "e.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_error_above_the_tolerance_exits_1(tmp_path):
    ref = write_reference(tmp_path / "tf")
    run = write_run(tmp_path / "run", perturb_um=0.5)
    cmp = compare_run_with_reference(run, ref, fraction=0.01)
    last = cmp.rows[-1]
    # a 0.5 um move of one node, shared by the alignment: the max error is a bit below 0.5 um
    assert 0.3 < last.max_error_um < 0.5 and not cmp.passed
    result = runner.invoke(app, ["compare-tissuefolding", str(run), str(ref)])
    assert result.exit_code == 1 and "ABOVE the tolerance" in result.stdout
    # a looser tolerance passes it
    loose = runner.invoke(app, ["compare-tissuefolding", str(run), str(ref), "--tolerance-fraction", "0.7"])
    assert loose.exit_code == 0, loose.output


@pytest.mark.parametrize("missing", ["positions.csv", "series.pvd", "frame"])
def test_missing_files_exit_2_naming_the_file(tmp_path, missing):
    ref = write_reference(tmp_path / "tf")
    run = write_run(tmp_path / "run")
    if missing == "positions.csv":
        (ref / "positions.csv").unlink()
        gone = ref / "positions.csv"
    elif missing == "series.pvd":
        (run / "series.pvd").unlink()
        gone = run / "series.pvd"
    else:
        gone = run / "frames" / "frame_000001.vtu"
        gone.unlink()
    result = runner.invoke(app, ["compare-tissuefolding", str(run), str(ref)])
    assert result.exit_code == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and str(gone) in lines[0]


def test_malformed_reference_exits_2(tmp_path):
    ref = tmp_path / "tf"
    ref.mkdir()
    (ref / "positions.csv").write_text("step,time,x\n0,0,1\n")
    run = write_run(tmp_path / "run")
    result = runner.invoke(app, ["compare-tissuefolding", str(run), str(ref)])
    assert result.exit_code == 2 and "positions.csv:1: expected the header" in result.stderr


@pytest.mark.data
def test_a_real_run_of_reference_case_a(tmp_path, tf_data):
    """Import case A's modelinput, run it with the CLI and compare: a user's whole path."""
    case = tf_data / "reference" / "caseA_prism_uniform"
    toml = tmp_path / "a.toml"
    assert runner.invoke(app, ["import-tissuefolding", str(case / "modelinput"), "-o", str(toml)]).exit_code == 0
    run = runner.invoke(app, ["run", str(toml), "-o", str(tmp_path / "run"), "--quiet"])
    assert run.exit_code == 0, run.output
    result = runner.invoke(app, ["compare-tissuefolding", str(tmp_path / "run"), str(case)])
    assert result.exit_code == 0, result.output
    cmp = compare_run_with_reference(tmp_path / "run", case)
    assert [r.step for r in cmp.rows] == [0, 1, 2, 3, 4, 5]
    assert max(r.max_error_um for r in cmp.rows) < 5e-8
