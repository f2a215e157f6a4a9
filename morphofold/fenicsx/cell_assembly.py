"""Assembly of the FFCx kernels cell by cell into reduced PETSc objects: the FEniCSx engine's
hot loop.

DOLFINx's own ``assemble_matrix`` inserts each cell's 18 x 18 tangent with ``MatSetValues``
(a sorted-row search per entry) into the full matrix K, and the reduced K_r = Pᵀ (K + D) P of
the constraints (spec eq. 27-30) then costs a ``MatPtAP``: together several times the kernel's
own time (docs/performance.md). Here K_r costs a small fraction of the kernel:

- ``CellKernels`` calls the FFCx-generated kernel of a compiled form or expression (FFCx's own
  code for the UFL of ``morphofold.fenicsx.forms``) on every local cell from a small C loop compiled
  once with cffi, as FFCx's JIT does (same compiler, portable ``-O2``, cached beside DOLFINx's
  JIT cache), and returns the element tensors as one NumPy array;
- ``ReducedMatrix`` holds K_r with the COO pattern of every element-matrix entry mapped to the
  reduced unknowns (a fixed DOF -> index -1, dropped; a slave DOF -> its master's unknown, so
  the sum over repeated entries *is* Pᵀ K P, P having one 1 per free or slave row), plus one
  diagonal entry per owned DOF for the drag c/dt (Pᵀ D P of eq. 14). ``MatSetValuesCOO`` sums
  the element matrices into K_r (off-process rows go to their owner rank) with a precomputed
  permutation: no search, no full matrix, no PtAP. The nonzero pattern is that of PtAP, so the
  factorization's symbolic analysis is still done once per layout.

Only elements without DOF transformations are packed (P1 and DG0 on prisms: all the engine has).
"""

from __future__ import annotations

import hashlib
import importlib.machinery
import importlib.util
import os
import tempfile

import numpy as np
from petsc4py import PETSc

from morphofold.fenicsx import dolfinx_compat as compat

__all__ = ["CellKernels", "ReducedMatrix", "cell_loop_library"]

# FFCx kernels *add* into A (ufcx.h), so each cell's block is zeroed first.
_C_SOURCE = r"""
#include <stdint.h>
#include <string.h>

typedef void (*tabulate_tensor_float64)(double*, const double*, const double*, const double*,
                                        const int*, const uint8_t*);

void tabulate_cells(uintptr_t kernel, int64_t num_cells, int64_t tensor_size,
                    const double* coefficients, int64_t coefficients_per_cell,
                    const double* constants, const double* coordinates,
                    int64_t coordinates_per_cell, double* out)
{
  tabulate_tensor_float64 tabulate = (tabulate_tensor_float64)kernel;
  memset(out, 0, sizeof(double) * (size_t)(num_cells * tensor_size));
  for (int64_t c = 0; c < num_cells; ++c)
    tabulate(out + c * tensor_size, coefficients + c * coefficients_per_cell, constants,
             coordinates + c * coordinates_per_cell, NULL, NULL);
}
"""
_C_DECLARATIONS = ("void tabulate_cells(uintptr_t, int64_t, int64_t, const double*, int64_t, const double*, "
                   "const double*, int64_t, double*);")
_COMPILE_ARGS = ["-O2", "-g0"]  # DOLFINx's JIT default: no -march=native in a shared cache

_library = None


def cell_loop_library():
    """The compiled C loop (cffi ``lib``), built on first use into the DOLFINx JIT cache
    directory under a name hashed from its source, so that every process and rank reuses it;
    a build goes to a temporary directory and is renamed into place (atomic: ranks or
    processes building at once do not see a half-written library)."""
    global _library
    if _library is not None:
        return _library
    digest = hashlib.sha1((_C_SOURCE + _C_DECLARATIONS + " ".join(_COMPILE_ARGS)).encode()).hexdigest()[:16]
    name = f"_morphofold_cells_{digest}"
    cache = compat.jit_cache_dir()
    cache.mkdir(parents=True, exist_ok=True)
    target = cache / (name + importlib.machinery.EXTENSION_SUFFIXES[0])
    if not target.exists():
        import cffi

        ffi = cffi.FFI()
        ffi.cdef(_C_DECLARATIONS)
        ffi.set_source(name, _C_SOURCE, extra_compile_args=_COMPILE_ARGS)
        with tempfile.TemporaryDirectory(dir=cache) as build, compat.quiet_jit():
            built = ffi.compile(tmpdir=build)
            os.replace(built, target)
    spec = importlib.util.spec_from_file_location(name, target)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    _library = module
    return module


class CellKernels:
    """The element tensors of compiled forms and expressions on this rank's cells.

    ``coordinates``: (cells, nodes, 3) µm, the reference cell node positions (DOLFINx pads
    coordinate DOFs to 3 components); ``cell_dofs``: (cells, 6) local block DOFs of the P1
    vector space (for ``ReducedMatrix`` and the vector scatter)."""

    def __init__(self, mesh, space):
        self._module = cell_loop_library()
        self.coordinates = np.ascontiguousarray(mesh.geometry.x[compat.geometry_cell_nodes(mesh)], dtype=np.float64)
        self.num_cells = self.coordinates.shape[0]
        blocks = compat.cell_dofs(space)  # (cells, 6)
        bs = space.dofmap.index_map_bs
        #: (cells, 6 bs) local DOF of each row of an element vector / matrix (FFCx's blocked order)
        self.cell_dofs = (bs * blocks[:, :, None] + np.arange(bs)).reshape(self.num_cells, -1)
        self._packing: dict[int, tuple[np.ndarray, list]] = {}

    def _pack(self, kernel: compat.CellKernel) -> np.ndarray:
        """w: (cells, coefficient values per cell), each Function's cell DOF values in turn."""
        key = id(kernel)
        if key not in self._packing:
            gathers = []
            for f in kernel.coefficients:
                space = f.function_space
                bs = space.dofmap.index_map_bs
                dofs = compat.cell_dofs(space)  # (cells, blocks per cell)
                gathers.append((bs * dofs[:, :, None] + np.arange(bs)).reshape(self.num_cells, -1))
            width = sum(g.shape[1] for g in gathers)
            self._packing[key] = (np.empty((self.num_cells, max(width, 1))), gathers)
        w, gathers = self._packing[key]
        column = 0
        for f, g in zip(kernel.coefficients, gathers):
            w[:, column:column + g.shape[1]] = f.x.array[g]
            column += g.shape[1]
        return w

    def tabulate(self, kernel: compat.CellKernel, out: np.ndarray | None = None) -> np.ndarray:
        """(cells, tensor size) the kernel's tensor of every local cell, at the coefficients'
        current values; into ``out`` (contiguous float64 of that size) when given."""
        w = self._pack(kernel)
        if out is None:
            out = np.empty((self.num_cells, kernel.tensor_size))
        if out.size != self.num_cells * kernel.tensor_size or out.dtype != np.float64 or not out.flags.c_contiguous:
            raise ValueError("out must be a contiguous float64 array of cells x tensor size")
        ffi, lib = self._module.ffi, self._module.lib
        constants = ffi.from_buffer("double[]", kernel.constants) if kernel.constants.size else ffi.NULL
        lib.tabulate_cells(kernel.address, self.num_cells, kernel.tensor_size, ffi.from_buffer("double[]", w),
                           w.shape[1], constants, ffi.from_buffer("double[]", self.coordinates),
                           self.coordinates.shape[1] * 3, ffi.from_buffer("double[]", out))
        return out.reshape(self.num_cells, kernel.tensor_size)

    def add_vectors(self, element_vectors: np.ndarray, local_size: int) -> np.ndarray:
        """(local DOFs,) the sum of (cells, 6 bs) element vectors at their local DOFs (owned and
        ghost: the caller sends ghost sums to their owners)."""
        return np.bincount(self.cell_dofs.ravel(), weights=element_vectors.ravel(), minlength=local_size)


class ReducedMatrix:
    """K_r = Pᵀ (K + D) P assembled straight from element matrices (MatSetValuesCOO).

    ``local_reduced``: (local DOFs,) the global reduced unknown of every local DOLFINx DOF, -1
    on fixed DOFs (``ReducedLayout.local_reduced_index``); ``cell_dofs``: (cells, n) local DOFs
    of each element-matrix row; ``num_owned``: DOFs this rank owns (they carry the diagonal)."""

    def __init__(self, local_reduced: np.ndarray, cell_dofs: np.ndarray, num_owned: int, owned_reduced: int,
                 comm):
        cells, n = cell_dofs.shape
        size = cells * n * n + num_owned
        # the COO indices in PETSc's integer type, written in place (no int64 temporaries: at
        # 10^5-10^6 cells these arrays are the largest of the engine's build)
        r = local_reduced[cell_dofs].astype(PETSc.IntType)  # (cells, n)
        rows, cols = np.empty(size, PETSc.IntType), np.empty(size, PETSc.IntType)
        rows[: cells * n * n].reshape(cells, n, n)[:] = r[:, :, None]
        cols[: cells * n * n].reshape(cells, n, n)[:] = r[:, None, :]
        rows[cells * n * n:] = cols[cells * n * n:] = local_reduced[:num_owned]
        self.mat = PETSc.Mat().create(comm=comm)
        self.mat.setSizes(((owned_reduced, PETSc.DECIDE), (owned_reduced, PETSc.DECIDE)))
        self.mat.setType(PETSc.Mat.Type.AIJ)
        compat.set_preallocation_coo(self.mat, rows, cols)  # may overwrite rows and cols
        del rows, cols
        #: the COO values: element matrices (cells, n, n) then the owned DOFs' diagonal (num_owned,)
        self.values = np.zeros(size)
        self.element_matrices = self.values[: cells * n * n].reshape(cells, n * n)
        self.diagonal = self.values[cells * n * n:]
        compat.set_values_coo(self.mat, self.values)  # assembled (zeros) from the start

    def assemble(self) -> None:
        """K_r = the sums of ``element_matrices`` and ``diagonal`` over their reduced entries."""
        compat.set_values_coo(self.mat, self.values)
