"""The IPC barrier ([contact.barrier], issue 21) on both engines: the FEniCSx engine's residual
and Jacobian with the barrier part equal the bespoke engine's, the Jacobian is the derivative of
the residual, and two MPI ranks give the serial positions of slabs pushed against the barrier."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import ipctk
import numpy as np
from jacobian_checks import central_difference_jacobian  # noqa: E402
from mpi_contact_scene import barrier_scene  # noqa: E402

from morphofold.config.schema.contact import ContactSection  # noqa: E402
from morphofold.fenicsx import dolfinx_compat  # noqa: F401,E402  (DOLFINx through the compat module)
from morphofold.mpi_launch import mpirun_command, mpirun_environment  # noqa: E402
from tests.contact_meshes import facing_slab_engines  # noqa: E402

HERE = Path(__file__).resolve().parent


def test_barrier_residual_and_jacobian_equal_the_bespoke_engine_and_the_derivative():
    # apical faces 0.05 µm apart, inside d̂ = 0.1 µm: vertex-face and edge-edge pairs across
    mesh, bespoke, fenicsx = facing_slab_engines(0.05, ContactSection(barrier={"activation_distance_um": 0.1}))
    fg = np.tile(np.eye(3), (mesh.num_elements, 1, 1))
    problem = bespoke.substep_system(mesh.positions_um, fg, 60.0)
    system = fenicsx.substep_system(mesh.positions_um, fg, 60.0)
    assert problem.prepared.counts["barrier_pairs"] >= 20
    red = problem.reduced
    x0 = red.enforce(mesh.positions_um.reshape(-1)
                     + 0.005 * np.random.default_rng(0).standard_normal(mesh.num_dofs))
    barrier = problem.prepared.term("barrier")
    assert barrier.min_distance_um(x0) < 0.1 and np.abs(barrier.residual(x0)).max() > 1.0  # pN: it acts
    ev = problem.evaluate(x0, with_matrix=True)
    order = system.rl.petsc_index
    g = system.reduced_residual(x0)[order]
    K = system.reduced_jacobian(x0).toarray()[np.ix_(order, order)]
    np.testing.assert_allclose(g, ev.residual, rtol=0, atol=1e-10 * np.abs(ev.residual).max())
    np.testing.assert_allclose(K, ev.matrix.toarray(), rtol=0, atol=1e-10 * np.abs(K).max())
    # with the exact pair Hessians (no PSD projection) K is the derivative of g
    for part in (barrier, system.prepared.term("barrier")):
        part.psd_projection = ipctk.PSDProjectionMethod.NONE
    K = system.reduced_jacobian(x0).toarray()[np.ix_(order, order)]
    fd = central_difference_jacobian(system, red, x0, h=1e-7, order=order)
    np.testing.assert_allclose(K, fd, rtol=0, atol=1e-5 * np.abs(K).max())


def test_two_ranks_push_against_the_barrier_as_one(tmp_path):
    out = tmp_path / "barrier.npz"
    env = mpirun_environment(python_path=[HERE.parents[1]])
    subprocess.run([*mpirun_command(2), sys.executable, str(HERE / "mpi_contact_scene.py"), str(out), "barrier"],
                   check=True, env=env, timeout=300, capture_output=True)
    saved = np.load(out)
    assert min(saved["barrier_owned_nodes"]) > 0  # the mesh is split
    serial, _, _, engine = barrier_scene()
    reference = engine.mesh.positions_um
    n = reference.shape[0] // 2
    # the walls closed from 0.4 µm to inside d̂ and stopped there
    gap = serial[n:, 2].min() - serial[:n, 2].max()
    assert 0.0 < gap < 0.1
    scale = np.abs(serial - reference).max()
    assert scale > 0.1
    assert np.abs(saved["barrier_positions_um"] - serial).max() <= 1e-9 * scale
