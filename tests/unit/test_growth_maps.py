"""Grid growth maps: reader (errors name file and line), writer (exact round trip), interpolation
(bilinear reproduces linear fields, step picks the nearest corner, angle averaging skips nearly
isotropic corners), the fill tool of Fig. S3D, and the ``morphofold growth-map`` command."""

from __future__ import annotations

import numpy as np
import pytest
from typer.testing import CliRunner

from morphofold.cli.main import app
from morphofold.growth.gridmap import (
    GrowthMap,
    GrowthMapError,
    interpolate_growth_map,
    interpolate_scalar_grid,
    read_growth_map,
    read_scalar_map,
    write_growth_map,
    write_scalar_map,
)
from morphofold.growth.mapbuild import build_growth_map, read_measurements


def linear_map(gx=5, gy=4):
    """rx = 0.01 + 0.02 u + 0.03 v, ry = 0.005 + 0.002 u, rz = 0.005 v; angle = 10 + 20 u + 5 v (u, v relative)."""
    u = np.linspace(0, 1, gx)[:, None] * np.ones((1, gy))
    v = np.ones((gx, 1)) * np.linspace(0, 1, gy)[None, :]
    rates = np.stack([0.01 + 0.02 * u + 0.03 * v, 0.005 + 0.002 * u, 0.005 * v], axis=-1)
    return GrowthMap(rates, 10 + 20 * u + 5 * v)


def linear_field(rel):
    u, v = rel[:, 0], rel[:, 1]
    return np.column_stack([0.01 + 0.02 * u + 0.03 * v, 0.005 + 0.002 * u, 0.005 * v]), 10 + 20 * u + 5 * v


def test_shipped_maps_read_with_the_documented_ordering(tf_data):
    gm = read_growth_map(tf_data / "growth_maps" / "Growth48-64hr")
    assert gm.shape == (60, 33)
    first_line = [float(t) for t in (tf_data / "growth_maps" / "Growth48-64hr").read_text().splitlines()[1].split()]
    # The first line of values is the largest y (j = 32), x index 0..59.
    assert np.array_equal(gm.rates_per_h[:3, 32].ravel(), first_line[:9])
    assert gm.rates_per_h[0, 32, 0] == 0.048772
    angles_first = [float(t) for t in (tf_data / "growth_maps" / "Growth48-64hr").read_text().splitlines()[34].split()]
    assert np.array_equal(gm.angles_deg[:, 32], angles_first)
    z_only = read_growth_map(tf_data / "growth_maps" / "Growth48-64hr-zOnly")
    assert np.all(z_only.rates_per_h[..., :2] == 0.0) and z_only.rates_per_h[..., 2].max() > 0


def test_writer_round_trips_exactly(tmp_path, tf_data):
    rng = np.random.default_rng(1)
    gm = GrowthMap(rng.normal(size=(7, 3, 3)) * 0.1, rng.uniform(-90, 90, (7, 3)))
    back = read_growth_map(write_growth_map(gm, tmp_path / "m"))
    assert np.array_equal(back.rates_per_h, gm.rates_per_h) and np.array_equal(back.angles_deg, gm.angles_deg)
    shipped = read_growth_map(tf_data / "growth_maps" / "Growth64-80hr")
    again = read_growth_map(write_growth_map(shipped, tmp_path / "s"))
    assert np.array_equal(again.rates_per_h, shipped.rates_per_h) and np.array_equal(again.angles_deg, shipped.angles_deg)
    v = rng.uniform(0.5, 2.0, (4, 6))
    assert np.array_equal(read_scalar_map(write_scalar_map(v, tmp_path / "vol")), v)


@pytest.mark.parametrize(
    "text, line, what",
    [
        ("", None, "empty file"),
        ("3\n", 1, "gridX gridY"),
        ("2 x\n", 1, "two integers"),
        ("1 2\n", 1, "at least 2 x 2"),
        ("2 2\n0 0 0 0 0 0\n0 0 0 0 0 0\n0 0 0\n", 4, "file ends early"),
        ("2 2\n0 0 0 0 0 0\n0 0 0 0 zero 0\n0 0 0 0\n", 3, "not a number: 'zero'"),
        ("2 2\n0 0 0 0 0 0\n0 0 0 0 0 0\n0 0\n0 0\n7\n", 6, "unexpected extra value '7'"),
        ("2 2\n0 0 0 0 0 0\n0 0 0 0 0 0\n0 nan\n0 0\n", 4, "not a finite number"),
    ],
)
def test_reader_errors_name_the_file_and_line(tmp_path, text, line, what):
    path = tmp_path / "bad_map"
    path.write_text(text)
    with pytest.raises(GrowthMapError) as info:
        read_growth_map(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}:{line}: " if line else f"{path}: ") and what in msg
    assert info.value.line == line


def test_bilinear_reproduces_a_linear_field_exactly():
    gm = linear_map()
    rng = np.random.default_rng(0)
    rel = rng.uniform(0, 1, (200, 2))
    rates, angles = interpolate_growth_map(gm, rel, method="linear")
    exp_rates, exp_angles = linear_field(rel)
    assert np.abs(rates - exp_rates).max() < 1e-15
    assert np.abs(angles - exp_angles).max() < 1e-12  # every corner has aspect ratio >= 1.1 here
    # outside the box: clamped to the edge
    r_out, _ = interpolate_growth_map(gm, np.array([[-0.5, 1.7]]))
    assert np.allclose(r_out, linear_field(np.array([[0.0, 1.0]]))[0], atol=1e-15)


def test_step_picks_the_nearest_corner():
    gm = linear_map(gx=3, gy=3)  # corners at 0, 0.5, 1
    rel = np.array([[0.24, 0.26], [0.26, 0.24], [0.74, 0.99], [0.0, 0.0], [1.0, 0.51]])
    nearest = np.array([[0.0, 0.5], [0.5, 0.0], [0.5, 1.0], [0.0, 0.0], [1.0, 0.5]])
    rates, angles = interpolate_growth_map(gm, rel, method="step")
    exp_rates, exp_angles = linear_field(nearest)
    assert np.abs(rates - exp_rates).max() < 1e-15 and np.abs(angles - exp_angles).max() < 1e-13


def test_angle_average_skips_corners_with_aspect_ratio_below_1_1():
    rates = np.zeros((2, 2, 3))
    rates[0, 0] = (0.10, 0.05, 0)  # ratio 2: oriented, 40 deg
    rates[1, 0] = (0.10, 0.095, 0)  # ratio 1.053 < 1.1: ignored, its 80 deg must not count
    rates[0, 1] = (0.03, 0.06, 0)  # ratio 2 (ry larger): oriented, 10 deg
    rates[1, 1] = (0.0, 0.0, 0.02)  # no planar growth: ignored
    angles = np.array([[40.0, 10.0], [80.0, -60.0]])
    gm = GrowthMap(rates, angles)
    rel = np.array([[0.3, 0.6]])
    w = {(0, 0): 0.7 * 0.4, (1, 0): 0.3 * 0.4, (0, 1): 0.7 * 0.6, (1, 1): 0.3 * 0.6}
    _, a = interpolate_growth_map(gm, rel)
    expected = (w[0, 0] * 40.0 + w[0, 1] * 10.0) / (w[0, 0] + w[0, 1])
    assert a[0] == pytest.approx(expected, abs=1e-12)
    # the same with the 1.053 corner made oriented (ratio 1.2) does count it
    rates[1, 0] = (0.12, 0.10, 0)
    _, a2 = interpolate_growth_map(GrowthMap(rates, angles), rel)
    expected2 = (w[0, 0] * 40 + w[0, 1] * 10 + w[1, 0] * 80) / (w[0, 0] + w[0, 1] + w[1, 0])
    assert a2[0] == pytest.approx(expected2, abs=1e-12)
    # just above the threshold (ratio 1.101) counts, just below (1.099) does not
    rates[1, 0] = (0.1101, 0.10, 0)
    _, a3 = interpolate_growth_map(GrowthMap(rates, angles), rel)
    assert a3[0] == pytest.approx(expected2, abs=1e-12)
    rates[1, 0] = (0.1099, 0.10, 0)
    _, a4 = interpolate_growth_map(GrowthMap(rates, angles), rel)
    assert a4[0] == pytest.approx(expected, abs=1e-12)


def test_scalar_grid_is_bilinear():
    v = np.array([[1.0, 3.0], [2.0, 6.0]])  # [i, j]
    out = interpolate_scalar_grid(v, np.array([[0.5, 0.5], [1.0, 0.0], [0.25, 1.0]]))
    assert np.allclose(out, [3.0, 2.0, 3.0 * 0.75 + 6.0 * 0.25], atol=1e-15)


def test_fill_reproduces_a_linear_field_at_the_data_and_fills_with_neighbour_means_in_visit_order():
    gx, gy = 12, 8
    rng = np.random.default_rng(3)
    # measurements at a scattered subset of grid points of a 24 x 14 µm box, two at some points
    ii, jj = np.meshgrid(np.arange(gx), np.arange(gy), indexing="ij")
    picked = rng.random((gx, gy)) < 0.3
    picked[0, 0] = picked[-1, -1] = True  # the data span the box
    i, j = ii[picked], jj[picked]
    rel = np.column_stack([i / (gx - 1), j / (gy - 1)])
    x, y = rel[:, 0] * 24.0, rel[:, 1] * 14.0
    rates, angles = linear_field(rel)
    # a second measurement at the first data point, off the grid point by less than half a cell
    x = np.append(x, x[0] + 0.3)
    y = np.append(y, y[0] + 0.2)
    rates = np.vstack([rates, rates[0] + 0.01])
    angles = np.append(angles, angles[0] + 2.0)
    filled = build_growth_map(x, y, rates, angles, grid=(gx, gy))
    gm = filled.growth_map
    exp_r, exp_a = linear_field(rel)
    exp_r[0] += 0.005  # mean of the two measurements there
    exp_a[0] += 1.0
    assert np.abs(gm.rates_per_h[i, j] - exp_r).max() < 1e-14
    assert np.abs(gm.angles_deg[i, j] - exp_a).max() < 1e-12
    assert np.array_equal(filled.had_data, picked)
    # every empty point was visited once, nearer points to the data first
    order = filled.visit_order
    assert sorted(order) == sorted(map(tuple, np.argwhere(~picked)))
    data_pts = np.argwhere(picked)
    dist = [np.abs(data_pts - np.array(p)).max(axis=1).min() for p in order]
    assert dist == sorted(dist) and dist[0] == 1
    # replaying the order: each empty point is the mean of its neighbours filled before it
    done = picked.copy()
    for a, b in order:
        nb = [(p, q) for p in range(a - 1, a + 2) for q in range(b - 1, b + 2)
              if 0 <= p < gx and 0 <= q < gy and (p, q) != (a, b) and done[p, q]]
        assert nb
        mean_r = np.mean([gm.rates_per_h[p, q] for p, q in nb], axis=0)
        mean_a = np.mean([gm.angles_deg[p, q] for p, q in nb])
        assert np.allclose(gm.rates_per_h[a, b], mean_r, rtol=0, atol=1e-15)
        assert gm.angles_deg[a, b] == pytest.approx(mean_a, abs=1e-12)
        done[a, b] = True


def test_growth_map_build_command_writes_a_readable_map(tmp_path):
    csv = tmp_path / "m.csv"
    csv.write_text("x_um,y_um,rx_per_h,ry_per_h,angle_deg\n0,0,0.1,0.05,10\n10,0,0.2,0.05,20\n0,5,0.1,0.1,0\n10,5,0.3,0.1,30\n")
    out = tmp_path / "map"
    res = CliRunner().invoke(app, ["growth-map", "build", str(csv), "--out", str(out), "--grid", "3", "2"])
    assert res.exit_code == 0, res.output
    gm = read_growth_map(out)
    assert gm.shape == (3, 2)
    # middle column had no data: mean of its 4 filled neighbours (the two columns either side)
    assert gm.rates_per_h[1, 0, 0] == pytest.approx((0.1 + 0.2 + 0.1 + 0.3) / 4, abs=1e-15)
    x, y, r, a = read_measurements(csv)
    assert np.array_equal(r[:, 2], np.zeros(4)) and a[3] == 30.0
    again = CliRunner().invoke(app, ["growth-map", "build", str(csv), "--out", str(out)])
    assert again.exit_code == 2 and "already exists" in again.output
    bad = tmp_path / "bad.csv"
    bad.write_text("x_um,y_um,rx_per_h,ry_per_h,angle_deg\n0,0,0.1,oops,10\n")
    res = CliRunner().invoke(app, ["growth-map", "build", str(bad), "--out", str(tmp_path / "m2")])
    assert res.exit_code == 2 and f"{bad}:2:" in res.output
    info = CliRunner().invoke(app, ["growth-map", "info", str(out)])
    assert info.exit_code == 0 and "3 x 2 grid" in info.output


def test_angles_are_averaged_as_axes_across_the_180_degree_seam():
    rates = np.tile(np.array([0.1, 0.02, 0.0]), (2, 2, 1))
    angles = np.array([[80.0, 80.0], [270.0, 270.0]])  # 270 deg is the axis of 90 deg
    _, a = interpolate_growth_map(GrowthMap(rates, angles), np.array([[0.25, 0.5], [0.75, 0.5]]))
    # heaviest corner 80 -> 270 taken as 90: 0.75*80 + 0.25*90; heaviest 270: 0.25*260 + 0.75*270
    assert a[0] == pytest.approx(82.5, abs=1e-12)
    assert a[1] == pytest.approx(267.5, abs=1e-12)
    assert (a[1] - a[0]) % 180.0 == pytest.approx(5.0, abs=1e-12)
