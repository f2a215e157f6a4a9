"""Every demo (demos/NAME.py) runs to its end on its small setting, writes non-blank pictures and
shows the physics it is there for; `morphofold demo` lists and runs them; the scenes' growth
internals (pins, clone, ECM) are what the paper's settings say; the README's Python example
runs as written. The full settings run in bench/run_demos.py."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from morphofold.cli.main import app
from morphofold.config import load_scenario, scenario_from_dict
from morphofold.datadir import ENV_VAR
from morphofold.demos import DemoNotFoundError, DemoResult, list_demos, load_demo, run_ends
from morphofold.simulation.simulation import Simulation

ROOT = Path(__file__).resolve().parents[2]
DEMOS = ROOT / "demos"
SCENES = (
    "default", "wing_disc_fold", "uniform_disc", "bilayer_curl", "tissuefolding_48h",
    "wing_disc_uniform", "wing_disc_experimental", "wing_disc_clone", "wing_disc_ecm", "mpi_run",
    "accuracy_study", "fit_fold_positions",
)
SCRIPTS = (*SCENES, "tissuefolding_import", "sweep_ecm_stiffness_drag")


def scene(name: str, **sections) -> Simulation:
    """The demo's scene with some sections replaced (e.g. a shorter [time])."""
    d = tomllib.loads((DEMOS / f"{name}.toml").read_text())
    for section, values in sections.items():
        d[section] = values
    return Simulation(scenario_from_dict(d, f"{name}.toml", base_dir=DEMOS))


def assert_picture(path: Path) -> None:
    """A PNG of at least 200 x 200 pixels that is not one flat colour."""
    from matplotlib.image import imread

    assert path.suffix == ".png" and path.is_file(), path
    image = imread(path)  # (H, W, 3 or 4) floats in [0, 1]
    assert image.shape[0] >= 200 and image.shape[1] >= 200, (path, image.shape)
    assert image[..., :3].std() > 0.02, f"{path} is blank"


def run_small(name: str, out: Path) -> DemoResult:
    """Run demos/NAME.py --small into ``out``; check its pictures and that it printed them."""
    result = load_demo(name).main(["--small", "--out", str(out)])
    assert result.out_dir == out.absolute() or result.out_dir == out
    assert result.pictures
    for p in result.pictures:
        assert_picture(p)
    names = {p.name for p in result.pictures}
    if name.startswith("sweep"):
        assert "score_map.png" in names
    elif name == "accuracy_study":
        assert names == {"pareto.png"}
    else:
        assert {"tissue_final.png", "tissue_timeline.png", "kymograph.png", "summary.png"} <= names
    return result


def test_every_scene_validates_and_has_its_script(tmp_path):
    assert sorted(p.stem for p in DEMOS.glob("*.toml")) == sorted(SCENES)
    for name in SCENES:
        assert load_scenario(DEMOS / f"{name}.toml").scenario.name == name
    assert sorted(d.name for d in list_demos()) == sorted(SCRIPTS)


@pytest.mark.parametrize("name", SCRIPTS)
def test_every_demo_docstring_says_what_how_long_and_which_pictures(name):
    doc = load_demo(name).__doc__
    assert doc and doc.strip().splitlines()[0].endswith(".")
    assert "Run time here" in doc and "RUNTIME" not in doc, "measure the run times (bench/run_demos.py)"
    assert "Pictures" in doc and ".png" in doc


def hinge_x_range(mesh) -> tuple[float, float]:
    xs = mesh.element_centres_um()[mesh.compartment_mask("hinge"), 0]
    return float(xs.min()), float(xs.max())


def test_wing_disc_fold_demo_folds_at_the_hinge(tmp_path):
    result = run_small("wing_disc_fold", tmp_path / "wing_disc_fold")
    lo, hi = hinge_x_range(run_ends(result.out_dir).mesh)
    assert result.numbers["fold_depth_um"] > 0.6
    assert lo - 3.0 < result.numbers["fold_x_um"] < hi + 3.0  # the fold is in the hinge (within a triangle side)


def test_default_demo_shows_a_fold_the_analysis_detects_at_the_hinge(tmp_path):
    """The first picture a user sees shows a fold in the sense of section 3.1: at the end (9 h)
    the analysis (facing apical faces within 3 µm) finds one fold region, it reaches the
    midline, and its elements started in the hinge, away from the rim."""
    from morphofold.analysis import analyze_run

    result = run_small("default", tmp_path / "default")
    mesh = run_ends(result.out_dir).mesh
    lo, hi = hinge_x_range(mesh)
    final = analyze_run(result.out_dir, threshold_um=3.0).times[-1]
    assert final.time_h == pytest.approx(9.0)
    assert final.detection.num_folds == 1  # measured 1 (--small and full), nothing at the rim
    assert len(final.folds) == 1 and result.numbers["midline_folds"] == 1.0
    fold = final.folds[0]
    assert fold.depth_um > 8.0  # measured 13.4 (--small), 13.0 (full)
    assert 0.35 < fold.relative_position < 0.55  # measured 0.446 (--small), 0.438 (full); the hinge is 0.40-0.52
    # the fold's element columns started in the hinge (within a triangle side) and far from the rim (|x| = 42 µm)
    x_ref = mesh.element_centres_um()[final.detection.elements_of(fold.fold_id), 0]
    assert lo - 4.0 <= x_ref.min() and x_ref.max() <= hi + 4.0, (x_ref.min(), x_ref.max())
    assert lo - 3.0 < result.numbers["fold_x_um"] < hi + 3.0
    # earlier on (7 h) the groove is open: the walls do not yet face each other within 3 µm
    assert analyze_run(result.out_dir, threshold_um=3.0, times_h=[7.0]).times[-1].detection.num_folds == 0
    # packing holds the walls apart: the nearest facing apical faces (opposed normals, each
    # pointing at the other) stay over 0.5 µm apart (measured 1.25 µm; 0.3 µm without packing)
    assert nearest_facing_apical_faces_um(mesh, run_ends(result.out_dir).last_um) > 0.5


def nearest_facing_apical_faces_um(mesh, positions_um) -> float:
    """The smallest centroid distance of two apical faces that face each other (section 3.1's pairs)."""
    from scipy.spatial import cKDTree

    from morphofold.analysis.topology import exposed_faces, face_normals

    _, tris = exposed_faces(mesh, "apical")
    c, n = face_normals(positions_um, tris, "apical")
    i, j = cKDTree(c).query_pairs(6.0, output_type="ndarray").T
    d = c[j] - c[i]
    facing = (np.einsum("kd,kd->k", n[i], n[j]) < 0) & (np.einsum("kd,kd->k", d, n[i]) > 0) & (np.einsum("kd,kd->k", d, n[j]) < 0)
    return float(np.linalg.norm(d[facing], axis=1).min())


def test_accuracy_study_demo_converges_at_second_order_in_the_mesh_side(tmp_path):
    """demos/accuracy_study.py --small: the bilayer's curvature error against Timoshenko falls
    with the mesh side at a fitted order near 2 (linear prisms), and both engines ran."""
    n = run_small("accuracy_study", tmp_path / "a").numbers
    assert 1.5 < n["mesh_side_order"] < 2.5  # measured 1.79 over 2, 1.41, 1 µm
    assert 0.0 < n["finest_mesh_error"] < 0.08  # 4.4 % at 1 µm
    assert n["runs"] == 5  # three sides (the base is one of them) and two engines
    assert "fenicsx" in (tmp_path / "a" / "study.csv").read_text()


def test_mpi_demo_gives_the_serial_positions_on_two_ranks(tmp_path):
    """demos/mpi_run.py: `mpirun -n 2` and a serial run of the same scene on the FEniCSx engine end
    in the same positions (relative to the largest displacement), and the hinge starts to fold."""
    n = run_small("mpi_run", tmp_path / "m").numbers
    assert n["max_relative_difference"] < 1e-10  # measured 1.9e-15 (full setting)
    assert n["fold_depth_um"] > 0.2  # 0.43 µm after the small setting's 2 h
    assert n["serial_wall_s"] > 0 and n["two_ranks_wall_s"] > 0


def test_uniform_disc_area_grows_as_the_growth(tmp_path):
    n = run_small("uniform_disc", tmp_path / "u").numbers
    assert n["growth_area_ratio"] == pytest.approx(np.exp(0.1 * 4.0), rel=1e-12)  # 5 %/h along x and y, 4 h
    # stress-free growth: the area follows Fg exactly
    assert n["apical_area_ratio"] == pytest.approx(n["growth_area_ratio"], rel=2e-3)


def test_bilayer_curls_with_the_growing_layer_outside(tmp_path):
    n = run_small("bilayer_curl", tmp_path / "b").numbers
    assert n["curvature_per_um"] > 0  # centre of curvature below: ends down, upper layer convex
    # linear prisms are stiffer in bending by ~side^2 / (2 h^2) = 9 % (shear locking)
    assert n["curvature_over_timoshenko"] == pytest.approx(0.92, abs=0.05)


def test_tissuefolding_48h_grows_and_lags_behind_its_growth(tmp_path, data_dir):
    n = run_small("tissuefolding_48h", tmp_path / "t").numbers
    # the apical drag (16000 Pa s/µm) holds the apical surface back: it grows, but less than Fg
    assert 1.1 < n["apical_area_ratio"] < n["growth_area_ratio"]
    assert n["bowl_depth_um"] > 0.5  # and bends into a bowl


def test_wing_disc_uniform_grows_every_element_alike(tmp_path, data_dir):
    n = run_small("wing_disc_uniform", tmp_path / "w").numbers
    assert n["growth_det_max_rel_error"] < 1e-12
    assert 1.0 < n["apical_area_ratio"] < n["growth_area_ratio"]


def test_wing_disc_experimental_grows_unevenly(tmp_path, data_dir):
    n = run_small("wing_disc_experimental", tmp_path / "e").numbers
    assert n["growth_det_max_over_min"] > 1.02  # the map is not uniform


def test_wing_disc_clone_grows_about_three_times_its_surroundings(tmp_path, data_dir):
    n = run_small("wing_disc_clone", tmp_path / "c").numbers
    assert n["clone_growth_exponent_ratio"] == pytest.approx(3.0, abs=0.5)  # the maps vary within 6 µm


def test_wing_disc_ecm_demo_has_its_membrane(tmp_path, data_dir):
    n = run_small("wing_disc_ecm", tmp_path / "m").numbers
    assert n["ecm_prisms"] == 1088 + 468  # basal and lateral ECM rows of Exp48hr-noPeri_08.mesh
    assert n["lateral_ecm_growth_det_max"] > 1.0  # the z-only maps grow the lateral ECM
    assert "midline_folds_at_48.5h" in n


def test_tissuefolding_import_demo_writes_and_runs_the_imported_scenario(tmp_path, data_dir):
    result = run_small("tissuefolding_import", tmp_path / "i")
    imported = load_scenario(result.out_dir / "imported.toml")
    assert imported.ecm is not None and imported.contact.adhesion  # ECM and adhesion of morphogenesis_36h mapped
    # two warnings: AddLateralECM absent (no lateral ECM, as in TissueFolding), not mapped
    # (SaveOptions' folder, the z-only maps); nothing is only approximated any more (cases C, D)
    assert result.numbers["unmapped_warnings"] == 2
    assert result.numbers["apical_area_ratio"] > 1.0
    assert result.run.step_index == 2


def test_sweep_demo_runs_two_cases(tmp_path):
    result = run_small("sweep_ecm_stiffness_drag", tmp_path / "s")
    assert result.numbers["cases_done"] == 2
    depths = [v for k, v in result.numbers.items() if k.startswith("fold_depth_um_")]
    assert len(depths) == 2 and all(d > 0.1 for d in depths)  # each case folds


# ---------------------------------------------------------------------------------------------
# morphofold demo

runner = CliRunner()


def test_cli_demo_list_names_every_demo_with_its_first_docstring_line():
    result = runner.invoke(app, ["demo", "--list"])
    assert result.exit_code == 0, result.output
    lines = result.output.strip().splitlines()
    assert [line.split()[0] for line in lines] == sorted(SCRIPTS)
    first = load_demo("uniform_disc").__doc__.strip().splitlines()[0]
    assert any(line.endswith(first) for line in lines)


def test_cli_demo_runs_one(tmp_path):
    out = tmp_path / "ud"
    result = runner.invoke(app, ["demo", "uniform_disc", "--small", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert "apical_area_ratio" in result.output and str(out / "pictures" / "summary.png") in result.output
    assert (out / "final.vtu").is_file()


def test_cli_demo_unknown_name_is_one_line_and_exit_2():
    result = runner.invoke(app, ["demo", "no_such_demo"])
    assert result.exit_code == 2
    assert result.output.count("\n") == 1 and "no demo 'no_such_demo'" in result.output


def test_cli_demo_with_a_data_dir_lacking_the_mesh_is_exit_2(tmp_path, monkeypatch):
    monkeypatch.setenv(ENV_VAR, str(tmp_path))
    result = runner.invoke(app, ["demo", "tissuefolding_48h", "--small", "--out", str(tmp_path / "o")])
    assert result.exit_code == 2
    assert "Exp48hr-noPeri_04.mesh" in result.output and "Traceback" not in result.output


def test_container_entry_point_runs_a_demo_into_the_output_root(tmp_path):
    """install/docker-entrypoint.sh `demo NAME ARGS` = morphofold demo NAME --out $MORPHOFOLD_OUTPUT_ROOT/NAME ARGS."""
    shim = tmp_path / "bin" / "morphofold"
    shim.parent.mkdir()
    shim.write_text(f"#!/bin/sh\nexec {sys.executable} -m morphofold.cli.main \"$@\"\n")
    shim.chmod(0o755)
    env = {**os.environ, "PATH": f"{shim.parent}{os.pathsep}{os.environ['PATH']}",
           "MORPHOFOLD_OUTPUT_ROOT": str(tmp_path / "outputs"),
           "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))}
    proc = subprocess.run(["bash", str(ROOT / "install" / "docker-entrypoint.sh"), "demo", "uniform_disc", "--small"],
                          env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "outputs" / "uniform_disc" / "pictures" / "tissue_final.png").is_file()


def test_load_demo_refuses_names_outside_the_demos_folder():
    for name in ("../bench/run_demos", "_helper", "nothing"):
        with pytest.raises(DemoNotFoundError):
            load_demo(name)


# ---------------------------------------------------------------------------------------------
# The scenes' growth internals (on the Simulation: what the outputs do not show)


def map_growth_exponent(sim, source_index: int, hours: float) -> np.ndarray:
    """(E,) tr(r) t of a grid source at the pinned positions: det Fg = exp of it."""
    from morphofold.growth.pinning import PINNED_REL_POSITIONS_KEY

    src = sim.model.growth_sources[source_index]
    src = getattr(src, "inner", src)
    rates, _ = src.rates_and_angles(sim.state.extras[PINNED_REL_POSITIONS_KEY])
    return rates.sum(axis=1) * hours


def test_wing_disc_experimental_grows_by_the_first_phase_map_at_its_pins(data_dir):
    sim = scene("wing_disc_experimental", time={"start_h": 48.0, "end_h": 49.0, "step_h": 0.5})
    assert [g.file.rsplit("/", 1)[1] for g in sim.scenario.growth] == ["Growth48-64hr", "Growth64-80hr", "Growth80-96hr"]
    sim.run()
    pins = sim.state.extras["growth.pinned_rel_positions"]
    assert np.array_equal(pins, sim.model.element_centres_relative(sim.mesh.positions_um))  # taken at 48 h
    expected = np.exp(map_growth_exponent(sim, 0, 1.0))
    assert np.allclose(np.linalg.det(sim.state.growth_gradients), expected, rtol=1e-12)
    assert expected.max() / expected.min() > 1.02  # the map is not uniform


def test_wing_disc_clone_grows_three_times_as_fast(data_dir):
    sim = scene("wing_disc_clone", time={"start_h": 48.0, "end_h": 49.0, "step_h": 0.5})
    sim.run()
    clone = sim.model.growth_sources[0].element_mask
    assert 2 <= clone.sum() <= 12  # a ~4 µm disc at 4 µm resolution, both rows
    factor = np.where(clone, sim.scenario.growth[2].multiplier, 1.0)
    expected = np.exp(factor * map_growth_exponent(sim, 0, 1.0))
    assert np.allclose(np.linalg.det(sim.state.growth_gradients), expected, rtol=1e-12)


def test_wing_disc_ecm_runs_with_its_membrane(data_dir):
    sim = scene("wing_disc_ecm", time={"start_h": 48.0, "end_h": 48.5, "step_s": 900.0})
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
    os.symlink(DEMOS, tmp_path / "demos")
    exec(compile(code, "README.md", "exec"), {})
    out = capsys.readouterr().out
    assert "Newton iterations" in out
    assert (tmp_path / "outputs").is_dir()
