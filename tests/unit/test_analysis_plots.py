"""Pictures of the fold analysis render headless (Agg) with labelled axes and one colour per
fold; the sweep score map reads a sweep folder (sweep.json + cases.csv + case-<id>/)."""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import numpy as np
import pytest
from matplotlib.colors import to_hex

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from folded_sheet import folded_sheet, write_fake_run  # noqa: E402

from morphofold.analysis import detect_folds, element_elastic_strain, strain_maps  # noqa: E402
from morphofold.io.atomic import OutputDirError  # noqa: E402
from morphofold.plot.folds import fold_colour, plot_indentation_map, plot_kymograph, plot_strain_maps  # noqa: E402
from morphofold.plot.sweep import plot_sweep, plot_sweep_dir, read_sweep  # noqa: E402


def fold_colours_drawn(ax) -> set[str]:
    """Distinct face colours of the fold artists drawn on an indentation map."""
    colours = set()
    for art in ax.collections:
        if art.get_label().startswith("fold "):
            colours |= {to_hex(c) for c in art.get_facecolors()}
    return colours


@pytest.mark.parametrize("n_folds", [0, 1, 3])
@pytest.mark.parametrize("half", [True, False], ids=["half", "whole"])
def test_indentation_map_has_one_colour_per_fold(n_folds, half, tmp_path):
    mesh, pos = folded_sheet(n_folds, half=half)
    det = detect_folds(mesh, pos)
    fig = plot_indentation_map(mesh, pos, det)
    ax = fig.axes[0]
    assert fold_colours_drawn(ax) == {fold_colour(k) for k in range(n_folds)}
    assert len(fold_colours_drawn(ax)) == n_folds
    notes = [t.get_text() for t in ax.texts]  # an empty map says why it is empty, and only then
    assert notes == ([f"no fold: no facing apical faces\nwithin {det.threshold_um:.3g} µm"] if n_folds == 0 else [])
    assert "µm" in ax.get_xlabel() and "µm" in ax.get_ylabel()
    # the half domain is drawn with its mirror image: y spans both signs
    assert ax.get_ylim()[0] < 0 < ax.get_ylim()[1]
    path = tmp_path / "map.png"
    fig.savefig(path)
    assert path.stat().st_size > 1000


def test_strain_and_kymograph_figures_are_labelled(tmp_path):
    mesh, pos = folded_sheet(1)
    maps = strain_maps(element_elastic_strain(mesh.positions_um, pos, mesh.elements))
    fig = plot_strain_maps(mesh, pos, maps)
    titles = [a.get_title() for a in fig.axes]
    assert any("DV" in t for t in titles) and any("AP" in t for t in titles)
    bar = fig.axes[-1]
    assert "strain" in bar.get_ylabel()
    # symmetric colour range around 0 covering the largest column-mean strain
    from morphofold.plot.folds import column_mean

    art = fig.axes[0].collections[0]
    lo, hi = art.get_clim()
    from morphofold.plot.folds import STRAIN_PERCENTILE

    shown = mesh.element_has_exposed_apical_face
    values = np.abs(np.concatenate([column_mean(mesh, maps.dv)[shown], column_mean(mesh, maps.ap)[shown]]))
    # half-domain picture: the mirrored copy repeats every value, which leaves the percentile as is
    assert lo == pytest.approx(-hi) and hi == pytest.approx(np.percentile(values, STRAIN_PERCENTILE))
    assert hi > 0.05
    # the column mean of a two-row column is the mean of its two elements
    col = column_mean(mesh, maps.dv)
    e = int(np.argmax(np.abs(maps.dv)))
    from morphofold.analysis import element_columns

    same = np.flatnonzero(element_columns(mesh.elements) == element_columns(mesh.elements)[e])
    assert same.size == 2 and col[e] == pytest.approx(maps.dv[same].mean())
    write_fake_run(tmp_path / "run", 2)
    from morphofold.analysis import kymograph, open_run
    from morphofold.analysis.run import analyze_time

    run = open_run(tmp_path / "run")
    kymo = kymograph(run, analyze_time(run, 2, threshold_um=3.0, experimental=None))
    fig = plot_kymograph(kymo)
    ax = fig.axes[0]
    assert ax.get_xlabel() == "time (h)" and "µm" in ax.get_ylabel()
    assert {to_hex(c.get_facecolors()[0]) for c in ax.collections} == {fold_colour(0), fold_colour(1)}


def make_sweep(folder: Path, *, runs: bool = True) -> Path:
    """A 2 x 3 sweep folder as the sweep branch writes it; cases a0..a5."""
    folder.mkdir()
    (folder / "sweep.json").write_text(json.dumps({"parameters": ["drag.apical_pa_s_per_um", "materials.0.youngs_modulus_pa"],
                                                   "base": "demos/default.toml"}))
    rows = []
    k = 0
    for e in (100.0, 400.0):
        for d in (10.0, 100.0, 1000.0):
            status = "failed" if k == 5 else "done"
            score = "" if status == "failed" else f"{20.0 * k:g}"
            rows.append({"case": f"a{k}", "status": status, "drag.apical_pa_s_per_um": d,
                         "materials.0.youngs_modulus_pa": e, "wall_s": 1.0, "steps": 4,
                         "newton_iterations_mean": 3.0, "fold_count": k % 4,
                         "fold_relative_positions": "0.2;0.5", "score_percent": score, "message": ""})
            if runs and status == "done" and k < 2:
                write_fake_run(folder / f"case-a{k}", k + 1)
            k += 1
    with open(folder / "cases.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    return folder


def test_sweep_score_map_grid_values_and_thumbnails(tmp_path):
    table = read_sweep(make_sweep(tmp_path / "sweep"))
    fig = plot_sweep(table)
    ax = fig.axes[0]
    grid = ax.images[0].get_array()
    # rows: Young's modulus 100, 400; columns: drag 10, 100, 1000; failed case masked (grey)
    np.testing.assert_allclose(grid[0].filled(np.nan), [0.0, 20.0, 40.0])
    assert grid[1, :2].tolist() == [60.0, 80.0] and bool(grid.mask[1, 2])
    assert ax.get_xlabel() == "drag.apical_pa_s_per_um" and ax.get_ylabel() == "materials.0.youngs_modulus_pa"
    assert [t.get_text() for t in ax.get_xticklabels()] == ["10", "100", "1000"]
    assert "score (%)" in fig.axes[-1].get_ylabel()  # the colour bar
    # thumbnails for the two cases with run folders, with their folds' colours (1 and 2 folds)
    thumbs = fig.axes[1:-1]
    assert len(thumbs) == 2
    assert sorted(len(fold_colours_drawn(a)) for a in thumbs) == [1, 2]


def test_sweep_bad_folders(tmp_path):
    with pytest.raises(OutputDirError, match="no sweep.json"):
        read_sweep(tmp_path)
    (tmp_path / "sweep.json").write_text('{"parameters": []}')
    with pytest.raises(OutputDirError, match="'parameters'"):
        read_sweep(tmp_path)
    (tmp_path / "sweep.json").write_text('{"parameters": ["a.b"]}')
    with pytest.raises(OutputDirError, match="without cases.csv"):
        read_sweep(tmp_path)
    (tmp_path / "cases.csv").write_text("case,status\nx,done\n")
    with pytest.raises(OutputDirError, match="column 'a.b' missing"):
        read_sweep(tmp_path)


def test_sweep_dir_writes_the_png(tmp_path):
    files = plot_sweep_dir(make_sweep(tmp_path / "sweep", runs=False))
    assert [f.name for f in files] == ["score_map.png"] and files[0].stat().st_size > 1000
