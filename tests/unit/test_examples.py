"""Every example runs (shortened where it is long) and shows the physics it is there for; the
README's Python example runs as written."""

from __future__ import annotations

import os
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest

from morphofold.config import load_scenario, scenario_from_dict
from morphofold.plot.tissue import fold_depth_um, midline_profile
from morphofold.simulation.simulation import Simulation

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "demos"
NAMES = (
    "default", "wing_disc_fold", "uniform_disc", "bilayer_curl", "tissuefolding_48h",
    "wing_disc_uniform", "wing_disc_experimental", "wing_disc_clone", "wing_disc_ecm",
)


def example(name: str, **sections) -> Simulation:
    """The example with some sections replaced (e.g. a shorter [time])."""
    d = tomllib.loads((EXAMPLES / f"{name}.toml").read_text())
    for section, values in sections.items():
        d[section] = values
    return Simulation(scenario_from_dict(d, f"{name}.toml", base_dir=EXAMPLES))


def apical_area_um2(sim: Simulation) -> float:
    m, x = sim.mesh, sim.positions_um
    tri = m.elements[m.element_has_exposed_apical_face][:, 3:]
    return 0.5 * float(np.linalg.norm(np.cross(x[tri[:, 1]] - x[tri[:, 0]], x[tri[:, 2]] - x[tri[:, 0]]), axis=1).sum())


def test_every_example_validates():
    assert sorted(p.stem for p in EXAMPLES.glob("*.toml")) == sorted(NAMES)
    for name in NAMES:
        s = load_scenario(EXAMPLES / f"{name}.toml")
        assert s.scenario.name == name


def test_uniform_disc_area_grows_as_the_growth(tmp_path):
    sim = example("uniform_disc", time={"end_h": 4.0, "step_h": 0.5})
    a0 = apical_area_um2(sim)
    sim.run()
    rx, ry, _ = sim.scenario.growth[0].rates_per_h
    expected = np.exp((rx + ry) * 4.0)  # stress-free growth: the area follows Fg exactly
    assert apical_area_um2(sim) / a0 == pytest.approx(expected, rel=2e-3)


def fit_circle(x: np.ndarray, z: np.ndarray) -> tuple[float, float]:
    """Radius and centre height of the least-squares circle through (x, z)."""
    a = np.column_stack([x, z, np.ones_like(x)])
    c = np.linalg.lstsq(a, x**2 + z**2, rcond=None)[0]
    xc, zc = c[0] / 2, c[1] / 2
    return float(np.sqrt(c[2] + xc**2 + zc**2)), float(zc)


def test_bilayer_curls_with_the_growing_layer_outside():
    sim = example("bilayer_curl", time={"end_h": 1.0, "step_h": 0.5})
    sim.run()
    ref, x = sim.mesh.positions_um, sim.positions_um
    interface = np.isclose(ref[:, 2], 3.0) & (np.abs(ref[:, 0]) < 40.0)  # away from the free ends
    radius, centre_z = fit_circle(x[interface, 0], x[interface, 2])
    assert centre_z < x[interface, 2].min()  # centre of curvature below: ends down, upper layer convex
    top = np.isclose(ref[:, 2], 6.0)
    assert x[top & (np.abs(ref[:, 0]) > 49.0), 2].max() < x[top & (np.abs(ref[:, 0]) < 1.0), 2].min()
    eps = np.exp(sim.scenario.growth[0].rates_per_h[0] * 1.0) - 1.0
    timoshenko = 1.5 * eps / 6.0  # equal layers: 6 eps (1 + 1)^2 / (h (3 (1 + 1)^2 + 2 * 2))
    # linear prisms are stiffer in bending by ~side^2 / (2 h^2) = 9 % (shear locking)
    assert (1.0 / radius) / timoshenko == pytest.approx(0.92, abs=0.05)


def fold(sim: Simulation) -> tuple[float, float]:
    """Fold depth (µm) and the reference x of the deepest apical midline point."""
    prof = midline_profile(sim.mesh, sim.positions_um)
    on_line = sim.mesh.node_on_symmetry_line & (sim.mesh.node_surface == 1)
    nodes = np.flatnonzero(on_line)[np.argsort(sim.mesh.positions_um[on_line, 0], kind="stable")]
    return fold_depth_um(prof), float(sim.mesh.positions_um[nodes[np.argmin(prof.apical_z_um)], 0])


def hinge_x_range(sim: Simulation) -> tuple[float, float]:
    hinge = sim.mesh.compartment_mask("hinge")
    xs = sim.mesh.element_centres_um()[hinge, 0]
    return float(xs.min()), float(xs.max())


@pytest.mark.parametrize(
    ("name", "hours", "step_h", "min_depth_um"), [("default", 4.0, 1.0, 1.0), ("wing_disc_fold", 3.0, 0.5, 0.6)]
)
def test_wing_disc_folds_at_the_hinge(name, hours, step_h, min_depth_um):
    sim = example(name, time={"end_h": hours, "step_h": step_h})
    sim.run()
    depth, where = fold(sim)
    lo, hi = hinge_x_range(sim)
    assert depth > min_depth_um
    assert lo - 3.0 < where < hi + 3.0  # the fold is in the hinge (within a triangle side)


def test_tissuefolding_48h_grows_and_lags_behind_its_growth(data_dir):
    sim = example("tissuefolding_48h", time={"end_h": 4.0, "step_h": 0.5})
    assert sim.mesh.num_elements == 204
    a0 = apical_area_um2(sim)
    sim.run()
    rx, ry, _ = sim.scenario.growth[0].rates_per_h
    ratio = apical_area_um2(sim) / a0
    # the apical drag (16000 Pa s/µm) holds the apical surface back: it grows, but less than Fg
    assert 1.1 < ratio < np.exp((rx + ry) * 4.0)
    assert fold_depth_um(midline_profile(sim.mesh, sim.positions_um)) > 0.5  # and bends into a bowl


def test_wing_disc_uniform_grows_its_apical_surface(data_dir):
    sim = example("wing_disc_uniform", time={"start_h": 48.0, "end_h": 49.0, "step_h": 0.5})
    a0 = apical_area_um2(sim)
    sim.run()
    rx, ry, _ = sim.scenario.growth[0].rates_per_h
    assert np.allclose(np.linalg.det(sim.state.growth_gradients), np.exp((rx + ry) * 1.0), rtol=1e-12)
    assert 1.0 < apical_area_um2(sim) / a0 < np.exp((rx + ry) * 1.0)


def map_growth_exponent(sim, source_index: int, hours: float) -> np.ndarray:
    """(E,) tr(r) t of a grid source at the pinned positions: det Fg = exp of it."""
    from morphofold.growth.pinning import PINNED_REL_POSITIONS_KEY

    src = sim.model.growth_sources[source_index]
    src = getattr(src, "inner", src)
    rates, _ = src.rates_and_angles(sim.state.extras[PINNED_REL_POSITIONS_KEY])
    return rates.sum(axis=1) * hours


def test_wing_disc_experimental_grows_by_the_first_phase_map_at_its_pins(data_dir):
    sim = example("wing_disc_experimental", time={"start_h": 48.0, "end_h": 49.0, "step_h": 0.5})
    assert [g.file.rsplit("/", 1)[1] for g in sim.scenario.growth] == ["Growth48-64hr", "Growth64-80hr", "Growth80-96hr"]
    sim.run()
    pins = sim.state.extras["growth.pinned_rel_positions"]
    assert np.array_equal(pins, sim.model.element_centres_relative(sim.mesh.positions_um))  # taken at 48 h
    expected = np.exp(map_growth_exponent(sim, 0, 1.0))
    assert np.allclose(np.linalg.det(sim.state.growth_gradients), expected, rtol=1e-12)
    assert expected.max() / expected.min() > 1.02  # the map is not uniform


def test_wing_disc_clone_grows_three_times_as_fast(data_dir):
    sim = example("wing_disc_clone", time={"start_h": 48.0, "end_h": 49.0, "step_h": 0.5})
    sim.run()
    clone = sim.model.growth_sources[0].element_mask
    assert 2 <= clone.sum() <= 12  # a ~4 µm disc at 4 µm resolution, both rows
    factor = np.where(clone, sim.scenario.growth[2].multiplier, 1.0)
    expected = np.exp(factor * map_growth_exponent(sim, 0, 1.0))
    assert np.allclose(np.linalg.det(sim.state.growth_gradients), expected, rtol=1e-12)


def test_wing_disc_ecm_runs_with_its_membrane(data_dir):
    sim = example("wing_disc_ecm", time={"start_h": 48.0, "end_h": 48.5, "step_s": 900.0})
    m = sim.mesh
    counts = {n: int(np.sum(m.element_layer == k)) for k, n in enumerate(m.layer_names)}
    assert counts == {"basal_ecm": 1088, "lateral_ecm": 468, "columnar": 2913, "apical_actin": 971}
    E = sim.model.youngs_modulus_pa
    ecm = m.layer_mask("basal_ecm", "lateral_ecm")
    assert np.all(E[ecm] == 1600.0) and np.all(E[m.layer_mask("apical_actin")] == 100.0)
    assert np.all(E[m.layer_mask("columnar") & (m.element_placement == 2)] == 25.0)
    reports = sim.run()
    assert len(reports) == 2 and sim.time_s == 48.5 * 3600.0
    fg = sim.state.growth_gradients
    # the basal ECM does not grow; it remodels (Fg != I after the second step) in plane only
    basal = m.layer_mask("basal_ecm")
    assert np.abs(fg[basal] - np.eye(3)).max() > 1e-5
    np.testing.assert_array_equal(fg[basal, 2, 2], 1.0)
    # the lateral ECM grows in z only, by its z-only map (remodelling leaves Fg_zz alone)
    lateral = m.layer_mask("lateral_ecm")
    assert np.all(fg[lateral, 2, 2] > 1.0)
    z_map = sim.model.growth_sources[3]
    rates, _ = z_map.rates_and_angles(sim.state.extras["growth.pinned_rel_positions"])
    np.testing.assert_allclose(fg[lateral, 2, 2], np.exp(rates[lateral, 2] * 0.5), rtol=1e-12)


def readme_python() -> str:
    text = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert blocks, "README has no python example"
    return blocks[0]


def test_readme_python_example_runs(tmp_path, capsys, monkeypatch):
    code = readme_python()
    assert len(code.strip().splitlines()) <= 12
    monkeypatch.chdir(tmp_path)
    os.symlink(EXAMPLES, tmp_path / "demos")
    exec(compile(code, "README.md", "exec"), {})
    out = capsys.readouterr().out
    assert "Newton iterations" in out
    assert (tmp_path / "outputs").is_dir()
