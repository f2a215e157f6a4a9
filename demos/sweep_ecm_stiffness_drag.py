"""A parameter sweep on dask: basal ECM stiffness x apical drag on the default demo (8 cases).

Sweep demos/sweeps/ecm_stiffness_drag.toml: the default demo's wing disc with the basal ECM's
Young's modulus 400, 800, 1600, 3200 Pa and the apical drag 8000, 16000 Pa·s/µm, each case a
normal run folder OUT/case-<id>/, run on a dask LocalCluster (one worker per core); cases.csv
gets each case's parameters, status, wall time and fold analysis. The demo starts the sweep
afresh (an earlier sweep in OUT is removed). --small: the first two ECM moduli at the first drag,
to 2 h. Numbers: cases_done, and fold_depth_um_E<modulus>pa_drag<drag>, the midline fold depth
of each case at the default's end (9 h): every case has one fold at the midline by the 3 µm rule
(r = 0.43-0.45); a lower apical drag (outside the hinge), and a stiffer membrane up to 1600 Pa,
give a deeper fold (9.6 µm at 400 Pa and 16000 Pa·s/µm, 13.0 µm at 1600 Pa, 12.2 µm at 3200 Pa;
at 8000 Pa·s/µm 21.2, 23.1, 25.3, 24.1 µm at 400 to 3200 Pa).

Run time here (shared 2-core machine under load): full 139 s wall, 96 s CPU, --small 9 s.
Pictures: OUT/pictures/score_map.png (each case's fold count and indentation map on the
parameter grid) and each case's run pictures in OUT/case-<id>/pictures/.
"""

import shutil
import sys
import time

from morphofold.demos import (
    DemoResult,
    demo_options,
    midline_fold,
    print_result,
    run_ends,
    scene_dict,
    with_overrides,
)

SWEEP = "sweeps/ecm_stiffness_drag"
SMALL_BASE = {"time.end_h": 2.0, "time.step_h": 1.0}


def small_sweep(raw, base_raw):
    """The sweep with an inline, shortened base and the grid cut to two cases."""
    grid = dict(raw["grid"])
    first, *others = grid
    grid[first] = grid[first][:2]
    for key in others:
        grid[key] = grid[key][:1]
    sweep = {k: v for k, v in raw["sweep"].items() if k != "base"}
    return {"sweep": sweep, "base": with_overrides(base_raw, SMALL_BASE, "base"), "grid": grid}


def main(argv=None):
    from morphofold.plot.sweep import plot_sweep_dir
    from morphofold.sweep import run_sweep, sweep_from_dict

    opts = demo_options("sweep_ecm_stiffness_drag", __doc__, argv)
    started = time.perf_counter()
    raw, path = scene_dict(SWEEP)
    if opts.small:
        base_raw, base_path = scene_dict(raw["sweep"]["base"].removesuffix(".toml"), path.parent)
        raw, base_dir = small_sweep(raw, base_raw), base_path.parent
    else:
        base_dir = path.parent
    spec = sweep_from_dict(raw, str(path), base_dir=base_dir, data_dir=opts.data_dir)
    if (opts.out / "sweep.json").is_file():
        shutil.rmtree(opts.out)  # a demo starts afresh: a --small sweep and the full one differ
    sweep = run_sweep(spec, opts.out)
    result = DemoResult(name=opts.name, out_dir=sweep.out_dir, pictures=plot_sweep_dir(sweep.out_dir), wall_s=0.0)
    result.numbers["cases_done"] = float(sweep.counts["done"])
    for case in spec.cases:
        ends = run_ends(sweep.out_dir / f"case-{case.id}")
        result.pictures += sorted((sweep.out_dir / f"case-{case.id}" / "pictures").glob("tissue_[ft]*.png"))
        modulus = case.parameters["materials.1.youngs_modulus_pa"]
        drag = case.parameters["drag.apical_pa_s_per_um"]
        result.numbers[f"fold_depth_um_E{modulus:g}pa_drag{drag:g}"] = midline_fold(ends.mesh, ends.last_um)[0]
    result.wall_s = time.perf_counter() - started
    print_result(result)
    return result


if __name__ == "__main__":
    main(sys.argv[1:])
