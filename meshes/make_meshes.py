"""Write the project's own mesh inputs in meshes/: two contours and one small generated mesh.

    python meshes/make_meshes.py            # rewrites meshes/contours/* and meshes/small_disc.vtu
    python meshes/make_meshes.py --out DIR  # the same files into DIR (the tests compare them)

* ``contours/ellipse_84x46um``: the default demo's half-wing-disc ellipse (84 µm along DV, 46 µm
  along AP, the 48 h disc's average size) as a closed polygon of 336 points (0.6 µm apart);
* ``contours/rectangle_84x46um``: a rectangle of the same size, a point every 1 µm along its
  sides (so that its corners stay vertices when the mesher resamples it);

both in TissueFolding's outline format (line 1: the number of points N; then N lines
``index<TAB>x<TAB>y``, index 1..N, counter-clockwise), read by ``morphofold.mesh.outline.read_outline``
like the program's own outlines, and in µm (a scenario scales any outline to its
``length_x_um`` x ``width_y_um``);

* ``small_disc.vtu``: the half disc meshed by gmsh from ``contours/ellipse_84x46um`` at a 12 µm
  triangle side, one 12.5 µm columnar layer in 2 rows, written by meshio (VTK wedges, node data
  ``node_surface``, cell data ``layer``, ``placement``): a mesh small enough for tests and
  for looking at in ParaView.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
LENGTH_X_UM, WIDTH_Y_UM = 84.0, 46.0
ELLIPSE_POINTS = 336
RECTANGLE_SPACING_UM = 1.0
SMALL_DISC_SIDE_UM = 12.0
SMALL_DISC_LAYERS = (("columnar", 12.5, 2),)


def outline_text(points_um: np.ndarray) -> str:
    """TissueFolding outline format: N, then ``index x y`` per point (index from 1)."""
    lines = [str(len(points_um))] + [f"{k}\t{x:.6f}\t{y:.6f}" for k, (x, y) in enumerate(points_um, start=1)]
    return "\n".join(lines) + "\n"


def ellipse_points() -> np.ndarray:
    """(336, 2) µm: the 84 x 46 µm ellipse, counter-clockwise from (42, 0)."""
    from morphofold.mesh.outline import ellipse_outline

    return ellipse_outline(LENGTH_X_UM / 2, WIDTH_Y_UM / 2, num_points=ELLIPSE_POINTS).points


def rectangle_points() -> np.ndarray:
    """(260, 2) µm: the 84 x 46 µm rectangle centred at 0, counter-clockwise from (-42, -23)."""
    hx, hy = LENGTH_X_UM / 2, WIDTH_Y_UM / 2
    corners = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
    sides = []
    for a, b in zip(corners, np.roll(corners, -1, axis=0)):
        n = math.ceil(np.linalg.norm(b - a) / RECTANGLE_SPACING_UM)
        sides.append(a + np.outer(np.arange(n) / n, b - a))  # a included, b starts the next side
    return np.concatenate(sides)


def small_disc_mesh(contour: Path):
    """The half disc of the ellipse contour (PrismMesh), 12 µm triangles, one columnar layer."""
    from morphofold.mesh import build_outline_mesh

    return build_outline_mesh(contour, length_x_um=LENGTH_X_UM, width_y_um=WIDTH_Y_UM,
                              target_side_um=SMALL_DISC_SIDE_UM, layers=SMALL_DISC_LAYERS, half_domain=True)


def write_all(out: Path) -> list[Path]:
    """Write the contours and the small mesh into ``out`` (contours/ created); returns the files."""
    from morphofold.io.vtk import write_vtu

    (out / "contours").mkdir(parents=True, exist_ok=True)
    ellipse = out / "contours" / "ellipse_84x46um"
    rectangle = out / "contours" / "rectangle_84x46um"
    ellipse.write_text(outline_text(ellipse_points()))
    rectangle.write_text(outline_text(rectangle_points()))
    mesh = small_disc_mesh(ellipse)
    vtu = write_vtu(out / "small_disc.vtu", mesh.positions_um, mesh.elements,
                    point_data={"node_surface": mesh.node_surface.astype(np.int32)},
                    cell_data={"layer": mesh.element_layer.astype(np.int32),
                               "placement": mesh.element_placement.astype(np.int32)})
    return [ellipse, rectangle, Path(vtu)]


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description="Write meshes/contours/* and meshes/small_disc.vtu.")
    parser.add_argument("--out", type=Path, default=HERE, help="folder to write into (default meshes/)")
    for path in write_all(parser.parse_args(argv).out):
        print(path)


if __name__ == "__main__":
    main(sys.argv[1:])
