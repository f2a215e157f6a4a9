"""The FEniCSx engine leaves no PETSc objects on petsc4py's garbage lists between sub-steps.

petsc4py 3.18 does not destroy a PETSc object when Python drops it: it queues it on its
communicator's garbage list until ``PETSc.garbage_cleanup`` (``dolfinx_compat``). Before the
engine collected them at the end of every sub-step, each new binding set queued the old layout's
K_r (with its COO maps), P and g_r, and every Newton iteration its trial vectors: from the Fig. 5G
state at 70 h, 311 objects and +105 MiB of RSS after 16 steps (docs/performance.md, "Memory")."""

from __future__ import annotations

import numpy as np
from mpi4py import MPI
from mpi_contact_scene import OPTIONS, barrier_scene, binding_scene
from petsc4py import PETSc

from morphofold.contact.model import ADHESION_KEY
from morphofold.fenicsx import dolfinx_compat as compat
from morphofold.fenicsx.engine import FenicsxEngine


def _queued(engine: FenicsxEngine) -> int:
    return sum(compat.petsc_garbage_count(c) for c in (engine.comm, engine.dolfinx_mesh.comm))


def test_the_garbage_count_sees_dropped_objects_and_the_collection_empties_it():
    comm = MPI.COMM_WORLD.Dup()
    try:
        for _ in range(5):
            v = PETSc.Vec().createMPI(100, comm=comm)
            A = PETSc.Mat().createAIJ([10, 10], nnz=1, comm=comm)
            A.assemble()
            del v, A
        kept = PETSc.Vec().createMPI(100, comm=comm)
        assert compat.petsc_garbage_count(comm) == 10  # dropped, not destroyed
        compat.collect_petsc_garbage(comm)
        assert compat.petsc_garbage_count(comm) == 0
        assert kept.getSize() == 100  # a live object is left alone
        kept.destroy()
        assert compat.petsc_garbage_count(comm) == 0  # an explicit destroy() never queues
    finally:
        comm.Free()


def test_sub_steps_with_new_binding_sets_leave_no_queued_petsc_objects():
    """The binding scene, then a sub-step on each of three more binding sets: every new set
    builds a layout that replaces the last one (its P, K_r, g_r and SNES dropped), and the
    packing blocks give a K_step per sub-step."""
    _, _, bindings, engine = binding_scene(FenicsxEngine, steps=4)
    assert bindings.size > 0 and _queued(engine) == 0
    mesh = engine.mesh
    free = np.flatnonzero(mesh.node_surface != 0)  # not the held basal nodes
    fg = np.tile(np.eye(3), (mesh.num_elements, 1, 1))
    rebuilds = len(engine.binding_rebuild_s)
    for k in range(3):
        extras = {ADHESION_KEY: np.array([[free[k], free[k + 4]]])}
        result, _ = engine.solve_substep(mesh.positions_um, fg, 360.0, extras, options=OPTIONS)
        assert result.converged
        assert _queued(engine) == 0
    assert len(engine.binding_rebuild_s) == rebuilds + 3


def test_barrier_sub_steps_leave_no_queued_petsc_objects():
    """The barrier scene: the step limit (collision-free step) and its trial vectors at every
    Newton iterate, and a K_step whose block pattern changes between iterates."""
    x, _, _, engine = barrier_scene(FenicsxEngine, steps=4)
    assert np.max(np.abs(x - engine.mesh.positions_um)) > 0.05  # the slabs moved against the barrier
    assert _queued(engine) == 0
