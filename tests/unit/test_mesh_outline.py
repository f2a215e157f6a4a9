"""Outlines: TissueFolding outline files (repair, closure, simplicity), scaling, half domain."""

from __future__ import annotations

import numpy as np
import pytest

from morphofold.mesh import (
    CLOSURE_GAP_FACTOR,
    MeshInputError,
    Outline,
    ellipse_outline,
    find_self_intersections,
    half_outline,
    read_outline,
    rectangle_outline,
    resample_outline,
    scale_outline,
)


def _write(tmp_path, points, *, header=None, name="outline"):
    """An outline file in TissueFolding's format: count, then 'index x y'."""
    lines = [str(len(points) if header is None else header)]
    lines += [f"{i + 1}\t{x}\t{y}" for i, (x, y) in enumerate(points)]
    path = tmp_path / name
    path.write_text("\n".join(lines) + "\n")
    return path


# --- shipped outlines ------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("name", "points_after_repair"),
    [
        # 1040 traced points; lines 1036-1040 run past the start again (1036 = line 1).
        ("48hrDiscOutline", 1035),
        # 1140 points: line 571 repeats line 570, the last repeats the first.
        ("48hrDiscSymmetricOutline", 1138),
        # 1218 points: lines 968-972 step back and forth along x = 878 (3 points removed).
        ("72hrDiscOutline", 1215),
        ("circleOutline", 63),
    ],
)
def test_shipped_outlines_read_closed_simple_ccw(tf_data, name, points_after_repair):
    outline = read_outline(tf_data / "outlines" / name)
    assert outline.num_points == points_after_repair
    assert outline.area() > 0  # counter-clockwise
    assert find_self_intersections(outline.points).shape == (0, 2)
    assert outline.line_numbers.shape == (points_after_repair,)


def test_circle_outline_file_is_radius_25(tf_data):
    outline = read_outline(tf_data / "outlines" / "circleOutline")
    r = np.linalg.norm(outline.points, axis=1)
    np.testing.assert_allclose(r, 25.0, rtol=1e-12)
    # 63-gon inscribed in a circle of radius 25 (points not quite equally spaced)
    assert outline.area() == pytest.approx(np.pi * 25.0**2, rel=2e-3)


def test_symmetric_outline_is_symmetric_about_its_box_centre(tf_data):
    outline = read_outline(tf_data / "outlines" / "48hrDiscSymmetricOutline")
    lo, hi = outline.bounding_box()
    yc = 0.5 * (lo[1] + hi[1])
    mirrored = outline.points * [1.0, -1.0] + [0.0, 2 * yc]
    a = {tuple(p) for p in outline.points}
    b = {tuple(p) for p in mirrored}
    assert a == b


# --- scaling and half domain -----------------------------------------------------------------
def test_scaling_gives_exactly_the_requested_box(tf_data):
    outline = read_outline(tf_data / "outlines" / "48hrDiscOutline")
    scaled = scale_outline(outline, length_x_um=84.0, width_y_um=46.0)
    lo, hi = scaled.bounding_box()
    assert tuple(lo) == (-42.0, -23.0) and tuple(hi) == (42.0, 23.0)
    assert np.ptp(scaled.points[:, 0]) == 84.0 and np.ptp(scaled.points[:, 1]) == 46.0
    # area scales with the product of the factors
    sx = 84.0 / np.ptp(outline.points[:, 0])
    sy = 46.0 / np.ptp(outline.points[:, 1])
    assert scaled.area() == pytest.approx(outline.area() * sx * sy, rel=1e-12)


def test_half_of_symmetric_outline_is_exactly_half(tf_data):
    full = scale_outline(
        read_outline(tf_data / "outlines" / "48hrDiscSymmetricOutline"), length_x_um=84.0, width_y_um=46.0
    )
    half = half_outline(full)
    assert half.points[:, 1].min() == 0.0
    assert half.area() == pytest.approx(0.5 * full.area(), rel=1e-12)
    # one straight cut from x = -42 to 42 (the DV axis), the rest is the curved boundary
    sym = half.symmetry_edges
    assert sym.sum() == 1
    i = int(np.flatnonzero(sym)[0])
    ends = half.points[[i, (i + 1) % half.num_points]]
    assert sorted(ends[:, 0]) == [-42.0, 42.0] and np.all(ends[:, 1] == 0.0)
    assert set(half.corners.tolist()) == {i, (i + 1) % half.num_points}


def test_half_of_ellipse_and_of_rectangle():
    e = half_outline(ellipse_outline(3.0, 2.0, num_points=4096))
    assert e.area() == pytest.approx(0.5 * ellipse_outline(3.0, 2.0).area(), rel=1e-12)
    r = half_outline(rectangle_outline(4.0, 2.0))
    assert r.area() == pytest.approx(4.0, rel=1e-15)
    # the old corners above y = 0 and both ends of the cut are kept
    assert r.num_points == 4 and r.corners.size == 4


def test_half_needs_a_single_cut():
    # A "U" open towards -y crosses y = 0 four times: the part y >= 0 meets the line twice.
    u = Outline(
        points=np.array([[0, -2], [1, -2], [1, 1], [2, 1], [2, -2], [3, -2], [3, 2], [0, 2]], float),
        source="U",
    )
    with pytest.raises(MeshInputError, match="2 separate stretches"):
        half_outline(u)
    with pytest.raises(MeshInputError, match="nothing to cut"):
        half_outline(Outline(points=np.array([[0, 1], [1, 1], [0, 2]], float), source="above"))


def test_resampling_keeps_corners_and_bbox():
    r = resample_outline(rectangle_outline(10.0, 4.0), 1.0)
    assert r.num_points == 28  # perimeter 28 at spacing 1
    assert r.area() == pytest.approx(40.0, rel=1e-14)
    spacing = np.linalg.norm(np.roll(r.points, -1, axis=0) - r.points, axis=1)
    np.testing.assert_allclose(spacing, 1.0, rtol=1e-12)
    e = resample_outline(ellipse_outline(5.0, 2.0), 0.5)
    lo, hi = e.bounding_box()
    assert tuple(lo) == (-5.0, -2.0) and tuple(hi) == (5.0, 2.0)


def test_generated_ellipse_area():
    assert ellipse_outline(42.0, 23.0).area() == pytest.approx(np.pi * 42.0 * 23.0, rel=5e-7)


# --- repair, closure and simplicity of file outlines -----------------------------------------
def _square_trace(n_side=10):
    """A counter-clockwise square traced point by point, 1 unit apart, no repeat of the start."""
    s = np.arange(n_side)
    return (
        [(x, 0) for x in s]
        + [(n_side, y) for y in s]
        + [(n_side - x, n_side) for x in s]
        + [(0, n_side - y) for y in s]
    )


def test_trace_repair_spike_repeat_and_overshoot(tmp_path):
    pts = _square_trace()
    pts = pts[:5] + [(4, 1), (4, 0)] + pts[5:]  # spike out of the bottom edge and back
    pts = pts[:12] + [pts[11]] + pts[12:]  # a repeated point
    pts = pts + [(0, 0), (1, 0), (2, 0)]  # overshoot past the start
    outline = read_outline(_write(tmp_path, pts))
    assert outline.num_points == 40
    assert outline.area() == pytest.approx(100.0)


def test_clockwise_file_outline_is_reversed(tmp_path):
    outline = read_outline(_write(tmp_path, _square_trace()[::-1]))
    assert outline.area() == pytest.approx(100.0)


def test_open_outline_is_rejected_with_its_last_line(tmp_path):
    theta = np.linspace(0.0, np.pi, 21)  # half a circle: the gap is the diameter
    path = _write(tmp_path, list(zip(10 * np.cos(theta), 10 * np.sin(theta))))
    with pytest.raises(MeshInputError, match=r"outline:22: outline is not closed") as err:
        read_outline(path)
    assert str(path) in str(err.value)
    assert f"{CLOSURE_GAP_FACTOR:g} times" in str(err.value)


def test_small_closing_gap_is_accepted(tmp_path):
    # The trace stops 4 spacings short of its start (traced contours stop a few pixels short).
    outline = read_outline(_write(tmp_path, _square_trace()[:-3]))
    assert outline.num_points == 37


def test_self_intersecting_outline_names_both_edges(tmp_path):
    # figure eight: the edges (line 2 -> 3) and (line 4 -> 5) cross at (1, 1)
    path = _write(tmp_path, [(0, 0), (2, 2), (2, 0), (0, 2)])
    with pytest.raises(MeshInputError, match=r"outline:4: outline is self-intersecting") as err:
        read_outline(path)
    assert "edge from line 4 to line 5 meets the edge from line 2 to line 3" in str(err.value)


def test_self_touching_outline_is_rejected(tmp_path):
    # the trace returns to a point of its middle (line 8 = line 4) long before its end
    pts = [(0, 0), (4, 0), (4, 2), (2, 2), (3, 3), (3, 4), (1, 4), (2, 2), (0, 2)]
    with pytest.raises(MeshInputError, match="self-intersecting"):
        read_outline(_write(tmp_path, pts))


@pytest.mark.parametrize(
    ("text", "line", "what"),
    [
        ("3\n1 0 0\n2 1 0\n3 0 x\n", 4, "not numbers"),
        ("3\n1 0 0\n2 1 0 7\n3 0 1\n", 3, "3 values"),
        ("3\n1 0 0\n3 1 0\n2 0 1\n", 3, "expected 2"),
        ("4\n1 0 0\n2 1 0\n3 0 1\n", 1, "header says 4 points but the file has 3"),
        ("three\n1 0 0\n2 1 0\n3 0 1\n", 1, "one integer"),
        ("3\n1 0 0\n\n2 1 0\n3 0 1\n", 3, "blank line"),
        ("2\n1 0 0\n2 1 0\n", 1, "at least 3"),
    ],
)
def test_malformed_outline_files_name_the_line(tmp_path, text, line, what):
    path = tmp_path / "bad_outline"
    path.write_text(text)
    with pytest.raises(MeshInputError, match=rf"bad_outline:{line}: .*{what}"):
        read_outline(path)


def test_find_self_intersections_cases():
    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    assert find_self_intersections(square).size == 0
    # a vertex touching a non-adjacent edge: the path visits (1, 0) on the edge (0,0)-(2,0)
    touching = np.array([[0, 0], [2, 0], [2, 2], [1, 0.0], [0, 2]], float)
    assert find_self_intersections(touching).tolist() == [[0, 2], [0, 3]]
    # consecutive edges folding back on each other
    fold = np.array([[0, 0], [2, 0], [1, 0], [1, 1]], float)
    assert [0, 1] in find_self_intersections(fold).tolist()


def test_scale_rejects_bad_sizes_and_half_outlines():
    with pytest.raises(MeshInputError, match="length_x_um must be a positive"):
        scale_outline(rectangle_outline(), length_x_um=-1.0, width_y_um=1.0)
    with pytest.raises(MeshInputError, match="before cutting"):
        scale_outline(half_outline(rectangle_outline()), length_x_um=1.0, width_y_um=1.0)


def test_degenerate_sizes_are_clean_errors_not_crashes():
    """Subnormal (~1e-300 µm) outlines, sides longer than the tissue and meshes too large to
    hold are refused before the mesh generator sees them."""
    import pytest as _pytest

    from morphofold.mesh import MeshInputError, build_outline_mesh

    for kwargs, match in (
        (dict(length_x_um=1e-300, width_y_um=1e-300, target_side_um=1e-301), "extent"),
        (dict(length_x_um=24.0, width_y_um=14.0, target_side_um=1e308), "longer than the outline"),
        (dict(length_x_um=24.0, width_y_um=14.0, target_side_um=1e-4), "triangles"),
        (dict(length_x_um=24.0, width_y_um=14.0, target_side_um=float("nan")), "positive number"),
    ):
        with _pytest.raises(MeshInputError, match=match):
            build_outline_mesh("ellipse", **kwargs)
