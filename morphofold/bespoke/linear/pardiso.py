"""Intel MKL PARDISO through ctypes (the library that pypardiso installs and finds): real
symmetric indefinite by default, the fastest backend."""

from __future__ import annotations

import ctypes
import logging
import os
import weakref
from functools import cache

import numpy as np
import scipy.sparse as sp

from morphofold.bespoke.linear.base import DEFAULT_RESIDUAL_TOL, _BackendFailure, _Pattern, _upper_with_diagonal
from morphofold.bespoke.linear.fallback import _FallbackBackend

logger = logging.getLogger(__name__)


_PARDISO_ERRORS = {
    -1: "input inconsistent",
    -2: "not enough memory",
    -3: "reordering problem",
    -4: "zero pivot, numerical factorization or iterative refinement problem",
    -5: "unclassified (internal) error",
    -6: "reordering failed",
    -7: "diagonal matrix is singular",
    -8: "32-bit integer overflow problem",
    -9: "not enough memory for out-of-core solver",
    -10: "error opening out-of-core files",
    -11: "read/write error with out-of-core files",
}


@cache
def _mkl_library() -> ctypes.CDLL:
    """MKL's runtime library as located by pypardiso (its env var, find_library, sys.prefix)."""
    import pypardiso

    lib = pypardiso.PyPardisoSolver().libmkl
    lib.pardiso.restype = None
    int_p = ctypes.POINTER(ctypes.c_int32)
    # pt, maxfct, mnum, mtype, phase, n, a, ia, ja, perm, nrhs, iparm, msglvl, b, x, error
    lib.pardiso.argtypes = [
        ctypes.POINTER(ctypes.c_int64), int_p, int_p, int_p, int_p, int_p, ctypes.c_void_p,
        int_p, int_p, int_p, int_p, int_p, int_p, ctypes.c_void_p, ctypes.c_void_p, int_p,
    ]
    lib.MKL_Set_Num_Threads_Local.restype = ctypes.c_int
    lib.MKL_Set_Num_Threads_Local.argtypes = [ctypes.c_int]
    return lib


def _ptr(array: np.ndarray, ctype=ctypes.c_int32):
    return array.ctypes.data_as(ctypes.POINTER(ctype))


def _default_threads() -> int:
    """Cores this process may use, capped at 8; 0 (MKL decides) if the user set MKL/OMP."""
    if os.environ.get("MKL_NUM_THREADS") or os.environ.get("OMP_NUM_THREADS"):
        return 0
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cores = os.cpu_count() or 1
    # The cap is a guess (the scaling is known only up to 2 cores, docs/performance.md): parameter
    # sweeps run several simulations side by side and must not oversubscribe the machine.
    return max(1, min(cores, 8))


class _PardisoHandle:
    """One PARDISO instance (``pt``): analysis once per pattern, numeric phases after."""

    def __init__(self, lib: ctypes.CDLL, mtype: int, threads: int):
        self._lib = lib
        self.mtype = mtype
        self.threads = threads
        self.pt = np.zeros(64, dtype=np.int64)  # opaque handle, must start zeroed
        self.iparm = np.zeros(64, dtype=np.int32)
        ip = self.iparm  # 0-based here: iparm[k] is the manual's iparm(k + 1)
        ip[0] = 1  # use the values below, not the defaults
        ip[1] = 2  # nested dissection ordering (METIS)
        ip[7] = 0  # iterative refinement steps: 0 = up to two when pivots were perturbed
        ip[9] = 13 if mtype == 11 else 8  # pivot perturbation 1e-13 (unsym) / 1e-8 (sym)
        ip[10] = 1 if mtype == 11 else 0  # scaling: MKL's default per matrix type
        ip[12] = 1 if mtype == 11 else 0  # weighted matching: MKL's default per type
        ip[17] = -1  # report nnz of the factors
        ip[20] = 1  # Bunch-Kaufman 1x1 and 2x2 pivots for symmetric indefinite
        ip[34] = 1  # zero-based indices: the CSR arrays go in without a copy
        self.n = 0
        self._arrays: tuple[np.ndarray, np.ndarray] | None = None
        self._finalizer = weakref.finalize(self, _PardisoHandle._release, lib, self.pt, mtype)

    @staticmethod
    def _release(lib, pt, mtype):
        if np.any(pt):
            error = ctypes.c_int32(0)
            one, phase, n = ctypes.c_int32(1), ctypes.c_int32(-1), ctypes.c_int32(0)
            mt = ctypes.c_int32(mtype)
            dummy = np.zeros(1)
            ia, iparm = np.zeros(1, np.int32), np.zeros(64, np.int32)
            lib.pardiso(
                _ptr(pt, ctypes.c_int64), ctypes.byref(one), ctypes.byref(one), ctypes.byref(mt),
                ctypes.byref(phase), ctypes.byref(n), dummy.ctypes.data, _ptr(ia), _ptr(ia),
                None, ctypes.byref(one), _ptr(iparm), ctypes.byref(ctypes.c_int32(0)),
                dummy.ctypes.data, dummy.ctypes.data, ctypes.byref(error),
            )
            pt[:] = 0

    def release(self) -> None:
        _PardisoHandle._release(self._lib, self.pt, self.mtype)
        self._arrays = None

    def call(self, phase: int, data: np.ndarray, b: np.ndarray | None = None) -> np.ndarray:
        indptr, indices = self._arrays
        if b is None:
            b = x = np.zeros(1)
            nrhs = 1
        else:
            b = np.asfortranarray(b, dtype=np.float64)  # PARDISO wants column-major rhs
            x = np.zeros_like(b, order="F")
            nrhs = 1 if b.ndim == 1 else b.shape[1]
        error = ctypes.c_int32(0)
        one = ctypes.c_int32(1)
        previous = self._lib.MKL_Set_Num_Threads_Local(self.threads) if self.threads else None
        try:
            self._lib.pardiso(
                _ptr(self.pt, ctypes.c_int64), ctypes.byref(one), ctypes.byref(one),
                ctypes.byref(ctypes.c_int32(self.mtype)), ctypes.byref(ctypes.c_int32(phase)),
                ctypes.byref(ctypes.c_int32(self.n)), data.ctypes.data, _ptr(indptr),
                _ptr(indices), None, ctypes.byref(ctypes.c_int32(nrhs)), _ptr(self.iparm),
                ctypes.byref(ctypes.c_int32(0)), b.ctypes.data, x.ctypes.data,
                ctypes.byref(error),
            )
        finally:
            if previous is not None:
                self._lib.MKL_Set_Num_Threads_Local(previous)
        if error.value != 0:
            raise _BackendFailure(
                f"PARDISO phase {phase} error {error.value}: "
                f"{_PARDISO_ERRORS.get(error.value, 'unknown')}"
            )
        return np.ascontiguousarray(x)

    def analyse(self, indptr: np.ndarray, indices: np.ndarray, data: np.ndarray) -> None:
        self.release()
        self.n = indptr.size - 1
        self._arrays = (indptr, indices)
        self.call(11, data)


class _PardisoNative:
    def __init__(self, handle: _PardisoHandle, data: np.ndarray):
        self._handle = handle
        self._data = data  # PARDISO may read the matrix values again in the solve phase

    def solve(self, b: np.ndarray) -> np.ndarray:
        return self._handle.call(33, self._data, b)


class PardisoSolver(_FallbackBackend):
    """Intel MKL PARDISO (``pip install morphofold[pardiso]``, x86-64).

    Parameters
    ----------
    mtype : int
        ``-2`` real symmetric indefinite (default: upper triangle, Bunch-Kaufman pivoting,
        reports the inertia), ``2`` real SPD, ``1`` real structurally symmetric, ``11`` real
        unsymmetric (full matrix). ``-2`` measured fastest on the prism-sheet tangents
        (docs/linear_solvers.md).
    threads : int or None
        OpenMP threads for PARDISO's calls only (set and restored around each call). None:
        the cores this process may use, capped at 8, unless ``MKL_NUM_THREADS`` or
        ``OMP_NUM_THREADS`` is set, which then rules.
    residual_tol : float
        See the module docstring.
    """

    name = "pardiso"

    def __init__(
        self,
        *,
        mtype: int = -2,
        threads: int | None = None,
        residual_tol: float = DEFAULT_RESIDUAL_TOL,
    ):
        super().__init__(residual_tol=residual_tol)
        if mtype not in (-2, 1, 2, 11):
            raise ValueError(f"unsupported PARDISO mtype {mtype}: use -2, 1, 2 or 11")
        self.mtype = mtype
        self.threads = _default_threads() if threads is None else int(threads)
        self._handle = _PardisoHandle(_mkl_library(), mtype, self.threads)
        self._pattern: _Pattern | None = None
        self._source: np.ndarray | None = None  # None: the full CSR data as is
        self.supports_indefinite = mtype != 2

    @property
    def _symmetric_storage(self) -> bool:
        return self.mtype in (-2, 2)

    def _factorize_native(self, a: sp.csr_array):
        h = self._handle
        if self._pattern is None or not self._pattern.matches(a):
            self._pattern = None
            if self._symmetric_storage:
                indptr, indices, self._source = _upper_with_diagonal(a, "csr")
            else:
                indptr, indices, self._source = a.indptr, a.indices, None
            indptr = np.ascontiguousarray(indptr, dtype=np.int32)
            indices = np.ascontiguousarray(indices, dtype=np.int32)
            data = self._values(a)
            self.analyses += 1
            h.analyse(indptr, indices, data)
            self._pattern = _Pattern(a)
        else:
            data = self._values(a)
        h.call(22, data)
        negative = None
        if self.mtype == -2:
            negative = int(h.iparm[22])  # iparm(23): number of negative eigenvalues
        elif self.mtype == 2:
            negative = 0
        if h.iparm[13]:
            logger.debug("pardiso: %d perturbed pivots", int(h.iparm[13]))
        return _PardisoNative(h, data), negative

    def _values(self, a: sp.csr_array) -> np.ndarray:
        if self._source is None:
            return np.ascontiguousarray(a.data)
        return np.append(a.data, 0.0)[self._source]

    def release(self) -> None:
        """Free PARDISO's memory now (it is also freed when the solver is garbage-collected)."""
        self._new_generation()
        self._pattern = None
        self._handle.release()
