"""The barrier's adaptive stiffness κ is state: checkpoints keep it (``contact.barrier_stiffness``
in the extras) and a run interrupted and resumed reaches the positions of one run straight
through, on both engines.

IPC's rule raises κ only when the smallest distance is below ε = 1e-9 x the bounding-box
diagonal (µm²) and still shrinking, which a small scene does not reach in a few steps. The test
replaces the rule by one that raises κ by 2 % at every iterate where the smallest distance
shrinks (the same rule in every run), so that κ changes during the run and its value at the
interruption matters: without the checkpointed κ the resumed run starts again at κ_min and ends
elsewhere (checked).
"""

from __future__ import annotations

import ipctk
import numpy as np
import pytest

from morphofold.config import scenario_from_dict
from morphofold.contact.model import BARRIER_STIFFNESS_KEY
from morphofold.io.checkpoint import list_checkpoints, load_checkpoint, save_checkpoint
from morphofold.simulation.runner import EXTRA_PREFIX, resume_directory, run_to_directory
from tests.contact_meshes import facing_slabs, write_tissuefolding_mesh

STOP_AT = 4  # the interruption, after the step: κ has risen above κ_min by then


def _raise_while_closing(previous_min_distance_sq, min_distance_sq, max_stiffness, stiffness, bbox_diagonal):
    return min(max_stiffness, 1.02 * stiffness) if min_distance_sq < previous_min_distance_sq else stiffness


@pytest.fixture(autouse=True)
def closing_raises_stiffness(monkeypatch):
    monkeypatch.setattr(ipctk, "update_barrier_stiffness", _raise_while_closing)


def _scenario(tmp_path, engine: str):
    # two slabs (6 x 6 x 2 µm, apical faces 0.3 µm apart) thickening in z against fixed basal
    # faces: their apical surfaces close in on each other against the barrier (d̂ 0.25 µm)
    mesh = facing_slabs(3, 3, 1, lx=6.0, ly=6.0, lz=2.0, gap_um=0.3, shift_xy=(0.1, 0.0))
    write_tissuefolding_mesh(tmp_path / "slabs.mesh", mesh)
    d = {
        "scenario": {"name": "barrier_resume", "data_dir": str(tmp_path)},
        "mesh": {"file": "slabs.mesh", "symmetric_y": False},
        "growth": [{"type": "uniform", "rates_per_h": [0.0, 0.0, 0.5]}],
        "boundary": {"circumference_no_bending": False,
                     "fixed_nodes": [{"region": "basal", "axes": ["x", "y", "z"]}]},
        "time": {"end_h": 0.6, "step_h": 0.1},
        "output": {"interval_h": 0.4, "checkpoint_interval_steps": 1, "pictures": False},
        "solver": {"engine": engine},
        "contact": {"barrier": {"activation_distance_um": 0.25}},
    }
    return scenario_from_dict(d, "barrier_resume.toml")


def _stiffness_at(out, step: int) -> float:
    path = dict(list_checkpoints(out / "checkpoints"))[step]
    return float(load_checkpoint(path)[0][EXTRA_PREFIX + BARRIER_STIFFNESS_KEY])


def _interrupted(sc, out):
    def progress(p):
        if p.event == "step" and p.step_index == STOP_AT:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_to_directory(sc, out, progress=progress)


@pytest.mark.parametrize("engine", ["bespoke", "fenicsx"])
def test_resumed_barrier_run_continues_with_its_stiffness(tmp_path, engine):
    sc = _scenario(tmp_path, engine)
    straight = run_to_directory(sc, tmp_path / "straight")
    assert straight.status == "completed"

    out = tmp_path / "interrupted"
    _interrupted(sc, out)
    kappa_stop = _stiffness_at(out, STOP_AT)
    assert kappa_stop > 1.2 * _stiffness_at(out, STOP_AT - 2)  # κ rises while the surfaces close in
    resumed = resume_directory(out)
    assert resumed.status == "completed"
    scale = np.abs(straight.positions_um).max()
    np.testing.assert_allclose(resumed.positions_um, straight.positions_um, rtol=0, atol=1e-10 * scale)
    last = max(step for step, _ in list_checkpoints(out / "checkpoints"))
    # κ is raised once per new iterate, so one Newton iterate more or less (round-off of a
    # threaded direct solver on a loaded machine, at the tolerance's edge) moves it by 2 %; a
    # resume that lost κ restarts at κ_min, more than 20 % below (asserted above at the stop)
    assert _stiffness_at(out, last) == pytest.approx(_stiffness_at(tmp_path / "straight", last), rel=0.03)

    # the same interruption, its checkpoint stripped of κ (a resume that restarts at κ_min):
    # the run ends elsewhere, so the check above can tell
    out = tmp_path / "stripped"
    _interrupted(sc, out)
    path = dict(list_checkpoints(out / "checkpoints"))[STOP_AT]
    arrays, meta = load_checkpoint(path)
    del arrays[EXTRA_PREFIX + BARRIER_STIFFNESS_KEY]
    save_checkpoint(path, arrays=arrays, metadata=meta)
    forgetful = resume_directory(out)
    assert np.abs(forgetful.positions_um - straight.positions_um).max() > 1e-6 * scale
