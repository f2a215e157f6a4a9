"""A wing disc whose hinge folds: the default demo's scene on a finer mesh (triangle side 3 µm).

Scene demos/wing_disc_fold.toml: notum / hinge / pouch on a half ellipse of the 48 h disc's size
(84 x 46 µm, 1600 prisms); the hinge grows fast along DV under a slow apical actin layer and
folds, about 7.7 µm deep at the midline at 10 h. Numbers: fold_depth_um, fold_x_um (the
reference x of the deepest point; in the hinge).

Run time here (bench/run_demos.py, shared 2-core machine): full 12 s, --small (3 h) 8 s.
Pictures in OUT/pictures/: tissue_final.png, tissue_timeline.png, tissue_NNNNNN.png per frame;
tissue_at_{0,5,10}.00h.png, indentation_at_*.png, strain_at_*.png, kymograph.png, summary.png.
"""

import sys

from morphofold.demos import fold_numbers, scene_demo_main


def main(argv=None):
    return scene_demo_main(__file__, __doc__, argv, small={"time.end_h": 3.0, "time.step_h": 0.5},
                           figure_times_h=(0.0, 5.0, 10.0), measure=fold_numbers)


if __name__ == "__main__":
    main(sys.argv[1:])
