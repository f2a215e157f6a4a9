"""Mesh generation benchmark (issue 12): gmsh, the only mesh generator, on the 48 h half wing
disc (48hrDiscSymmetricOutline scaled to 84 x 46 µm, half y >= 0, the wing-disc layers basal_ecm
0.5 µm / columnar 12.5 µm in 2 rows / apical_actin 0.5 µm) at 2, 1 and 0.5 µm target side.

    PYTHONPATH=. python bench/bench_mesh_generation.py [--repeats 3] [--sides 2 1 0.5] [--no-dolfinx]

Per side: wall time of ``build_outline_mesh`` (outline read, scaling, cut, meshing, tags,
orientation check; median of --repeats), prisms, planar triangles, the footprint quality
(smallest angle, mean smallest angle, largest and mean radius ratio R/2r, mean side) and the time
of ``morphofold.fenicsx.tags.tagged_prism_mesh`` (DOLFINx mesh and MeshTags). Writes a markdown
table to stdout. Triangle, which gmsh replaced, was measured by this script up to commit 9ffabf2
(its numbers: docs/mesh_generation.md, tests/unit/test_mesh_gmsh.py).
"""

from __future__ import annotations

import argparse

from timing import median_time

from morphofold.mesh import build_outline_mesh, footprint_quality

OUTLINE = "tissuefolding/outlines/48hrDiscSymmetricOutline"
LAYERS = [("basal_ecm", 0.5, 1), ("columnar", 12.5, 2), ("apical_actin", 0.5, 1)]
COMPARTMENTS = [("notum", 0.3), ("hinge", 0.5), ("pouch", 1.0)]


def _build(side_um: float):
    return build_outline_mesh(
        OUTLINE, length_x_um=84.0, width_y_um=46.0, target_side_um=side_um, half_domain=True,
        layers=LAYERS, compartments=COMPARTMENTS,
    )


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--sides", type=float, nargs="+", default=[2.0, 1.0, 0.5])
    parser.add_argument("--no-dolfinx", action="store_true", help="skip the DOLFINx MeshTags timing")
    args = parser.parse_args(argv)

    tagged_prism_mesh = None
    if not args.no_dolfinx:
        from morphofold.fenicsx.tags import tagged_prism_mesh

    _build(4.0)  # imports, libgmsh load, caches
    print("| side µm | build s | prisms | triangles | min angle ° | mean min angle ° "
          "| max R/2r | mean R/2r | mean side µm | DOLFINx + tags s |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for side in args.sides:
        seconds, mesh = median_time(lambda: _build(side), args.repeats)
        q = footprint_quality(mesh)
        dolfinx_s = "-"
        if tagged_prism_mesh is not None:
            dolfinx_s = f"{median_time(lambda: tagged_prism_mesh(mesh), args.repeats)[0]:.3f}"
        print(
            f"| {side:g} | {seconds:.3f} | {mesh.num_elements} | {q.num_triangles} "
            f"| {q.min_angle_deg:.1f} | {q.mean_min_angle_deg:.1f} | {q.max_radius_ratio:.2f} "
            f"| {q.mean_radius_ratio:.3f} | {q.mean_side_um:.3f} | {dolfinx_s} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
