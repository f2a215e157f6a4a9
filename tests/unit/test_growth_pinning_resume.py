"""Pinned grid-map positions are kept in checkpoints: a run interrupted and resumed reads the map
at the same pins as an uninterrupted one (it must not re-pin at its restart time)."""

from __future__ import annotations

import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from morphofold.config import scenario_from_dict
from morphofold.io.checkpoint import CheckpointStore
from morphofold.simulation.runner import resume_directory, run_to_directory

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tiny_scenario import tiny_scenario_toml  # noqa: E402

PIN_AT_S = 2700.0


def pinned_scenario():
    d = tomllib.loads(tiny_scenario_toml(end_s=5400.0, interval_s=1800.0, checkpoint_every=2))
    d["growth"] = [{
        "type": "grid", "file": "tissuefolding/growth_maps/Growth48-64hr", "positions": "pinned",
        "pin_times_s": [PIN_AT_S], "layers": ["columnar"],
    }]
    return scenario_from_dict(d, "pinned.toml")


def test_pins_survive_an_interrupted_run(tmp_path, data_dir):
    ref = run_to_directory(pinned_scenario(), tmp_path / "ref")
    _, arrays, _ = CheckpointStore(tmp_path / "ref" / "checkpoints").load_latest()
    assert arrays["extra.growth.pinned_at_s"][0] == PIN_AT_S  # re-pinned at 2700 s, not later

    def stop_after_step_2(p):
        if p.event == "step" and p.step_index == 2:
            raise KeyboardInterrupt

    out = tmp_path / "cut"
    with pytest.raises(KeyboardInterrupt):
        run_to_directory(pinned_scenario(), out, progress=stop_after_step_2)
    _, arrays, meta = CheckpointStore(out / "checkpoints").load_latest()
    assert meta["step_index"] == 2 and meta["time_s"] == 1800.0
    assert arrays["extra.growth.pinned_at_s"][0] == 0.0  # the pins of the start, stored
    resumed = resume_directory(out)
    assert resumed.status == "completed"
    np.testing.assert_allclose(resumed.positions_um, ref.positions_um, rtol=0, atol=1e-10)
    _, arrays2, _ = CheckpointStore(out / "checkpoints").load_latest()
    _, arrays_ref, _ = CheckpointStore(tmp_path / "ref" / "checkpoints").load_latest()
    assert np.abs(arrays2["extra.growth.pinned_rel_positions"] - arrays_ref["extra.growth.pinned_rel_positions"]).max() < 1e-12
    np.testing.assert_allclose(arrays2["growth_gradients"], arrays_ref["growth_gradients"], rtol=0, atol=1e-12)


def test_losing_the_pins_would_change_the_run(tmp_path, data_dir):
    """The check above can fail: pins retaken at the restart time give another growth."""
    from morphofold.growth.pinning import PINNED_AT_KEY, PINNED_REL_POSITIONS_KEY
    from morphofold.simulation.simulation import Simulation

    sim = Simulation(pinned_scenario())
    sim.run()
    kept = sim.state.growth_gradients
    sim2 = Simulation(pinned_scenario())
    for _ in range(2):
        sim2.step()
    state = sim2.state
    sim2.state = type(state)(state.time_s, state.step_index, state.positions_um, state.growth_gradients,
                             {k: v for k, v in state.extras.items() if k not in (PINNED_AT_KEY, PINNED_REL_POSITIONS_KEY)})
    sim2.run()
    assert np.abs(sim2.state.growth_gradients - kept).max() > 1e-9
