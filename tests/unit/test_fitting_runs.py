"""The fitting objectives through whole runs (gradients of morphofold.sensitivity against central
differences of the runs) and the synthetic truth of demos/fit_fold_positions.py on its small
setting: from uniform growth the fit recovers the six stripe rates within 5 % (relative L2) and
both fold positions within one element side."""

from __future__ import annotations

import pytest

from morphofold.demos import load_demo, scenario_with_overrides, scene_dict

SMALL = {"time.step_h": 1.0}


@pytest.fixture(scope="module")
def small_scene():
    raw, path = scene_dict("fit_fold_positions")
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


def test_fit_recovers_the_stripe_rates_and_both_fold_positions(tmp_path):
    from matplotlib.image import imread

    result = load_demo("fit_fold_positions").main(["--small", "--out", str(tmp_path / "demo")])
    n = result.numbers
    assert n["start_relative_l2_error"] > 0.5  # uniform growth is far from the stripes
    assert n["grid_relative_l2_error"] < 0.05
    assert n["folds_true"] == 2 and n["folds_fitted"] == 2
    assert n["fold_x_error_um"] < n["element_side_um"]
    for p in result.pictures:
        image = imread(p)
        assert image.shape[0] >= 200 and image[..., :3].std() > 0.02, p
    assert {p.name for p in result.pictures} == {"convergence.png", "growth_map.png", "profiles.png"}
