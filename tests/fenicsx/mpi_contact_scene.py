"""Contact scenes for the 2-rank test, on the FEniCSx engine (or another engine class):

- ``packing_scene``: two slabs pushed together (2 pN per node) through drag; packing keeps
  their apical faces apart (the pairs join nodes of both slabs: of both ranks, once split);
- ``binding_scene``: two slabs thickening into each other (apical faces 1.2 µm apart, basal
  faces fixed); their apical nodes adhere (and may collapse) between steps, so the bindings'
  masters and slaves may sit on different ranks;
- ``barrier_scene``: the slabs of ``packing_scene`` pushed together against the IPC barrier
  ([contact.barrier], no packing): every rank holds the whole collision surface.

    mpirun -n 2 python tests/fenicsx/mpi_contact_scene.py OUT.npz [SCENE ...]   (default: packing binding)

Rank 0 saves the final positions, the most packing pairs of any step, the bindings and, for
each binding, the ranks that own its master and its slave.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from mpi4py import MPI

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from morphofold.config.schema.contact import ContactSection  # noqa: E402
from morphofold.constraints import DofConstraints  # noqa: E402
from morphofold.contact.model import ADHESION_KEY, COLLAPSE_KEY  # noqa: E402
from morphofold.convergence import NewtonOptions  # noqa: E402
from morphofold.fenicsx.engine import FenicsxEngine  # noqa: E402
from morphofold.growth import UniformGrowth  # noqa: E402
from morphofold.simulation.stepper import advance  # noqa: E402
from morphofold.state import TissueState  # noqa: E402
from tests.contact_meshes import facing_slabs, pushed_slab_engine  # noqa: E402

OPTIONS = NewtonOptions(update_tolerance_um=1e-11, residual_rtol=1e-12)


def _solver(engine_class):
    if engine_class is FenicsxEngine:
        return None  # PETSc's
    from tests.slab import SuperLUSolver

    return SuperLUSolver()


def _run(engine, mesh, steps: int, dt_s: float):
    state = TissueState.initial(mesh.positions_um, mesh.num_elements)
    most_pairs = 0
    for _ in range(steps):
        state, report = advance(engine, state, dt_s, linear_solver=_solver(type(engine)), options=OPTIONS)
        most_pairs = max(most_pairs, report.counts.get("packing_pairs", 0))
    bindings = np.concatenate([np.asarray(state.extras.get(k, np.zeros((0, 2))), np.int64).reshape(-1, 2)
                               for k in (ADHESION_KEY, COLLAPSE_KEY)])
    return state.positions_um, most_pairs, bindings, engine


def packing_scene(engine_class=FenicsxEngine, steps: int = 30):
    """(final positions (N, 3) µm, most packing pairs of a step, bindings (k, 2), engine)."""
    mesh, engine = pushed_slab_engine(engine_class, ContactSection(packing={"force_per_volume_pa_per_um": 100.0}),
                                 gap_um=1.0)
    return _run(engine, mesh, steps, 0.1)


def barrier_scene(engine_class=FenicsxEngine, steps: int = 12):
    """As ``packing_scene``, the walls held apart by the IPC barrier (d̂ = 0.1 µm) instead."""
    mesh, engine = pushed_slab_engine(engine_class, ContactSection(barrier={"activation_distance_um": 0.1}),
                                 gap_um=0.4, shift_xy=(0.13, 0.07))
    return _run(engine, mesh, steps, 0.1)


def binding_scene(engine_class=FenicsxEngine, steps: int = 10):
    """As ``packing_scene``, with adhesion and collapse (and packing) on."""
    mesh = facing_slabs(3, 3, 1, lx=6.0, ly=6.0, lz=2.0, gap_um=1.2, shift_xy=(0.1, 0.0))
    basal = np.flatnonzero(mesh.node_surface == 0)
    constraints = DofConstraints(mesh.num_dofs).fix((3 * basal[:, None] + np.arange(3)).ravel(),
                                                    mesh.positions_um[basal].ravel())
    engine = engine_class(
        mesh, youngs_modulus_pa=100.0, poisson_ratio=0.29, apical_viscosity_pa_s_per_um=1000.0,
        basal_viscosity_pa_s_per_um=10.0, constraints=constraints,
        growth_sources=[UniformGrowth((0.0, 0.0, 0.5), 0.0, 0.0, 1e9, np.ones(mesh.num_elements, bool))],
        contact=ContactSection(packing=True, adhesion=True, collapse=True),
    )
    return _run(engine, mesh, steps, 360.0)


if __name__ == "__main__":
    out = {}
    scenes = {"packing": packing_scene, "binding": binding_scene, "barrier": barrier_scene}
    for name in sys.argv[2:] or ("packing", "binding"):
        scene = scenes[name]
        x, most_pairs, bindings, engine = scene()
        out[f"{name}_positions_um"] = x
        out[f"{name}_packing_pairs"] = most_pairs
        out[f"{name}_bindings"] = bindings
        out[f"{name}_binding_owners"] = engine.layout.node_owner[bindings].reshape(-1, 2)
        out[f"{name}_owned_nodes"] = MPI.COMM_WORLD.allgather(engine.layout.num_owned_blocks)
    if MPI.COMM_WORLD.rank == 0:
        np.savez(sys.argv[1], **out)
