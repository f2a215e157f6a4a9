"""Fig. 5G: the wing disc with an explicit basement membrane (ECM) and apical actin, 48 -> 84 h AEL.

Scene demos/wing_disc_ecm.toml: TissueFolding's 48 h mesh Exp48hr-noPeri_08.mesh (5440 prisms,
read from the data directory) with the morphogenesis_36h parameters: basal and lateral ECM
1600 Pa remodelling with a half-life of 8 h, apical actin, the five growth maps pinned at 48 h
and re-pinned at 64 and 80 h, packing, adhesion and node collapse. Three folds form at the
midline by 64-72 h (two are detected at 84 h). Numbers: ecm_prisms (basal + lateral ECM elements of the output's layer
data), lateral_ecm_growth_det_max (> 1: the lateral ECM grows in z by the z-only maps) and
midline_folds at 64, 72 h and at the end.

Run time here (bench/run_demos.py, shared 2-core machine): full 116 s, --small (48 -> 48.5 h) 8 s.
Pictures in OUT/pictures/: tissue_final.png, tissue_timeline.png, tissue_NNNNNN.png per frame;
tissue_at_{64,72,84}.00h.png, indentation_at_*.png (each fold region in its colour),
strain_at_*.png, kymograph.png, summary.png (the README's picture).
"""

import sys

import numpy as np

from morphofold.demos import midline_fold_count, scene_demo_main

FOLD_TIMES_H = (64.0, 72.0)


def ecm_numbers(ends):
    layer = ends.last_cells["layer"].astype(int)
    names = list(ends.mesh.layer_names)
    ecm = np.isin(layer, [names.index("basal_ecm"), names.index("lateral_ecm")])
    lateral = layer == names.index("lateral_ecm")
    numbers = {"ecm_prisms": float(ecm.sum()),
               "lateral_ecm_growth_det_max": float(ends.last_cells["growth_det"][lateral].max())}
    end_h = ends.scenario["time"]["end_s"] / 3600.0
    for t in (*[t for t in FOLD_TIMES_H if t < end_h], end_h):
        numbers[f"midline_folds_at_{t:g}h"] = midline_fold_count(ends.out_dir, t)
    return numbers


def main(argv=None):
    return scene_demo_main(__file__, __doc__, argv, small={"time.end_h": 48.5},
                           figure_times_h=(*FOLD_TIMES_H, 84.0), measure=ecm_numbers)


if __name__ == "__main__":
    main(sys.argv[1:])
