"""Fig. 4C: the 48 h wing disc growing by the three experimental growth-phase maps, 48 -> 84 h AEL.

Scene demos/wing_disc_experimental.toml: the symmetric 48 h outline (466 prisms, half domain),
no ECM; the maps Growth48-64hr, Growth64-80hr and Growth80-96hr (read from the data directory)
read bilinearly at positions pinned on the tissue at 48 h and re-pinned at 64 and 80 h, as in
TissueFolding's morphogenesis_36h. The growth is uneven (at 84 h the largest det F_g is 4.1
times the smallest) and the disc sinks into a bowl, 53 µm deep at the midline, deeper than
under uniform growth (wing_disc_uniform: 43 µm); without the ECM no fold closes (no apical faces
within the 3 µm detection distance at the midline by 84 h). Numbers: growth_det_max_over_min,
bowl_depth_um, midline_folds.

Run time here (bench/run_demos.py, shared 2-core machine): full 13 s, --small (48 -> 49 h) 8 s.
Pictures in OUT/pictures/: tissue_final.png, tissue_timeline.png, tissue_NNNNNN.png per frame;
tissue_at_{64,72,84}.00h.png, indentation_at_*.png, strain_at_*.png (Fig. S6B), kymograph.png,
summary.png.
"""

import sys

from morphofold.demos import bowl_numbers, scene_demo_main


def uneven_growth(ends):
    det = ends.last_cells["growth_det"]
    return {"growth_det_max_over_min": float(det.max() / det.min()), **bowl_numbers(ends)}


def main(argv=None):
    return scene_demo_main(__file__, __doc__, argv, small={"time.end_h": 49.0, "time.step_h": 0.5},
                           figure_times_h=(64.0, 72.0, 84.0), measure=uneven_growth)


if __name__ == "__main__":
    main(sys.argv[1:])
