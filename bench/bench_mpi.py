"""What MPI buys the FEniCSx engine: time per step and peak memory per rank on 1 and 2 ranks.

    mpirun -n 1 python bench/bench_mpi.py [--side 0.565] [--steps 2] [--linear-solver mumps]
    mpirun -n 2 python bench/bench_mpi.py [--side 0.565] [--steps 2] [--linear-solver mumps]

The gmsh 48 h half wing disc of bench_fenicsx_linear_solvers.py at target side ``--side`` µm
(0.565 µm: 90k DOF), the materials, drag and uniform growth there, ``--steps`` steps of 900 s
(the first one timed apart: MUMPS's analysis). Each rank reports its peak RSS (VmHWM, from
the start of the mesh build) and how many nodes it owns; rank 0 prints one markdown row.

Every rank holds the whole state in NumPy in input order (positions, Fg, growth; what the
time loop, checkpoints and outputs need), so only the DOLFINx mesh, the forms' data, K, K_r
and the factors are split: MPI saves the memory of the solve, not of the state.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from mpi4py import MPI

sys.path.insert(0, str(Path(__file__).resolve().parent))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--side", type=float, default=0.565)
    ap.add_argument("--steps", type=int, default=2)
    ap.add_argument("--linear-solver", default="mumps")
    args = ap.parse_args()
    import bench_fenicsx_linear_solvers as b

    from morphofold.convergence import NewtonOptions
    from morphofold.fenicsx.engine import FenicsxEngine
    from morphofold.growth import UniformGrowth
    from morphofold.mesh import build_outline_mesh
    from morphofold.mesh.prism_mesh import ElementPlacement

    comm = MPI.COMM_WORLD
    b._reset_peak()
    mesh = build_outline_mesh("ellipse", length_x_um=84.0, width_y_um=46.0, target_side_um=args.side,
                              layers=b.LAYERS, half_domain=True)
    E = np.where(mesh.element_placement == ElementPlacement.APICAL, 100.0, 25.0)
    growth = UniformGrowth((0.05, 0.05, 0.0), 0.0, 0.0, 1e12, np.ones(mesh.num_elements, bool))
    engine = FenicsxEngine(mesh, youngs_modulus_pa=E, poisson_ratio=0.29, apical_viscosity_pa_s_per_um=16000.0,
                           basal_viscosity_pa_s_per_um=10.0, growth_sources=[growth],
                           linear_solver=args.linear_solver, comm=comm)
    x = mesh.positions_um
    fg = np.broadcast_to(np.eye(3), (mesh.num_elements, 3, 3)).copy()
    walls, its = [], []
    for k in range(args.steps):
        fg = engine.grown(x, fg, k * 900.0, (k + 1) * 900.0)
        comm.barrier()
        t = time.perf_counter()
        result, _ = engine.solve_substep(x, fg, 900.0, None, options=NewtonOptions())
        walls.append(time.perf_counter() - t)
        its.append(result.iterations)
        assert result.converged, result.reason
        x = result.positions_flat.reshape(-1, 3)
    peaks = comm.gather(b._peak_mib(), root=0)
    owned = comm.gather(engine.layout.num_owned_blocks, root=0)
    if comm.rank == 0:
        later = walls[1:] or walls
        print(f"| {comm.size} | {3 * mesh.num_nodes} | {engine.linear_solver_name} | {walls[0]:.2f} | "
              f"{np.median(later):.2f} | {its} | {', '.join(str(n) for n in owned)} | "
              f"{', '.join(f'{p:.0f}' for p in peaks)} | {sum(peaks):.0f} |", flush=True)


if __name__ == "__main__":
    main()
