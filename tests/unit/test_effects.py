"""Effects are opt-in (issue 13): a scene names its effects, a run builds and calls only those,
`morphofold validate` lists them with what they touch, the log and summary.json record them,
and bad effect input is a one-line error (exit 2)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from morphofold.cli.main import app
from morphofold.config import load_scenario, scenario_from_dict
from morphofold.config.errors import ScenarioError
from morphofold.simulation.simulation import Simulation

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tiny_scenario import tiny_scenario_toml  # noqa: E402

runner = CliRunner()
TINY = tiny_scenario_toml(end_s=1800.0, interval_s=1800.0, checkpoint_every=0)


def _scene(tmp_path: Path, extra: str) -> Path:
    path = tmp_path / "scene.toml"
    path.write_text(TINY + extra)
    return path


def _rectangle(**sections) -> dict:
    return {
        "scenario": {"name": "r"},
        "mesh": {"outline": "rectangle", "length_x_um": 12.0, "width_y_um": 6.0, "target_side_um": 3.0,
                 "half_domain": False, "layers": [{"name": "columnar", "thickness_um": 4.0, "rows": 2}]},
        "growth": [{"type": "uniform", "rates_per_h": [0.05, 0.0, 0.0]}],
        "time": {"end_h": 1.0, "step_h": 0.25},
        **sections,
    }


# --- defaults: mechanics and drag only ---------------------------------------------------------


def test_a_scene_without_effects_builds_no_contact_and_no_updater():
    sim = Simulation(scenario_from_dict(_rectangle()))
    assert sim.model.contact is None and sim.model.state_updaters == ()
    assert sim.model.reduced.slave_dofs.size == 0  # no rim condition unless named
    assert [e.name for e in _effects(sim)] == ["mechanics", "drag", "growth[0] uniform"]


def _effects(sim):
    from morphofold.simulation.effects import scenario_effects

    return scenario_effects(sim.scenario, sim.mesh, sim.model)


def test_no_contact_search_and_no_remodelling_callback_unless_named(monkeypatch):
    import morphofold.contact.model as contact_model
    from morphofold.simulation import remodelling

    calls = {"search": 0, "remodel": 0}
    search, remodel = contact_model.find_close_pairs, remodelling.ECMRemodelling.before_step

    def counting_search(*a, **k):
        calls["search"] += 1
        return search(*a, **k)

    def counting_remodel(self, *a, **k):
        calls["remodel"] += 1
        return remodel(self, *a, **k)

    monkeypatch.setattr(contact_model, "find_close_pairs", counting_search)
    monkeypatch.setattr(remodelling.ECMRemodelling, "before_step", counting_remodel)
    Simulation(scenario_from_dict(_rectangle(ecm={}))).run()  # an ECM layer, no remodelling, no contact
    assert calls == {"search": 0, "remodel": 0}
    named = _rectangle(ecm={"remodelling_half_life_h": 8.0}, contact={"packing": {}, "adhesion": {}})
    sim = Simulation(scenario_from_dict(named))
    sim.run()
    assert calls["remodel"] == 4  # once per step
    assert calls["search"] >= 2 * 4  # adhesion (each step) and packing (each sub-step)
    assert [type(u).__name__ for u in sim.model.state_updaters] == ["ECMRemodelling", "ContactModel"]


def test_each_contact_effect_is_its_own_switch():
    from morphofold.simulation.setup import contact_settings

    assert contact_settings(scenario_from_dict(_rectangle())) is None
    s = contact_settings(scenario_from_dict(_rectangle(contact={"packing": {"threshold_fraction": 0.3}})))
    assert (s.packing_on, s.adhesion_on, s.collapse_on, s.packing.threshold_fraction) == (True, False, False, 0.3)
    s = contact_settings(scenario_from_dict(_rectangle(contact={"collapse": True, "packing": False})))
    assert (s.packing_on, s.adhesion_on, s.collapse_on, s.collapse.edge_fraction) == (False, False, True, 0.1)


def test_remodelling_changes_the_ecm_and_only_the_ecm():
    # remodelling absorbs elastic strain into Fg of the ECM elements (eq. 20-23): the same scene
    # with and without it differs in the ECM's Fg; the other elements' Fg only follow the shape
    # (the growth axes rotate with the element), hundreds of times less
    plain = Simulation(scenario_from_dict(_rectangle(ecm={"lateral": False})))
    remodelled = Simulation(scenario_from_dict(_rectangle(ecm={"lateral": False, "remodelling_half_life_h": 0.5})))
    plain.run()
    remodelled.run()
    ecm = plain.mesh.layer_mask("basal_ecm")
    d = np.abs(plain.state.growth_gradients - remodelled.state.growth_gradients).max(axis=(1, 2))
    assert d[ecm].max() > 1e-4 and d[~ecm].max() < 1e-2 * d[ecm].max()


def test_the_state_updaters_are_the_registry_s_in_its_order():
    # the set-up builds a step's state updaters from the effect registry, the same table that
    # validate and summary.json list: each named effect with updaters gives them, in registry order
    from morphofold.simulation.effects import effects_registry
    from morphofold.simulation.remodelling import ECMRemodelling, ForceRelaxation
    from morphofold.simulation.setup import state_updaters

    scenario = scenario_from_dict(_rectangle(ecm={"lateral": False, "remodelling_half_life_h": 8.0},
                                             force_relaxation=[{"time_h": 0.5}]))
    sim = Simulation(scenario)
    assert [type(u) for u in sim.model.state_updaters] == [ForceRelaxation, ECMRemodelling]
    assert [type(u) for u in state_updaters(scenario, sim.mesh)] == [ForceRelaxation, ECMRemodelling]
    with_updaters = [e.name for e in effects_registry() if e.updaters is not None and e.named(scenario)]
    assert with_updaters == ["force_relaxation", "ecm_remodelling"]
    listed = [e.name for e in _effects(sim)]
    assert listed.index("force_relaxation") < listed.index("ecm_remodelling")
    # an effect that is not named builds nothing
    plain = scenario_from_dict(_rectangle())
    assert state_updaters(plain, Simulation(plain).mesh) == []


# --- validate, log, summary --------------------------------------------------------------------


def test_validate_lists_the_effects_that_will_run(tmp_path):
    plain = runner.invoke(app, ["validate", str(_scene(tmp_path, ""))])
    assert plain.exit_code == 0, plain.output
    lines = plain.stdout.splitlines()
    listed = lines[lines.index(next(line for line in lines if line.strip().startswith("effects"))) + 1:]
    assert [line.split()[0] for line in listed] == ["mechanics", "drag", "growth[0]", "symmetry_line", "circumference_no_bending"]
    assert "packing" not in plain.stdout
    named = runner.invoke(app, ["validate", str(_scene(tmp_path, "\n[contact.packing]\n[contact.collapse]\n"))])
    assert named.exit_code == 0, named.output
    assert "packing [contact.packing]:" in named.stdout and "surface nodes searched" in named.stdout
    assert "collapse [contact.collapse]:" in named.stdout and "element edges" in named.stdout
    assert "adhesion" not in named.stdout


def test_the_log_and_summary_record_the_effects(tmp_path):
    result = runner.invoke(app, ["run", str(_scene(tmp_path, "\n[contact.packing]\n")), "--out", str(tmp_path / "o"), "-q"])
    assert result.exit_code == 0, result.output
    doc = json.loads((tmp_path / "o" / "summary.json").read_text())
    names = [e["name"] for e in doc["effects"]]
    assert names == ["mechanics", "drag", "growth[0] uniform", "packing", "symmetry_line",
                     "circumference_no_bending"]
    assert all(e["touches"] > 0 for e in doc["effects"])
    log = (tmp_path / "o" / "log.txt").read_text()
    assert "effects: mechanics (" in log and "packing (" in log


# --- bad input ---------------------------------------------------------------------------------


@pytest.mark.parametrize("extra, key, words", [
    ("\n[contact.packing]\n[contact.packing]\n", None, "line"),  # named twice: TOML says where
    ("\n[contact]\npacking = true\n[contact.packing]\n", None, "line"),
    ("\n[contact.packin]\n", "contact.packin", "did you mean 'packing'"),
    ("\n[remodeling]\n", "remodeling", "unknown key"),
    ("\n[ecm]\nenabled = false\nremodelling_half_life_h = 8.0\n", "ecm.remodelling_half_life_h", "needs the ECM layer"),
    ("\n[actin]\nenabled = false\nyoungs_modulus_pa = 400.0\n", "actin.youngs_modulus_pa", "needs the actin layer"),
    ("\n[[force_relaxation]]\ntime_s = 900.0\n[[force_relaxation]]\ntime_h = 0.25\n",
     "force_relaxation[1].time_s", "named twice"),
    ("\n[[force_relaxation]]\ntime_h = 5.0\n", "force_relaxation[0].time_s", "never happen"),
    ("\n[contact]\npacking_threshold_fraction = 0.3\n", "contact.packing_threshold_fraction", "[contact.packing]"),
])
def test_bad_effects_are_one_line_errors_with_exit_2(tmp_path, extra, key, words):
    path = _scene(tmp_path, extra)
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    message = str(err.value)
    assert "\n" not in message and message.startswith(str(path)) and words in message
    if key is not None:
        assert f"'{key}'" in message
    result = runner.invoke(app, ["validate", str(path)])
    assert result.exit_code == 2 and len(result.stderr.strip().splitlines()) == 1


def test_a_resolved_dump_names_the_same_effects():
    import tomllib

    from morphofold.config.loader import dump_scenario_toml, scenario_hash

    named = scenario_from_dict(_rectangle(contact={"packing": {"saturation": 4.0}, "collapse": True}))
    again = scenario_from_dict(tomllib.loads(dump_scenario_toml(named)))
    assert again == named and scenario_hash(again) == scenario_hash(named)
    assert again.contact.packing_on and again.contact.collapse_on and not again.contact.adhesion_on
    assert scenario_hash(named) != scenario_hash(scenario_from_dict(_rectangle(contact={"packing": {"saturation": 4.0}})))
