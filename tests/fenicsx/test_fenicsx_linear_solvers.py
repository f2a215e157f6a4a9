"""The FEniCSx engine's linear solvers (morphofold.fenicsx.linear_solvers): every named solver
gives the same sub-step as the bespoke engine, GAMG gets the rigid-body near-nullspace, "auto"
picks by size, and the factorization is timed apart from the solve."""

from __future__ import annotations

import numpy as np
import pytest
from slab import SuperLUSolver  # noqa: E402

from morphofold.bespoke.engine import BespokeEngine  # noqa: E402
from morphofold.constraints import standard_constraints  # noqa: E402
from morphofold.convergence import NewtonOptions  # noqa: E402

# DOLFINx through the compat module first: a plain `import dolfinx` makes VTK abort later
from morphofold.fenicsx import dolfinx_compat  # noqa: F401,E402
from morphofold.fenicsx.engine import FenicsxEngine  # noqa: E402
from morphofold.fenicsx.linear_solvers import (  # noqa: E402
    ITERATIVE_ABOVE_REDUCED_DOFS,
    LINEAR_SOLVER_OPTIONS,
    resolve_linear_solver,
    rigid_body_modes,
)
from morphofold.growth import UniformGrowth  # noqa: E402
from morphofold.mesh import build_outline_mesh  # noqa: E402
from morphofold.state import TissueState  # noqa: E402

TIGHT = NewtonOptions(update_tolerance_um=1e-11, residual_rtol=1e-12)


@pytest.fixture(scope="module")
def half_disc():
    mesh = build_outline_mesh("ellipse", length_x_um=30.0, width_y_um=20.0, target_side_um=3.0,
                              layers=[("basal", 2.0, 1), ("apical", 2.0, 1)], half_domain=True)
    apical = mesh.element_layer == 1
    growth = UniformGrowth((0.1, 0.03, 0.0), 20.0, 0.0, 1e9, apical)
    kw = dict(youngs_modulus_pa=np.where(apical, 100.0, 25.0), poisson_ratio=0.29,
              apical_viscosity_pa_s_per_um=1600.0, basal_viscosity_pa_s_per_um=10.0,
              constraints=standard_constraints(mesh), growth_sources=[growth])
    bespoke = BespokeEngine(mesh, **kw)
    state = TissueState.initial(mesh.positions_um, mesh.num_elements)
    fg = bespoke.grown(state.positions_um, state.growth_gradients, 0.0, 900.0)
    reference, _ = bespoke.solve_substep(state.positions_um, fg, 900.0, None, linear_solver=SuperLUSolver(),
                                         options=TIGHT)
    assert reference.converged
    return mesh, kw, state, fg, reference


@pytest.mark.parametrize("name", sorted(LINEAR_SOLVER_OPTIONS))
def test_every_linear_solver_gives_the_bespoke_substep(half_disc, name):
    """Direct or CG + GAMG (relative tolerance 1e-10): the same converged positions as the bespoke
    engine with SuperLU, to 1e-8 of the displacement, factorization timed apart from the solve."""
    mesh, kw, state, fg, reference = half_disc
    engine = FenicsxEngine(mesh, linear_solver=name, **kw)
    assert engine.linear_solver_name == name
    result, _ = engine.solve_substep(state.positions_um, fg, 900.0, None, options=TIGHT)
    assert result.converged, result.reason
    displacement = np.abs(reference.positions_flat - mesh.positions_um.ravel()).max()
    assert displacement > 1e-2
    assert np.abs(result.positions_flat - reference.positions_flat).max() <= 1e-8 * displacement
    t = result.timings_s
    assert t["factorization"] > 0 and t["solve"] > 0 and t["assembly"] > 0
    if LINEAR_SOLVER_OPTIONS[name]["ksp_type"] == "preonly":
        assert t["linear_iterations"] == result.iterations  # one application of the factors per Newton iteration
    else:
        assert t["linear_iterations"] > 2 * result.iterations  # CG iterates


def test_petsc_options_override_the_linear_solver():
    mesh = build_outline_mesh("ellipse", length_x_um=20.0, width_y_um=12.0, target_side_um=4.0,
                              layers=[("basal", 2.0, 1), ("apical", 2.0, 1)], half_domain=True)
    engine = FenicsxEngine(mesh, youngs_modulus_pa=50.0, poisson_ratio=0.3, linear_solver="mumps",
                           petsc_options={"pc_type": "lu"})
    assert engine.petsc_options["pc_type"] == "lu"
    assert engine.petsc_options["pc_factor_mat_solver_type"] == "mumps"
    assert engine.petsc_options["snes_type"] == "newtonls"


def test_auto_is_direct_up_to_the_threshold_and_iterative_above():
    assert resolve_linear_solver("auto", 10_000) == "mumps"
    assert resolve_linear_solver("auto", 410_000) == "mumps"  # direct was the faster at 409k DOF (OpenBLAS)
    assert resolve_linear_solver("auto", ITERATIVE_ABOVE_REDUCED_DOFS) == "mumps"
    assert resolve_linear_solver("auto", ITERATIVE_ABOVE_REDUCED_DOFS + 1) == "cg_gamg"
    assert resolve_linear_solver("cholmod", 10) == "cholmod"
    with pytest.raises(ValueError, match="unknown FEniCSx linear solver 'pardiso'"):
        resolve_linear_solver("pardiso", 10)


def test_rigid_body_modes_are_orthonormal_and_free_of_stress(half_disc):
    """The reduced elastic tangent (no drag) maps the x and z translations to ~0: the modes GAMG
    receives are the elastic operator's nullspace where the constraints allow one (y moves and
    rotations meet the fixed y of the symmetry line, so there they are only near-null)."""
    mesh, kw, *_ = half_disc
    engine = FenicsxEngine(mesh, **{**kw, "apical_viscosity_pa_s_per_um": 0.0, "basal_viscosity_pa_s_per_um": 0.0})
    rl = engine.reduced_layout
    modes = rigid_body_modes(rl, mesh.positions_um)
    gram = np.array([[a.dot(b) for b in modes] for a in modes])
    assert np.allclose(gram, np.eye(6), atol=1e-12)
    system = engine.substep_system(mesh.positions_um, np.tile(np.eye(3), (mesh.num_elements, 1, 1)), 900.0)
    K = system.reduced_jacobian(mesh.positions_um.ravel())
    scale = np.abs(K).max()
    for m in (modes[0], modes[2]):  # x and z translations (the bound columns move with their masters)
        assert np.abs(K @ m.array).max() <= 1e-10 * scale
    assert np.abs(K @ modes[1].array).max() > 1e-3 * scale  # y translation: held by the symmetry line
