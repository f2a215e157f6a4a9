"""The default demo (make run): a half wing disc whose hinge folds in 10 h.

Scene demos/default.toml: a half ellipse of the 48 h disc's size (84 x 46 µm, 924 prisms),
notum / hinge / pouch along DV; the hinge cells grow fast along DV (12 %/h) under a slow apical
actin layer (2 %/h) and buckle into a groove across the disc, about 6.8 µm deep at the midline at
10 h. Numbers: fold_depth_um, and fold_x_um, where the deepest point started (the hinge's element centres span
x = -8.0 .. 0.1 µm).

Run time here (bench/run_demos.py, shared 2-core machine): full 10 s, --small (4 h) 8 s.
Pictures in OUT/pictures/: tissue_final.png (apical surface from above + midline section),
tissue_timeline.png, tissue_NNNNNN.png per frame; tissue_at_{0,5,10}.00h.png,
indentation_at_*.png, strain_at_*.png, kymograph.png, summary.png.
"""

import sys

from morphofold.demos import fold_numbers, scene_demo_main


def main(argv=None):
    return scene_demo_main(__file__, __doc__, argv, small={"time.end_h": 4.0, "time.step_h": 1.0},
                           figure_times_h=(0.0, 7.0, 9.0), measure=fold_numbers)


if __name__ == "__main__":
    main(sys.argv[1:])
