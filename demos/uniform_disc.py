"""A disc growing uniformly: its area follows the growth exactly, A(t) = A(0) exp((r_x + r_y) t).

Scene demos/uniform_disc.toml: a 60 µm disc, 10 µm thick (half domain), every element growing
5 %/h along x and y for 10 h with equal drag on both surfaces: compatible growth, no stress, no
bending; the area grows by e = 2.718 (measured 2.716). Numbers: apical_area_ratio (end / start)
and growth_area_ratio, exp((r_x + r_y) t).

Run time here (bench/run_demos.py, shared 2-core machine): full 10 s, --small (4 h) 9 s.
Pictures in OUT/pictures/: tissue_final.png, tissue_timeline.png, tissue_NNNNNN.png per frame;
tissue_at_{0,5,10}.00h.png, indentation_at_*.png, strain_at_*.png, kymograph.png, summary.png.
"""

import sys

from morphofold.demos import area_numbers, scene_demo_main


def main(argv=None):
    return scene_demo_main(__file__, __doc__, argv, small={"time.end_h": 4.0}, figure_times_h=(0.0, 5.0, 10.0),
                           measure=area_numbers)


if __name__ == "__main__":
    main(sys.argv[1:])
