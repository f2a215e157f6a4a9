"""What accuracy costs in time: the bilayer strip over a ladder of settings, against Timoshenko.

Scene demos/accuracy_study.toml (a two-layer strip whose upper layer grows 0.1 % along x, nu = 0,
so Timoshenko's bimetal curvature is exact); ladder bench/accuracy/bilayer.toml: mesh side,
rows, time step, Newton tolerance, engine, linear solver, quadrature degree and MPI ranks, each
varied alone from the base run (``morphofold study accuracy``, docs/accuracy.md). Numbers:
mesh_side_order (the fitted order of the curvature error in the mesh side: 2, measured 1.89),
finest_mesh_error (relative curvature error at the finest side: measured 1.2 % at 0.5 µm) and
runs (26). --small runs only the mesh-side and engine knobs at three and two values.

Run time here (bench/run_demos.py, shared 2-core machine, loaded): full 49 s (26 runs),
--small 12 s.
Pictures in OUT/: pareto.png (error against wall time, log-log, one marker per knob), with
study.csv, study.md and study.json beside it.
"""

import sys
import tempfile
import time
from pathlib import Path

from morphofold.demos import DemoResult, demo_options, demos_dir, print_result

SMALL_LADDER = '''scene = "{scene}"
quantity = "bilayer_curvature"

[[knob]]
name = "mesh side"
key = "mesh.target_side_um"
values = [2.0, 1.41, 1.0]
expected_order = 2

[[knob]]
name = "engine"
key = "solver.engine"
values = ["bespoke", "fenicsx"]
size = "none"
'''


def main(argv=None):
    from morphofold.study.accuracy import load_ladder, run_study

    opts = demo_options("accuracy_study", __doc__, argv)
    scene = demos_dir() / "accuracy_study.toml"
    started = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        if opts.small:
            ladder_file = Path(tmp) / "small.toml"
            ladder_file.write_text(SMALL_LADDER.format(scene=scene.as_posix()))
        else:
            ladder_file = demos_dir().parent / "bench" / "accuracy" / "bilayer.toml"
        ladder = load_ladder(ladder_file, scene=scene)
        result = run_study(ladder, opts.out, data_dir=opts.data_dir)
    side = [r for r in result.records if r.knob == "mesh side" and r.status == "ok"]
    finest = min(side, key=lambda r: float(r.value))
    numbers = {"mesh_side_order": float(result.orders["mesh side"]["observed"]),
               "finest_mesh_error": float(finest.error),
               "runs": float(len(result.records))}
    demo = DemoResult(name="accuracy_study", out_dir=Path(opts.out), pictures=[Path(opts.out) / "pareto.png"],
                      wall_s=time.perf_counter() - started, numbers=numbers)
    print_result(demo)
    return demo


if __name__ == "__main__":
    main(sys.argv[1:])
