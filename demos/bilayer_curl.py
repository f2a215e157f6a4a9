"""A two-layer strip whose upper layer grows curls like a bimetal (Timoshenko's formula).

Scene demos/bilayer_curl.toml: a 100 x 10 µm strip, two equal 3 µm layers; the upper one grows
2 %/h along x for 5 h and the strip curls through about 140°, ends down. Timoshenko's bimetal
curvature for equal layers is 3 ε / (2 h); linear prisms are ~9 % too stiff in bending (shear
locking), so the strip reaches ~0.9 of it (measured 0.88). Numbers: curvature_per_um (of the circle fitted to
the layer interface away from the free ends), timoshenko_per_um and their ratio.

Run time here (bench/run_demos.py, shared 2-core machine): full 10 s, --small (1 h) 7 s.
Pictures in OUT/pictures/: tissue_final.png (the strip from above + its section along y = 0),
tissue_timeline.png, tissue_NNNNNN.png per frame; tissue_at_{0,2,5}.00h.png, indentation_at_*.png,
strain_at_*.png, kymograph.png, summary.png.
"""

import math
import sys

import numpy as np

from morphofold.demos import scene_demo_main


def fitted_circle(x, z):
    """Radius and centre height of the least-squares circle through the points (x, z)."""
    a = np.column_stack([x, z, np.ones_like(x)])
    c = np.linalg.lstsq(a, x**2 + z**2, rcond=None)[0]
    xc, zc = c[0] / 2, c[1] / 2
    return float(np.sqrt(c[2] + xc**2 + zc**2)), float(zc)


def curvature(ends):
    ref, x = ends.mesh.positions_um, ends.last_um
    thickness = float(ref[:, 2].max() - ref[:, 2].min())  # µm, two equal layers
    interface = np.isclose(ref[:, 2], thickness / 2) & (np.abs(ref[:, 0]) < 40.0)  # away from the free ends
    radius, centre_z = fitted_circle(x[interface, 0], x[interface, 2])
    eps = math.exp(ends.scenario["growth"][0]["rates_per_h"][0] * ends.hours) - 1.0
    timoshenko = 1.5 * eps / thickness  # equal layers and moduli: 6 ε (1 + 1)² / (h (3 (1 + 1)² + 2·2))
    sign = 1.0 if centre_z < x[interface, 2].min() else -1.0  # centre below: the growing layer outside
    return {"curvature_per_um": sign / radius, "timoshenko_per_um": timoshenko,
            "curvature_over_timoshenko": sign / radius / timoshenko}


def main(argv=None):
    return scene_demo_main(__file__, __doc__, argv, small={"time.end_h": 1.0, "time.step_h": 0.5},
                           figure_times_h=(0.0, 2.0, 5.0), measure=curvature)


if __name__ == "__main__":
    main(sys.argv[1:])
