"""TissueFolding's own outputs (reference cases of data/tissuefolding/reference/README.md)
reproduced by the FEniCSx engine, from the cases' modelinputs: A-C each to about 1e-8 of the shape
change at every step (as the bespoke engine: the same growth rules, [tissuefolding_compat]); D, the
full example with contact, and F, the same on a 3-row mesh, to 6e-8 and 3.3e-8 at every step
(TissueFolding's float rates), as on the bespoke engine; F's Fg after every step to 1e-8."""

from __future__ import annotations

import numpy as np
import pytest

from morphofold.analysis.tissuefolding_cases import impose_growth_rates, reference_growth_rates, run_reference_case  # noqa: E402
from morphofold.analysis.tissuefolding_compare import compare_positions, read_reference_positions  # noqa: E402
from morphofold.config import scenario_from_dict  # noqa: E402
from morphofold.fenicsx import dolfinx_compat  # noqa: E402,F401  (DOLFINx through the compat module)
from morphofold.io.tissuefolding_modelinput import convert_modelinput  # noqa: E402
from morphofold.simulation.simulation import Simulation  # noqa: E402

STEPS = 5  # TissueFolding steps while t <= SimulationLength: 7200 s at 1800 s is five steps


def _rigid_residual(x, y):
    """max |x - (R y + c)| after the best rigid alignment (TissueFolding rotates the tissue)."""
    xc, yc = x - x.mean(0), y - y.mean(0)
    U, _, Vt = np.linalg.svd(xc.T @ yc)
    R = U @ np.diag([1, 1, np.sign(np.linalg.det(U @ Vt))]) @ Vt
    return np.abs(xc - yc @ R.T).max()


# measured: the largest error / shape change over steps 1-5 (A 9.8e-9 to 1.27e-8, B 1.11e-8 to
# 1.13e-8, C 6.5e-9 to 7.3e-9; C was 1.8 % before TissueFolding's isotropic-corner rule)
@pytest.mark.parametrize("case, measured", [
    ("caseA_prism_uniform", 1.3e-8),
    ("caseB_wing04_uniform", 1.2e-8),
    ("caseC_wing04_grid", 7.3e-9),
])
def test_reference_case_on_the_fenicsx_engine(tf_data, data_dir, case, measured):
    folder = tf_data / "reference" / case
    mesh_file = next(folder.glob("*.mesh"))
    scenario, _ = convert_modelinput(folder / "modelinput", mesh_file=mesh_file, data_dir=data_dir)
    scenario["solver"] = {**scenario.get("solver", {}), "engine": "fenicsx"}
    scenario["contact"] = {"packing": False, "adhesion": False, "collapse": False}  # none in A, B
    scenario["time"] = {"start_s": 0.0, "end_s": STEPS * 1800.0, "step_s": 1800.0}
    sim = Simulation(scenario_from_dict(scenario), data_dir=data_dir)
    ref = np.loadtxt(folder / "positions.csv", delimiter=",", skiprows=1)  # step,time_s,node_id,x,y,z
    assert int(ref[:, 0].max()) == STEPS
    start = ref[ref[:, 0] == 0]
    assert np.array_equal(start[:, 2], np.arange(sim.mesh.num_nodes))  # file node order = ours
    for step in range(1, STEPS + 1):
        sim.step()
        end = ref[ref[:, 0] == step][:, 3:]
        shape_change = _rigid_residual(end, start[:, 3:])
        error = _rigid_residual(sim.positions_um, end)
        assert shape_change > 0.3
        assert error <= 0.01 * shape_change  # the target
        assert error <= 1.4 * measured * shape_change, step  # and what was measured (both engines alike)
    assert sim.finished and len(sim.reports) == STEPS and shape_change > 1.0


@pytest.mark.parametrize("rates_from", [None, "caseC_wing04_grid"])
def test_case_d_on_the_fenicsx_engine_at_every_step(tf_data, data_dir, rates_from):
    """Case D (41 steps: ECM with remodelling, actin, adhesion, node collapse, circumference
    binding, grid maps) on the FEniCSx engine, contact included, within the issue's 1 % at every
    step: as imported, and grown with TissueFolding's own rates of every element (case C's Fg:
    the same map, mesh and pinning), which separates the mechanics from the grid-map rules.
    Measured 6.2e-8 at most as imported (TissueFolding's float rates), 1.1e-10 with case C's
    rates (the bespoke engine's ratios to 1e-13)."""
    folder = tf_data / "reference" / "caseD_morphogenesis_full_04"
    rates = None if rates_from is None else reference_growth_rates(tf_data / "reference" / rates_from)
    engines = []

    def on_fenicsx(d):
        d["solver"] = {**d.get("solver", {}), "engine": "fenicsx"}

    def prepare(sim):
        engines.append(type(sim.model).__name__)
        if rates is not None:
            impose_growth_rates(sim, rates)

    times, positions = run_reference_case(folder, edit=on_fenicsx, prepare=prepare, data_dir=data_dir)
    assert engines == ["FenicsxEngine"]
    cmp = compare_positions(times, positions, read_reference_positions(folder))
    assert len(cmp.rows) == 42 and cmp.rows[1].max_error_um < 1e-12  # step 1: no growth yet
    ratios = np.array([r.ratio(cmp.floor_um) for r in cmp.rows[1:]])
    assert ratios[1] < (1e-7 if rates is None else 1e-10)  # step 2, measured 2.0e-8 / 3.6e-12
    assert ratios.max() < 0.01  # the target
    # what was measured over steps 2-41: 6.2e-8 as imported (TF's float rates), 1.1e-10 with them
    assert ratios[1:].max() < (9e-8 if rates is None else 1.6e-10)


def test_case_f_on_the_fenicsx_engine_at_every_step(tf_data, data_dir):
    """Case F (case D's modelinput on the 3-row mesh _06: ECM row, one columnar row, actin row;
    12 steps) on the FEniCSx engine: Fg equals TissueFolding's after every step (measured 6.6e-9)
    and the positions are within 3.3e-8 of its shape change at every step (the issue: 1 %)."""
    folder = tf_data / "reference" / "caseF_full_06"
    fg = {}

    def on_fenicsx(d):
        d["solver"] = {**d.get("solver", {}), "engine": "fenicsx"}

    def prepare(sim):
        assert type(sim.model).__name__ == "FenicsxEngine"
        step = sim.step

        def step_and_keep_fg():
            report = step()
            fg[report.step_index] = sim.state.growth_gradients.copy()
            return report

        sim.step = step_and_keep_fg

    times, positions = run_reference_case(folder, edit=on_fenicsx, prepare=prepare, data_dir=data_dir)
    table = np.loadtxt(folder / "Fg.csv", delimiter=",", skiprows=1)  # frame,time_s,element_id,Fg00..Fg22
    assert sorted(fg) == list(range(1, 13))
    for frame, ours in fg.items():
        rows = table[table[:, 0] == frame]
        tf = rows[np.argsort(rows[:, 2]), 3:].reshape(-1, 3, 3)
        assert np.abs(ours - tf).max() < 1e-8, frame  # the issue asks 1e-6
    cmp = compare_positions(times, positions, read_reference_positions(folder))
    assert len(cmp.rows) == 13
    ratios = np.array([r.ratio(cmp.floor_um) for r in cmp.rows[1:]])
    assert ratios.max() < 0.01  # the target
    assert ratios.max() < 4.6e-8  # measured 3.3e-8
