"""Fig. 6: an overgrowth clone (300 % of the maps' growth) in the growing wing disc, 48 -> 75 h AEL.

Scene demos/wing_disc_clone.toml: the experimentally growing 48 h disc of wing_disc_experimental
(maps of 48-64 and 64-80 h) with a clone of radius 2 µm at 60 % along DV, 20 % of the half
width, growing at 3 x the rates around it from 48 h; it sinks into an ectopic pit (Fig. S6C),
5.5 µm below its surroundings at 75 h.
Numbers: clone_growth_exponent_ratio (mean log det F_g in the clone over that of the elements
within 6 µm around it: ~3, the maps varying a little over that distance) and clone_depth_um
(how far the clone's apical surface lies below the mean of the apical nodes within 10 µm).

Run time here (bench/run_demos.py, shared 2-core machine): full 15 s, --small (48 -> 49 h) 8 s.
Pictures in OUT/pictures/: tissue_final.png, tissue_timeline.png, tissue_NNNNNN.png per frame;
tissue_at_{48,62,75}.00h.png, indentation_at_*.png, strain_at_*.png, kymograph.png, summary.png.
"""

import sys

import numpy as np

from morphofold.demos import scene_demo_main


def clone_numbers(ends):
    clone = next(g for g in ends.scenario["growth"] if g["type"] == "clone")
    ref = ends.mesh.positions_um
    lo, hi = ref[:, :2].min(axis=0), ref[:, :2].max(axis=0)
    centre = lo + np.asarray(clone["centre_rel"]) * (hi - lo)  # as morphofold.simulation.setup places it
    distance = np.linalg.norm(ends.mesh.element_centres_um()[:, :2] - centre, axis=1)  # (E,) µm
    inside, around = distance <= clone["radius_um"], (distance > clone["radius_um"]) & (distance <= 6.0)
    exponent = np.log(ends.last_cells["growth_det"])
    apical = ends.mesh.node_surface == 1
    node_distance = np.linalg.norm(ref[:, :2] - centre, axis=1)
    z = ends.last_um[:, 2]
    depth = z[apical & (node_distance <= 10.0)].mean() - z[apical & (node_distance <= clone["radius_um"] + 2.0)].mean()
    return {"clone_growth_exponent_ratio": float(exponent[inside].mean() / exponent[around].mean()),
            "clone_depth_um": float(depth)}


def main(argv=None):
    return scene_demo_main(__file__, __doc__, argv, small={"time.end_h": 49.0, "time.step_h": 0.5},
                           figure_times_h=(48.0, 62.0, 75.0), measure=clone_numbers)


if __name__ == "__main__":
    main(sys.argv[1:])
