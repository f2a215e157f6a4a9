"""The small gradient scene's FEniCSx gradient on however many ranks it is started on; rank 0
writes {"objective": J, "gradient": {key: dJ/dkey}, "owned_nodes": [per rank]} as JSON.

    mpirun -n 2 python tests/fenicsx/mpi_gradient_scene.py OUT.json
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
from mpi4py import MPI

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from gradient_scene import small_scene  # noqa: E402

from morphofold.sensitivity import TargetPositions, gradient_of_run  # noqa: E402
from morphofold.simulation.setup import build_mesh  # noqa: E402

#: the keys of the 2-rank check: growth, materials, drag
KEYS = ["growth[1].rates_per_h[0]", "growth[1].angle_deg", "materials[0].youngs_modulus_pa",
        "materials[1].poisson_ratio", "drag.apical_pa_s_per_um"]


def scene_gradient():
    """(J, {key: dJ/dkey}, nodes owned by each rank) of the small scene on the FEniCSx engine."""
    scene = small_scene()
    mesh = build_mesh(scene)
    target = mesh.positions_um + np.random.default_rng(1).normal(size=mesh.positions_um.shape)
    result = gradient_of_run(scene, KEYS, TargetPositions(target), engine="fenicsx")
    # the partition of the mesh the run's engine was built on (DOLFINx partitions it the same way)
    from morphofold.fenicsx import dolfinx_compat as compat

    owned = compat.owned_size(compat.vector_p1_space(compat.create_prism_mesh(mesh.positions_um, mesh.elements,
                                                                              MPI.COMM_WORLD)))
    return result.objective, result.gradient, MPI.COMM_WORLD.allgather(int(owned))


if __name__ == "__main__":
    J, gradient, owned = scene_gradient()
    if MPI.COMM_WORLD.rank == 0:
        Path(sys.argv[1]).write_text(json.dumps({"objective": J, "gradient": gradient, "owned_nodes": owned}))
