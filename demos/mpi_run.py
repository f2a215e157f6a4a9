"""The same scene on 1 and on 2 MPI ranks: the FEniCSx engine under mpirun gives the serial fold.

Scene demos/mpi_run.toml: the wing-disc hinge groove (wing_disc_fold at 4 µm, half ellipse,
10 h) on the FEniCSx engine. The demo runs it serially (OUT/ranks1) and with `mpirun -n 2` (OUT/ranks2; rank 0
writes, the others only compute) and reports the largest difference of the final node
positions relative to the largest displacement (max_relative_difference: round-off, measured
2e-15), both wall times, and the fold depth of the 2-rank run. On this 2-vCPU machine 2 ranks
are slower than 1 (the two vCPUs do not give two cores' throughput and MPI adds halo exchange);
on a workstation the point is memory and larger meshes.

Run time here (bench/run_demos.py, shared 2-core machine): full 18 s (serial 6.7 s, 2 ranks 6.9 s),
--small (2 h) 15 s.
Pictures in OUT/ranks2/pictures/: tissue_final.png, tissue_NNNNNN.png per frame;
tissue_at_{0,5,10}.00h.png, indentation_at_*.png, strain_at_*.png, kymograph.png, summary.png.
"""

import shutil
import subprocess
import sys
import time

import numpy as np

from morphofold.demos import (
    DemoResult,
    demo_options,
    draw_figure_pictures,
    midline_fold,
    print_result,
    scenario_with_overrides,
    scene_dict,
)
from morphofold.mpi_launch import mpirun_command, mpirun_environment

SMALL = {"time.end_h": 2.0}


def _run(command, env, label):
    started = time.perf_counter()
    done = subprocess.run(command, env=env, capture_output=True, text=True)
    if done.returncode != 0:
        sys.stderr.write(done.stderr[-3000:])
        raise SystemExit(f"demo mpi_run: the {label} run failed (exit {done.returncode})")
    return time.perf_counter() - started


def main(argv=None):
    from morphofold.analysis.run import open_run
    from morphofold.config.loader import dump_scenario_toml
    from morphofold.io.vtk import read_vtu

    opts = demo_options("mpi_run", __doc__, argv)
    try:
        mpirun = mpirun_command(2)
    except RuntimeError as exc:
        raise SystemExit(f"demo mpi_run: {exc}") from None
    raw, path = scene_dict("mpi_run")
    scenario = scenario_with_overrides(raw, SMALL if opts.small else {}, source=str(path), base_dir=path.parent,
                                       data_dir=opts.data_dir)
    if opts.out.exists():
        shutil.rmtree(opts.out)
    opts.out.mkdir(parents=True)
    scene = opts.out / "scene.toml"
    scene.write_text(dump_scenario_toml(scenario))
    env = mpirun_environment()
    cli = [sys.executable, "-m", "morphofold.cli.main", "run", str(scene), "--quiet"]
    if opts.data_dir is not None:
        cli += ["--data-dir", str(opts.data_dir)]
    serial_s = _run([*cli, "--out", str(opts.out / "ranks1")], env, "serial")
    mpi_s = _run([*mpirun, *cli, "--out", str(opts.out / "ranks2")], env, "2-rank")
    run = open_run(opts.out / "ranks2")
    x0, _ = run.read(0)
    x1 = read_vtu(opts.out / "ranks1" / "final.vtu")[0]
    x2 = read_vtu(opts.out / "ranks2" / "final.vtu")[0]
    scale = float(np.abs(x1 - x0).max())  # the largest displacement, µm
    pictures = sorted((opts.out / "ranks2" / "pictures").glob("*.png"))
    pictures += draw_figure_pictures(opts.out / "ranks2", None if opts.small else (0.0, 5.0, 10.0))
    depth_um, _ = midline_fold(run.mesh, x2)
    result = DemoResult(name="mpi_run", out_dir=opts.out, pictures=pictures, wall_s=serial_s + mpi_s,
                        numbers={"max_relative_difference": float(np.abs(x2 - x1).max()) / scale,
                                 "serial_wall_s": serial_s, "two_ranks_wall_s": mpi_s, "fold_depth_um": depth_um})
    print_result(result)
    return result


if __name__ == "__main__":
    main(sys.argv[1:])
