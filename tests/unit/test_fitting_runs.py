"""The fitting objectives through whole runs (gradients of morphofold.sensitivity against central
differences of the runs) and the synthetic truth of demos/fit_fold_positions.py on its small
setting: from uniform growth the fit recovers the 9 x 2 control grid of the actin's growth map
within 5 % (relative L2) and both fold positions within one element side.

The objectives and the soft fold measure are checked on a scene of the same strip whose actin is
cut into six stripes, each with its own uniform rate (s1 and s4 constricting at -40 %/h): its two
folds end in one lowest midline point each, away from the ties that the demo's wider bulb-shaped
troughs make (two lowest points 1.3 µm apart, 0.05 µm in height)."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from morphofold.demos import load_demo, scenario_with_overrides, scene_dict

SMALL = {"time.step_h": 1.0}
STRIPE_RATES_PER_H = (0.0, -0.4, 0.0, 0.0, -0.4, 0.0)
STRIPE_ENDS_REL = (0.1667, 0.3333, 0.5, 0.6667, 0.8333, 1.0)


@pytest.fixture(scope="module")
def small_scene():
    """The demo's strip with six actin stripes of uniform rates instead of the growth map."""
    raw, path = scene_dict("fit_fold_positions")
    raw = copy.deepcopy(raw)
    # the scene these checks were written for: no contact (the demo's barrier keeps its own closed
    # folds apart; these -40 %/h troughs end in one lowest point each without it)
    raw.pop("contact", None)
    raw.pop("solver", None)
    columnar = [g for g in raw["growth"] if g["layers"] == ["columnar"]]
    raw["mesh"]["compartments"] = [{"name": f"s{i}", "x_rel_max": x} for i, x in enumerate(STRIPE_ENDS_REL)]
    raw["growth"] = [{"type": "uniform", "rates_per_h": [0.0, 0.0, 0.0], "compartments": [f"s{i}"],
                      "layers": ["apical_actin"]} for i in range(len(STRIPE_RATES_PER_H))] + columnar
    raw["fit"] = {"objective": "folds:0.25,0.75", "parameters": [
        {"key": f"growth[{i}].rates_per_h[0]", "lower": -0.6, "upper": 0.2, "initial": sum(STRIPE_RATES_PER_H) / 6,
         "truth": r} for i, r in enumerate(STRIPE_RATES_PER_H)]}
    return scenario_with_overrides(raw, SMALL, source=str(path), base_dir=path.parent, data_dir=None)


def test_objectives_through_a_run_match_central_differences_of_the_run(small_scene, tmp_path):
    from morphofold.fitting.specs import objective_from_spec
    from morphofold.sensitivity import gradient_of_run, with_parameters
    from morphofold.simulation.runner import run_to_directory

    fit = small_scene.fit
    truth = {p.key: p.truth for p in fit.parameters}
    run_to_directory(with_parameters(small_scene, truth), tmp_path / "truth", overwrite=True)
    keys = [fit.keys[1], fit.keys[2]]  # a constricting stripe and a flat one
    values = {k: p.initial for k, p in zip(fit.keys, fit.parameters)}
    # the profile at 4 h: shallow dents. Against the final folds, whose bottoms hold midline
    # points 0.02 µm apart, the central differences converge as h^2 to the adjoint (5.8306,
    # 5.84378, 5.843908 for h = 1e-4, 1e-5, 1e-6 against 5.843909) but need h = 1e-6 for 1e-6
    for spec in (f"positions:{tmp_path / 'truth'}", "folds:0.25,0.75", f"profile:{tmp_path / 'truth'};time_h=4"):
        objective = objective_from_spec(spec, small_scene)
        result = gradient_of_run(small_scene, keys, objective, values=values)
        assert result.objective > 0
        for key in keys:
            h = 1e-4
            up, dn = dict(values), dict(values)
            up[key] += h
            dn[key] -= h
            fd = (gradient_of_run(small_scene, [], objective, values=up).objective
                  - gradient_of_run(small_scene, [], objective, values=dn).objective) / (2 * h)
            assert result.gradient[key] == pytest.approx(fd, rel=1e-5, abs=1e-7 * abs(result.objective)), (spec, key)


def test_fit_recovers_the_control_grid_and_both_fold_positions(tmp_path):
    from matplotlib.image import imread

    result = load_demo("fit_fold_positions").main(["--small", "--out", str(tmp_path / "demo")])
    n = result.numbers
    assert n["start_relative_l2_error"] > 0.5  # uniform control is far from the two bands
    assert n["grid_relative_l2_error"] < 0.05
    assert n["folds_true"] == 2 and n["folds_fitted"] == 2
    assert n["fold_x_error_um"] < n["element_side_um"]
    for p in result.pictures:
        image = imread(p)
        assert image.shape[0] >= 200 and image[..., :3].std() > 0.02, p
    assert {p.name for p in result.pictures} == {"convergence.png", "growth_map.png", "profiles.png"}


def test_gradient_of_the_demo_objective_with_respect_to_its_control_grid(tmp_path):
    """The demo's fit objective (aligned positions + fold positions) at its uniform start: the
    adjoint derivatives with respect to a constricting and a flat control node against central
    differences of the runs."""
    from morphofold.fitting.specs import objective_from_spec
    from morphofold.sensitivity import gradient_of_run, with_parameters
    from morphofold.simulation.runner import run_to_directory

    demo = load_demo("fit_fold_positions")
    _, _, _, scene = demo.demo_scene(tmp_path, small=True)
    truth = {p.key: p.truth for p in scene.fit.parameters}
    start = {p.key: p.initial for p in scene.fit.parameters}
    run_to_directory(with_parameters(scene, truth), tmp_path / "truth", overwrite=True)
    objective = objective_from_spec(f"positions:{tmp_path / 'truth'} + folds:0.26,0.74", scene)
    keys = ["growth[0].control[2,0]", "growth[0].control[4,1]"]
    result = gradient_of_run(scene, keys, objective, values=start)
    for key in keys:
        h = 1e-4
        up, dn = dict(start), dict(start)
        up[key] += h
        dn[key] -= h
        fd = (gradient_of_run(scene, [], objective, values=up).objective
              - gradient_of_run(scene, [], objective, values=dn).objective) / (2 * h)
        assert abs(fd) > 1e-3 * result.objective  # the key moves J
        assert result.gradient[key] == pytest.approx(fd, rel=1e-5), key


def test_soft_fold_positions_agree_with_the_detector_on_a_run(small_scene, tmp_path):
    """On a real run (the truth of the small setting: two folds, section 3.1 at 3 µm), the cold
    soft measure gives the detector's relative positions, the default one within a tenth of an
    element side."""
    from morphofold.analysis.run import analyze_run, open_run
    from morphofold.fitting.midline import midline_map
    from morphofold.fitting.objectives import FoldPositions
    from morphofold.fitting.specs import _run_frame
    from morphofold.sensitivity import with_parameters
    from morphofold.simulation.runner import run_to_directory

    truth = {p.key: p.truth for p in small_scene.fit.parameters}
    run_to_directory(with_parameters(small_scene, truth), tmp_path / "truth", overwrite=True)
    r_det = analyze_run(tmp_path / "truth", threshold_um=3.0).to_dict()["final"]["fold_relative_positions"]
    assert len(r_det) == 2
    mesh = open_run(tmp_path / "truth").mesh
    final, _ = _run_frame(tmp_path / "truth", None)
    line = midline_map(mesh)
    warm = FoldPositions(line, (0.3, 0.7))
    z = line.points(final)[:, 2]
    gap = min(np.diff(np.unique(z[warm.measure.window == k])[:2])[0] for k in range(2))
    # the two lowest points of a trough differ by 2.6e-4 µm here (its collapsed bottom): close,
    # but far above the solver tolerance, so the deepest point is well defined
    assert gap > 1e-5
    cold = FoldPositions(line, (0.3, 0.7), temperature_um=gap / 50)
    np.testing.assert_allclose(cold.positions(final), r_det, atol=1e-12)
    span = np.ptp(line.points(final)[:, 0])
    # default temperature: within a tenth of an element side (measured 0.19 and 0.17 µm)
    np.testing.assert_allclose(warm.positions(final) * span, np.array(r_det) * span,
                               atol=0.1 * small_scene.mesh.target_side_um)


def test_growth_map_picture_of_the_pinned_map_is_its_rate_times_the_control_grid(tmp_path):
    """The picture's map (mean r_x + r_y, 1/h) of the demo's truth: in the actin the map's -0.6 1/h
    times the bilinear control grid at the element centres' relative positions in the reference
    box (where the pinned map reads them), in the columnar layer its uniform 0.06 1/h."""
    from morphofold.fitting.outputs import control_grids, mean_planar_growth_per_h
    from morphofold.growth.gridmap import interpolate_scalar_grid
    from morphofold.simulation.setup import build_mesh

    demo = load_demo("fit_fold_positions")
    _, _, _, scene = demo.demo_scene(tmp_path, small=True)
    mesh = build_mesh(scene)
    grid = control_grids(scene, scene.fit.keys)[0]
    assert grid.shape == (9, 2) and grid[2, 0] == 1.0 and grid[3, 1] == 0.0
    x = mesh.positions_um
    lo, hi = x[:, :2].min(axis=0), x[:, :2].max(axis=0)
    rel = (x[mesh.elements].mean(axis=1)[:, :2] - lo) / (hi - lo)
    actin = mesh.element_layer == mesh.layer_names.index("apical_actin")
    expected = np.where(actin, demo.ACTIN_MAP_RATES_PER_H[0] * interpolate_scalar_grid(grid, rel), 0.06)
    np.testing.assert_allclose(mean_planar_growth_per_h(scene, mesh), expected, rtol=1e-12, atol=1e-15)
    assert expected[actin].min() == pytest.approx(-0.6, rel=0.2)  # elements near the band rows constrict
