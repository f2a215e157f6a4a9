"""The FEniCSx engine's own assembly (morphofold.fenicsx.cell_assembly) against DOLFINx's: the
FFCx kernels run cell by cell sum to DOLFINx's assembled vector and matrix, and K_r summed by
MatSetValuesCOO straight into the reduced unknowns equals Pᵀ (K + D) P by MatPtAP, with fixed
DOFs, a slave bound to a master and the drag diagonal."""

from __future__ import annotations

import numpy as np
import pytest
from jacobian_checks import reduced_jacobian_errors  # noqa: E402
from petsc4py import PETSc  # noqa: E402
from slab import slab_mesh  # noqa: E402

from morphofold.constraints import DofConstraints  # noqa: E402
from morphofold.fenicsx import dolfinx_compat as compat  # noqa: F401  (DOLFINx through the compat module)
from morphofold.fenicsx.engine import FenicsxEngine  # noqa: E402


def _engine_at_random_state(seed: int = 3, bind: bool = True, **kw):
    mesh = slab_mesh(3, 2, 2, lx=3.0, ly=2.0, lz=1.0, jitter=0.2)
    # fixed DOFs (z of three bottom nodes, x of one) and one node bound to another (eq. 27-30)
    constraints = DofConstraints(mesh.num_dofs).fix([2, 5, 8, 0], [0.0, 0.0, 0.0, 0.0])
    if bind:
        constraints = constraints.bind(3 * 20 + np.arange(3), 3 * 21 + np.arange(3))
    engine = FenicsxEngine(mesh, youngs_modulus_pa=np.linspace(50, 150, mesh.num_elements), poisson_ratio=0.3,
                           constraints=constraints, **kw)
    rng = np.random.default_rng(seed)
    engine.set_growth_gradients(np.eye(3) + 0.05 * rng.normal(size=(mesh.num_elements, 3, 3)))
    x = mesh.positions_um + 0.05 * rng.normal(size=mesh.positions_um.shape)
    engine.set_displacements_owned(engine.layout.owned(x) - engine.layout.owned(mesh.positions_um))
    return engine, rng


def _dolfinx_matrix(engine):
    A = compat.create_matrix(engine.forms.jacobian)
    compat.assemble_matrix_into(A, engine.forms.jacobian)
    return A


def test_cell_loop_sums_to_dolfinx_assembled_residual_and_tangent():
    engine, _ = _engine_at_random_state()
    b = compat.create_vector(engine.forms.residual)
    compat.assemble_vector_into(b, engine.forms.residual)
    engine.assemble_elastic_forces()
    assert np.abs(b.array).max() > 1.0  # a stressed state (pN)
    assert np.abs(engine.residual_vector.array - b.array).max() <= 1e-13 * np.abs(b.array).max()

    import scipy.sparse

    A = _dolfinx_matrix(engine)
    Ke = engine.cells.tabulate(engine._jacobian_kernel)  # (cells, 324)
    dofs = engine.cells.cell_dofs  # (cells, 18)
    rows = np.broadcast_to(dofs[:, :, None], (dofs.shape[0], 18, 18)).ravel()
    cols = np.broadcast_to(dofs[:, None, :], (dofs.shape[0], 18, 18)).ravel()
    mine = scipy.sparse.coo_matrix((Ke.ravel(), (rows, cols)), shape=A.getSize()).tocsr()
    indptr, indices, data = A.getValuesCSR()
    theirs = scipy.sparse.csr_matrix((data, indices, indptr), shape=A.getSize())
    assert abs(mine - theirs).max() <= 1e-13 * abs(theirs).max()


def test_coo_reduced_matrix_equals_ptap_of_the_full_matrix_with_drag():
    engine, rng = _engine_at_random_state()
    rl = engine.reduced_layout
    assert rl.reduced.num_reduced < engine.mesh.num_dofs - 4  # fixed DOFs and a slave are gone
    _, _, K_r, _ = engine.solver_for(rl)
    drag = rng.uniform(1.0, 2.0, engine.layout.owned_input_dofs.size)  # c/dt, Pa µm
    engine.assemble_reduced_jacobian(drag)
    A = _dolfinx_matrix(engine)
    d = A.createVecLeft()
    d.array[:] = drag
    A.setDiagonal(d, addv=PETSc.InsertMode.ADD_VALUES)
    expected = A.PtAP(rl.prolongation)
    diff = K_r.copy()
    diff.axpy(-1.0, expected, structure=PETSc.Mat.Structure.DIFFERENT_NONZERO_PATTERN)
    assert expected.norm(PETSc.NormType.INFINITY) > 10.0
    assert diff.norm(PETSc.NormType.INFINITY) <= 1e-13 * expected.norm(PETSc.NormType.INFINITY)
    assert K_r.getInfo()["nz_used"] == expected.getInfo()["nz_used"]  # PtAP's pattern: one analysis per layout


def test_det_fe_through_the_cell_loop_equals_dolfinx_expression():
    engine, _ = _engine_at_random_state()
    cells = np.arange(engine.cells.num_cells, dtype=np.int32)
    theirs = compat.evaluate_expression(engine.forms.det_fe, cells).min(axis=1)
    mine = engine.min_det_fe_local()
    assert np.ptp(mine) > 0.01  # det Fe differs between cells
    np.testing.assert_allclose(mine, theirs, rtol=1e-14)


def test_inverted_cell_is_found_and_the_check_is_redone_when_u_changes():
    engine, _ = _engine_at_random_state()
    assert engine.bad_cells_local().size == 0
    u = engine.u.x.array
    top = engine.cells.cell_dofs[0].reshape(6, 3)[3:, 2]  # z DOFs of cell 0's upper triangle
    u[top] -= 5.0  # far below its lower triangle (thickness 0.5 µm): det F < 0
    assert 0 in engine.bad_cells_local()
    u[top] += 5.0
    assert engine.bad_cells_local().size == 0


@pytest.mark.parametrize("options", [dict(reduced_volumetric=True), dict(quadrature_degree=3)])
def test_tangent_equals_finite_differences_for_the_other_rules(options):
    """The closed-form tangent with the lambda terms at the cell centre, or on FFCx's rule of
    degree 3, is still the derivative of its residual (central differences)."""
    engine, rng = _engine_at_random_state(bind=False, **options)
    mesh, red = engine.mesh, engine.reduced
    fg = np.eye(3) + 0.05 * rng.normal(size=(mesh.num_elements, 3, 3))
    system = engine.substep_system(mesh.positions_um, fg, 100.0)
    x = red.enforce(mesh.positions_um.ravel() + 0.05 * rng.normal(size=mesh.num_dofs))
    _, asymmetry, fd_error = reduced_jacobian_errors(system, red, x, rng, directions=2)
    assert asymmetry <= 1e-10  # the Hessian of the stored energy + drag
    assert fd_error <= 1e-7
