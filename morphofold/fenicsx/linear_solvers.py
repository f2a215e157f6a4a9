"""The FEniCSx engine's linear solvers: named PETSc option sets for K_r δx_r = -g_r, the choice
between them by problem size, and the rigid-body near-nullspace that algebraic multigrid needs.

K_r = Pᵀ (K_elast + c/dt I) P is symmetric, and positive definite away from buckling. The choice
was made by measurement (bench/bench_fenicsx_linear_solvers.py, tables in docs/performance.md):
MUMPS's LDLᵀ factorization (METIS ordering, symbolic analysis kept while the pattern is) up to
``ITERATIVE_ABOVE_REDUCED_DOFS`` reduced unknowns, CG preconditioned by smoothed-aggregation AMG
(GAMG, with the 6 rigid-body modes as its near-nullspace) above. With OpenBLAS the direct solver
is the faster at every size measured; its time grows as ~N^1.5 and its memory as ~N^1.2 against
~N^1.3 and ~N for CG + GAMG, so the times cross near 0.9M unknowns (extrapolated; the figures
are in docs/performance.md).
Every name maps to PETSc options under the engine's prefix; the scenario's
``[solver] petsc_options`` are applied over them.
"""

from __future__ import annotations

import numpy as np
from petsc4py import PETSc

__all__ = [
    "LINEAR_SOLVER_OPTIONS",
    "ITERATIVE_ABOVE_REDUCED_DOFS",
    "resolve_linear_solver",
    "linear_solver_options",
    "rigid_body_modes",
    "orthonormalize",
    "set_near_nullspace",
]

#: name -> PETSc KSP/PC options (without prefix)
LINEAR_SOLVER_OPTIONS: dict[str, dict[str, str]] = {
    # sparse LDLᵀ (sym = 2: right for an indefinite K_r too) by MUMPS; symbolic analysis kept across Newton
    # iterations and steps (the pattern of K_r never changes while the constraints do not)
    # (ICNTL(7) = 5: METIS ordering, the fastest of AMD, SCOTCH, PORD, METIS measured)
    "mumps": {"ksp_type": "preonly", "pc_type": "cholesky", "pc_factor_mat_solver_type": "mumps",
              "mat_mumps_icntl_7": "5"},
    "mumps_lu": {"ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": "mumps"},
    # SuiteSparse's supernodal Cholesky (SPD only: a non-positive pivot fails the sub-step, which
    # is then halved)
    "cholmod": {"ksp_type": "preonly", "pc_type": "cholesky", "pc_factor_mat_solver_type": "cholmod"},
    # CG + smoothed aggregation AMG with the rigid-body near-nullspace. An inexact Newton: with a
    # relative tolerance of 1e-6 each iteration still contracts the error ~1e-6-fold, and the
    # Newton test (on the updates) decides when the step is converged, not the linear one
    # (the same Newton iterations as with 1e-10 and fewer CG iterations: docs/performance.md)
    "cg_gamg": {"ksp_type": "cg", "pc_type": "gamg", "ksp_rtol": "1e-6", "ksp_atol": "0",
                "ksp_max_it": "1000", "ksp_norm_type": "unpreconditioned"},
}

#: "auto" uses a direct solver up to this many reduced unknowns, CG + GAMG above (measured)
ITERATIVE_ABOVE_REDUCED_DOFS = 1_000_000
AUTO_DIRECT = "mumps"
AUTO_ITERATIVE = "cg_gamg"


def resolve_linear_solver(name: str, num_reduced_dofs: int) -> str:
    """The named option set "auto" stands for at this size, or ``name`` itself."""
    if name == "auto":
        return AUTO_ITERATIVE if num_reduced_dofs > ITERATIVE_ABOVE_REDUCED_DOFS else AUTO_DIRECT
    if name not in LINEAR_SOLVER_OPTIONS:
        raise ValueError(f"unknown FEniCSx linear solver {name!r}; expected 'auto' or one of "
                         f"{', '.join(LINEAR_SOLVER_OPTIONS)}")
    return name


def linear_solver_options(name: str, num_reduced_dofs: int) -> tuple[str, dict[str, str]]:
    """(resolved name, PETSc options) of a linear solver name at this size."""
    resolved = resolve_linear_solver(name, num_reduced_dofs)
    return resolved, dict(LINEAR_SOLVER_OPTIONS[resolved])


def orthonormalize(vectors: list[PETSc.Vec]) -> None:
    """Modified Gram-Schmidt in place (collective)."""
    for i, v in enumerate(vectors):
        for w in vectors[:i]:
            v.axpy(-w.dot(v), w)
        v.normalize()


def rigid_body_modes(reduced_layout, reference_positions_um: np.ndarray) -> list[PETSc.Vec]:
    """The 6 rigid-body modes of the input mesh (3 translations, 3 rotations about the centroid,
    µm) in the reduced unknowns (each unknown takes the mode's value at its master DOF),
    orthonormalised: the near-nullspace of elasticity that GAMG builds its coarse spaces from."""
    rl = reduced_layout
    X = np.asarray(reference_positions_um, float)
    X = X - X.mean(axis=0)  # (N, 3) µm
    dofs = rl.reduced.free_dofs[rl.owned_reduced]  # (owned reduced,) morphofold DOF 3 node + c
    node, comp = dofs // 3, dofs % 3
    x, y, z = X[node, 0], X[node, 1], X[node, 2]  # (owned reduced,)
    modes = [(comp == c).astype(float) for c in range(3)]
    modes.append(np.where(comp == 0, -y, np.where(comp == 1, x, 0.0)))  # rotation about z
    modes.append(np.where(comp == 1, -z, np.where(comp == 2, y, 0.0)))  # about x
    modes.append(np.where(comp == 2, -x, np.where(comp == 0, z, 0.0)))  # about y
    vecs = []
    for m in modes:
        v = rl.create_reduced_vector()
        v.array[:] = m
        vecs.append(v)
    orthonormalize(vecs)
    return vecs


def set_near_nullspace(matrix: PETSc.Mat, modes: list[PETSc.Vec]) -> None:
    """Attach the modes as the matrix's near-nullspace (read by GAMG, ignored by the others)."""
    matrix.setNearNullSpace(PETSc.NullSpace().create(vectors=modes, comm=matrix.getComm()))
