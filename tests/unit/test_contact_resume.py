"""Contact through the scenario and the runner: bindings persist in checkpoints and a resumed
run equals an uninterrupted one; contact counts per step in summary.json."""

from __future__ import annotations

import json

import numpy as np
import pytest

from morphofold.config import scenario_from_dict
from morphofold.contact.model import ADHESION_KEY
from morphofold.io.checkpoint import list_checkpoints, load_checkpoint
from morphofold.simulation.runner import EXTRA_PREFIX, resume_directory, run_to_directory
from tests.contact_meshes import facing_slabs, write_tissuefolding_mesh


def _scenario(tmp_path, **contact):
    # two slabs (6 x 6 x 2 µm, apical faces 1.2 µm apart) thickening in z against fixed basal
    # faces: their apical surfaces meet after ~0.4 h and adhere
    mesh = facing_slabs(3, 3, 1, lx=6.0, ly=6.0, lz=2.0, gap_um=1.2, shift_xy=(0.1, 0.0))
    write_tissuefolding_mesh(tmp_path / "slabs.mesh", mesh)
    d = {
        "scenario": {"name": "adhesion", "data_dir": str(tmp_path)},
        "mesh": {"file": "slabs.mesh", "symmetric_y": False},
        "growth": [{"type": "uniform", "rates_per_h": [0.0, 0.0, 0.5]}],
        "boundary": {"circumference_no_bending": False,
                     "fixed_nodes": [{"region": "basal", "axes": ["x", "y", "z"]}]},
        "time": {"end_h": 1.0, "step_h": 0.1},
        "output": {"interval_h": 0.5, "checkpoint_interval_steps": 1, "pictures": False},
        # the three contact effects named (contact is off unless the scenario names it)
        "contact": {"packing": True, "adhesion": True, "collapse": True, **contact},
    }
    return scenario_from_dict(d, "adhesion.toml"), mesh


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("ref")
    sc, mesh = _scenario(tmp)
    result = run_to_directory(sc, tmp / "run")
    return tmp / "run", result, mesh


def test_summary_counts_adhesions_per_step(reference):
    out, result, mesh = reference
    steps = json.loads((out / "summary.json").read_text())["steps"]
    adhesions = [s["counts"]["adhesions"] for s in steps]
    assert adhesions[0] == 0 and adhesions[-1] == 16  # the 4 x 4 facing apical nodes
    assert all(b >= a for a, b in zip(adhesions, adhesions[1:]))
    pairs = load_checkpoint(list_checkpoints(out / "checkpoints")[-1][1])[0][EXTRA_PREFIX + ADHESION_KEY]
    np.testing.assert_array_equal(result.positions_um[pairs[:, 0]], result.positions_um[pairs[:, 1]])


def test_resumed_run_keeps_its_bindings(tmp_path, reference):
    ref_out, ref, _ = reference
    sc, _ = _scenario(tmp_path)
    out = tmp_path / "interrupted"
    first_bound = next(i for i, s in enumerate(json.loads((ref_out / "summary.json").read_text())["steps"], 1)
                       if s["counts"]["adhesions"])
    stop_at = first_bound + 1

    def progress(p):
        if p.event == "step" and p.step_index == stop_at:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_to_directory(sc, out, progress=progress)
    arrays, meta = load_checkpoint(list_checkpoints(out / "checkpoints")[-1][1])
    assert meta["step_index"] == stop_at
    saved = arrays[EXTRA_PREFIX + ADHESION_KEY]
    assert saved.shape == (16, 2)
    result = resume_directory(out)
    assert result.status == "completed"
    np.testing.assert_allclose(result.positions_um, ref.positions_um, rtol=0, atol=1e-10)
    final = load_checkpoint(list_checkpoints(out / "checkpoints")[-1][1])[0][EXTRA_PREFIX + ADHESION_KEY]
    ref_final = load_checkpoint(list_checkpoints(ref_out / "checkpoints")[-1][1])[0][EXTRA_PREFIX + ADHESION_KEY]
    np.testing.assert_array_equal(final, saved)  # the same bindings, none lost or re-made
    np.testing.assert_array_equal(final, ref_final)


def test_without_adhesion_the_surfaces_pack(tmp_path):
    sc, _ = _scenario(tmp_path, adhesion=False)
    run_to_directory(sc, tmp_path / "run")
    steps = json.loads((tmp_path / "run" / "summary.json").read_text())["steps"]
    assert all(s["counts"]["adhesions"] == 0 for s in steps)
    assert max(s["counts"]["packing_pairs"] for s in steps) >= 16
