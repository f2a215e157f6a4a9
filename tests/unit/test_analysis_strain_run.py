"""Strain maps (Green-Lagrange elastic strain, Fig. S6B), run-folder analysis, folds.csv and
summary.json, kymographs; on synthetic output folders and on a real tiny run."""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from folded_sheet import H, fold_centres_x, folded_sheet, write_fake_run  # noqa: E402
from slab import slab_mesh  # noqa: E402

from morphofold.analysis import (  # noqa: E402
    analyze_run,
    element_elastic_strain,
    kymograph,
    open_run,
    strain_maps,
    strain_maps_from_cell_data,
    write_analysis,
)
from morphofold.analysis.run import analyze_time  # noqa: E402
from morphofold.io.atomic import OutputDirError  # noqa: E402


def test_strain_of_a_uniformly_stretched_slab_is_the_applied_green_strain():
    mesh = slab_mesh(4, 3, 2, lx=8.0, ly=6.0, lz=3.0, jitter=0.2)
    lx, ly, lz = 1.3, 0.9, 1.1
    pos = mesh.positions_um * [lx, ly, lz] + [2.0, -1.0, 0.5]
    maps = strain_maps(element_elastic_strain(mesh.positions_um, pos, mesh.elements))
    np.testing.assert_allclose(maps.dv, (lx**2 - 1) / 2, rtol=1e-12)  # 0.345, not 0.3 or ln 1.3
    np.testing.assert_allclose(maps.ap, (ly**2 - 1) / 2, rtol=1e-12)
    # with growth F_g = diag(1.2, 1.5, 1): the elastic part is what is left, F F_g^-1
    fg = np.broadcast_to(np.diag([1.2, 1.5, 1.0]), (mesh.num_elements, 3, 3))
    grown = mesh.positions_um * [1.2 * lx, 1.5 * ly, lz]
    maps = strain_maps(element_elastic_strain(mesh.positions_um, grown, mesh.elements, fg))
    np.testing.assert_allclose(maps.dv, (lx**2 - 1) / 2, rtol=1e-12)
    np.testing.assert_allclose(maps.ap, (ly**2 - 1) / 2, rtol=1e-12)
    # a rotation about z after the stretch changes nothing (material directions)
    c, s = np.cos(0.7), np.sin(0.7)
    rot = pos @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]).T
    maps_rot = strain_maps(element_elastic_strain(mesh.positions_um, rot, mesh.elements))
    np.testing.assert_allclose(maps_rot.dv, (lx**2 - 1) / 2, rtol=1e-12)


def test_strain_agrees_with_the_elastic_model_field_written_to_frames():
    from morphofold.bespoke.elasticity import ElasticModel

    mesh = slab_mesh(3, 2, 2, lx=6.0, ly=4.0, lz=2.0, jitter=0.25)
    rng = np.random.default_rng(1)
    pos = mesh.positions_um * [1.1, 0.95, 1.05] + 0.05 * rng.standard_normal(mesh.positions_um.shape)
    fg = np.broadcast_to(np.diag([1.05, 1.02, 1.0]), (mesh.num_elements, 3, 3)).copy()
    model = ElasticModel(mesh.positions_um, mesh.elements, np.full(mesh.num_elements, 10.0),
                         np.full(mesh.num_elements, 20.0))
    frame_field = model.fields(pos, fg).elastic_strain  # what frames store as 'elastic_strain'
    np.testing.assert_allclose(element_elastic_strain(mesh.positions_um, pos, mesh.elements, fg), frame_field,
                               atol=1e-12)
    maps = strain_maps_from_cell_data({"elastic_strain": frame_field.reshape(-1, 9)})
    np.testing.assert_allclose(maps.dv, frame_field[:, 0, 0])
    np.testing.assert_allclose(maps.ap, frame_field[:, 1, 1])
    assert strain_maps_from_cell_data({}) is None


@pytest.fixture(scope="module")
def fake_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("fake") / "run"
    write_fake_run(out, 3)
    return out


def test_analyze_run_on_a_fake_run_folder(fake_run):
    exp = (0.2, 0.5, 0.8)
    res = analyze_run(fake_run, experimental_positions=exp)
    assert res.times_h == [0.0, 1.0, 2.0, 3.0]
    counts = [len(t.folds) for t in res.times]
    assert counts == [0, 1, 2, 3]  # the folds form one after the other
    # missing folds count 100 % each: frame 0 scores 300 %
    assert res.times[0].score.score_percent == pytest.approx(300.0)
    # frame 1: one fold at x = 14.5 of a tissue whose apical midline spans the current x range
    t1 = res.times[1]
    assert t1.score.missing_count == 2
    rel = t1.folds[0].relative_position
    assert t1.score.score_percent == pytest.approx(200.0 + 100 * abs(rel - 0.2))
    final = res.to_dict()["final"]
    json.dumps(res.to_dict(), allow_nan=False)  # JSON-serialisable
    assert final["time_h"] == 3.0 and final["fold_count"] == 3
    np.testing.assert_allclose(final["fold_relative_positions"], fold_centres_x(3) / 67.0, atol=H / 2 / 67.0)
    expected = 100 * sum(abs(r - e) for r, e in zip(final["fold_relative_positions"], exp))
    assert final["score_percent"] == pytest.approx(expected)
    # a selection of times takes the nearest frames; outside the frames: an error
    assert analyze_run(fake_run, times_h=[0.9, 3.2]).times_h == [1.0, 3.0]
    with pytest.raises(ValueError, match="no frame at t = 9 h"):
        analyze_run(fake_run, times_h=[9.0])
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        analyze_run(fake_run, experimental_positions=[0.5, 2.0])
    assert analyze_run(fake_run).final.score is None


def test_write_analysis_folds_csv_and_summary(fake_run):
    res = analyze_run(fake_run, experimental_positions=(0.2, 0.5, 0.8), times_h=[2, 3])
    csv_path, summary_path = write_analysis(res)
    rows = list(csv.DictReader(open(csv_path)))
    assert [r["time_h"] for r in rows] == ["2", "2", "3", "3", "3"]
    assert list(rows[0]) == ["time_h", "fold_id", "x_um", "relative_position", "depth_um", "track_id", "detection",
                             "experimental_fold", "deviation_percent"]
    # tracked over the two analysed frames (2 and 3 h): folds 0, 1 from the first, 2 born at 3 h
    assert [(r["track_id"], r["detection"]) for r in rows] == [("0", "detected"), ("1", "detected"),
                                                              ("0", "detected"), ("1", "detected"), ("2", "detected")]
    last = [r for r in rows if r["time_h"] == "3"]
    np.testing.assert_allclose([float(r["x_um"]) for r in last], fold_centres_x(3), atol=H / 2)
    doc = json.loads(summary_path.read_text())
    assert doc["format"] == "morphofold-run-summary"  # the rest is kept
    assert doc["analysis"]["final"]["fold_count"] == 3
    assert doc["analysis"]["times_h"] == [2.0, 3.0]


def test_kymograph_follows_the_fold_nodes(fake_run):
    run = open_run(fake_run)
    final = analyze_time(run, len(run.frames) - 1, threshold_um=3.0, experimental=None)
    kymo = kymograph(run, final)
    assert kymo.fold_ids == [0, 1, 2] and kymo.times_h.tolist() == [0.0, 1.0, 2.0, 3.0]
    for fid, nodes, x in zip(kymo.fold_ids, kymo.nodes, kymo.x_um):
        assert x.shape == (4, nodes.size)
        for k in range(4):
            np.testing.assert_array_equal(x[k], run.read(k)[0][nodes, 0])
        # at the reference time the nodes are in the fold, around its centre
        assert abs(np.median(x[-1]) - fold_centres_x(3)[fid]) < 0.5
    # before fold 2 forms, its nodes lie flat further out (the sheet shortens as folds form)
    assert kymo.x_um[2][0].min() > kymo.x_um[2][-1].max()


def test_open_run_rebuilds_the_mesh_tags(fake_run, tmp_path):
    run = open_run(fake_run)
    mesh, _ = folded_sheet(3)
    np.testing.assert_allclose(run.mesh.positions_um, mesh.positions_um, atol=1e-12)
    np.testing.assert_array_equal(run.mesh.node_surface, mesh.node_surface)
    np.testing.assert_array_equal(run.mesh.node_on_symmetry_line, mesh.node_on_symmetry_line)
    assert run.mesh.layer_names == ("columnar",) and run.name == "folded sheet"
    with pytest.raises(OutputDirError, match="no such output folder"):
        open_run(tmp_path / "missing")
    with pytest.raises(OutputDirError, match="not a morphofold output folder"):
        open_run(tmp_path)


def test_whole_domain_fake_run(tmp_path):
    write_fake_run(tmp_path / "whole", 3, half=False)
    res = analyze_run(tmp_path / "whole")
    assert [len(t.folds) for t in res.times] == [0, 1, 2, 3]
    np.testing.assert_allclose([f.x_um for f in res.final.folds], fold_centres_x(3), atol=H / 2)
