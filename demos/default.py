"""The default demo (make run): a half wing disc whose hinge folds in 9 h, a fold the 3 µm rule detects.

Scene demos/default.toml: a half ellipse of the 48 h disc's size (84 x 46 µm, 924 prisms),
notum / hinge / pouch along DV; the notum and pouch (stiffer cells) grow 3 %/h against a rim held
in x, y and push the hinge, whose apical actin constricts (-15 %/h along DV) and whose apical
surface sinks against a lower drag: a V-shaped fold across the disc, its walls held apart by
packing. At 9 h one fold at the midline (section 3.1: facing apical faces within 3 µm) at
r = 0.44 of the DV length, in the hinge, 13.0 µm deep. Numbers: fold_depth_um, fold_x_um (where the deepest point started: the
hinge's element centres span x = -8.0 .. 0.0 µm), midline_folds (the analysis' count at 9 h).

Run time here (shared 2-core machine, load ~7): full 24 s wall, 16 s CPU (JIT cache warm, pictures
included; the simulation alone 8 s CPU); --small (the same 9 h in 30 min steps) 12 s wall, 5 s CPU
for the simulation.
Pictures in OUT/pictures/: tissue_final.png (apical surface from above + midline section),
tissue_timeline.png, tissue_NNNNNN.png per frame; tissue_at_{0,7,9}.00h.png,
indentation_at_*.png, strain_at_*.png, kymograph.png, summary.png.
"""

import sys

from morphofold.demos import fold_numbers, midline_fold_count, scene_demo_main


def fold_and_count(ends):
    """fold_numbers plus the number of folds the analysis (3 µm) finds at the midline at the end."""
    return {**fold_numbers(ends), "midline_folds": float(midline_fold_count(ends.out_dir))}


def main(argv=None):
    # --small: the fold needs the whole 9 h; the test suite takes 30 min steps instead of 15
    return scene_demo_main(__file__, __doc__, argv, small={"time.step_s": 1800.0},
                           figure_times_h=(0.0, 7.0, 9.0), measure=fold_and_count)


if __name__ == "__main__":
    main(sys.argv[1:])
