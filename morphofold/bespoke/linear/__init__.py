"""Pluggable sparse direct solvers for the Newton iterations.

The Newton tangent ``K`` (elastic Hessian plus the diagonal viscous drag ``eta A / dt``,
3 DOF per node, CSR float64) is symmetric, usually positive definite, and indefinite near
buckling. Its sparsity pattern is fixed for a whole run, so every backend keeps what it can
of the analysis (ordering, symbolic factorisation) for as long as the pattern stays the same
and redoes only the numeric factorisation.

Backends
--------
``"superlu"``
    ``scipy.sparse.linalg.splu``: always installed, the portable default and the fallback of
    the others. Minimum degree on ``A + A^T`` with SuperLU's symmetric mode (less fill
    and faster than scipy's default COLAMD on prism-sheet tangents: docs/performance.md) and a
    small diagonal pivot threshold, so SPD matrices keep diagonal pivots but an indefinite one
    may still pivot off the diagonal.
``"qdldl"``
    ``qdldl.Solver``: LDL^T without pivoting, AMD ordering; wheels on all platforms, but 2-3x
    slower than SuperLU at 100k DOF.
``"cholespy"``
    ``cholespy.CholeskySolverD`` (CHOLMOD): SPD only, optional; no refactorisation API.
``"pardiso"``
    Intel MKL PARDISO through ``pypardiso``'s MKL library (``pip install morphofold[pardiso]``,
    x86-64 only): real symmetric indefinite (``mtype=-2``, Bunch-Kaufman pivoting, METIS).
    The fastest by far: 6-9x SuperLU's speed at 100k DOF.

Every factorisation checks ``||A x - b|| / ||b||`` after each solve (one SpMV). If it is not
below ``residual_tol`` (default 1e-8) or not finite it does one step of iterative refinement,
and if that does not help it falls back to SuperLU with a logged warning; SuperLU's own last
resort is full partial pivoting. A matrix none of this can solve raises
:class:`LinearSolverError`: a solve never returns garbage silently.

A solver object owns one factorisation at a time: ``factorize`` reuses (overwrites) the
native storage of the previous one for the same pattern, so an earlier :class:`Factorization`
of the same solver object raises :class:`LinearSolverError` if it is used afterwards. Keep one
solver object per matrix you need to hold factorised at once.

Examples
--------
>>> solver = make_solver("auto")
>>> x = solver.factorize(K).solve(-g)  # doctest: +SKIP

Modules
-------
``base`` (error, protocols, input checks, pattern helpers), ``checked``
(:class:`CheckedFactorization`), ``superlu``, ``fallback`` (the base of the optional backends),
``ldlt`` (qdldl), ``cholmod`` (cholespy and cvxopt), ``pardiso`` and ``registry``
(:func:`make_solver`). Import the names from here.
"""

from morphofold.bespoke.linear.base import (
    DEFAULT_RESIDUAL_TOL,
    Factorization,
    LinearSolver,
    LinearSolverError,
    _BackendFailure,
)
from morphofold.bespoke.linear.checked import CheckedFactorization
from morphofold.bespoke.linear.cholmod import CholespySolver, CholmodSolver
from morphofold.bespoke.linear.ldlt import QDLDLSolver
from morphofold.bespoke.linear.pardiso import PardisoSolver
from morphofold.bespoke.linear.registry import PREFERENCE_ORDER, available_solvers, make_solver
from morphofold.bespoke.linear.superlu import SuperLUSolver

__all__ = [
    "Factorization",
    "LinearSolver",
    "LinearSolverError",
    "CheckedFactorization",
    "PREFERENCE_ORDER",
    "available_solvers",
    "make_solver",
    "SuperLUSolver",
    "QDLDLSolver",
    "CholespySolver",
    "PardisoSolver",
]
