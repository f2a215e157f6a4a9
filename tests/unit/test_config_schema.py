"""Scenario schema: defaults, time-unit resolution, derived values, dump/load round trip, hash."""

from __future__ import annotations

import copy
import os
import tomllib
from pathlib import Path

import pytest
from pydantic import ValidationError

from morphofold.config import (
    FileMesh,
    Layer,
    OutlineMesh,
    Scenario,
    ScenarioError,
    ScenarioInfo,
    TimeSettings,
    UniformGrowth,
    dump_scenario_toml,
    load_scenario,
    scenario_from_dict,
    scenario_hash,
)
from morphofold.config.loader import data_path_keys, format_toml
from morphofold.config.schema import FILE_MESH_LAYER

SCENARIOS = Path(__file__).parent / "scenarios"
FIXTURES = sorted(SCENARIOS.glob("*.toml"))


def minimal(**sections):
    return {"scenario": {"name": "t"}, "mesh": {"outline": "ellipse"}, **sections}


def test_fixtures_present():
    assert {p.name for p in FIXTURES} >= {"layered_compartments.toml", "wing_disc_file_mesh.toml"}


def test_defaults_are_the_morphogenesis_36h_values(tf_data):
    """Defaults come from morphogenesis_36h.modelinput: E apical 100, basal/mid 25 Pa, ν 0.29,
    drag 16000 / 10 Pa·s/µm, dt 900 s. Read the numbers from the file, not from memory."""
    text = (tf_data / "modelinputs" / "morphogenesis_36h.modelinput").read_text()
    assert "YoungsModulusApical: 100.0" in text and "YoungsModulusBasal: 25.0" in text
    assert "YoungsModulusMid: 25.0" in text and "PoissonsRatio: 0.29" in text
    assert "DiscProperApicalExternalViscosity: 16000.0" in text
    assert "DiscProperBasalExternalViscosity: 10.0" in text and "TimeStep(sec): 900" in text

    s = scenario_from_dict(minimal())
    modulus = {}
    for placement in ("apical", "basal", "middle"):
        rule = [r for r in s.materials if r.matches(layer="columnar", compartment="tissue", placement=placement)][-1]
        modulus[placement] = (rule.youngs_modulus_pa, rule.poisson_ratio)
    assert modulus == {"apical": (100.0, 0.29), "basal": (25.0, 0.29), "middle": (25.0, 0.29)}
    assert (s.drag.apical_pa_s_per_um, s.drag.basal_pa_s_per_um) == (16000.0, 10.0)
    assert s.time.step_s == 900.0
    assert s.solver.update_tolerance_um == 1e-8
    assert s.analysis.fold_distance_um == 3.0
    assert s.boundary.symmetry_y_fixed is True  # a half mesh comes with its symmetry line
    assert s.boundary.circumference_no_bending is False  # an effect: off unless the scene names it
    assert isinstance(s.mesh, OutlineMesh) and s.mesh.half_domain
    assert s.mesh.layer_names == ("columnar",) and s.mesh.compartment_names == ("tissue",)


@pytest.mark.parametrize(
    ("hours", "seconds"),
    [
        ({"start_h": 48.0, "end_h": 84.0, "step_h": 0.25}, {"start_s": 172800.0, "end_s": 302400.0, "step_s": 900.0}),
        ({"start_h": 0, "end_h": 10, "step_h": 0.5}, {"start_s": 0, "end_s": 36000, "step_s": 1800}),
        ({"start_h": 1.5, "end_s": 9000.0, "step_h": 0.125}, {"start_s": 5400.0, "end_s": 9000.0, "step_s": 450.0}),
    ],
)
def test_time_in_hours_or_seconds_resolves_to_the_same_seconds(hours, seconds):
    a = scenario_from_dict(minimal(time=hours))
    b = scenario_from_dict(minimal(time=seconds))
    assert a.time == b.time
    assert (a.time.start_s, a.time.end_s, a.time.step_s) == tuple(float(seconds[k]) for k in ("start_s", "end_s", "step_s"))
    assert a.time.step_h == pytest.approx(a.time.step_s / 3600.0)
    assert scenario_hash(a) == scenario_hash(b)


def test_growth_and_output_times_in_hours():
    growth = {"type": "uniform", "rates_per_h": [0.01, 0.02, 0.0]}
    a = scenario_from_dict(minimal(growth=[{**growth, "start_h": 2, "end_h": 4.5}], output={"interval_h": 0.5}))
    b = scenario_from_dict(minimal(growth=[{**growth, "start_s": 7200, "end_s": 16200}], output={"interval_s": 1800}))
    assert a == b
    assert a.growth[0].start_s == 7200.0 and a.growth[0].end_s == 16200.0
    assert a.output.interval_s == 1800.0
    open_ended = scenario_from_dict(minimal(growth=[growth]))
    assert open_ended.growth[0].end_s is None and open_ended.growth[0].end_or_inf_s == float("inf")


def test_models_are_frozen_and_reject_unknown_keys():
    s = scenario_from_dict(minimal())
    with pytest.raises(ValidationError):
        s.time.step_s = 1.0  # type: ignore[misc]
    with pytest.raises(ValidationError):
        Scenario.model_validate(minimal(extra_section={}))
    with pytest.raises(TypeError):
        OutlineMesh("ellipse")  # type: ignore[misc]  # keyword-only


def test_circle_width_defaults_to_its_length():
    s = scenario_from_dict(minimal(mesh={"outline": "circle", "length_x_um": 50.0}))
    assert s.mesh.width_y_um == 50.0
    assert scenario_from_dict(minimal(mesh={"outline": "ellipse", "length_x_um": 50.0})).mesh.width_y_um == 46.0


def test_symmetry_line_fixing_follows_the_mesh_unless_given():
    whole = scenario_from_dict(minimal(mesh={"outline": "ellipse", "half_domain": False}))
    assert whole.boundary.symmetry_y_fixed is False
    half = scenario_from_dict(minimal(mesh={"outline": "ellipse", "half_domain": True}))
    assert half.boundary.symmetry_y_fixed is True
    free = scenario_from_dict(minimal(boundary={"symmetry_y_fixed": False}))
    assert free.boundary.symmetry_y_fixed is False


def test_layer_placements_follow_the_node_rule():
    s = load_scenario(SCENARIOS / "layered_compartments.toml")
    assert s.mesh.layer_placements() == {
        "ecm": ("basal",),
        "columnar": ("middle",),
        "actin": ("apical",),
    }
    one_row = scenario_from_dict(minimal(mesh={"outline": "ellipse", "layers": [{"name": "a", "thickness_um": 5.0}]}))
    assert one_row.mesh.layer_placements() == {"a": ("middle",)}
    assert one_row.mesh.thickness_um == 5.0


def test_material_rules_later_override_earlier():
    s = load_scenario(SCENARIOS / "layered_compartments.toml")

    def modulus(layer, compartment, placement):
        rules = [r for r in s.materials if r.matches(layer=layer, compartment=compartment, placement=placement)]
        return rules[-1].youngs_modulus_pa

    assert modulus("ecm", "notum", "basal") == 1600.0
    assert modulus("actin", "pouch", "apical") == 100.0
    assert modulus("columnar", "notum", "middle") == 25.0
    assert modulus("columnar", "hinge", "middle") == 30.0


def test_drag_overrides_per_compartment():
    s = load_scenario(SCENARIOS / "layered_compartments.toml")
    assert s.drag.coefficients("pouch") == (8000.0, 10.0)
    assert s.drag.coefficients("notum") == (16000.0, 10.0)


def test_file_mesh_has_the_columnar_layer(tf_data):
    s = load_scenario(SCENARIOS / "wing_disc_file_mesh.toml")
    assert isinstance(s.mesh, FileMesh) and s.mesh.layer_names == (FILE_MESH_LAYER,)
    assert s.data_path(s.mesh.file) == (tf_data / "meshes" / "Exp48hr-noPeri_04.mesh").resolve()
    assert data_path_keys(s) == [("mesh.file", "tissuefolding/meshes/Exp48hr-noPeri_04.mesh")]


@pytest.mark.parametrize("path", FIXTURES, ids=lambda p: p.name)
def test_dump_load_round_trip(path, tmp_path):
    s = load_scenario(path)
    text = dump_scenario_toml(s)
    out = tmp_path / "resolved.toml"
    out.write_text(text)
    again = load_scenario(out)
    assert again == s
    assert scenario_hash(again) == scenario_hash(s)
    assert dump_scenario_toml(again) == text  # the resolved form is a fixed point
    # The dump is resolved: hours are gone, every section is present ([fit], what
    # `morphofold fit` fits, only when the scene has one).
    parsed = tomllib.loads(text)
    assert set(parsed) == set(Scenario.model_fields) - ({"fit"} if s.fit is None else set())
    assert "end_h" not in text and "interval_h" not in text


def test_dump_round_trip_of_a_minimal_scenario_keeps_defaults_explicit():
    s = scenario_from_dict(minimal())
    parsed = tomllib.loads(dump_scenario_toml(s))
    assert parsed["time"] == {"start_s": 0.0, "end_s": 36000.0, "step_s": 900.0}
    assert parsed["mesh"]["layers"] == [{"name": "columnar", "thickness_um": 12.5, "rows": 2}]
    assert scenario_from_dict(parsed) == s


def test_hash_is_stable_and_sensitive():
    s = scenario_from_dict(minimal())
    h = scenario_hash(s)
    assert len(h) == 64 and int(h, 16) >= 0
    # Same scenario written differently: defaults spelt out, keys reordered.
    spelt = minimal(time={"step_s": 900.0, "end_s": 36000.0, "start_s": 0.0}, drag={"basal_pa_s_per_um": 10.0})
    assert scenario_hash(scenario_from_dict(spelt)) == h
    # Any change of a value changes it.
    assert scenario_hash(scenario_from_dict(minimal(time={"step_s": 450.0}))) != h
    assert scenario_hash(scenario_from_dict(minimal(drag={"basal_pa_s_per_um": 11.0}))) != h
    # the quadrature changes the answer (the engine alone does not: both have the spec's rule)
    assert scenario_hash(scenario_from_dict(minimal(solver={"quadrature_degree": 3}))) != h
    assert scenario_hash(scenario_from_dict(minimal(solver={"volumetric_integration": "reduced"}))) != h
    assert scenario_hash(scenario_from_dict(minimal(solver={"engine": "bespoke"}))) == h
    # The data directory says where inputs are, not what is simulated.
    with_dir = scenario_from_dict(minimal(scenario={"name": "t", "data_dir": "/"}))
    assert with_dir.scenario.data_dir == "/" and scenario_hash(with_dir) == h


def test_hash_known_value_guards_canonical_form():
    """A change of the canonical form (key names, defaults, serialisation) must be deliberate:
    update this value and bump _HASH_VERSION together."""
    s = scenario_from_dict(minimal())
    assert scenario_hash(s) == EXPECTED_MINIMAL_HASH


def test_load_records_the_data_dir_used(tf_data, tmp_path):
    data_root = tf_data.parent
    s = load_scenario(SCENARIOS / "wing_disc_file_mesh.toml", data_dir=data_root)
    assert s.scenario.data_dir == str(data_root.resolve())
    # A relative data_dir in the file is taken from the file's folder.
    d = tomllib.loads((SCENARIOS / "wing_disc_file_mesh.toml").read_text())
    d["scenario"]["data_dir"] = os.path.relpath(data_root, tmp_path)
    f = tmp_path / "s.toml"
    f.write_text(format_toml(d))
    assert load_scenario(f).scenario.data_dir == str(data_root.resolve())


def test_models_can_be_built_in_python():
    s = Scenario(
        scenario=ScenarioInfo(name="py"),
        mesh=OutlineMesh(outline="circle", length_x_um=40.0, half_domain=False,
                         layers=[Layer(name="a", thickness_um=5.0, rows=3)]),
        growth=[UniformGrowth(type="uniform", rates_per_h=[0.01, 0.01, 0.0], end_h=2.0)],
        time=TimeSettings(end_h=2.0, step_h=0.25),
    )
    assert s.mesh.width_y_um == 40.0 and s.boundary.symmetry_y_fixed is False
    assert s.growth[0].end_s == 7200.0 and s.time.num_steps == 8
    assert scenario_from_dict(tomllib.loads(dump_scenario_toml(s))) == s


def test_check_files_false_skips_missing_data():
    d = minimal(mesh={"file": "nowhere/x.mesh"})
    assert scenario_from_dict(d, check_files=False).mesh.file == "nowhere/x.mesh"
    with pytest.raises(ScenarioError):
        scenario_from_dict(d)


def test_input_dict_is_not_modified():
    d = minimal(time={"step_h": 0.25}, mesh={"outline": "circle"},
                growth=[{"type": "uniform", "rates_per_h": [0, 0, 0], "end_h": 1}])
    before = copy.deepcopy(d)
    scenario_from_dict(d)
    assert d == before


EXPECTED_MINIMAL_HASH = "887d0be579a00bf26275d8f719ca3789a65009bf2dfc5d6979491076101ccb86"
