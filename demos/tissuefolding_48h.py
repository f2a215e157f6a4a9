"""TissueFolding's own 48 h wing-disc mesh, read from the data directory, growing uniformly.

Scene demos/tissuefolding_48h.toml: Exp48hr-noPeri_04.mesh (204 prisms, read in place from
DATA/tissuefolding/meshes, never copied) with the materials and drag of TissueFolding's
morphogenesis_36h example, 3.5 %/h in-plane growth for 10 h. The stiff apical drag (16000 Pa·s/µm)
holds the apical surface back: it grows less than F_g and the disc bends into a bowl about 4 µm
deep. Numbers: apical_area_ratio (< growth_area_ratio = exp((r_x + r_y) t)), bowl_depth_um and
midline_folds (0).

Run time here (bench/run_demos.py, shared 2-core machine): full 10 s, --small (4 h) 9 s.
Pictures in OUT/pictures/: tissue_final.png, tissue_timeline.png, tissue_NNNNNN.png per frame;
tissue_at_{0,5,10}.00h.png, indentation_at_*.png, strain_at_*.png, kymograph.png, summary.png.
"""

import sys

from morphofold.demos import area_numbers, bowl_numbers, scene_demo_main


def bowl(ends):
    return {**area_numbers(ends), **bowl_numbers(ends)}


def main(argv=None):
    return scene_demo_main(__file__, __doc__, argv, small={"time.end_h": 4.0, "time.step_h": 0.5},
                           figure_times_h=(0.0, 5.0, 10.0), measure=bowl)


if __name__ == "__main__":
    main(sys.argv[1:])
