"""Selection of a backend by name: which are installed, in which order "auto" prefers them."""

from __future__ import annotations

import importlib.util
from functools import cache

from morphofold.bespoke.linear.base import LinearSolver
from morphofold.bespoke.linear.cholmod import CholespySolver, CholmodSolver
from morphofold.bespoke.linear.ldlt import QDLDLSolver
from morphofold.bespoke.linear.pardiso import PardisoSolver, _mkl_library
from morphofold.bespoke.linear.superlu import SuperLUSolver

#: Installed backends are listed fastest first in this static order: the numeric
#: refactorisation on a fixed pattern, which every Newton iteration after the first pays, as
#: bench/bench_linear_solvers.py measures it on the prism-sheet tangents (docs/performance.md,
#: docs/linear_solvers.md). "auto" takes the first installed one that also handles indefinite
#: matrices (so never cholespy): near buckling an SPD-only backend fails on every tangent and
#: each failure costs a SuperLU factorisation on top. The exception is cholmod (cvxopt):
#: CHOLMOD stops at the first non-positive pivot, so its failures are cheap.
PREFERENCE_ORDER: tuple[str, ...] = ("pardiso", "cholmod", "superlu", "cholespy", "qdldl")


_CLASSES = {
    "superlu": SuperLUSolver,
    "qdldl": QDLDLSolver,
    "cholespy": CholespySolver,
    "cholmod": CholmodSolver,
    "pardiso": PardisoSolver,
}


@cache
def _installed(name: str) -> bool:
    if name == "superlu":
        return True
    if name == "pardiso":
        if importlib.util.find_spec("pypardiso") is None:
            return False
        try:
            _mkl_library()
        except (ImportError, OSError, AttributeError):
            return False
        return True
    if name == "cholmod":
        return importlib.util.find_spec("cvxopt") is not None
    return importlib.util.find_spec(name) is not None


def available_solvers() -> list[str]:
    """Installed backends, fastest first (``PREFERENCE_ORDER``)."""
    return [n for n in PREFERENCE_ORDER if _installed(n)]


def make_solver(name: str = "auto", **options) -> LinearSolver:
    """Create a sparse direct solver.

    Parameters
    ----------
    name : str
        ``"auto"`` (the first installed backend of ``PREFERENCE_ORDER`` that handles
        indefinite matrices), ``"superlu"``, ``"qdldl"``,
        ``"cholespy"`` or ``"pardiso"``.
    **options
        Keyword options of the backend class (e.g. ``residual_tol``, ``threads`` and
        ``mtype`` for PARDISO). With ``"auto"`` only ``residual_tol`` is accepted.

    Returns
    -------
    LinearSolver

    Raises
    ------
    ValueError
        Unknown name.
    ImportError
        The backend's package is not installed.
    """
    key = name.lower()
    if key == "auto":
        unknown = set(options) - {"residual_tol"}
        if unknown:
            raise ValueError(f"'auto' accepts only residual_tol, got {sorted(unknown)}")
        key = next(
            n for n in PREFERENCE_ORDER
            if _installed(n) and (_CLASSES[n].supports_indefinite or getattr(_CLASSES[n], "cheap_failure", False))
        )
    if key not in _CLASSES:
        raise ValueError(f"unknown linear solver {name!r}: choose from 'auto', {list(_CLASSES)}")
    if not _installed(key):
        extra = {"pardiso": "morphofold[pardiso]", "cholespy": "morphofold[cholespy]", "cholmod": "cvxopt"}.get(key, key)
        raise ImportError(f"linear solver {key!r} is not installed (pip install {extra})")
    return _CLASSES[key](**options)
