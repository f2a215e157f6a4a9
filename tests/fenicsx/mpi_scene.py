"""A small scene for the 2-rank test: a growing half disc with symmetry, circumference and drag,
three 900 s steps on the FEniCSx engine; rank 0 saves the final positions (input order).

    mpirun -n 2 python tests/fenicsx/mpi_scene.py OUT.npy
"""

from __future__ import annotations

import sys

import numpy as np
from mpi4py import MPI

from morphofold.convergence import NewtonOptions
from morphofold.fenicsx.engine import FenicsxEngine
from morphofold.growth import UniformGrowth
from morphofold.mesh import build_outline_mesh
from morphofold.simulation.stepper import advance
from morphofold.state import TissueState


def run_scene() -> tuple[np.ndarray, np.ndarray, list[int]]:
    """(final positions, reference positions) in µm, input order, on every rank, and the number
    of nodes each rank owns."""
    mesh = build_outline_mesh("ellipse", length_x_um=30.0, width_y_um=20.0, target_side_um=4.0,
                              layers=[("basal", 2.0, 1), ("apical", 2.0, 1)], half_domain=True)
    apical = mesh.element_layer == 1
    engine = FenicsxEngine(mesh, youngs_modulus_pa=np.where(apical, 100.0, 25.0), poisson_ratio=0.29,
                           apical_viscosity_pa_s_per_um=1600.0, basal_viscosity_pa_s_per_um=10.0,
                           growth_sources=[UniformGrowth((0.1, 0.03, 0.0), 20.0, 0.0, 1e9, apical)])
    state = TissueState.initial(mesh.positions_um, mesh.num_elements)
    for _ in range(3):
        state, _ = advance(engine, state, 900.0, linear_solver=None,
                           options=NewtonOptions(update_tolerance_um=1e-11, residual_rtol=1e-12))
    return state.positions_um, mesh.positions_um, MPI.COMM_WORLD.allgather(engine.layout.num_owned_blocks)


if __name__ == "__main__":
    x, _, owned = run_scene()
    if MPI.COMM_WORLD.rank == 0:
        np.savez(sys.argv[1], positions_um=x, owned_nodes=owned)
