"""Fold detection (section 3.1), midline positions and the fold-position score (section 3.2)
on synthetic folded sheets with known folds (tests/folded_sheet.py)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from folded_sheet import FOLD_DEPTH, RC, H, R, T, fold_centres_x, folded_sheet  # noqa: E402

from morphofold.analysis import (  # noqa: E402
    detect_folds,
    element_columns,
    fold_position_score,
    midline_folds,
    parse_positions,
)


@pytest.mark.parametrize("half", [True, False], ids=["half", "whole"])
@pytest.mark.parametrize("n_folds", [0, 1, 3])
def test_detection_finds_exactly_the_known_folds(n_folds, half):
    mesh, pos = folded_sheet(n_folds, half=half)
    det = detect_folds(mesh, pos, threshold_um=3.0)
    assert det.num_folds == n_folds
    folds = midline_folds(mesh, pos, det)
    assert len(folds) == n_folds
    x = np.array([f.x_um for f in folds])
    np.testing.assert_allclose(x, fold_centres_x(n_folds), atol=H / 2)  # within half an element
    # depth of each fold: RC + WALL + R below the flat apical surface (the apical nodes of the
    # bottom lie on the half circle, so the discrete depth is exact up to that circle's chord sag)
    np.testing.assert_allclose([f.depth_um for f in folds], FOLD_DEPTH, atol=0.02)
    # relative DV position: (x - x_min) / (x_max - x_min) of the apical midline line
    apical = pos[mesh.node_surface == 1]
    x0, x1 = apical[:, 0].min(), apical[:, 0].max()
    np.testing.assert_allclose([f.relative_position for f in folds], (x - x0) / (x1 - x0), rtol=1e-12)


def test_fold_regions_span_the_fold_and_the_whole_thickness():
    mesh, pos = folded_sheet(1)
    det = detect_folds(mesh, pos)
    fold = det.element_fold >= 0
    # through the thickness: every column is wholly in or wholly out
    col = element_columns(mesh.elements)
    assert col.max() + 1 == mesh.num_elements // 2  # two rows
    for c in np.unique(col[fold]):
        assert np.all(fold[col == c])
    # the region covers the bottom half circle and the facing walls, not the flat parts: the
    # apical centroids of marked elements lie within the fold's x range (the walls and the
    # start of the bends at its top), and reach down to the bottom
    centres = pos[mesh.elements[fold & mesh.element_has_exposed_apical_face][:, 3:]].mean(axis=1)
    cx = fold_centres_x(1)[0]
    assert np.all(np.abs(centres[:, 0] - cx) <= R + RC)
    walls = np.abs(np.abs(centres[:, 0] - cx) - (R - T / 2)) < 1e-6  # on the vertical apical walls
    assert walls.sum() > 0 and np.ptp(centres[walls, 2]) > 5.0
    assert centres[:, 2].min() == pytest.approx(pos[mesh.node_surface == 1, 2].min(), abs=0.1)
    assert np.all(np.einsum("kd,kd->k", *_pair_normals(mesh, pos, det.pairs)) < 0)


def _pair_normals(mesh, pos, pairs):
    from morphofold.analysis import face_normals

    tris = mesh.elements[pairs.ravel(), 3:]
    _, n = face_normals(pos, tris, "apical")
    n = n.reshape(-1, 2, 3)
    return n[:, 0], n[:, 1]


def test_threshold_decides_whether_walls_count_and_basal_folds_are_separate():
    mesh, pos = folded_sheet(3)
    # the apical walls face each other 2 (R - T/2) = 2 µm apart and the apical bottom is a half
    # circle of radius 1 µm: faces there more than 90 degrees apart (normals opposed) are at
    # least 2 sin(45 deg) = 1.41 µm apart, so a 1 µm threshold sees no fold
    assert 2 * (R - T / 2) * np.sin(np.pi / 4) > 1.0
    assert detect_folds(mesh, pos, threshold_um=1.0).num_folds == 0
    assert detect_folds(mesh, pos, threshold_um=6.0).num_folds == 3
    # the basal side of an apical fold is a ridge: nothing to detect there
    assert detect_folds(mesh, pos, surfaces=("basal",)).num_folds == 0
    # the sheet bent the other way: folds of the basal surface, none of the apical one
    mesh, pos = folded_sheet(3, apical_inside=False)
    assert detect_folds(mesh, pos).num_folds == 0
    assert detect_folds(mesh, pos, surfaces=("basal",)).num_folds == 3
    with pytest.raises(ValueError, match="threshold"):
        detect_folds(mesh, pos, threshold_um=0.0)


def test_facing_condition_rejects_the_two_flanks_of_a_tight_ridge():
    # A ridge of the apical surface: the flanks' normals are opposed (dot < 0) but point away
    # from each other. The sheet bent the other way has exactly that on its apical side.
    mesh, pos = folded_sheet(1, apical_inside=False)
    from scipy.spatial import cKDTree

    from morphofold.analysis import exposed_faces, face_normals
    from morphofold.analysis.folds import _facing_pairs

    _, tris = exposed_faces(mesh, "apical")
    c, n = face_normals(pos, tris, "apical")
    pairs = cKDTree(c).query_pairs(6.0, output_type="ndarray")
    opposed = np.einsum("kd,kd->k", n[pairs[:, 0]], n[pairs[:, 1]]) < 0
    assert opposed.sum() > 0  # dot < 0 alone would mark the ridge
    assert _facing_pairs(c, n, 6.0).shape == (0, 2)


def test_score_hand_computed():
    exp = (0.25, 0.5, 0.75)
    # perfect
    assert fold_position_score([0.25, 0.5, 0.75], exp).score_percent == pytest.approx(0.0)
    # each off by a little: 100 * (0.02 + 0.03 + 0.05) = 10 %
    s = fold_position_score([0.27, 0.47, 0.80], exp)
    assert s.score_percent == pytest.approx(10.0)
    assert s.matched == (0, 1, 2) and s.extra == ()
    # one missing fold: the two found ones match the nearest experimental ones, 100 % for the third
    s = fold_position_score([0.26, 0.74], exp)
    assert s.score_percent == pytest.approx(1.0 + 100.0 + 1.0)
    assert s.matched == (0, -1, 1) and s.missing_count == 1
    np.testing.assert_allclose(s.deviations_percent, [1.0, 100.0, 1.0])
    # none found: 300 %
    assert fold_position_score([], exp).score_percent == pytest.approx(300.0)
    # an extra fold is reported, not penalised: the best three are matched
    s = fold_position_score([0.1, 0.24, 0.52, 0.75], exp)
    assert s.score_percent == pytest.approx(1.0 + 2.0 + 0.0)
    assert s.extra == (0,) and s.matched == (1, 2, 3)
    # the matching minimises the sum, not greedy nearest: 0.4 would go to 0.5 greedily
    s = fold_position_score([0.4, 0.6], (0.3, 0.5))
    assert s.score_percent == pytest.approx(20.0) and s.matched == (0, 1)
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        fold_position_score([0.5], (0.2, 1.2))
    with pytest.raises(ValueError, match="at least one"):
        fold_position_score([0.5], ())


def test_score_of_the_detected_folds_of_the_sheet():
    mesh, pos = folded_sheet(3)
    folds = midline_folds(mesh, pos, detect_folds(mesh, pos))
    rel = [f.relative_position for f in folds]
    exp = (0.2, 0.5, 0.8)
    expected = 100 * sum(abs(r - e) for r, e in zip(rel, exp))
    assert fold_position_score(rel, exp).score_percent == pytest.approx(expected)
    # the sheet's folds at 14.5, 33.5, 52.5 of 67 µm: 0.216, 0.5, 0.784 within half an element
    np.testing.assert_allclose(rel, fold_centres_x(3) / 67.0, atol=H / 2 / 67.0)


def test_parse_positions():
    assert parse_positions("0.3, 0.5,0.7") == (0.3, 0.5, 0.7)
    for bad in ("", "0.3,,0.5", "0.3,x"):
        with pytest.raises(ValueError):
            parse_positions(bad)


@pytest.mark.parametrize("threshold", [3.0, 6.0])
def test_nearest_partner_boxes_mark_the_same_regions_as_every_pair_box(threshold):
    mesh, pos = folded_sheet(3, half=False)
    fast = detect_folds(mesh, pos, threshold_um=threshold)
    full = detect_folds(mesh, pos, threshold_um=threshold, exhaustive_boxes=True)
    np.testing.assert_array_equal(fast.element_fold, full.element_fold)
    assert fast.pairs.shape == full.pairs.shape  # every facing pair is still reported
