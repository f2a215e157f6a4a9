"""Picture benchmark (issue 16): wall time of each tissue picture, pyvista (3D, off screen) against
the matplotlib figure it replaces, on the default demo's final state (995 nodes, 1 396 prisms;
the positions stored for the reference image test) and on a finer sheet.

    PYTHONPATH=$PWD python bench/bench_pictures.py [--repeats 5]

Timed (medians over --repeats, after one warm-up picture; the machine is shared and noisy):

- ``frame, reused plotter``: one apical view, 800 x 500 pixels, drawn with the
  ``TissueRenderer`` a run keeps for all its frames (what a run pays per output interval);
- ``frame, new plotter``: the same with a new renderer (a new OpenGL context) each time;
- ``final sheet``: apical, section and basal views, 960 x 600 each (``tissue_final.png``);
- ``plot sheet``: the four views with the fold regions (``morphofold plot``'s ``tissue_at_*``);
- ``matplotlib figure``: ``morphofold.plot.tissue.save_tissue_picture`` at 90 dpi (the frame
  picture before issue 16), for comparison;
- PNG encoding is included in every row (Pillow for pyvista, Agg for matplotlib).

Writes a markdown table to stdout and bench/results/pictures.md.
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import tempfile
from pathlib import Path

import numpy as np
from timing import median_time

ROOT = Path(__file__).resolve().parents[1]


def _picture_s(fn, repeats: int) -> float:
    """Median seconds of a picture after one untimed warm-up (a process's first picture compiles
    shaders and loads fonts)."""
    return median_time(fn, repeats, warm_up=True)[0]


def _reference():
    spec = importlib.util.spec_from_file_location("make_reference_images",
                                                  ROOT / "tests" / "reference_images" / "make_reference_images.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def bench_state(label: str, mesh, positions: np.ndarray, repeats: int, out: Path) -> list[tuple[str, str, float]]:
    from morphofold.analysis.folds import detect_folds
    from morphofold.plot.tissue import save_tissue_picture as save_matplotlib
    from morphofold.plot.views3d import TissueRenderer, ViewSpec, save_png

    frame_spec = ViewSpec.from_states(mesh, [(positions, None)], window_size=(800, 500))
    final_spec = ViewSpec.from_states(mesh, [(positions, None)])
    fold = detect_folds(mesh, positions, threshold_um=3.0).element_fold
    rows = []
    with TissueRenderer(mesh, frame_spec) as renderer:
        rows.append(("frame, reused plotter", _picture_s(
            lambda: save_png(renderer.image("apical", positions, time_s=0.0, name="bench"), out / "f.png"), repeats)))

    def new_plotter():
        with TissueRenderer(mesh, frame_spec) as r:
            save_png(r.image("apical", positions, time_s=0.0, name="bench"), out / "g.png")

    rows.append(("frame, new plotter", _picture_s(new_plotter, repeats)))
    with TissueRenderer(mesh, final_spec) as renderer:
        rows.append(("final sheet (3 views)", _picture_s(
            lambda: save_png(renderer.sheet(positions, views=("apical", "section", "basal")), out / "s.png"), repeats)))
        rows.append(("plot sheet (4 views)", _picture_s(
            lambda: save_png(renderer.sheet(positions, element_fold=fold), out / "p.png"), repeats)))
    rows.append(("matplotlib figure, 90 dpi", _picture_s(
        lambda: save_matplotlib(out / "m.png", mesh, positions, dpi=90, time_s=0.0), repeats)))
    return [(label, what, t) for what, t in rows]


def main(argv: list[str]) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    from morphofold.mesh import build_outline_mesh

    ref = _reference()
    mesh = ref.default_mesh()
    final = np.load(ref.POSITIONS)["positions_um"].astype(float)
    fine = build_outline_mesh("ellipse", length_x_um=84.0, width_y_um=46.0, target_side_um=1.5,
                              layers=[("basal_ecm", 0.5, 1), ("columnar", 12.5, 4), ("apical_actin", 0.5, 1)],
                              half_domain=True)
    x = fine.positions_um.copy()
    x[:, 2] -= 7.0 * np.exp(-((x[:, 0] + 8.0) / 8.0) ** 2)  # a groove like the default demo's
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        rows += bench_state(f"default demo, {mesh.num_elements} prisms", mesh, final, args.repeats, Path(tmp))
        rows += bench_state(f"ellipse 1.5 µm, {fine.num_elements} prisms", fine, x, args.repeats, Path(tmp))
    import pyvista
    import vtk

    lines = [f"pyvista {pyvista.__version__}, VTK {vtk.vtkVersion.GetVTKVersion()}, "
             f"{pyvista.Report().gpu_renderer if hasattr(pyvista.Report(), 'gpu_renderer') else ''}",
             "", "| state | picture | median wall (s) |", "|---|---|---|"]
    lines += [f"| {state} | {what} | {t:.3f} |" for state, what, t in rows]
    text = "\n".join(lines) + "\n"
    sys.stdout.write(text)
    results = ROOT / "bench" / "results"
    results.mkdir(exist_ok=True)
    (results / "pictures.md").write_text(text)


if __name__ == "__main__":
    main(sys.argv[1:])
