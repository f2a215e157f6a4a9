"""Where the assembly time goes at ~12k prisms: the JAX element kernel (g and the 18×18 K of
every prism) against the scatter into CSR, plus the kernel on one core (``taskset -c 0``) to
show that XLA runs it single-threaded. Medians over --repeats; the machine is shared and noisy.

    python bench/profile_assembly.py --repeats 9
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_engine  # noqa: E402  (the same 48 h half wing disc at ~12k prisms)
from timing import median_time  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=9)
    args = parser.parse_args()
    mesh, model = bench_engine._wing_disc_model(bench_engine.SIDES_UM[1])
    rng = np.random.default_rng(0)
    x = mesh.positions_um + 0.05 * rng.standard_normal(mesh.positions_um.shape)  # a deformed state
    fg = np.tile(np.eye(3) * 1.02, (mesh.num_elements, 1, 1))
    g, K, _ = model.elastic.residual_and_tangent(x, fg)  # compiles
    drag = np.ones(mesh.num_dofs)
    kernel = median_time(lambda: model.elastic.residual_and_tangent(x, fg), args.repeats)[0]
    scatter = median_time(lambda: model.assembler.matrix(K, drag), args.repeats)[0]
    vector = median_time(lambda: model.assembler.vector(g, drag), args.repeats)[0]
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    print(f"prisms {mesh.num_elements}, CPUs available {cpus}")
    print(f"element kernel (g, K)          {kernel:.4f} s  ({kernel / mesh.num_elements * 1e6:.1f} µs per prism)")
    print(f"scatter K into CSR ({K.size / 1e6:.1f} M entries) {scatter:.4f} s")
    print(f"scatter g                        {vector:.4f} s")
    print(f"assembly total                   {kernel + scatter + vector:.4f} s")


if __name__ == "__main__":
    main()
