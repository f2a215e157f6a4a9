"""Objectives of the final positions (morphofold.fitting): values from geometry, gradients against
central differences, and the smooth fold positions against the detector of section 3.1 on
folded sheets with known folds (tests/folded_sheet.py)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from folded_sheet import H, fold_centres_x, folded_sheet, write_fake_run  # noqa: E402

from morphofold.analysis import detect_folds, midline_folds  # noqa: E402
from morphofold.analysis.folds import midline_apical_points  # noqa: E402
from morphofold.config.errors import ScenarioError  # noqa: E402
from morphofold.fitting.midline import midline_map  # noqa: E402
from morphofold.fitting.objectives import (  # noqa: E402
    AlignedPositions,
    FoldPositions,
    GridSmoothness,
    MidlineProfile,
    ObjectiveSum,
)
from morphofold.fitting.specs import objective_from_mesh  # noqa: E402


def _rotation(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def central_difference_errors(objective, x, *, h=1e-5, directions=4, seed=0) -> tuple[np.ndarray, float]:
    """Relative errors of <dJ/dx, v> against (J(x + h v) - J(x - h v)) / 2h for random v and for
    the single coordinates of largest gradient (each against max(|exact|, 1e-3 |dJ/dx|)), and
    |dJ/dx|: a test asserts both (a zero gradient would pass any derivative check)."""
    _, g = objective.value_and_gradient(x)
    rng = np.random.default_rng(seed)
    vs = [rng.standard_normal(x.shape) for _ in range(directions)]
    for flat in np.argsort(np.abs(g).ravel())[-3:]:
        v = np.zeros(x.size)
        v[flat] = 1.0
        vs.append(v.reshape(x.shape))
    errors = []
    for v in vs:
        fd = (objective.value_and_gradient(x + h * v)[0] - objective.value_and_gradient(x - h * v)[0]) / (2 * h)
        exact = float(np.sum(g * v))
        errors.append(abs(fd - exact) / max(abs(exact), 1e-3 * np.linalg.norm(g)))
    return np.array(errors), float(np.linalg.norm(g))


# --------------------------------------------------------------------------------------------
# midline map


@pytest.mark.parametrize("half", [True, False], ids=["half", "whole"])
def test_midline_map_gives_the_analysis_midline(half):
    mesh, pos = folded_sheet(2, half=half)
    line = midline_apical_points(mesh, pos)
    pts = midline_map(mesh).points(pos)
    np.testing.assert_allclose(pts[:, 0], line.x_um, atol=1e-12)
    np.testing.assert_allclose(pts[:, 2], line.z_um, atol=1e-12)


# --------------------------------------------------------------------------------------------
# aligned positions


def test_aligned_positions_vanish_for_a_rigid_motion_and_measure_the_rest():
    mesh, pos = folded_sheet(1)
    rot = _rotation([1.0, 2.0, 0.5], 0.7)
    target = pos @ rot.T + np.array([3.0, -1.0, 2.0])
    assert AlignedPositions(target).value_and_gradient(pos)[0] < 1e-20
    # a uniform stretch of the target along its own axis: what no rigid motion removes
    stretched = pos.copy()
    stretched[:, 1] *= 1.1
    j = AlignedPositions(stretched @ rot.T).value_and_gradient(pos)[0]
    yc = pos[:, 1] - pos[:, 1].mean()
    assert j == pytest.approx(np.mean((0.1 * yc) ** 2), rel=1e-6)


@pytest.mark.parametrize("nodes", ["all", "apical"])
def test_aligned_positions_gradient_by_the_envelope_theorem_matches_central_differences(nodes):
    mesh, pos = folded_sheet(1)
    rng = np.random.default_rng(1)
    target = (pos + rng.normal(0, 0.5, pos.shape)) @ _rotation([0.3, 1, 0.2], 0.4).T + 5.0
    sel = None if nodes == "all" else np.flatnonzero(mesh.node_surface == 1)
    obj = AlignedPositions(target, 2.5, sel)
    errors, gradient_norm = central_difference_errors(obj, pos)
    assert gradient_norm > 1e-3 and errors.max() < 1e-6, (gradient_norm, errors)
    if sel is not None:  # nodes outside the set do not count
        assert np.all(obj.value_and_gradient(pos)[1][mesh.node_surface != 1] == 0)


# --------------------------------------------------------------------------------------------
# midline profile


def _dented(mesh, depth, centre, width=4.0):
    pos = mesh.positions_um.copy()
    pos[:, 2] -= depth * np.exp(-((pos[:, 0] - centre) / width) ** 2)
    return pos


@pytest.mark.parametrize("half", [True, False], ids=["half", "whole"])
def test_midline_profile_value_and_gradient(half):
    mesh, _ = folded_sheet(1, half=half)
    target = _dented(mesh, 3.0, 20.0)
    line = midline_map(mesh).points(target)
    own = MidlineProfile(midline_map(mesh), line[:, 0], line[:, 2])
    assert own.value_and_gradient(target)[0] < 1e-24  # the spline interpolates its own points
    obj = MidlineProfile(midline_map(mesh), line[:, 0], line[:, 2], weight=0.7)
    moved = _dented(mesh, 2.0, 23.0)
    # the profiles differ by 2 exp(-((x-23)/4)^2) - 3 exp(-((x-20)/4)^2) at the same x
    x = midline_map(mesh).points(moved)[:, 0]
    expected = np.mean((3.0 * np.exp(-((x - 20) / 4) ** 2) - 2.0 * np.exp(-((x - 23) / 4) ** 2)) ** 2)
    assert obj.value_and_gradient(moved)[0] == pytest.approx(0.7 * expected, rel=1e-4)
    rng = np.random.default_rng(2)
    errors, gradient_norm = central_difference_errors(obj, moved + rng.normal(0, 0.05, moved.shape))
    assert gradient_norm > 1e-3 and errors.max() < 1e-6, (gradient_norm, errors)


# --------------------------------------------------------------------------------------------
# fold positions: the smooth measure against the detector


def _tie_free_sheet(n_folds, half=True, shift_um=0.0):
    """A folded sheet whose folds sit off the node grid by different fractions of an element,
    so that no two apical midline points of a trough's bottom have the same height (a
    symmetric trough centred between two nodes is a tie: the detector takes the first of the
    two, a soft-argmin their mean)."""
    flats = [10.0 + shift_um + 0.13 * H] + [10.0 + 0.21 * H * (k + 1) for k in range(n_folds)]
    return folded_sheet(n_folds, half=half, flats_um=flats)


def _bottom_gaps(obj, pos):
    """Per window, the height difference (µm) between its lowest and second lowest point."""
    z = obj.midline.points(pos)[:, 2]
    return np.array([np.diff(np.unique(z[obj.measure.window == k])[:2])[0] for k in range(obj.measure.num_folds)])


@pytest.mark.parametrize("half", [True, False], ids=["half", "whole"])
@pytest.mark.parametrize("n_folds", [1, 2, 3])
def test_soft_fold_positions_agree_with_the_detector_away_from_ties(n_folds, half):
    mesh, pos = _tie_free_sheet(n_folds, half)
    detected = midline_folds(mesh, pos, detect_folds(mesh, pos, threshold_um=3.0))
    r_det = np.array([f.relative_position for f in detected])
    assert r_det.size == n_folds
    # observations off the folds by a few % (they only choose the windows)
    observed = tuple(np.clip(r_det + 0.03 * (-1) ** np.arange(n_folds), 0, 1))
    gaps = _bottom_gaps(FoldPositions(midline_map(mesh), observed), pos)
    assert gaps.min() > 1e-3  # away from ties
    cold = FoldPositions(midline_map(mesh), observed, temperature_um=gaps.min() / 50)
    np.testing.assert_allclose(cold.positions(pos), r_det, atol=1e-12)
    # the default temperature averages over the trough's bottom: within a quarter of an element
    warm = FoldPositions(midline_map(mesh), observed)
    span = np.ptp(midline_map(mesh).points(pos)[:, 0])
    np.testing.assert_allclose(warm.positions(pos) * span, r_det * span, atol=0.25 * H)
    j, _ = cold.value_and_gradient(pos)
    assert j == pytest.approx(np.sum((r_det - observed) ** 2), rel=1e-9)


def test_soft_fold_positions_follow_the_detector_through_a_run_output(tmp_path):
    """Frames of an output folder (read back as a run): the last has two folds; the measure on
    it gives the detector's positions (analyze_run), the objective their squared offsets.
    These folds are symmetric troughs with a node at the bottom: no tie."""
    from morphofold.analysis.run import analyze_run, open_run
    from morphofold.fitting.specs import _run_frame

    write_fake_run(tmp_path / "run", n_folds=2)
    r_det = analyze_run(tmp_path / "run", threshold_um=3.0).to_dict()["final"]["fold_relative_positions"]
    assert len(r_det) == 2
    mesh = open_run(tmp_path / "run").mesh
    final, _ = _run_frame(tmp_path / "run", None)
    probe = FoldPositions(midline_map(mesh), (0.3, 0.7))
    tau = _bottom_gaps(probe, final).min() / 50
    obj = objective_from_mesh(f"folds:0.3,0.7;temperature_um={tau!r}", mesh)
    np.testing.assert_allclose(obj.positions(final), r_det, atol=1e-12)
    assert obj.value_and_gradient(final)[0] == pytest.approx((r_det[0] - 0.3) ** 2 + (r_det[1] - 0.7) ** 2)


@pytest.mark.parametrize("temperature", [0.05, 0.5, 2.0])
def test_fold_positions_gradient_matches_central_differences(temperature):
    mesh, pos = folded_sheet(2)
    rng = np.random.default_rng(3)
    pos = pos + rng.normal(0, 0.02, pos.shape)  # no symmetric trough: a generic point
    obj = FoldPositions(midline_map(mesh), (0.3, 0.6), weight=3.0, temperature_um=temperature)
    # J = 3 sum_k (r_k - r_k_obs)^2: its gradient is that of the soft positions, which move with
    # the trough nodes (a node at the bottom moved by dx along DV moves r by about dx / span)
    r = obj.positions(pos)
    assert np.all(np.abs(r - np.array([0.3, 0.6])) > 1e-3)  # J is not at its minimum here
    errors, gradient_norm = central_difference_errors(obj, pos, h=1e-6)
    assert gradient_norm > 1e-3 and errors.max() < 1e-6, (gradient_norm, errors)


def test_folds_moved_by_four_elements_move_the_measure_by_four_elements():
    """Cold, the measure jumps from node to node (the nodes of the sheet lie 0.4988 µm apart,
    not H); at the default temperature it follows the trough within a tenth of an element."""
    mesh, a = _tie_free_sheet(2)
    _, b = _tie_free_sheet(2, shift_um=4 * H)  # both folds 4 elements later
    warm = FoldPositions(midline_map(mesh), (0.3, 0.7))
    tau = min(_bottom_gaps(warm, a).min(), _bottom_gaps(warm, b).min()) / 50
    cold = FoldPositions(midline_map(mesh), (0.3, 0.7), temperature_um=tau)
    span = np.ptp(midline_map(mesh).points(a)[:, 0])
    spacing = np.ptp(mesh.positions_um[:, 0]) / (np.unique(mesh.positions_um[:, 0]).size - 1)
    np.testing.assert_allclose((cold.positions(b) - cold.positions(a)) * span, 4 * H, atol=spacing / 2)
    np.testing.assert_allclose((warm.positions(b) - warm.positions(a)) * span, 4 * H, atol=0.1 * H)
    x0 = midline_map(mesh).points(a)[:, 0].min()
    centres = fold_centres_x(2) + np.array([0.13, 0.13 + 0.21]) * H
    np.testing.assert_allclose(cold.positions(a) * span + x0, centres, atol=spacing / 2)


# --------------------------------------------------------------------------------------------
# smoothness, sums, specs


def test_grid_smoothness_value_and_gradient():
    keys = tuple(f"g[{i}]" for i in range(6))
    term = GridSmoothness(((keys, (2, 3)),), 0.5, num_nodes=4)
    v = {k: float(x) for k, x in zip(keys, [1, 2, 4, 0, 0, 1])}
    # rows [1 2 4], [0 0 1]: along rows 1+4+0+1, across 1+4+9
    j, g = term.parameter_term(v)
    assert j == pytest.approx(0.5 * 20)
    for k in keys:
        up, dn = dict(v), dict(v)
        up[k] += 1e-6
        dn[k] -= 1e-6
        fd = (term.parameter_term(up)[0] - term.parameter_term(dn)[0]) / 2e-6
        assert g[k] == pytest.approx(fd, rel=1e-7)
    with pytest.raises(ValueError, match="g\\[0\\]"):
        term.parameter_term({})


def test_spec_sum_of_parts_and_errors(tmp_path):
    mesh, pos = folded_sheet(2)
    csv = tmp_path / "p.csv"
    line = midline_map(mesh).points(_dented(mesh, 1.0, 15.0))
    csv.write_text("x_um,z_um\n" + "".join(f"{x!r},{z!r}\n" for x, z in line[:, [0, 2]]))
    obj = objective_from_mesh(f"folds:0.3,0.6;weight=2 + profile:{csv};weight=0.1 + smoothness:a,b;shape=1x2",
                              mesh)
    assert isinstance(obj, ObjectiveSum)
    j = obj.value_and_gradient(pos)[0]
    j_folds = objective_from_mesh("folds:0.3,0.6", mesh).value_and_gradient(pos)[0]
    j_prof = objective_from_mesh(f"profile:{csv}", mesh).value_and_gradient(pos)[0]
    assert j == pytest.approx(2 * j_folds + 0.1 * j_prof, rel=1e-12)
    assert obj.parameter_term({"a": 1.0, "b": 3.0}) == (4.0, {"a": -4.0, "b": 4.0})
    # control-grid keys with [a,b] indices keep their commas
    grid = objective_from_mesh("smoothness:g.control[0,0],g.control[0,1];shape=1x2", mesh)
    assert grid.parameter_term({"g.control[0,0]": 1.0, "g.control[0,1]": 2.0})[0] == 1.0
    for bad, says in [("folds:0.3,x", "must be a number"), ("fold:0.3", "KIND one of"), ("folds:1.5", "[0, 1]"),
                      ("folds:0.3;tau=1", "unknown option"), ("positions:nowhere", "not an output folder"),
                      ("smoothness:a,b;shape=3", "KxM"), ("folds:0.5;weight=-1", ">= 0")]:
        with pytest.raises(ScenarioError) as err:
            objective_from_mesh(bad, mesh)
        assert str(err.value).startswith(f"objective '{bad}': ") and says in str(err.value)
        assert "\n" not in str(err.value)
