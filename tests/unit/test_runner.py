"""run_to_directory / resume_directory: the output folder, stops, and exact resumption.

All runs use the same tiny tissue (a 20 µm disc, ~60 prisms), so JAX compiles its kernels once.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest

from morphofold.config import load_scenario, scenario_from_dict, scenario_hash
from morphofold.io.atomic import OutputDirError
from morphofold.io.checkpoint import CheckpointError, list_checkpoints, load_checkpoint
from morphofold.io.series import read_pvd
from morphofold.io.vtk import read_vtu
from morphofold.simulation.runner import check_scenario, resume_directory, run_to_directory
from morphofold.simulation.stepper import StepFailedError

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tiny_scenario import RATE_PER_H, tiny_scenario_toml  # noqa: E402

TINY = tiny_scenario_toml(end_s=7200.0, interval_s=1800.0, checkpoint_every=3)


def tiny(**sections) -> dict:
    d = tomllib.loads(TINY)
    for name, values in sections.items():
        d.setdefault(name, {}).update(values)
    return d


def scenario(**sections):
    return scenario_from_dict(tiny(**sections), "tiny.toml")


def tree_bytes(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """One uninterrupted run of the tiny scenario."""
    out = tmp_path_factory.mktemp("ref") / "out"
    result = run_to_directory(scenario(), out)
    return out, result


def test_run_writes_every_output(reference):
    out, result = reference
    assert result.status == "completed" and result.step_index == 8 and result.time_s == 7200.0
    for name in ("scenario.toml", "log.txt", "summary.json", "series.pvd", "series.xdmf", "series.h5", "final.vtu"):
        assert (out / name).is_file(), name
    # scenario.toml is the resolved scenario: it loads back to the same hash
    assert scenario_hash(load_scenario(out / "scenario.toml")) == scenario_hash(scenario())
    assert "[output]" in (out / "scenario.toml").read_text() and "max_newton_iterations" in (out / "scenario.toml").read_text()

    frames = read_pvd(out / "series.pvd")
    assert [f.time_s for f in frames] == [0.0, 1800.0, 3600.0, 5400.0, 7200.0]
    points, elements, point_data, cell_data = read_vtu(out / frames[-1].file)
    np.testing.assert_array_equal(points, result.positions_um)
    assert set(point_data) == {"displacement", "input_node_id"}
    assert set(cell_data) == {"growth_det", "elastic_strain", "cauchy_stress", "von_mises", "layer", "compartment", "placement",
                              "input_cell_id"}
    # the bespoke engine keeps the input mesh's numbering: the identity, in frames and final.vtu
    for data, n in ((point_data["input_node_id"], points.shape[0]), (cell_data["input_cell_id"], elements.shape[0])):
        np.testing.assert_array_equal(data, np.arange(n))
    assert cell_data["elastic_strain"].shape == (elements.shape[0], 9)
    # det Fg = exp((r_x + r_y) t) exactly (growth is applied as exp(r dt) per step)
    np.testing.assert_allclose(cell_data["growth_det"], np.exp(2 * RATE_PER_H * 2.0), rtol=1e-12)
    ref_points = read_vtu(out / frames[0].file)[0]
    np.testing.assert_allclose(point_data["displacement"], points - ref_points, atol=1e-12)
    final = read_vtu(out / "final.vtu")
    np.testing.assert_array_equal(final[0], result.positions_um)
    np.testing.assert_array_equal(final[2]["input_node_id"], np.arange(points.shape[0]))

    doc = json.loads((out / "summary.json").read_text())
    assert doc["status"] == "completed" and doc["scenario_hash"] == scenario_hash(scenario())
    assert doc["package_version"] and len(doc["steps"]) == 8
    step = doc["steps"][0]
    assert set(step) >= {"time_s", "dt_s", "newton_iterations", "final_residual", "wall_s", "halvings"}
    assert doc["totals"]["steps"] == 8 and doc["totals"]["peak_memory_mib"] > 0
    assert doc["totals"]["newton_iterations"] == result.newton_iterations > 0

    # checkpoints every 3 steps and at the end, the newest 3 kept
    assert [s for s, _ in list_checkpoints(out / "checkpoints")] == [3, 6, 8]
    arrays, meta = load_checkpoint(out / "checkpoints" / "step_00000008.npz")
    np.testing.assert_array_equal(arrays["positions_um"], result.positions_um)
    assert arrays["growth_gradients"].shape == (elements.shape[0], 3, 3)
    assert meta["time_s"] == 7200.0 and meta["step_index"] == 8
    assert meta["scenario_hash"] == doc["scenario_hash"] and meta["version"]
    log = (out / "log.txt").read_text()
    assert "started 'tiny'" in log and "step 8/8" in log and "completed: 8 steps" in log


@pytest.mark.parametrize(
    ("interval_s", "times"),
    [
        (2000.0, [0.0, 2700.0, 4500.0, 6300.0, 7200.0]),  # first step end in each interval, and the end
        (300.0, [900.0 * k for k in range(9)]),  # shorter than a step: every step
    ],
)
def test_frames_follow_the_output_interval(tmp_path, interval_s, times):
    s = scenario(output={"interval_s": interval_s, "checkpoint_interval_steps": 0})
    result = run_to_directory(s, tmp_path / "o")
    assert [f.time_s for f in read_pvd(tmp_path / "o" / "series.pvd")] == times
    assert result.frames == len(times) == check_scenario(s).num_frames
    assert list_checkpoints(tmp_path / "o" / "checkpoints") == []  # 0: no periodic checkpoints


def test_existing_folder_is_refused_and_left_untouched(tmp_path):
    out = tmp_path / "results"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    before = tree_bytes(out)
    with pytest.raises(OutputDirError, match="already exists and is not empty"):
        run_to_directory(scenario(), out)
    assert tree_bytes(out) == before


def test_overwrite_does_not_clear_the_folder_for_a_scenario_that_does_not_build(tmp_path, reference):
    out = tmp_path / "old"
    run_to_directory(scenario(time={"end_s": 1800.0}), out)
    before = tree_bytes(out)
    too_fine = scenario(mesh={"target_side_um": 1e-4})
    with pytest.raises(Exception, match="target_side_um"):
        run_to_directory(too_fine, out, overwrite=True)
    assert tree_bytes(out) == before


def test_ctrl_c_stops_with_a_checkpoint_and_resume_gives_the_same_run(tmp_path, reference):
    ref_out, ref = reference
    out = tmp_path / "interrupted"
    seen = []

    def progress(p):
        seen.append(p.event)
        if p.event == "step" and p.step_index == 5:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_to_directory(scenario(), out, progress=progress)
    doc = json.loads((out / "summary.json").read_text())
    assert doc["status"] == "interrupted" and len(doc["steps"]) == 5
    assert [s for s, _ in list_checkpoints(out / "checkpoints")][-1] == 5  # the last completed step
    assert not (out / "final.vtu").exists()

    result = resume_directory(out)
    assert result.status == "completed"
    np.testing.assert_allclose(result.positions_um, ref.positions_um, rtol=0, atol=1e-10)
    assert [f.time_s for f in read_pvd(out / "series.pvd")] == [f.time_s for f in read_pvd(ref_out / "series.pvd")]
    doc = json.loads((out / "summary.json").read_text())
    assert doc["status"] == "completed" and [s["step"] for s in doc["steps"]] == list(range(1, 9))
    assert len(doc["segments"]) == 2
    assert "resumed from step_00000005.npz" in (out / "log.txt").read_text()
    assert seen[0] == "start" and seen.count("end") == 1


def test_failed_step_keeps_the_last_good_state(tmp_path):
    # No growth for two steps (trivially converged), then one Newton iteration is not enough.
    d = tiny(solver={"max_newton_iterations": 1, "max_step_halvings": 0})
    d["growth"][0]["start_s"] = 1800.0
    bad = scenario_from_dict(d, "tiny.toml")
    out = tmp_path / "failed"
    with pytest.raises(StepFailedError, match="step 3 failed"):
        run_to_directory(bad, out)
    doc = json.loads((out / "summary.json").read_text())
    assert doc["status"] == "failed" and "step 3 failed" in doc["message"]
    assert [s for s, _ in list_checkpoints(out / "checkpoints")][-1] == 2
    frames = read_pvd(out / "series.pvd")
    assert frames[-1].time_s == 1800.0  # the last good state is the final frame
    assert (out / "final.vtu").is_file() and (out / "series.xdmf").is_file()
    assert "ERROR" in (out / "log.txt").read_text()


def test_resume_refuses_a_changed_scenario(tmp_path):
    out = tmp_path / "o"
    run_to_directory(scenario(time={"end_s": 1800.0}), out)
    text = (out / "scenario.toml").read_text().replace("rates_per_h = [0.05, 0.05, 0.0]", "rates_per_h = [0.06, 0.05, 0.0]")
    (out / "scenario.toml").write_text(text)
    with pytest.raises(CheckpointError, match="another scenario"):
        resume_directory(out)


def test_resume_of_a_folder_without_a_run(tmp_path):
    with pytest.raises(OutputDirError, match="not a morphofold output folder"):
        resume_directory(tmp_path)


def test_run_with_resume_flag_continues_or_starts(tmp_path):
    out = tmp_path / "o"
    first = run_to_directory(scenario(), out, resume=True)  # nothing there: starts
    again = run_to_directory(scenario(), out, resume=True)  # completed: finished again, not re-run
    np.testing.assert_array_equal(first.positions_um, again.positions_um)
    with pytest.raises(OutputDirError, match="another scenario"):
        run_to_directory(scenario(time={"end_s": 3600.0}), out, resume=True)


def test_pictures_are_written_when_asked(tmp_path):
    out = tmp_path / "pics"
    result = run_to_directory(scenario(time={"end_s": 1800.0}, output={"pictures": True}), out)
    names = sorted(p.name for p in (out / "pictures").iterdir())
    assert names == ["tissue_000000.png", "tissue_000001.png", "tissue_final.png", "tissue_timeline.png"]
    assert all((out / "pictures" / n).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for n in names)
    assert set(result.pictures) == {out / "pictures" / n for n in names}
    from PIL import Image

    sizes = {}
    for n in names:
        with Image.open(out / "pictures" / n) as img:
            sizes[n] = img.size
            pixels = np.asarray(img.convert("RGB"))
        assert pixels.std() > 15.0, n  # not blank
    # pyvista: one apical view per frame (800 x 500), three views two per row at the end
    assert sizes["tissue_000000.png"] == sizes["tissue_000001.png"] == (800, 500)
    assert sizes["tissue_final.png"] == (2 * 960, 2 * 600)
    assert not any("picture" in w for w in result.warnings)


def test_check_scenario_reports_the_sizes():
    check = check_scenario(scenario())
    assert check.num_dofs == 3 * check.num_nodes and 0 < check.num_free_dofs < check.num_dofs
    assert check.num_steps == 8 and check.num_frames == 5 and check.half_domain
    assert sum(check.layers.values()) == check.num_elements


def test_kill_minus_nine_and_resume_reproduce_the_uninterrupted_run(tmp_path):
    """A run killed with SIGKILL mid-way and resumed ends in the same state (to 1e-10 µm)."""
    long = tiny(time={"end_s": 100 * 900.0}, output={"interval_s": 18000.0, "checkpoint_interval_steps": 2})
    long["growth"][0]["rates_per_h"] = [0.01, 0.01, 0.0]
    file = tmp_path / "long.toml"
    from morphofold.config.loader import format_toml

    file.write_text(format_toml(long))
    killed = tmp_path / "killed"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "morphofold.cli.main", "run", str(file), "--out", str(killed), "--quiet"],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
    )
    try:
        deadline = time.monotonic() + 120
        while not (killed / "checkpoints" / "step_00000008.npz").exists():
            assert proc.poll() is None, proc.stderr.read().decode()
            assert time.monotonic() < deadline, "no checkpoint appeared"
            time.sleep(0.005)
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait()
    assert proc.returncode == -signal.SIGKILL
    assert not (killed / "final.vtu").exists(), "the run ended before the kill: make it longer"
    assert json.loads((killed / "summary.json").read_text())["status"] == "running"

    resumed = resume_directory(killed)
    uninterrupted = run_to_directory(load_scenario(file), tmp_path / "whole")
    np.testing.assert_allclose(resumed.positions_um, uninterrupted.positions_um, rtol=0, atol=1e-10)
    a, _ = load_checkpoint(killed / "checkpoints" / "step_00000100.npz")
    b, _ = load_checkpoint(tmp_path / "whole" / "checkpoints" / "step_00000100.npz")
    np.testing.assert_allclose(a["positions_um"], b["positions_um"], rtol=0, atol=1e-10)
    np.testing.assert_allclose(a["growth_gradients"], b["growth_gradients"], rtol=0, atol=1e-14)
    assert [f.time_s for f in read_pvd(killed / "series.pvd")] == [f.time_s for f in read_pvd(tmp_path / "whole" / "series.pvd")]
    doc = json.loads((killed / "summary.json").read_text())
    assert doc["status"] == "completed" and [s["step"] for s in doc["steps"]] == list(range(1, 101))


class _StepCounter:
    """A state updater that counts completed steps in ``extras`` (and checks the hook order)."""

    def before_step(self, model, state, dt_s):
        assert dt_s > 0
        return state

    def after_step(self, model, previous, state):
        count = previous.extras.get("test.steps", np.zeros(1))
        return state.with_extras(**{"test.steps": count + 1})


def test_state_extras_survive_checkpoint_and_resume(tmp_path, monkeypatch):
    import morphofold.simulation.simulation as simulation_module

    real_build_model = simulation_module.build_engine

    def build_model_with_counter(*args, **kwargs):
        model = real_build_model(*args, **kwargs)
        model.state_updaters = (_StepCounter(),)
        return model

    monkeypatch.setattr(simulation_module, "build_engine", build_model_with_counter)
    out = tmp_path / "extras"

    def progress(p):
        if p.event == "step" and p.step_index == 5:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_to_directory(scenario(), out, progress=progress)
    arrays, _ = load_checkpoint(list_checkpoints(out / "checkpoints")[-1][1])
    np.testing.assert_array_equal(arrays["extra.test.steps"], [5.0])
    result = resume_directory(out)
    assert result.status == "completed"
    arrays, meta = load_checkpoint(list_checkpoints(out / "checkpoints")[-1][1])
    assert meta["step_index"] == 8
    np.testing.assert_array_equal(arrays["extra.test.steps"], [8.0])
