"""`[solver] engine = "fenicsx"` through the scenario, the Simulation API and the CLI."""

from __future__ import annotations

import numpy as np
from ctrl_c import ctrl_c_after_step  # noqa: E402
from tiny_scenario import tiny_scenario_toml  # noqa: E402
from typer.testing import CliRunner  # noqa: E402

from morphofold.cli.main import app  # noqa: E402
from morphofold.config.loader import load_scenario  # noqa: E402
from morphofold.fenicsx import dolfinx_compat  # noqa: E402,F401  (DOLFINx through the compat module: it keeps VTK working)
from morphofold.fenicsx.engine import FenicsxEngine  # noqa: E402
from morphofold.io.vtk import read_vtu  # noqa: E402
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
    # nor do the reuse options: the same sub-steps, solved to the same Newton tolerance (issue 25)
    reuse = 'factorization_reuse = "lagged"\nfirst_iterate = "extrapolated"\n'
    assert scenario_hash(load_scenario(_scene(tmp_path, "fenicsx", petsc=reuse))) \
        == scenario_hash(load_scenario(_scene(tmp_path, "bespoke")))


# --- the default engine, and the bespoke one where a scene names it ---------------------------
def test_a_scene_that_names_no_engine_runs_on_fenicsx_and_bespoke_stays_selectable(tmp_path):
    from morphofold.bespoke.engine import BespokeEngine

    plain = tmp_path / "plain.toml"
    plain.write_text(tiny_scenario_toml(end_s=1800.0, interval_s=1800.0, checkpoint_every=0))
    assert load_scenario(plain).solver.engine == "fenicsx"
    assert isinstance(Simulation(load_scenario(plain)).model, FenicsxEngine)
    assert isinstance(Simulation(load_scenario(_scene(tmp_path, "bespoke"))).model, BespokeEngine)


def test_the_bespoke_engine_through_run_interrupt_resume_and_a_sweep(tmp_path, monkeypatch):
    """A scene that names the bespoke engine runs on it through `morphofold run`, a Ctrl-C and
    `morphofold resume`, and as the base of a sweep on dask workers; every path ends where the
    default FEniCSx engine ends (same forms and rule: 1e-10 of the displacement)."""
    import json
    import tomllib

    from morphofold.analysis.run import open_run
    from morphofold.sweep import load_sweep, run_sweep
    from morphofold.sweep.runner import start_local_cluster

    text = tiny_scenario_toml(end_s=2700.0, interval_s=900.0, checkpoint_every=1)
    bespoke_file = tmp_path / "bespoke.toml"
    bespoke_file.write_text(text + '\n[solver]\nengine = "bespoke"\n')
    reference = Simulation(load_scenario(_scene_text(tmp_path, text)))  # no engine named: FEniCSx
    reference.run()
    displacement = np.abs(reference.positions_um - reference.mesh.positions_um).max()

    engines = []
    original_init, original_step = Simulation.__init__, Simulation.step

    def recording_init(self, *args, **kwargs):
        original_init(self, *args, **kwargs)
        engines.append(type(self.model).__name__)

    monkeypatch.setattr(Simulation, "__init__", recording_init)
    ctrl_c_after_step(monkeypatch)
    out = tmp_path / "run"
    cli = CliRunner()
    assert cli.invoke(app, ["run", str(bespoke_file), "--out", str(out), "--quiet"]).exit_code == 130
    monkeypatch.setattr(Simulation, "step", original_step)
    resumed = cli.invoke(app, ["resume", str(out)])
    assert resumed.exit_code == 0, resumed.output
    assert engines == ["BespokeEngine", "BespokeEngine"]
    assert json.loads((out / "summary.json").read_text())["status"] == "completed"
    run = open_run(out)
    final, _ = run.read(len(run.frames) - 1)
    assert np.abs(final - reference.positions_um).max() <= 1e-10 * displacement

    from morphofold.config.toml_io import format_toml

    sweep_dir = tmp_path / "sweep"
    sweep_dir.mkdir()
    (sweep_dir / "base.toml").write_text(bespoke_file.read_text())
    (sweep_dir / "sweep.toml").write_text(format_toml({"sweep": {"name": "bespoke", "base": "base.toml"},
                                                              "grid": {"drag.basal_pa_s_per_um": [10.0]}}))
    cluster, client = start_local_cluster(1)
    try:
        result = run_sweep(load_sweep(sweep_dir / "sweep.toml"), tmp_path / "sweep_out", client=client, analyzer=None)
    finally:
        client.close()
        cluster.close()
    assert result.counts["done"] == 1
    (case,) = [p for p in (tmp_path / "sweep_out").iterdir() if p.name.startswith("case-")]
    assert tomllib.loads((case / "scenario.toml").read_text())["solver"]["engine"] == "bespoke"
    case_run = open_run(case)
    case_final, _ = case_run.read(len(case_run.frames) - 1)
    assert np.abs(case_final - reference.positions_um).max() <= 1e-10 * displacement


def _scene_text(tmp_path, text: str):
    path = tmp_path / "default_engine.toml"
    path.write_text(text)
    return path


def test_a_fenicsx_run_loads_no_jax(tmp_path):
    """JAX is the bespoke engine's: a FEniCSx run, its output fields included, never imports it
    (it cost the import and the fields' JIT compilation in every run)."""
    import subprocess
    import sys

    scene = _scene(tmp_path, "fenicsx")
    code = ("import sys; from morphofold.config.loader import load_scenario; "
            "from morphofold.simulation.runner import run_to_directory; "
            f"run_to_directory(load_scenario({scene!r}), {str(tmp_path / 'out')!r}); "
            "print(sorted(m for m in sys.modules if m == 'jax' or m.startswith('jax.')))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip().splitlines()[-1] == "[]"
    cell = read_vtu(tmp_path / "out" / "final.vtu")[3]
    assert np.abs(cell["cauchy_stress"]).max() > 0  # the fields were written
