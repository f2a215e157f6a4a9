"""Gradients of the combined scene of issue 24 against central finite differences of whole runs:
a grid map under a control grid read at pins taken again during the run, the explicit ECM with
remodelling (a half-life) and the IPC barrier with active pairs in every step
(tests/gradient_scenes_combined.py)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

import morphofold.sensitivity.adjoint as adjoint
from morphofold.growth.pinning import PINNED_AT_KEY
from morphofold.sensitivity import TargetPositions, gradient_of_run
from morphofold.simulation.setup import build_mesh

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from gradient_scene import central_difference_of_runs as central_difference  # noqa: E402
from gradient_scenes_combined import COMBINED, scene  # noqa: E402


def test_the_combined_scene_s_gradients_match_central_differences(monkeypatch, data_dir):
    """A grid map under a control grid at pins taken again after the first step, ECM remodelling
    with a half-life and the barrier with hundreds of active pairs in every step."""
    from morphofold.simulation.simulation import Simulation

    sc = scene(COMBINED, data_dir)
    mesh = build_mesh(sc)
    assert 200 <= mesh.num_elements <= 700 and {"basal_ecm", "lateral_ecm"} <= set(mesh.layer_names)
    sim = Simulation(sc)
    sim.run()
    assert len(sim.reports) >= 2 and min(r.counts["barrier_pairs"] for r in sim.reports) > 100
    assert float(sim.state.extras[PINNED_AT_KEY][0]) == 900.0  # pinned again during the run
    objective = TargetPositions(mesh.positions_um + np.random.default_rng(9).normal(size=mesh.positions_um.shape))
    keys = ["growth[0].control[1,2]", "growth[1].rates_per_h[0]", "ecm.youngs_modulus_pa",
            "ecm.remodelling_half_life_s", "drag.apical_pa_s_per_um"]
    result = gradient_of_run(sc, keys, objective)
    fd = {key: central_difference(sc, key, objective) for key in keys}
    for key in keys:
        assert abs(fd[key]) > 0, key
        assert result.gradient[key] == pytest.approx(fd[key], rel=1e-5), key
    # the pins' cotangent carried back to the sub-step that took them matters: without it, fails
    with monkeypatch.context() as m:
        m.setattr(adjoint._PinnedPositions, "pullback", lambda self, growth, sub, bar: None)
        dropped = gradient_of_run(sc, keys[:1], objective).gradient
    assert abs(dropped[keys[0]] / fd[keys[0]] - 1.0) > 1e-4
