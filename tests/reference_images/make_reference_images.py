"""Make the reference image of tests/unit/test_views3d.py: the default demo's final state.

    PYTHONPATH=$PWD python tests/reference_images/make_reference_images.py [RUN_DIR]

RUN_DIR: an output folder of ``morphofold run demos/default.toml`` (default: run the demo now
into a temporary folder, pictures off, about 20 s here). Writes, next to this script:

* ``default_final_positions.npz``: the final node positions (µm, float32, about 12 kB), so
  that the test draws the state without running the simulation;
* ``default_final.png``: the apical and section views of that state (400 x 250 pixels each),
  drawn with ``morphofold.plot.views3d``.

Run it again (and look at the PNG) after a deliberate change of the pictures.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
SCENE = ROOT / "demos" / "default.toml"
POSITIONS = HERE / "default_final_positions.npz"
IMAGE = HERE / "default_final.png"
VIEWS = ("apical", "section")
VIEW_PIXELS = (400, 250)


def default_mesh():
    from morphofold.config.loader import load_scenario
    from morphofold.simulation.setup import build_mesh

    return build_mesh(load_scenario(SCENE))


def render(mesh, positions: np.ndarray, time_s: float | None = None) -> np.ndarray:
    """The reference picture of ``positions`` (the test calls this too), titled with ``time_s``
    (default: the time of the stored final frame)."""
    from morphofold.plot.views3d import TissueRenderer, ViewSpec

    if time_s is None:
        time_s = float(np.load(POSITIONS)["time_s"])
    spec = ViewSpec.from_states(mesh, [(positions, None)], window_size=VIEW_PIXELS)
    with TissueRenderer(mesh, spec) as renderer:
        return renderer.sheet(positions, time_s=time_s, name="default", views=VIEWS)


def main(argv: list[str]) -> None:
    from morphofold.analysis.run import open_run
    from morphofold.plot.views3d import save_png

    if argv:
        run_dir = Path(argv[0])
    else:
        from morphofold.config.loader import load_scenario
        from morphofold.simulation.runner import run_to_directory

        run_dir = Path(tempfile.mkdtemp()) / "default"
        scenario = load_scenario(SCENE)
        scenario = scenario.model_copy(update={"output": scenario.output.model_copy(update={"pictures": False})})
        run_to_directory(scenario, run_dir)
    run = open_run(run_dir)
    mesh = default_mesh()
    first, _ = run.read(0)
    if first.shape != mesh.positions_um.shape or not np.allclose(first, mesh.positions_um, atol=1e-9):
        raise SystemExit(f"{run_dir}: its first frame is not the mesh of {SCENE}")
    final, _ = run.read(len(run.frames) - 1)
    np.savez_compressed(POSITIONS, positions_um=final.astype(np.float32),
                        time_s=np.float64(run.frames[-1].time_s))
    positions = np.load(POSITIONS)["positions_um"].astype(float)
    save_png(render(mesh, positions), IMAGE)
    print(f"wrote {POSITIONS} and {IMAGE}")


if __name__ == "__main__":
    main(sys.argv[1:])
