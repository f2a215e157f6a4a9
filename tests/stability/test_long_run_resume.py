"""A long run (144 steps, as the 48-84 h wing disc) resumed in the middle equals the run that
was not interrupted, on a tiny mesh (a 20 µm disc, two layers growing at different rates).

The run is stopped at step 72 as Ctrl-C stops it (the runner checkpoints the last completed
step, writes the summary with status "interrupted" and re-raises), resumed with
``resume_directory``, and its final state compared with the uninterrupted run's: the same to the
last bit on both engines (serial runs are deterministic). Over the 144 steps: no halving, no
NaN, no inverted element; the disc's length grows by 1.963 (between the layers' e^0.36 and
e^0.72), and a run of 36 steps of 3600 s gives the same length to 1 % (step-size independence).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from morphofold.config.loader import scenario_from_dict
from morphofold.io.vtk import read_vtu
from morphofold.simulation.runner import resume_directory, run_to_directory

STEP_S = 900.0
STEPS = 144


def _scene(engine: str, step_s: float = STEP_S) -> dict:
    return {
        "scenario": {"name": "long_tiny"},
        "mesh": {"outline": "circle", "length_x_um": 20.0, "target_side_um": 5.0,
                 "layers": [{"name": "basal", "thickness_um": 2.0, "rows": 1},
                            {"name": "apical", "thickness_um": 2.0, "rows": 1}]},
        "materials": [{"youngs_modulus_pa": 25.0, "poisson_ratio": 0.29},
                      {"layers": ["apical"], "youngs_modulus_pa": 100.0, "poisson_ratio": 0.29}],
        "drag": {"apical_pa_s_per_um": 100.0, "basal_pa_s_per_um": 10.0},
        "growth": [{"type": "uniform", "rates_per_h": [0.02, 0.02, 0.0], "layers": ["apical"]},
                   {"type": "uniform", "rates_per_h": [0.01, 0.01, 0.0], "layers": ["basal"]}],
        "contact": {"packing": False, "adhesion": False, "collapse": False},
        "solver": {"engine": engine},
        "time": {"end_s": STEPS * STEP_S, "step_s": step_s},
        "output": {"interval_s": 36 * STEP_S, "checkpoint_interval_steps": 24, "pictures": False},
    }


class _StopAt:
    def __init__(self, step: int):
        self.step = step

    def __call__(self, p) -> None:
        if p.event == "step" and p.step_index == self.step:
            raise KeyboardInterrupt


@pytest.fixture(scope="module", params=["bespoke", "fenicsx"])
def engine(request):
    if request.param == "fenicsx":
        from morphofold.fenicsx import dolfinx_compat  # noqa: F401  (DOLFINx through the compat module: it keeps VTK working)
    return request.param


def test_144_steps_resumed_at_72_equal_the_uninterrupted_run(engine, tmp_path):
    scenario = scenario_from_dict(_scene(engine))
    whole, split = tmp_path / "whole", tmp_path / "split"
    done = run_to_directory(scenario, whole)
    assert done.step_index == STEPS
    with pytest.raises(KeyboardInterrupt):
        run_to_directory(scenario, split, progress=_StopAt(STEPS // 2))
    assert json.loads((split / "summary.json").read_text())["status"] == "interrupted"
    resumed = resume_directory(split)
    assert resumed.step_index == STEPS
    x_whole, elements, _, _ = read_vtu(whole / "final.vtu")
    x_split, _, _, _ = read_vtu(split / "final.vtu")
    assert np.array_equal(x_whole, x_split)

    totals = json.loads((whole / "summary.json").read_text())["totals"]
    assert totals["halvings"] == 0
    assert np.all(np.isfinite(x_whole))
    # every prism keeps its orientation: (x1 - x0) x (x2 - x0) . (x3 - x0) > 0 at the basal corner
    p = x_whole[elements]
    assert np.all(np.einsum("ij,ij->i", np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), p[:, 3] - p[:, 0]) > 0)

    coarse = tmp_path / "coarse"
    run_to_directory(scenario_from_dict(_scene(engine, 4 * STEP_S)), coarse)
    x_coarse, _, _, _ = read_vtu(coarse / "final.vtu")
    span = np.ptp(x_whole[:, 0])
    # between the two layers' growths e^0.36 and e^0.72, near the stiffness-weighted
    # e^(0.018 * 36) = 1.91 (measured 1.963: the stiff fast apical layer dominates, and it domes)
    assert np.exp(0.01 * 36.0) < span / 20.0 < np.exp(0.02 * 36.0)
    assert span / 20.0 == pytest.approx(1.963, rel=0.01)
    assert np.ptp(x_coarse[:, 0]) == pytest.approx(span, rel=0.01)
