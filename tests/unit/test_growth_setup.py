"""Scenario [[growth]] types grid / ring / clone: validation errors are one line with the key, and
setup builds the sources they describe (masks, z-range, clone membership, volume field)."""

from __future__ import annotations

import numpy as np
import pytest

from morphofold.config import ScenarioError, scenario_from_dict
from morphofold.growth import GridGrowth, GrowthMap, GrowthPinning, RingGrowth, ScaledGrowth, write_growth_map
from morphofold.growth.gridmap import write_scalar_map
from morphofold.simulation.setup import build_engine, build_mesh


def base(growth, rows=4):
    return {
        "scenario": {"name": "g"},
        "mesh": {"outline": "rectangle", "length_x_um": 20.0, "width_y_um": 10.0, "target_side_um": 2.5,
                 "half_domain": False, "layers": [{"name": "columnar", "thickness_um": 8.0, "rows": rows}]},
        "growth": growth,
    }


def build(growth, **kw):
    s = scenario_from_dict(base(growth, **kw), "g.toml")
    mesh = build_mesh(s)
    return s, mesh, build_engine(s, mesh, "g.toml")


@pytest.fixture
def map_file(tmp_path):
    u = np.linspace(0, 1, 3)[:, None] * np.ones((1, 2))
    gm = GrowthMap(np.stack([0.02 + 0.04 * u, 0.01 + 0 * u, 0 * u], -1), 0 * u)
    return str(write_growth_map(gm, tmp_path / "map"))


def test_grid_with_z_range_volume_field_and_pinning(tmp_path, map_file):
    vol = str(write_scalar_map(np.array([[1.0, 1.0], [2.0, 2.0], [3.0, 3.0]]), tmp_path / "vol"))
    s, mesh, model = build([{"type": "grid", "file": map_file, "z_range": [0.5, 1.0], "volume_map": vol,
                             "positions": "pinned", "pin_times_h": [2.0], "start_h": 1.0, "end_h": 3.0}])
    (src,) = model.growth_sources
    assert isinstance(src, GridGrowth) and src.pinned and (src.start_s, src.end_s) == (3600.0, 10800.0)
    zc = mesh.positions_um[mesh.elements, 2].mean(axis=1)
    assert np.array_equal(src.element_mask, zc >= 4.0) and src.element_mask.sum() == mesh.num_elements // 2
    assert np.allclose(src.volume_field, [[0.5, 0.5], [1.0, 1.0], [1.5, 1.5]])
    # the pinning first; the contact updater (on by default) last
    assert [type(u).__name__ for u in model.state_updaters] == ["GrowthPinning"]  # no contact named: none built
    assert isinstance(model.state_updaters[0], GrowthPinning) and model.state_updaters[0].times_s == (7200.0,)
    r, _ = src.rates_and_angles(np.array([[1.0, 0.0], [0.5, 0.5]]))
    assert np.allclose(r[:, 0], [0.06 * 1.5, 0.04 * 1.0], atol=1e-15)


def test_ring_and_clone_sources(map_file):
    s, mesh, model = build([
        {"type": "uniform", "rates_per_h": [0.1, 0.1, 0.0]},
        {"type": "ring", "centre_um": [0.0, 0.0], "inner_radius_um": 1.0, "outer_radius_um": 4.0, "rates_per_h": [0.2, 0.0, 0.0]},
        {"type": "clone", "centre_um": [5.0, 0.0], "radius_um": 2.0, "multiplier": 3.0, "end_h": 5.0},
    ])
    assert [type(x) for x in model.growth_sources] == [ScaledGrowth, ScaledGrowth]
    assert isinstance(model.growth_sources[1].inner, RingGrowth)
    clone = model.growth_sources[0].element_mask
    c = mesh.element_centres_um()
    assert np.array_equal(clone, np.hypot(c[:, 0] - 5.0, c[:, 1]) <= 2.0) and clone.any()
    assert model.growth_sources[0].multiplier == 3.0 and model.growth_sources[0].end_s == 18000.0


@pytest.mark.parametrize(
    ("growth", "key", "what"),
    [
        ({"type": "grid", "file": "MAP", "z_range": [0.6, 0.4]}, "growth[0].z_range", "0 <= z0 <= z1 <= 1"),
        ({"type": "grid", "file": "MAP", "pin_times_s": [10.0]}, "growth[0].pin_times_s", "only with positions = 'pinned'"),
        ({"type": "grid", "file": "MAP", "interpolation": "cubic"}, "growth[0].interpolation", ""),
        ({"type": "grid", "file": "no/such/map"}, "growth[0].file", "data file not found"),
        ({"type": "ring", "centre_um": [0, 0], "inner_radius_um": 3.0, "outer_radius_um": 2.0, "rates_per_h": [0.1, 0.1, 0]},
         "growth[0].outer_radius_um", "must be > inner_radius_um"),
        ({"type": "clone", "radius_um": 2.0, "multiplier": 2.0},
         "growth[0].centre_um", "exactly one of centre_um and centre_rel"),
        ({"type": "clone", "centre_um": [0, 0], "radius_um": 2.0, "multiplier": -1.0}, "growth[0].multiplier", ""),
        ({"type": "grid", "file": "MAP", "layers": ["basal_ecm"]}, "growth[0].layers[0]", "unknown layer 'basal_ecm'"),
    ],
)
def test_bad_growth_entries_are_one_line_errors_with_the_key(map_file, growth, key, what):
    growth = {k: (map_file if v == "MAP" else v) for k, v in growth.items()}
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(base([growth]), "g.toml")
    msg = str(info.value)
    assert "\n" not in msg and f"'{key}'" in msg and what in msg


def test_pinned_maps_must_share_their_pin_times(map_file):
    g = {"type": "grid", "file": map_file, "positions": "pinned"}
    with pytest.raises(ScenarioError, match=r"growth\[1\].pin_times_s.*one set of pins"):
        scenario_from_dict(base([{**g, "pin_times_s": [1.0]}, {**g, "pin_times_s": [2.0]}]), "g.toml")


def test_malformed_map_and_empty_clone_fail_at_setup_naming_file_line_and_key(tmp_path):
    bad = tmp_path / "bad"
    bad.write_text("2 2\n0 0 0 0 0 0\n0 0 0 x 0 0\n0 0\n0 0\n")
    with pytest.raises(ScenarioError) as info:
        build([{"type": "grid", "file": str(bad)}])
    assert "growth[0].file" in str(info.value) and f"{bad}:3: not a number: 'x'" in str(info.value)
    with pytest.raises(ScenarioError, match=r"growth\[0\].radius_um.*no element"):
        build([{"type": "clone", "centre_um": [500.0, 0.0], "radius_um": 1.0, "multiplier": 2.0}])
