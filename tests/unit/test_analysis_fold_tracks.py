"""Fold tracking in time (morphofold.analysis.fold_tracks): births, merges, hysteresis over a
one-frame drop-out, stable ids of folds that stay apart, and the kymograph's one line per
track; on folded sheets through the real detector (tests/folded_sheet.py) and on hand-made
midline observations."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from matplotlib.colors import to_hex

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from folded_sheet import H, R, T, fold_centres_x, folded_sheet  # noqa: E402

from morphofold.analysis import detect_folds, midline_folds  # noqa: E402
from morphofold.analysis.fold_tracks import (  # noqa: E402
    KEPT,
    FoldObservation,
    FoldTracker,
    TrackingParameters,
    line_observations,
    midline_observations,
    midline_troughs,
)
from morphofold.plot.fold_tracks import plot_track_kymograph  # noqa: E402
from morphofold.plot.folds import fold_colour  # noqa: E402

# a fold with a bottom radius of 4 µm: its apical walls face each other 2 (4 - T/2) = 5 µm
# apart and the faces of its half-circle bottom with opposed normals are at least
# 2 (4 - T/2) sin 45° = 3.54 µm apart: no fold at 3 µm, one at the 4.5 µm keep distance
WIDE_R = 4.0


def track_sheets(sheets, times_h, **params):
    """Track a sequence of (mesh, positions) through detect_folds at 3 µm."""
    tracker = FoldTracker(TrackingParameters(3.0, **params))
    for (mesh, pos), t in zip(sheets, times_h):
        tracker.add_detection(t, mesh, pos, detect_folds(mesh, pos, threshold_um=3.0))
    return tracker.finish()


def test_the_wide_fold_is_between_the_detection_and_the_keep_distance():
    assert 2 * (R - T / 2) * np.sin(np.pi / 4) < 3.0 < 2 * (WIDE_R - T / 2) * np.sin(np.pi / 4) < 4.5
    mesh, pos = folded_sheet(3, radii_um=[R, WIDE_R, R])
    assert detect_folds(mesh, pos, threshold_um=3.0).num_folds == 2
    assert detect_folds(mesh, pos, threshold_um=4.5).num_folds == 3


def test_folds_that_appear_one_after_the_other_are_born_at_their_frames_with_stable_ids():
    # frame k (t = k h) has the first k folds formed, then two more frames with all three
    sheets = [folded_sheet(3, formed=min(k, 3)) for k in range(6)]
    tracks = track_sheets(sheets, [float(k) for k in range(6)])
    doc = tracks.to_dict()
    assert doc["trough_counts"] == [0, 1, 2, 3, 3, 3] == doc["tracked_counts"]
    assert [(t["id"], t["birth_h"], t["end_h"], t["merged_into"]) for t in doc["tracks"]] == [
        (0, 1.0, 5.0, None), (1, 2.0, 5.0, None), (2, 3.0, 5.0, None)]
    # the ids follow the folds: track k is fold k (by x) at every frame it lives in
    for tr in tracks.tracks:
        assert [o.fold_id for o in tr.observations] == [tr.track_id] * len(tr.frames)
        assert tr.bridged == [] and all(o.kind == "detected" for o in tr.observations)
    final = [o.x_um for _, o in tracks.observations_at(5)]
    np.testing.assert_allclose(final, fold_centres_x(3), atol=H / 2)
    # the kymograph: one line per track, from its birth to the end, through its deepest point
    ax = plot_track_kymograph(tracks).axes[0]
    lines = [ln for ln in ax.lines if ln.get_label().startswith("track ")]
    assert [ln.get_label() for ln in lines] == ["track 0: 1-5 h", "track 1: 2-5 h", "track 2: 3-5 h"]
    assert [list(ln.get_xdata()) for ln in lines] == [[1, 2, 3, 4, 5], [2, 3, 4, 5], [3, 4, 5]]
    np.testing.assert_allclose([ln.get_ydata()[-1] for ln in lines], fold_centres_x(3), atol=H / 2)
    assert [t.get_text() for t in ax.texts] == ["0", "1", "2"]


@pytest.mark.parametrize("half", [True, False], ids=["half", "whole"])
def test_a_fold_under_the_detection_distance_for_one_frame_is_kept_by_hysteresis(half):
    radii = [[R, R, R]] * 2 + [[R, WIDE_R, R]] + [[R, R, R]] * 2
    sheets = [folded_sheet(3, radii_um=r, half=half) for r in radii]
    times = [60.0, 62.0, 64.0, 66.0, 68.0]
    tracks = track_sheets(sheets, times)
    doc = tracks.to_dict()
    assert doc["trough_counts"] == [3, 3, 2, 3, 3]
    assert doc["tracked_counts"] == [3, 3, 3, 3, 3]
    assert [t["id"] for t in doc["tracks"]] == [0, 1, 2]
    middle = doc["tracks"][1]
    assert (middle["birth_h"], middle["end_h"], middle["kept_h"], middle["bridged_h"]) == (60.0, 68.0, [64.0], [])
    kept = tracks.tracks[1].observations[2]
    assert kept.kind == KEPT and abs(kept.x_um - fold_centres_x(3)[1]) < WIDE_R - R + H
    # without the hysteresis band, the gap of one frame is bridged instead ...
    doc = track_sheets(sheets, times, keep_threshold_um=3.0).to_dict()
    assert doc["tracked_counts"] == [3, 3, 3, 3, 3]
    assert (doc["tracks"][1]["kept_h"], doc["tracks"][1]["bridged_h"]) == ([], [64.0])
    # ... and with neither, the fold dies at 62 h and a new one is born at 66 h
    doc = track_sheets(sheets, times, keep_threshold_um=3.0, max_gap_frames=0).to_dict()
    assert doc["tracked_counts"] == [3, 3, 2, 3, 3]
    assert [(t["id"], t["birth_h"], t["end_h"]) for t in doc["tracks"]] == [
        (0, 60.0, 68.0), (1, 60.0, 62.0), (2, 60.0, 68.0), (3, 66.0, 68.0)]


def test_the_keep_observations_leave_out_folds_already_detected():
    mesh, pos = folded_sheet(3, radii_um=[R, WIDE_R, R])
    strong = midline_observations(mesh, pos, detect_folds(mesh, pos, threshold_um=3.0))
    wide = detect_folds(mesh, pos, threshold_um=4.5)
    held = np.concatenate([o.points for o in strong])
    kept = midline_observations(mesh, pos, wide, kind=KEPT, exclude_points=held)
    assert len(strong) == 2 and len(kept) == 1
    assert abs(kept[0].x_um - fold_centres_x(3)[1]) < WIDE_R - R + H


def test_troughs_are_cut_at_ridges_higher_than_ridge_um():
    # two troughs 10 µm deep: the crest (index 2) ends the left one
    np.testing.assert_array_equal(midline_troughs([10, 0, 10, 0, 10], 2.0), [0, 0, 0, 1, 1])
    # a ridge 1.5 µm above the higher bottom is two troughs at 1 µm, one at 2 µm
    z = [10, 0, 2.0, 0.5, 10]
    np.testing.assert_array_equal(midline_troughs(z, 1.0), [0, 0, 0, 1, 1])
    np.testing.assert_array_equal(midline_troughs(z, 2.0), [0] * 5)
    # a wiggle on a wall (0.5 µm) is no trough; the lowest ridge is joined first, so the real
    # trough beyond the 10 µm ridge stays apart
    np.testing.assert_array_equal(midline_troughs([12, 8, 8.5, 5, 0, 5, 10, 1, 10], 2.0),
                                  [0, 0, 0, 0, 0, 0, 0, 1, 1])
    assert midline_troughs([], 2.0).size == 0


def joined(detection, a: int, b: int):
    """The detection with region b relabelled a: two folds joined into one region off the midline."""
    from dataclasses import replace

    fold = detection.element_fold.copy()
    fold[fold == b] = a
    return replace(detection, element_fold=fold, num_folds=detection.num_folds - 1)


def test_two_folds_in_one_region_stay_two_tracks():
    mesh, pos = folded_sheet(3)
    det = detect_folds(mesh, pos, threshold_um=3.0)
    one = joined(det, 0, 1)
    assert len(midline_folds(mesh, pos, one)) == 2  # the score counts regions: 2 at the midline
    observed = midline_observations(mesh, pos, one)
    assert [o.fold_id for o in observed] == [0, 0, 2]  # ... the midline has three troughs
    np.testing.assert_allclose([o.x_um for o in observed], fold_centres_x(3), atol=H / 2)
    assert sorted(o.regions for o in observed[:2]) == [(), (0,)] and observed[2].regions == (2,)
    tracker = FoldTracker(TrackingParameters(3.0))
    for t, d in enumerate([det, det, one, det]):
        tracker.add_detection(float(t), mesh, pos, d)
    tracks = tracker.finish()
    doc = tracks.to_dict()
    assert doc["tracked_counts"] == [3, 3, 3, 3] and len(doc["tracks"]) == 3
    assert all(t["merged_into"] is None and t["bridged_h"] == [] and t["kept_h"] == [] for t in doc["tracks"])
    # region 0 of the joined frame belongs to the track of its deepest trough, one of 0 and 1
    assert tracks.track_id_of(2, 0) in (0, 1) and tracks.track_id_of(2, 2) == 2


def w_profile(ridge_um: float):
    """A synthetic apical midline (x 0..100 µm, 201 points, flat at z = 0): a W of two
    parabolic troughs 10 µm deep at x = 40 and 60 µm, the ridge between them cut flat at
    ``ridge_um`` above their bottoms; points deeper than 2 µm are fold points, of region 0 left
    of x = 50 and of region 1 right of it."""
    from morphofold.analysis.folds import MidlineApical

    x = np.linspace(0.0, 100.0, 201)
    z = np.minimum(np.minimum(-10.0 + 0.1 * (x - 40.0) ** 2, -10.0 + 0.1 * (x - 60.0) ** 2), 0.0)
    z = np.where((x > 40.0) & (x < 60.0), np.minimum(z, -10.0 + ridge_um), z)
    fold = np.where(z < -2.0, np.where(x < 50.0, 0, 1), -1)
    return MidlineApical(x, z, fold)


def test_two_troughs_whose_ridge_sinks_merge_into_the_survivor():
    # the ridge of a W sinks from 8 to 0.5 µm above the bottoms: two troughs while it rises at
    # least ridge_um = 2 µm, then one, whose deepest point (the first of the two equal bottoms)
    # is the left fold's: the left track survives, the right one merges into it
    tracker = FoldTracker(TrackingParameters(3.0, ridge_um=2.0))
    counts = []
    for k, ridge in enumerate([8.0, 5.0, 2.5, 1.5, 0.5]):
        observed = line_observations(w_profile(ridge), ridge_um=2.0)
        counts.append(len(observed))
        tracker.add_frame(float(k), observed)
    assert counts == [2, 2, 2, 1, 1]
    doc = tracker.finish().to_dict()
    assert [(t["id"], t["birth_h"], t["end_h"], t["merged_into"], t["merged_h"]) for t in doc["tracks"]] == [
        (0, 0.0, 4.0, None, None), (1, 0.0, 2.0, 0, 3.0)]
    assert doc["tracked_counts"] == [2, 2, 2, 1, 1]
    np.testing.assert_allclose(doc["tracks"][1]["mean_relative_position"], 0.6)
    # the merged trough holds both regions' deepest points
    assert line_observations(w_profile(0.5), ridge_um=2.0)[0].regions == (0, 1)


def obs(r: float, first: int, last: int) -> FoldObservation:
    """A midline fold at relative position r holding midline points first..last (x = 100 r µm)."""
    points = np.arange(first, last + 1)
    return FoldObservation(0, r, 100.0 * r, 5.0, points, points.astype(float))


@pytest.mark.parametrize("meeting_r, survivor", [(0.33, 0), (0.38, 1)])
def test_folds_that_merge_end_in_the_survivor(meeting_r, survivor):
    # A at 0.30 and B at 0.40 join into one region holding the points of both; C at 0.7 stays
    tracker = FoldTracker(TrackingParameters(3.0))
    tracker.add_frame(60.0, [obs(0.30, 10, 19), obs(0.40, 25, 34), obs(0.70, 60, 69)])
    tracker.add_frame(62.0, [obs(0.31, 10, 19), obs(0.39, 25, 34), obs(0.70, 60, 69)])
    tracker.add_frame(64.0, [obs(meeting_r, 12, 32), obs(0.71, 60, 69)])
    tracker.add_frame(66.0, [obs(meeting_r, 12, 32), obs(0.71, 60, 69)])
    tracks = tracker.finish()
    doc = tracks.to_dict()
    merged = 1 - survivor
    rows = {t["id"]: t for t in doc["tracks"]}
    assert len(rows) == 3  # no new track for the joined fold
    assert (rows[survivor]["end_h"], rows[survivor]["merged_into"]) == (66.0, None)
    assert (rows[merged]["end_h"], rows[merged]["merged_into"], rows[merged]["merged_h"]) == (62.0, survivor, 64.0)
    assert (rows[2]["birth_h"], rows[2]["end_h"], rows[2]["merged_into"]) == (60.0, 66.0, None)
    assert doc["tracked_counts"] == [3, 3, 2, 2]
    # the kymograph: one line per track, in its colour; the merged one joins the survivor
    fig = plot_track_kymograph(tracks)
    ax = fig.axes[0]
    labelled = [ln for ln in ax.lines if ln.get_label().startswith("track ")]
    assert [ln.get_label() for ln in labelled] == [
        "track 0: 60-66 h" if survivor == 0 else "track 0: 60-62 h, merged into 1",
        "track 1: 60-62 h, merged into 0" if survivor == 0 else "track 1: 60-66 h", "track 2: 60-66 h"]
    assert [to_hex(ln.get_color()) for ln in labelled] == [fold_colour(k) for k in range(3)]
    np.testing.assert_allclose(labelled[survivor].get_xdata(), [60, 62, 64, 66])
    np.testing.assert_allclose(labelled[survivor].get_ydata(), [30 + survivor * 10, 31 + survivor * 8,
                                                                100 * meeting_r, 100 * meeting_r])
    dashed = [ln for ln in ax.lines if ln.get_linestyle() == "--"]
    assert len(dashed) == 1
    np.testing.assert_allclose(dashed[0].get_xydata(), [[62, 31 + merged * 8], [64, 100 * meeting_r]])


def test_matching_by_position_keeps_ids_when_folds_move_and_a_new_one_starts_between():
    # two folds drift apart by 0.02 per frame; a third appears between them: it is born, the
    # others keep their ids although they are no longer first and second by x
    tracker = FoldTracker(TrackingParameters(3.0))
    tracker.add_frame(1.0, [obs(0.30, 10, 19), obs(0.60, 40, 49)])
    tracker.add_frame(2.0, [obs(0.28, 10, 19), obs(0.62, 40, 49)])
    tracker.add_frame(3.0, [obs(0.26, 10, 19), obs(0.45, 28, 33), obs(0.64, 40, 49)])
    tracks = tracker.finish()
    assert [[o.relative_position for o in t.observations] for t in tracks.tracks] == [
        [0.30, 0.28, 0.26], [0.60, 0.62, 0.64], [0.45]]
    assert tracks.to_dict()["tracks"][2]["birth_h"] == 3.0
    # a jump past the gate with no shared tissue is a new fold, not the old one moved
    tracker = FoldTracker(TrackingParameters(3.0, gate=0.05, max_gap_frames=0))
    tracker.add_frame(1.0, [obs(0.30, 10, 19)])
    tracker.add_frame(2.0, [obs(0.40, 30, 39)])
    assert [(t["birth_h"], t["end_h"]) for t in tracker.finish().to_dict()["tracks"]] == [(1.0, 1.0), (2.0, 2.0)]


def test_bad_parameters_and_frame_order():
    for bad, match in (({"keep_threshold_um": 2.0}, "keep threshold"), ({"gate": 0.0}, "gate"),
                       ({"max_gap_frames": -1}, "max_gap_frames")):
        with pytest.raises(ValueError, match=match):
            TrackingParameters(3.0, **bad)
    tracker = FoldTracker(TrackingParameters(3.0))
    tracker.add_frame(2.0, [])
    with pytest.raises(ValueError, match="time order"):
        tracker.add_frame(2.0, [])
