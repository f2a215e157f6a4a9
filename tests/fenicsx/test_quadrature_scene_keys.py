"""`[solver] quadrature_degree` and `[solver] volumetric_integration` (FEniCSx engine only)
reach the engine from a scene and change the answer as the quadrature says.

The scene is demos/accuracy_study.toml (a two-layer strip whose upper layer grows 0.1 % along x,
Timoshenko's bimetal curvature as the reference) on a 2 µm mesh (186 prisms, ~1 s a run).
"""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path

import pytest

from morphofold.config.errors import ScenarioError  # noqa: E402
from morphofold.config.loader import scenario_from_dict  # noqa: E402
from morphofold.fenicsx import dolfinx_compat  # noqa: F401  (DOLFINx through the compat module: it keeps VTK working)
from morphofold.simulation.simulation import Simulation  # noqa: E402
from morphofold.study.quantities import bilayer_analytic, bilayer_curvature  # noqa: E402

SCENE = Path(__file__).resolve().parents[2] / "demos" / "accuracy_study.toml"


def _scene(poisson_ratio: float = 0.0, **solver) -> dict:
    raw = tomllib.loads(SCENE.read_text(encoding="utf-8"))
    raw = copy.deepcopy(raw)
    raw["mesh"]["target_side_um"] = 2.0
    for m in raw["materials"]:
        m["poisson_ratio"] = poisson_ratio
    raw.setdefault("output", {})["pictures"] = False
    raw["solver"] = {**raw.get("solver", {}), **solver}
    return raw


def _curvature_error(raw: dict) -> tuple[float, Simulation]:
    scenario = scenario_from_dict(raw, str(SCENE), base_dir=str(SCENE.parent))
    sim = Simulation(scenario)
    sim.run()
    k = bilayer_curvature(scenario, sim.mesh, sim.positions_um)["curvature_per_um"]
    return k / bilayer_analytic(scenario) - 1.0, sim


def test_quadrature_degree_reaches_the_engine_and_under_integration_shows():
    spec_rule, sim = _curvature_error(_scene(engine="fenicsx"))
    assert sim.model.quadrature_degree is None
    degree_2, sim2 = _curvature_error(_scene(engine="fenicsx", quadrature_degree=2))
    degree_1, sim1 = _curvature_error(_scene(engine="fenicsx", quadrature_degree=1))
    assert (sim2.model.quadrature_degree, sim1.model.quadrature_degree) == (2, 1)
    # linear prisms lock in bending at this side (measured -15.2 %; docs/accuracy.md)
    assert -0.17 < spec_rule < -0.13
    # FFCx's degree-2 prism rule integrates what the spec's 6-point rule does: the same answer
    assert degree_2 == pytest.approx(spec_rule, abs=1e-9)
    # one point per cell under-integrates: hourglass modes soften the strip (measured +3.8 %,
    # 19 points above the 6-point rule)
    assert degree_1 - spec_rule > 0.15


def test_reduced_volumetric_integration_relieves_locking_only_where_there_is_a_volumetric_term():
    # nu = 0: lambda = 0, the volumetric terms vanish, the rule changes nothing
    full0, _ = _curvature_error(_scene(0.0, engine="fenicsx"))
    reduced0, sim = _curvature_error(_scene(0.0, engine="fenicsx", volumetric_integration="reduced"))
    assert sim.model.reduced_volumetric
    assert reduced0 == pytest.approx(full0, abs=1e-10)
    # nu = 0.45: the full rule locks (the strip bends less); at the centre it does not
    # (measured -22.0 % and -8.7 % against the nu = 0 formula)
    full, _ = _curvature_error(_scene(0.45, engine="fenicsx"))
    reduced, _ = _curvature_error(_scene(0.45, engine="fenicsx", volumetric_integration="reduced"))
    assert reduced - full > 0.10


@pytest.mark.parametrize("key, value, message", [
    ("quadrature_degree", 1, "key 'solver.quadrature_degree': needs engine = 'fenicsx'"),
    ("volumetric_integration", "reduced", "key 'solver.volumetric_integration': 'reduced' needs engine = 'fenicsx'"),
])
def test_the_bespoke_engine_refuses_the_fenicsx_only_keys(key, value, message):
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(_scene(engine="bespoke", **{key: value}), str(SCENE), base_dir=str(SCENE.parent))
    assert message in str(info.value) and "\n" not in str(info.value)


def test_the_bespoke_engine_takes_a_scene_with_the_lagged_factorization():
    """factorization_reuse says how the FEniCSx engine solves the same sub-step, not what it is: a
    scene that sets it (demos/wing_disc_ecm.toml does) runs on the bespoke engine by changing only
    its engine."""
    scenario = scenario_from_dict(_scene(engine="bespoke", factorization_reuse="lagged"), str(SCENE),
                                  base_dir=str(SCENE.parent))
    assert scenario.solver.engine == "bespoke" and scenario.solver.factorization_reuse == "lagged"
