"""The importer's growth mapping: grid maps (files through the data directory, pinning,
interpolation, zRange, ApplyTo* flags), rings and clones; the imported 36 h example grows by its
first phase map."""

from __future__ import annotations

import numpy as np
import pytest

from morphofold.config import scenario_from_dict
from morphofold.io.tissuefolding import convert_modelinput
from morphofold.simulation.simulation import Simulation

HEAD = (
    "InputMeshParameters:\n  MeshInputMode(int-seeDocumentation): 4\n  MeshFile(full-path): a.mesh\n"
    "  symmetricInY(bool): 1\n"
    "TimeParameters:\n  TimeStep(sec): 600\n  SimulationLength(hour): 2\n"
)


def test_morphogenesis_36h_imports_its_grid_maps_and_grows_by_them(tf_data, data_dir):
    d, _ = convert_modelinput(tf_data / "modelinputs" / "morphogenesis_36h.modelinput",
                              mesh_file="tissuefolding/meshes/Exp48hr-noPeri_04.mesh", data_dir=data_dir)
    s = scenario_from_dict(d, "morphogenesis_36h", data_dir=data_dir)  # map files checked
    # the two z-only maps of the lateral ECM act on nothing (TissueFolding marks no lateral ECM)
    phases = ("48-64hr", "64-80hr", "80-96hr")
    assert [g.file for g in s.growth] == [f"tissuefolding/growth_maps/Growth{p}" for p in phases]
    assert all(g.positions == "pinned" and g.pin_times_s == (57600.0, 115200.0) for g in s.growth)
    sim = Simulation(s)
    sim.step()
    # TissueFolding's window rule: the first phase starts at InitialTime 10 s, after the start of
    # the first step (0 s), so that step does not grow at all
    np.testing.assert_array_equal(sim.state.growth_gradients, np.broadcast_to(np.eye(3), sim.state.growth_gradients.shape))
    sim.step()  # starts at 900 s, inside [10 s, 57600 s): grows for the whole 900 s
    pins = sim.state.extras["growth.pinned_rel_positions"]
    growing = sim.mesh.layer_mask("columnar", "apical_actin")
    actin = sim.mesh.layer_mask("apical_actin")
    rates, _ = sim.model.growth_sources[0].rates_and_angles(pins)
    rates[actin, 2] = 0.0  # TissueFolding's actin row grows in plane only (actin_z_growth = false)
    det_fg = np.linalg.det(sim.state.growth_gradients)
    assert np.allclose(det_fg[growing], np.exp(rates.sum(axis=1) * 0.25)[growing], rtol=1e-12)
    np.testing.assert_allclose(sim.state.growth_gradients[actin, 2, 2], 1.0, rtol=0, atol=1e-12)
    basal = sim.mesh.layer_mask("basal_ecm")
    np.testing.assert_array_equal(sim.state.growth_gradients[basal, 2, 2], 1.0)


def test_grid_options_ring_and_clone(tmp_path, data_dir):
    f = tmp_path / "g.modelinput"
    f.write_text(
        HEAD
        + "GrowthOptions:\n  NumberofGrowthFunctions(int): 2\n"
        "  GridGrowthsPinnedOnInitialMesh(bool): 0\n  PinningUpdateTimes(number-times(sec)): 1 3600\n"
        "  GridGrowthsInterpolationType(0=step,1=linear): 0\n"
        "  GrowthFunctionType(int-seeDocumentation): 3\n  InitialTime(sec): 0\n  FinalTime(sec): 3600\n"
        "  ApplyToColumnarLayer(bool): 1\n  ApplyToPeripodialMembrane(bool): 0\n  ApplyToBasalECM(bool): 0\n"
        "  ApplyToLateralECM(bool): 1\n  Filename(full-path): ../GrowthMaps/Growth48-64hr\n  zRange: 0.5 1.0\n"
        "  GrowthFunctionType(int-seeDocumentation): 2\n  InitialTime(sec): 600\n  FinalTime(sec): 7200\n"
        "  ApplyToColumnarLayer(bool): 1\n  ApplyToPeripodialMembrane(bool): 0\n  ApplyToBasalECM(bool): 0\n"
        "  ApplyToLateralECM(bool): 0\n  Centre: 30.0 0.0\n  InnerRadius: 30.0\n  OuterRadius: 40.0\n"
        "  MaxValue(fractionPerHour-DV,AP,AB): -0.062 -0.062 0\n  Angle(degrees): 10\n"
        "MutationOptions:\n  numberOfClones(int): 1\n"
        "  cloneInformation(double-relativeX,relativeY,micronRadius,usingAbsoluteGrowth(bool),"
        "growthRatePerHour_OR_growthFoldIncrease):\n"
        "  0.6 0.2 5 0 3.0\n"
    )
    d, warnings = convert_modelinput(f, data_dir=data_dir)
    assert d["growth"] == [
        {"type": "grid", "file": "tissuefolding/growth_maps/Growth48-64hr", "interpolation": "step", "z_range": [0.5, 1.0],
         "start_s": 0.0, "end_s": 3600.0, "layers": ["columnar"]},
        {"type": "ring", "centre_um": [30.0, 0.0], "inner_radius_um": 30.0, "outer_radius_um": 40.0,
         "rates_per_h": [-0.062, -0.062, 0.0], "angle_deg": 10.0, "start_s": 600.0, "end_s": 7200.0, "layers": ["columnar"]},
        {"type": "clone", "centre_rel": [0.6, 0.2], "radius_um": 5.0, "multiplier": 3.0},
    ]
    w = " ".join(warnings)
    # the lateral-ECM target is listed (no such layer in a .mesh without explicit ECM)
    assert "growth function 1 (line 13, type 3 grid map, mapped to growth[0] without these): ApplyToLateralECM(bool) = 1" in w
    for key in ("GridGrowthsInterpolationType", "PinningUpdateTimes", "GridGrowthsPinnedOnInitialMesh", "cloneInformation",
                "zRange"):
        assert key not in w
    s = scenario_from_dict(d, check_files=False)
    assert s.growth[0].z_range == (0.5, 1.0) and s.growth[2].multiplier == 3.0


@pytest.mark.parametrize(("clone", "listed"), [("0.6 0.2 5 1 0.05", True), ("1.6 0.2 5 0 2.0", True), ("0.6 0.2 5 0 2.0", False)])
def test_clones_that_morphofold_cannot_place_are_listed(tmp_path, clone, listed):
    f = tmp_path / "c.modelinput"
    f.write_text(HEAD + "MutationOptions:\n  numberOfClones(int): 1\n  cloneInformation(double-x): " + clone + "\n")
    d, warnings = convert_modelinput(f)
    assert ("cloneInformation" in " ".join(warnings)) is listed
    assert ("growth" in d) is (not listed)
