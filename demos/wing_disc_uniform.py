"""Fig. 3A: the 48 h wing disc growing uniformly in plane, 48 -> 84 h AEL.

Scene demos/wing_disc_uniform.toml: TissueFolding's symmetric 48 h outline (read from the data
directory) scaled to 84 x 46 µm, 12.5 µm columnar layer (466 prisms, half domain), 3.5 %/h along
DV and AP (about the mean rate of the 48-64 h map), the morphogenesis_36h materials and drag.
Uniform growth gives every element the same F_g, det F_g = exp((r_x + r_y) t), while the
apical drag and the circumference held from bending make the disc sink into a bowl (43 µm deep
at the midline at 84 h) without a fold. Numbers: growth_det_max_rel_error (of the columnar
elements' det F_g against exp((r_x + r_y) t)), apical_area_ratio (9.2 at 84 h, under the
growth_area_ratio 12.4: the drag holds the apical surface back), bowl_depth_um, midline_folds
(folds detected at the midline at the end: 0).

Run time here (bench/run_demos.py, shared 2-core machine): full 11 s, --small (48 -> 49 h) 6 s.
Pictures in OUT/pictures/: tissue_final.png, tissue_timeline.png, tissue_NNNNNN.png per frame;
tissue_at_{48,66,84}.00h.png, indentation_at_*.png (the Fig. 3A indentation maps),
strain_at_*.png, kymograph.png, summary.png.
"""

import sys

import numpy as np

from morphofold.demos import area_numbers, bowl_numbers, scene_demo_main


def uniform_growth(ends):
    rx, ry, _ = ends.scenario["growth"][0]["rates_per_h"]
    det = ends.last_cells["growth_det"]
    error = float(np.abs(det / np.exp((rx + ry) * ends.hours) - 1.0).max())
    return {**area_numbers(ends), "growth_det_max_rel_error": error, **bowl_numbers(ends)}


def main(argv=None):
    return scene_demo_main(__file__, __doc__, argv, small={"time.end_h": 49.0, "time.step_h": 0.5},
                           figure_times_h=(48.0, 66.0, 84.0), measure=uniform_growth)


if __name__ == "__main__":
    main(sys.argv[1:])
