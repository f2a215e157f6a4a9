"""What computed a result (issue 23, item 6): summary.json, the log's first line, the pictures'
caption and `morphofold analyze` name the engine, its linear solver (and PETSc options), the
MPI ranks and the versions."""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest

from morphofold.io.provenance import collect_provenance, provenance_caption, provenance_line, read_provenance
from morphofold.io.summary import RunSummary
from morphofold.plot.caption import caption_figure, caption_image
from tests.tiny_scenario import tiny_scenario_toml


@pytest.fixture(scope="module")
def two_engine_runs(tmp_path_factory):
    """One step of the tiny scene on each engine."""
    from morphofold.config.loader import load_scenario
    from morphofold.simulation.runner import run_to_directory

    root = tmp_path_factory.mktemp("provenance")
    out = {}
    for engine in ("fenicsx", "bespoke"):
        scene = root / f"{engine}.toml"
        scene.write_text(tiny_scenario_toml(end_s=900.0, interval_s=900.0, checkpoint_every=1)
                         + f'\n[solver]\nengine = "{engine}"\n')
        out[engine] = run_to_directory(load_scenario(scene), root / engine).out_dir
    return out


def test_two_engines_give_summaries_that_tell_them_apart(two_engine_runs):
    docs = {e: json.loads((d / "summary.json").read_text()) for e, d in two_engine_runs.items()}
    assert docs["fenicsx"]["scenario_hash"] == docs["bespoke"]["scenario_hash"]  # the engine is not hashed
    fem, bes = docs["fenicsx"]["provenance"], docs["bespoke"]["provenance"]
    assert (fem["engine"], bes["engine"]) == ("fenicsx", "bespoke")
    # FEniCSx: the resolved PETSc solver and every option the engine set; bespoke: its backend
    assert fem["linear_solver"] in ("mumps", "mumps_lu", "cholmod", "cg_gamg")
    assert fem["petsc_options"]["snes_type"] == "newtonls" and "pc_type" in fem["petsc_options"]
    from morphofold.bespoke.linear import make_solver

    assert bes["linear_solver"] == make_solver("auto").name and "petsc_options" not in bes
    assert fem["mpi_ranks"] == bes["mpi_ranks"] == 1
    import dolfinx
    import jax
    import scipy
    from petsc4py import PETSc

    assert fem["versions"]["dolfinx"] == dolfinx.__version__
    assert fem["versions"]["petsc"] == ".".join(map(str, PETSc.Sys.getVersion()))
    assert bes["versions"]["jax"] == jax.__version__ and bes["versions"]["scipy"] == scipy.__version__
    assert fem["versions"]["numpy"] == bes["versions"]["numpy"] == np.__version__
    assert "jax" not in fem["versions"] and "dolfinx" not in bes["versions"]
    assert docs["fenicsx"]["segments"][0]["provenance"] == fem  # per segment: a resume may change it
    for engine, d in two_engine_runs.items():
        first = (d / "log.txt").read_text().splitlines()[0]
        assert f"engine {engine};" in first and "1 MPI rank;" in first and f"numpy {np.__version__}" in first
        assert read_provenance(d) == docs[engine]["provenance"]
    assert "PETSc options -" in (two_engine_runs["fenicsx"] / "log.txt").read_text().splitlines()[0]


def test_analyze_shows_the_engine(two_engine_runs):
    from typer.testing import CliRunner

    from morphofold.cli.main import app

    result = CliRunner().invoke(app, ["analyze", str(two_engine_runs["bespoke"])])
    assert result.exit_code == 0, result.output
    assert "computed by morphofold's bespoke engine" in result.output and "1 MPI rank" in result.output


def test_a_fake_two_rank_engine_counts_two_ranks():
    engine = SimpleNamespace(comm=SimpleNamespace(size=2), linear_solver_name="mumps",
                             petsc_options={"ksp_type": "preonly", "pc_type": "cholesky"})
    record = collect_provenance("fenicsx", model=engine)
    assert record["mpi_ranks"] == 2 and record["linear_solver"] == "mumps"
    wrapped = SimpleNamespace(engine=engine)  # a model around the engine (contact)
    assert collect_provenance("fenicsx", model=wrapped)["mpi_ranks"] == 2
    assert "2 MPI ranks" in provenance_line(record) and "2 MPI ranks" in provenance_caption(record)
    assert "-ksp_type preonly -pc_type cholesky" in provenance_line(record)


def test_a_resumed_summary_keeps_each_segments_record(tmp_path):
    summary = RunSummary(scenario_hash="h")
    summary.set_provenance({"engine": "fenicsx", "mpi_ranks": 2, "versions": {}})
    summary.to_json(tmp_path / "summary.json")
    again = RunSummary.from_json(tmp_path / "summary.json", resume_from_time_s=0.0)
    assert again.provenance["mpi_ranks"] == 2
    again.set_provenance({"engine": "bespoke", "mpi_ranks": 1, "versions": {}})
    doc = again.to_dict()
    assert [s["provenance"]["engine"] for s in doc["segments"]] == ["fenicsx", "bespoke"]
    assert doc["provenance"]["engine"] == "bespoke"


def test_captions_on_figures_and_images():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    record = {"engine": "fenicsx", "linear_solver": "mumps", "mpi_ranks": 2,
              "versions": {"morphofold": "0.1.0", "dolfinx": "0.5.2"}}
    text = provenance_caption(record)
    assert text == "computed by morphofold's fenicsx engine (mumps), 2 MPI ranks; DOLFINx 0.5.2; morphofold 0.1.0"
    fig = plt.figure()
    assert text in [t.get_text() for t in caption_figure(fig, text).texts]
    plt.close(fig)
    image = np.full((300, 800, 3), 255, np.uint8)
    out = caption_image(image, text)
    assert out.shape == image.shape  # the picture keeps its size
    ink = np.argwhere(out.min(axis=2) < 200)
    assert len(ink) > 100 and ink[:, 0].min() > 250 and ink[:, 1].min() > 400  # bottom-right only
    assert provenance_caption(None) == "" and caption_image(image, "") is image
