"""`[solver] engine = "fenicsx"` through the scenario, the Simulation API and the CLI."""

from __future__ import annotations

import numpy as np

from morphofold.fenicsx import dolfinx_compat  # noqa: E402,F401  (DOLFINx through the compat module: it keeps VTK working)

from typer.testing import CliRunner  # noqa: E402

from tiny_scenario import tiny_scenario_toml  # noqa: E402

from morphofold.cli.main import app  # noqa: E402
from morphofold.config.loader import load_scenario  # noqa: E402
from morphofold.fenicsx.engine import FenicsxEngine  # noqa: E402
from morphofold.simulation.simulation import Simulation  # noqa: E402

NO_CONTACT = ""  # contact is off unless the scene names it
CONTACT = "\n[contact.packing]\n[contact.adhesion]\n[contact.collapse]\n"


def _scene(tmp_path, engine: str, contact: str = NO_CONTACT, petsc: str = "") -> str:
    path = tmp_path / f"tiny_{engine}.toml"
    path.write_text(tiny_scenario_toml(end_s=1800.0, interval_s=1800.0, checkpoint_every=0)
                    + f'\n[solver]\nengine = "{engine}"\n{petsc}' + contact)
    return str(path)


def test_both_engines_run_the_same_scenario_to_the_same_state(tmp_path):
    petsc = 'petsc_options = {pc_type = "cholesky"}\n'
    fx = Simulation(load_scenario(_scene(tmp_path, "fenicsx", petsc=petsc)))
    bs = Simulation(load_scenario(_scene(tmp_path, "bespoke")))
    assert isinstance(fx.model, FenicsxEngine) and fx.model.petsc_options["pc_type"] == "cholesky"
    fx.run()
    bs.run()
    displacement = np.abs(bs.positions_um - bs.mesh.positions_um).max()
    assert displacement > 1e-2
    # same forms, same quadrature, same convergence test: the same Newton iterates (measured 1e-14)
    assert [r.newton_iterations for r in fx.reports] == [r.newton_iterations for r in bs.reports]
    assert np.abs(fx.positions_um - bs.positions_um).max() <= 1e-10 * displacement
    assert np.allclose(fx.cauchy_stress_pa, bs.cauchy_stress_pa, rtol=1e-9, atol=1e-9)


def test_a_contact_scene_runs_on_the_fenicsx_engine_as_on_the_bespoke_one(tmp_path):
    fx = Simulation(load_scenario(_scene(tmp_path, "fenicsx", contact=CONTACT)))
    bs = Simulation(load_scenario(_scene(tmp_path, "bespoke", contact=CONTACT)))
    assert fx.model.contact is not None and fx.model.contact in fx.model.state_updaters
    fx.run()
    bs.run()
    displacement = np.abs(bs.positions_um - bs.mesh.positions_um).max()
    assert np.abs(fx.positions_um - bs.positions_um).max() <= 1e-10 * displacement
    assert [r.counts for r in fx.reports] == [r.counts for r in bs.reports]


def test_morphofold_run_works_on_the_fenicsx_engine(tmp_path):
    result = CliRunner().invoke(app, ["run", _scene(tmp_path, "fenicsx"), "--out", str(tmp_path / "out")])
    assert result.exit_code == 0, result.stderr
    assert (tmp_path / "out" / "final.vtu").exists()


def test_the_engine_does_not_change_the_scenario_hash(tmp_path):
    """Both engines simulate the same thing: a checkpoint of one resumes on the other."""
    from morphofold.config.loader import scenario_hash

    assert scenario_hash(load_scenario(_scene(tmp_path, "fenicsx", petsc='petsc_options = {pc_type = "cholesky"}\n'))) \
        == scenario_hash(load_scenario(_scene(tmp_path, "bespoke")))
