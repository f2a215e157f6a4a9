"""Explicit ECM / actin layers, stiffness patterns (Fig. S2, S4), noise, and their scenario keys."""

from __future__ import annotations

import numpy as np
import pytest

from morphofold.config import ScenarioError, scenario_from_dict
from morphofold.config.loader import dump_scenario_toml, scenario_hash
from morphofold.io.tissuefolding_modelinput import convert_modelinput
from morphofold.simulation.remodelling import ECMRemodelling, ForceRelaxation
from morphofold.simulation.setup import build_engine, build_mesh

MESH_08 = "tissuefolding/meshes/Exp48hr-noPeri_08.mesh"


def _rectangle(**extra):
    return {
        "scenario": {"name": "t"},
        "mesh": {
            "outline": "rectangle", "length_x_um": 20.0, "width_y_um": 12.0, "target_side_um": 3.0,
            "layers": [
                {"name": "basal_ecm", "thickness_um": 0.5, "rows": 1},
                {"name": "columnar", "thickness_um": 6.0, "rows": 2},
                {"name": "apical_actin", "thickness_um": 0.5, "rows": 1},
            ],
        },
        **extra,
    }


def _counts(mesh) -> dict[str, int]:
    return {n: int(np.sum(mesh.element_layer == k)) for k, n in enumerate(mesh.layer_names)}


def test_layers_of_a_generated_mesh():
    s = scenario_from_dict(_rectangle(ecm={"youngs_modulus_pa": 1600.0}, actin={}))
    mesh = build_mesh(s)
    assert mesh.layer_names == ("basal_ecm", "lateral_ecm", "columnar", "apical_actin") == s.layer_names
    # independent count: in one row, triangles with a corner on the rectangle's outer edges
    # (x = min, x = max or y = max; y = 0 is the symmetry cut); 4 rows of equal triangles
    X = mesh.positions_um
    base = mesh.elements[:, :3]
    row0 = np.flatnonzero(np.all(X[base, 2] == 0.0, axis=1))
    x, y = X[base[row0], 0], X[base[row0], 1]
    edge = (np.abs(x - X[:, 0].min()) < 1e-9) | (np.abs(x - X[:, 0].max()) < 1e-9) | (np.abs(y - X[:, 1].max()) < 1e-9)
    n_tri, n_edge = row0.size, int(np.any(edge, axis=1).sum())
    assert mesh.num_elements == 4 * n_tri and 0 < n_edge < n_tri
    assert _counts(mesh) == {
        "basal_ecm": n_tri,
        "lateral_ecm": 3 * n_edge,
        "columnar": 2 * (n_tri - n_edge),
        "apical_actin": n_tri - n_edge,
    }
    model = build_engine(s, mesh)
    E = model.youngs_modulus_pa
    assert np.all(E[mesh.layer_mask("basal_ecm", "lateral_ecm")] == 1600.0)
    # actin without its own modulus keeps the default apical rule (100 Pa), the rest 25 Pa
    assert np.all(E[mesh.layer_mask("apical_actin")] == 100.0)
    assert np.all(E[mesh.layer_mask("columnar")] == 25.0)


def _read_mesh_file_independently(path):
    lines = path.read_text().split("\n")
    n = int(lines[0])
    nodes = np.array([[float(v) for v in ln.split()] for ln in lines[1 : n + 1]])
    m = int(lines[n + 1])
    elements = np.array([[int(v) for v in ln.split()[1:7]] for ln in lines[n + 2 : n + 2 + m]])
    return nodes, elements


def test_layers_of_the_tissuefolding_wing_disc_mesh(data_dir, tf_data):
    nodes, elements = _read_mesh_file_independently(tf_data / "meshes" / "Exp48hr-noPeri_08.mesh")
    x, y, z, placement, circ = nodes[:, 0], nodes[:, 1], nodes[:, 2], nodes[:, 3], nodes[:, 5] == 1
    # the circumference of the half disc: the file's flag, minus the symmetry cut y = 0 except
    # its two ends (the extreme x of the cut at each height)
    cut = y < 1e-6
    ends = np.zeros_like(cut)
    for level in np.unique(z):
        on = np.flatnonzero(cut & (z == level))
        ends[on[np.argmin(x[on])]] = ends[on[np.argmax(x[on])]] = True
    rim = circ & (~cut | ends)
    basal = np.any(placement[elements] == 0, axis=1) & ~np.any(placement[elements] == 1, axis=1)
    apical = np.any(placement[elements] == 1, axis=1) & ~np.any(placement[elements] == 0, axis=1)
    lateral = np.any(rim[elements], axis=1) & ~basal
    expected = {
        "basal_ecm": int(basal.sum()),
        "lateral_ecm": int(lateral.sum()),
        "columnar": int((~basal & ~lateral & ~apical).sum()),
        "apical_actin": int((apical & ~lateral).sum()),
    }
    # the file: 5 rows of 1088 prisms; 117 prisms per row touch the rim
    assert expected == {"basal_ecm": 1088, "lateral_ecm": 4 * 117, "columnar": 3 * 971, "apical_actin": 971}
    s = scenario_from_dict(
        {"scenario": {"name": "t", "data_dir": str(data_dir)}, "mesh": {"file": MESH_08}, "ecm": {}, "actin": {}}
    )
    assert _counts(build_mesh(s)) == expected
    # without a lateral ECM and without actin, only the basal row changes
    s2 = scenario_from_dict(
        {"scenario": {"name": "t", "data_dir": str(data_dir)}, "mesh": {"file": MESH_08}, "ecm": {"lateral": False}}
    )
    assert _counts(build_mesh(s2)) == {"basal_ecm": 1088, "columnar": 4 * 1088}


def test_explicit_ecm_needs_a_basal_row():
    d = _rectangle(ecm={})
    d["mesh"]["layers"] = [{"name": "columnar", "thickness_um": 6.0, "rows": 1}]
    with pytest.raises(ScenarioError, match="explicit ECM needs a basal element row"):
        build_mesh(scenario_from_dict(d))


def test_layer_selectors_know_the_explicit_layers():
    growth = [{"type": "uniform", "rates_per_h": [0.0, 0.0, 0.01], "layers": ["lateral_ecm"]}]
    s = scenario_from_dict({"scenario": {"name": "t"}, "mesh": {"outline": "circle"}, "ecm": {}, "growth": growth})
    assert s.layer_names == ("basal_ecm", "lateral_ecm", "columnar")
    with pytest.raises(ScenarioError, match="unknown layer 'lateral_ecm'"):
        scenario_from_dict({"scenario": {"name": "t"}, "mesh": {"outline": "circle"}, "growth": growth})


PATTERNS = {  # pattern -> placements that get ratio x the modulus
    "uniform": (),
    "apical": ("apical",),
    "midline": ("middle",),
    "apical_basal": ("apical", "basal"),
}


@pytest.mark.parametrize("pattern", sorted(PATTERNS))
def test_stiffness_patterns_give_the_moduli_their_ratios_say(pattern):
    d = _rectangle(stiffness={"pattern": pattern, "youngs_modulus_pa": 20.0, "ratio": 4.0, "poisson_ratio": 0.3})
    d["mesh"]["layers"] = [{"name": "columnar", "thickness_um": 8.0, "rows": 4}]
    s = scenario_from_dict(d)
    mesh = build_mesh(s)
    model = build_engine(s, mesh)
    names = np.array(["basal", "apical", "middle"])[mesh.element_placement]  # ElementPlacement codes
    stiff = np.isin(names, PATTERNS[pattern])
    assert np.all(model.youngs_modulus_pa[stiff] == 80.0)
    assert np.all(model.youngs_modulus_pa[~stiff] == 20.0)
    assert np.all(model.poisson_ratio == 0.3)
    assert {str(p) for p in names} == {"basal", "apical", "middle"}


def test_pattern_rules_then_materials_then_ecm():
    d = _rectangle(
        stiffness={"pattern": "apical", "youngs_modulus_pa": 25.0, "ratio": 4.0},
        materials=[{"layers": ["columnar"], "placements": ["middle"], "youngs_modulus_pa": 30.0, "poisson_ratio": 0.29}],
        ecm={"youngs_modulus_pa": 1600.0, "lateral": False},
        actin={"youngs_modulus_pa": 250.0},
    )
    s = scenario_from_dict(d)
    mesh = build_mesh(s)
    E = build_engine(s, mesh).youngs_modulus_pa
    assert np.all(E[mesh.layer_mask("basal_ecm")] == 1600.0)
    assert np.all(E[mesh.layer_mask("apical_actin")] == 250.0)
    assert np.all(E[mesh.layer_mask("columnar")] == 30.0)  # the columnar rows are all 'middle'


def test_pattern_without_materials_round_trips_through_the_dump(tmp_path):
    s = scenario_from_dict(_rectangle(stiffness={"pattern": "midline", "youngs_modulus_pa": 25.0, "ratio": 2.0}))
    assert s.materials == ()  # the default rules would override the pattern
    f = tmp_path / "s.toml"
    f.write_text(dump_scenario_toml(s))
    from morphofold.config import load_scenario

    again = load_scenario(f)
    assert again.material_rules() == s.material_rules() and scenario_hash(again) == scenario_hash(s)


@pytest.mark.parametrize(
    "stiffness, key",
    [
        ({"pattern": "apical"}, "stiffness.youngs_modulus_pa"),
        ({"youngs_modulus_pa": 10.0}, "stiffness.pattern"),
        ({"pattern": "apical", "youngs_modulus_pa": 10.0, "ratio": 0.0}, "stiffness.ratio"),
        ({"noise_percent": 100.0}, "stiffness.noise_percent"),
        ({"pattern": "stiffest"}, "stiffness.pattern"),
    ],
)
def test_bad_stiffness_sections_name_the_key(stiffness, key):
    with pytest.raises(ScenarioError) as err:
        scenario_from_dict(_rectangle(stiffness=stiffness))
    assert key in str(err.value)


def test_noise_is_seeded_reproducible_and_has_the_requested_spread(data_dir):
    def moduli(**noise):
        s = scenario_from_dict(
            {"scenario": {"name": "t", "data_dir": str(data_dir)}, "mesh": {"file": MESH_08},
             "ecm": {}, "stiffness": noise}
        )
        mesh = build_mesh(s)
        return mesh, build_engine(s, mesh).youngs_modulus_pa

    mesh, clean = moduli()
    _, a = moduli(noise_percent=10.0, noise_seed=7)
    _, b = moduli(noise_percent=10.0, noise_seed=7)
    _, c = moduli(noise_percent=10.0, noise_seed=8)
    np.testing.assert_array_equal(a, b)
    ecm = mesh.layer_mask("basal_ecm", "lateral_ecm")
    assert np.all(a[~ecm] != c[~ecm])
    np.testing.assert_array_equal(a[ecm], clean[ecm])  # the ECM has its own modulus, no noise
    rel = a[~ecm] / clean[~ecm] - 1.0  # 3884 samples of U(-0.1, 0.1)
    assert np.all(np.abs(rel) <= 0.1) and np.abs(rel).max() > 0.099
    # standard deviation 0.1/sqrt(3) = 0.0577; the sample std has a relative standard error of
    # 0.45/sqrt(N) = 0.7 % for a uniform law: 4 standard errors allowed
    assert abs(rel.std() / (0.1 / np.sqrt(3)) - 1.0) < 0.03
    assert abs(rel.mean()) < 4 * 0.0577 / np.sqrt(rel.size)


def test_ecm_remodelling_and_relaxation_scenario_keys():
    s = scenario_from_dict(
        _rectangle(ecm={"remodelling_half_life_h": 8.0}, force_relaxation=[{"time_h": 9.0}, {"time_s": 600.0}])
    )
    assert s.ecm.remodelling_half_life_s == 8 * 3600.0
    mesh = build_mesh(s)
    updaters = build_engine(s, mesh).state_updaters
    relax, remodel = updaters  # exactly the two named (no contact: not named)
    assert isinstance(relax, ForceRelaxation) and relax.times_s == (600.0, 32400.0)
    assert isinstance(remodel, ECMRemodelling) and remodel.half_life_s == 28800.0
    np.testing.assert_array_equal(remodel.element_mask, mesh.layer_mask("basal_ecm", "lateral_ecm"))
    with pytest.raises(ScenarioError, match="remodelling_half_life"):
        scenario_from_dict(_rectangle(ecm={"remodelling_half_life_h": 8.0, "remodelling_half_life_s": 1.0}))
    with pytest.raises(ScenarioError, match="ecm.remodelling_half_life_s"):
        scenario_from_dict(_rectangle(ecm={"remodelling_half_life_s": 0.0}))


def test_importer_maps_the_mechanics_of_morphogenesis_36h(tf_data):
    d, warnings = convert_modelinput(tf_data / "modelinputs" / "morphogenesis_36h.modelinput", mesh_file=MESH_08)
    assert d["materials"] == [
        {"youngs_modulus_pa": 25.0, "poisson_ratio": 0.29},
        {"placements": ["basal"], "youngs_modulus_pa": 25.0, "poisson_ratio": 0.29},
        {"placements": ["apical"], "youngs_modulus_pa": 100.0, "poisson_ratio": 0.29},
    ]
    # no AddLateralECM: TissueFolding marks no element lateral ECM; its ECM has Poisson ratio 0 and
    # its actin row no modulus of its own: the rules by placement in the cell layer give it
    # (placement_above_ecm; cases D and F, docs/verification.md)
    assert d["ecm"] == {"youngs_modulus_pa": 1600.0, "remodelling_half_life_s": 8 * 3600.0, "lateral": False,
                        "poisson_ratio": 0.0}
    assert d["actin"] == {"enabled": True}
    assert d["tissuefolding_compat"]["placement_above_ecm"] is True
    assert "stiffness" not in d  # Noise 0
    joined = "\n".join(warnings)
    assert "ExplicitECMOptions" not in joined and "ExplicitActinOptions" not in joined
    # the full-options file: 400 Pa, 1 h, lateral ECM on, its thickness reported as not mapped
    d2, w2 = convert_modelinput(tf_data / "modelinputs" / "paperversion_full_options.modelinput", mesh_file=MESH_08)
    assert d2["ecm"]["youngs_modulus_pa"] == 400.0 and d2["ecm"]["remodelling_half_life_s"] == 3600.0
    assert "actin" not in d2
    assert "LateralECMThickness(microns) = 0.2" in "\n".join(w2)


def _with_stiffness_line_edited(tf_data, out, old: str, new: str):
    """morphogenesis_36h.modelinput written to ``out`` with ``old`` -> ``new`` on its stiffness line
    (the one holding YoungsModulusApical)."""
    text = (tf_data / "modelinputs" / "morphogenesis_36h.modelinput").read_text()
    line = next(ln for ln in text.splitlines() if "YoungsModulusApical" in ln)
    assert old in line
    out.write_text(text.replace(line, line.replace(old, new)))
    return out


def test_importer_warns_where_the_cell_row_moduli_are_not_known(tf_data, tmp_path):
    """Cases D and F fix TissueFolding's moduli of the cell rows on its ECM where YoungsModulusBasal
    = -Mid (25 Pa); where they differ, which rows take the basal one is not known: the import says
    so. A stiffer apical modulus alone is fixed by case F (the actin row takes it) and not warned."""
    f = _with_stiffness_line_edited(tf_data, tmp_path / "stiff_apical.modelinput",
                                    "YoungsModulusApical: 100.0", "YoungsModulusApical: 200.0")
    d, warnings = convert_modelinput(f, mesh_file=MESH_08)
    assert d["actin"] == {"enabled": True}
    assert not any("only approximated" in w for w in warnings)
    f = _with_stiffness_line_edited(tf_data, tmp_path / "stiff_basal.modelinput",
                                    "YoungsModulusBasal: 25.0", "YoungsModulusBasal: 50.0")
    d, warnings = convert_modelinput(f, mesh_file=MESH_08)
    approx = next(w for w in warnings if "only approximated" in w)
    assert "ThereIsExplicitECM = 1" in approx and "(25, 50 Pa)" in approx


def test_importer_maps_youngs_modulus_noise(tf_data, tmp_path):
    f = _with_stiffness_line_edited(tf_data, tmp_path / "noisy.modelinput", "Noise(%-int): 0", "Noise(%-int): 5")
    d, warnings = convert_modelinput(f, mesh_file=MESH_08)
    assert d["stiffness"] == {"noise_percent": 5.0, "noise_seed": 0}
    assert "noise_seed 0" in "\n".join(warnings)
