"""The bespoke engine against TissueFolding's own outputs (reference data, read in place).

Each case folder holds the exact modelinput TissueFolding ran and the node positions it wrote
after every step (reference/README.md of the data). The modelinput is imported as a user would
(which switches on the [tissuefolding_compat] options), rerun, and compared node by node after a
rigid (Kabsch) alignment; the scale is TissueFolding's own shape change at each step. The
per-step tables are in docs/verification.md (bench/bench_tissuefolding_reference.py prints them).
"""

from __future__ import annotations

import numpy as np
import pytest

from morphofold.analysis.tissuefolding_cases import import_reference_case, run_reference_case
from morphofold.analysis.tissuefolding_compare import compare_positions, read_reference_positions
from morphofold.config.loader import scenario_from_dict
from morphofold.growth.gridmap import ANISOTROPY_THRESHOLD
from morphofold.simulation.simulation import Simulation

pytestmark = pytest.mark.data


@pytest.fixture(scope="module")
def reference_dir(tf_data):
    return tf_data / "reference"


def _on_bespoke(scenario: dict) -> None:
    # this file verifies the bespoke engine (FEniCSx, the default engine, has
    # tests/fenicsx/test_tissuefolding_reference_fenicsx.py)
    scenario["solver"] = {**scenario.get("solver", {}), "engine": "bespoke"}


def _compare(case_dir, steps=None):
    times, positions = run_reference_case(case_dir, steps=steps, edit=_on_bespoke)
    return times, compare_positions(times, positions, read_reference_positions(case_dir))


def _tf_growth_gradients(case_dir):
    """{step: (E, 3, 3)} from TissueFolding's Fg.csv."""
    table = np.loadtxt(case_dir / "Fg.csv", delimiter=",", skiprows=1)
    out = {}
    for frame in np.unique(table[:, 0]).astype(int):
        rows = table[table[:, 0] == frame]
        out[frame] = rows[np.argsort(rows[:, 2]), 3:].reshape(-1, 3, 3)
    return out


def test_case_a_single_prism_to_round_off(reference_dir):
    times, cmp = _compare(reference_dir / "caseA_prism_uniform")
    # TissueFolding steps while t <= SimulationLength: 7200 s at 1800 s is 5 steps
    assert len(times) == 6 and [r.step for r in cmp.rows] == [0, 1, 2, 3, 4, 5]
    # floor: Newton stops at |du| < 1e-4 um and TF stores rates as float (6e-10 relative on Fg)
    assert max(r.max_error_um for r in cmp.rows) < 5e-8
    assert cmp.rows[-1].shape_change_um == pytest.approx(1.667, abs=1e-3)


def test_case_b_wing_disc_uniform_growth(reference_dir):
    case = reference_dir / "caseB_wing04_uniform"
    _, cmp = _compare(case)
    assert len(cmp.rows) == 6
    # 1.4e-7 um after five steps against a shape change of 11.15 um (1.2e-8 relative); without
    # TissueFolding's rotation rules (threshold, tissue frame) it is 1.1e-2 um (1e-3)
    assert all(r.ratio(cmp.floor_um) < 5e-8 for r in cmp.rows)
    assert cmp.rows[-1].max_error_um < 3e-7


def test_case_b_growth_tensors_follow_the_rotation_rules(reference_dir):
    """Fg after each step equals TF's to its float storage: the rigid-rotation correction acts only
    above 0.974 deg of rotation about z, measured in TF's tissue frame (basal axis onto +x)."""
    case = reference_dir / "caseB_wing04_uniform"
    d, _ = import_reference_case(case)
    _on_bespoke(d)
    sim = Simulation(scenario_from_dict(d, str(case / "modelinput")))
    tf = _tf_growth_gradients(case)
    for step in sorted(tf):
        sim.step()
        np.testing.assert_allclose(sim.state.growth_gradients, tf[step], rtol=0, atol=1e-8)


def test_case_c_grid_map(reference_dir):
    case = reference_dir / "caseC_wing04_grid"
    d, _ = import_reference_case(case)
    _on_bespoke(d)
    sim = Simulation(scenario_from_dict(d, str(case / "modelinput")))
    sim.step()
    tf = _tf_growth_gradients(case)[1]
    # The map read on the half mesh's mirrored box, with the ±45 deg quarter-turn rule: every
    # element of a grid cell with four oriented corners grows as in TissueFolding (186 of 204).
    grid = sim.model.growth_sources[0]
    gm = grid.growth_map
    rel = sim.model.element_centres_relative(sim.mesh.positions_um)
    size = np.array(gm.shape) - 1
    i0 = np.minimum(np.floor(np.clip(rel, 0, 1) * size).astype(int), size - 1)
    corners = np.stack([gm.rates_per_h[i0[:, 0] + a, i0[:, 1] + b] for a, b in ((0, 0), (1, 0), (0, 1), (1, 1))], 1)
    big = np.maximum(abs(corners[..., 0]), abs(corners[..., 1]))
    small = np.minimum(abs(corners[..., 0]), abs(corners[..., 1]))
    oriented_cell = np.all(big >= ANISOTROPY_THRESHOLD * small, axis=1)
    assert oriented_cell.sum() == 168
    diff = np.abs(sim.state.growth_gradients - tf).reshape(len(tf), -1).max(axis=1)
    assert diff[oriented_cell].max() < 1e-8
    assert (diff < 1e-8).sum() == 186
    # Cells with a near-isotropic corner still differ (up to 1e-2 on Fg): the node error stays at
    # about 2 % of TissueFolding's shape change, NOT within the 1 % (docs/verification.md).
    _, cmp = _compare(case)
    assert len(cmp.rows) == 6
    ratios = [r.ratio(cmp.floor_um) for r in cmp.rows[1:]]
    assert max(ratios) < 0.025 and ratios[-1] < 0.02


def test_case_d_full_morphogenesis_example(reference_dir):
    """What is reached, not the target: step 1 (no growth: the first window opens at 10 s, after
    the step's start) agrees to round-off; from the first growth step on the error is 46-78 % of
    TissueFolding's shape change (explicit actin layer not reproduced, docs/verification.md)."""
    times, cmp = _compare(reference_dir / "caseD_morphogenesis_full_04")
    assert len(times) == 42 and cmp.rows[-1].step == 41  # 36000 s at 900 s: 41 steps
    assert cmp.rows[1].max_error_um < 1e-12 and cmp.rows[1].shape_change_um < 1e-12
    ratios = np.array([r.ratio(cmp.floor_um) for r in cmp.rows[2:]])
    assert ratios.max() < 0.8
    assert cmp.rows[-1].max_error_um < 1.6  # 2.1 um before the importer's TissueFolding rules
