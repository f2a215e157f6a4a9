"""Two MPI ranks give the same final positions as one (relative 1e-10 of the displacement)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
from mpi_scene import run_scene  # noqa: E402

from morphofold.fenicsx import dolfinx_compat  # noqa: E402,F401  (DOLFINx through the compat module: it keeps VTK working)
from morphofold.mpi_launch import mpirun_command, mpirun_environment  # noqa: E402

HERE = Path(__file__).resolve().parent


def test_two_ranks_give_the_serial_positions(tmp_path):
    out = tmp_path / "positions.npz"
    env = mpirun_environment(python_path=[HERE.parents[1]])
    subprocess.run([*mpirun_command(2), sys.executable, str(HERE / "mpi_scene.py"), str(out)],
                   check=True, env=env, timeout=300, capture_output=True)
    saved = np.load(out)
    parallel = saved["positions_um"]
    assert len(saved["owned_nodes"]) == 2 and min(saved["owned_nodes"]) > 0  # the mesh is split
    serial, reference, _ = run_scene()
    displacement = np.abs(serial - reference).max()
    assert displacement > 1e-2
    assert np.abs(parallel - serial).max() <= 1e-10 * displacement


def test_mpirun_morphofold_run_writes_the_serial_outputs_once(tmp_path):
    """`mpirun -n 2 morphofold run`: rank 0 writes --out (the others a scratch folder), and the
    final state equals a serial run's."""
    from tiny_scenario import tiny_scenario_toml

    from morphofold.io.vtk import read_vtu

    scene = tmp_path / "tiny.toml"
    scene.write_text(tiny_scenario_toml(end_s=1800.0, interval_s=1800.0, checkpoint_every=0)
                     + '\n[solver]\nengine = "fenicsx"\n')  # no contact: not named
    env = mpirun_environment(python_path=[HERE.parents[1]])
    cli = [sys.executable, "-c", "from morphofold.cli.main import app; app()", "run", str(scene), "-q"]
    subprocess.run([*mpirun_command(2), *cli, "--out", str(tmp_path / "mpi")],
                   check=True, env=env, timeout=300, capture_output=True)
    subprocess.run([*cli, "--out", str(tmp_path / "serial")], check=True, env=env, timeout=300, capture_output=True)
    parallel, serial = (read_vtu(tmp_path / name / "final.vtu")[0] for name in ("mpi", "serial"))
    assert np.abs(np.asarray(parallel) - np.asarray(serial)).max() <= 1e-12
    assert sorted(p.name for p in (tmp_path / "mpi").iterdir()) == sorted(p.name for p in (tmp_path / "serial").iterdir())
    # the summaries and logs say how many ranks computed them (issue 23)
    ranks = {name: json.loads((tmp_path / name / "summary.json").read_text())["provenance"]["mpi_ranks"]
             for name in ("mpi", "serial")}
    assert ranks == {"mpi": 2, "serial": 1}
    assert "; 2 MPI ranks;" in (tmp_path / "mpi" / "log.txt").read_text().splitlines()[0]


def _tiny_fenicsx_scene(tmp_path: Path, steps: int) -> Path:
    from tiny_scenario import tiny_scenario_toml

    scene = tmp_path / "tiny.toml"
    scene.write_text(tiny_scenario_toml(end_s=steps * 900.0, interval_s=900.0, checkpoint_every=1)
                     + '\n[solver]\nengine = "fenicsx"\n\n[contact]\npacking = false\nadhesion = false\ncollapse = false\n')
    return scene


def test_checkpoints_resume_on_another_rank_count(tmp_path):
    """Interrupted after step 2 on 2 ranks, resumed on 1 (and the other way round): the final
    positions equal an uninterrupted serial run's (relative 1e-10 of the displacement), and the
    resumed folder holds the same files as the uninterrupted one."""
    from morphofold.io.vtk import read_vtu

    scene = _tiny_fenicsx_scene(tmp_path, steps=4)
    env = mpirun_environment(python_path=[HERE.parents[1]])
    mpi = mpirun_command(2)
    cli = [sys.executable, "-c", "from morphofold.cli.main import app; app()"]
    interrupt = [sys.executable, str(HERE / "interrupted_run.py"), str(scene)]

    def sh(cmd):
        proc = subprocess.run(cmd, env=env, timeout=300, capture_output=True, text=True)
        assert proc.returncode == 0, proc.stderr[-2000:]
        return proc

    sh([*cli, "run", str(scene), "-q", "--out", str(tmp_path / "serial")])
    sh([*mpi, *interrupt, str(tmp_path / "two_then_one"), "2"])
    sh([*interrupt, str(tmp_path / "one_then_two"), "2"])
    for name in ("two_then_one", "one_then_two"):
        summary = json.loads((tmp_path / name / "summary.json").read_text())
        assert summary["status"] == "interrupted" and summary["totals"]["steps"] == 2
    sh([*cli, "resume", str(tmp_path / "two_then_one"), "-q"])
    proc = sh([*mpi, *cli, "resume", str(tmp_path / "one_then_two")])
    assert proc.stdout.count("Completed 4 steps") == 1  # the report from rank 0 only (the others are quiet)

    reference = read_vtu(tmp_path / "serial" / "final.vtu")[0]
    from morphofold.config.loader import load_scenario
    from morphofold.simulation.setup import build_mesh

    mesh = build_mesh(load_scenario(scene))
    displacement = np.abs(np.asarray(reference) - mesh.positions_um).max()
    assert displacement > 1e-2
    serial_files = sorted(p.name for p in (tmp_path / "serial").iterdir())
    for name in ("two_then_one", "one_then_two"):
        final, _, point_data, cell_data = read_vtu(tmp_path / name / "final.vtu")
        assert np.abs(np.asarray(final) - np.asarray(reference)).max() <= 1e-10 * displacement
        # the state is kept in input order on every rank: the input numbering is the identity
        assert np.array_equal(point_data["input_node_id"], np.arange(mesh.num_nodes))
        assert np.array_equal(cell_data["input_cell_id"], np.arange(mesh.num_elements))
        summary = json.loads((tmp_path / name / "summary.json").read_text())
        assert summary["status"] == "completed"
        assert sorted(p.name for p in (tmp_path / name).iterdir()) == serial_files
        # each segment records the ranks it ran on
        assert [s["provenance"]["mpi_ranks"] for s in summary["segments"]] == (
            [2, 1] if name == "two_then_one" else [1, 2])
