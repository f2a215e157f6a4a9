"""The one module that knows which DOLFINx it runs on: Debian 12's DOLFINx 0.5.2.

Why 0.5.2: it is the DOLFINx of Debian 12 ("bookworm"), packaged with the basix (0.5.1), UFL
(2022.2), FFCx, PETSc/petsc4py (3.18) and OpenMPI it was built and tested with, on the
machines and in the container morphofold targets. Every call below whose spelling changed in
later releases is wrapped here, with what was measured on this version:

- ``dolfinx.mesh.create_mesh`` looks the UFL cell up in a table without "prism"
  (``KeyError: 'prism'``), so prism meshes are built through ``dolfinx.cpp.mesh.create_mesh``
  with a prism ``CoordinateElement`` and wrapped in ``dolfinx.mesh.Mesh``.
- In parallel the cells are distributed with ``GhostMode.none``: with the default
  shared-facet ghosting, ``create_entities(2)`` on prisms never returned.
- ``dolfinx.io.gmshio.model_to_mesh`` does not know gmsh's element type 6 (prism); gmsh nodes
  and cells are read by the caller and passed here as arrays (gmsh's extruded prisms already
  have DOLFINx's vertex order: basal triangle 0-2, apical triangle 3-5).
- FFCx 0.5 takes a custom cell quadrature rule through the integral metadata
  (``quadrature_rule="custom"`` with ``quadrature_points``/``quadrature_weights`` in the
  reference prism's coordinates, z in [0, 1]); it refuses exterior-facet integrals on prisms
  ("Cell type prism not supported for integral type exterior_facet").
- ``dolfinx.fem.Expression(expr, points).eval(cells)`` returns (cells, points * value size).
- Entities and tags: ``topology.create_entities`` / ``create_connectivity`` and
  ``topology.connectivity(d, 0)`` (an AdjacencyList_int32; prism facets have 3 or 4 vertices),
  ``dolfinx.mesh.exterior_facet_indices(topology)`` and
  ``dolfinx.mesh.meshtags(mesh, dim, indices, values)`` with sorted int32 indices.
- ``import dolfinx`` sets the interpreter's dlopen flags to RTLD_GLOBAL for good, which broke
  pyvista/VTK in the same process (see below): import DOLFINx through this module first.
- ``FunctionSpace(mesh, element)`` (0.6+ renamed to ``functionspace``) and
  ``mesh.geometry.input_global_indices`` / ``mesh.topology.original_cell_index`` for the
  input node and cell indices.
- The FFCx kernel of a compiled form is ``form.ufcx_form.integrals(IntegralType)[k]
  .tabulate_tensor_float64``, of an Expression ``expression.ufcx_expression
  .tabulate_tensor_float64`` (both cffi pointers of FFCx's ufcx.h ABI; 0.6+ moved them);
  the kernel's coefficient order is ``ufcx_form.original_coefficient_position`` over
  ``form.coefficients`` (already in kernel order here) and ``original_coefficient_positions``
  over the expression's UFL coefficients.
- petsc4py 3.18 has no ``Mat.setPreallocationCOO``/``setValuesCOO`` (3.19+ has), although
  libpetsc 3.18 has ``MatSetPreallocationCOO``/``MatSetValuesCOO``: they are called through
  ctypes on the libpetsc that petsc4py loaded. Measured: entries with a negative row or
  column are dropped, repeated entries summed, off-process rows sent to their owner
  (tests/fenicsx/test_cell_assembly.py).
- JIT output: FFCx 0.5's ``__init__`` calls ``logging.basicConfig()`` (a stderr handler on the
  root logger), and its ``_compile_objects`` builds with cffi ``verbose=True``, so setuptools'
  distutils logger (the root logger, lowered to INFO for the build) prints every compiler
  command (``INFO:root:running build_ext``, ``x86_64-linux-gnu-gcc ...``, about 24 lines for a
  first run). Every call here that compiles (spaces, forms, expressions) runs inside
  ``_quiet_jit``: one console line, the compiler lines into the run's log
  (:mod:`morphofold.compiler_output`). The JIT cache is ``dolfinx.jit.get_parameters()
  ["cache_dir"]``: ``$XDG_CACHE_HOME/fenics`` (``~/.cache/fenics``), read when ``dolfinx.jit``
  is imported (0.5's ``DOLFINX_DEFAULT_JIT_PARAMETERS``), or a ``dolfinx_jit_parameters.json``.
"""

from __future__ import annotations

import sys

import numpy as np

# DOLFINx 0.5's __init__ sets the interpreter's dlopen flags to RTLD_NOW | RTLD_GLOBAL for good
# (its restoring line is commented out), so its C++ libraries (and every extension loaded after
# it) export their symbols to all others. VTK's wheels (pyvista) are built with the old C++
# string ABI; their std::regex template instances then bound to DOLFINx's new-ABI ones and the
# first scalar bar rendered after a DOLFINx import aborted with std::bad_alloc. Restoring the
# flags afterwards is not enough (DOLFINx's own libraries are already global), so DOLFINx is
# imported with that call made a no-op: its libraries load RTLD_LOCAL. The flag was there for
# OpenMPI's plugins, which need libmpi's symbols global: mpi4py, imported first, loads libmpi
# that way itself. Measured: assembly, MUMPS and pyvista rendering in one process, serial and
# on 2 ranks (tests/fenicsx/test_dolfinx_compat.py).
from mpi4py import MPI  # first: it opens libmpi with RTLD_GLOBAL for OpenMPI's plugins

_dlopen_flags = sys.getdlopenflags()
_set_dlopen_flags = sys.setdlopenflags
sys.setdlopenflags = lambda flags: None  # keep DOLFINx's __init__ from making its libraries global
try:
    import dolfinx
    import dolfinx.cpp
    import dolfinx.fem
    import dolfinx.fem.petsc
    import dolfinx.mesh
    import ufl
finally:
    sys.setdlopenflags = _set_dlopen_flags
    sys.setdlopenflags(_dlopen_flags)
from petsc4py import PETSc  # noqa: E402  (after DOLFINx, which initialises it)

from morphofold import compiler_output  # noqa: E402

__all__ = [
    "DOLFINX_VERSION",
    "REQUIRED_DOLFINX",
    "create_prism_mesh",
    "vector_p1_space",
    "input_node_indices",
    "original_cell_indices",
    "check_version",
    "cell_dg0_space",
    "cell_dofs",
    "geometry_cell_nodes",
    "owned_size",
    "global_block_indices",
    "reference_positions",
    "quadrature_measure",
    "compile_form",
    "compile_expression",
    "evaluate_expression",
    "function",
    "create_matrix",
    "create_vector",
    "assemble_matrix_into",
    "assemble_vector_into",
    "scatter_forward",
    "collect_petsc_garbage",
    "petsc_garbage_count",
    "num_local_entities",
    "num_owned_entities",
    "entity_vertices",
    "exterior_facet_indices",
    "vertex_geometry_nodes",
    "make_meshtags",
    "CellKernel",
    "cell_kernel_of_form",
    "cell_kernel_of_expression",
    "jit_cache_dir",
    "quiet_jit",
    "set_preallocation_coo",
    "set_values_coo",
]

DOLFINX_VERSION = dolfinx.__version__
REQUIRED_DOLFINX = "0.5"  # the series these calls are written for


def check_version() -> None:
    """Raise if the DOLFINx found is not the series this module was written for."""
    if not DOLFINX_VERSION.startswith(REQUIRED_DOLFINX + "."):
        raise RuntimeError(
            f"morphofold's FEniCSx engine is written for DOLFINx {REQUIRED_DOLFINX}.x (Debian 12's "
            f"python3-dolfinx-real); found {DOLFINX_VERSION}: adapt morphofold/fenicsx/dolfinx_compat.py"
        )


def create_prism_mesh(
    positions_um: np.ndarray, prisms: np.ndarray, comm: MPI.Comm = MPI.COMM_WORLD, *, root: int = 0
) -> dolfinx.mesh.Mesh:
    """A DOLFINx mesh of 6-node prisms (P1 geometry) from node positions (N, 3) in µm and cells
    (E, 6) in DOLFINx/gmsh vertex order (basal triangle, then the apical one above it).

    The arrays are read on rank ``root`` only (other ranks may pass anything) and distributed
    with ``GhostMode.none``. The result's ``input_node_indices``/``original_cell_indices`` give
    each local node's and cell's index in these arrays.
    """
    check_version()
    domain = ufl.Mesh(ufl.VectorElement("Lagrange", ufl.Cell("prism"), 1))
    if comm.rank == root:
        x = np.ascontiguousarray(positions_um, dtype=np.float64).reshape(-1, 3)
        cells = np.ascontiguousarray(prisms, dtype=np.int64).reshape(-1, 6)
    else:
        x = np.zeros((0, 3), np.float64)
        cells = np.zeros((0, 6), np.int64)
    cmap = dolfinx.cpp.fem.CoordinateElement(dolfinx.cpp.mesh.CellType.prism, 1)
    partitioner = dolfinx.cpp.mesh.create_cell_partitioner()
    cpp_mesh = dolfinx.cpp.mesh.create_mesh(
        comm, dolfinx.cpp.graph.AdjacencyList_int64(cells), cmap, x, dolfinx.cpp.mesh.GhostMode.none, partitioner
    )
    return dolfinx.mesh.Mesh(cpp_mesh, domain)


def quiet_jit(comm: MPI.Comm = MPI.COMM_WORLD):
    """Context of a JIT compilation: the compiler's log lines are captured, and the first
    compilation of the process prints one line on rank 0 (see the module docstring)."""
    return compiler_output.capturing("the FEniCSx forms", announce=comm.rank == 0)


def vector_p1_space(mesh: dolfinx.mesh.Mesh) -> dolfinx.fem.FunctionSpace:
    """The P1 vector (displacement/position) space on a mesh."""
    with quiet_jit(mesh.comm):
        return dolfinx.fem.FunctionSpace(mesh, ufl.VectorElement("Lagrange", mesh.ufl_cell(), 1))


def input_node_indices(mesh: dolfinx.mesh.Mesh) -> np.ndarray:
    """(local geometry nodes,) int64: each local geometry node's index in the input arrays."""
    return np.asarray(mesh.geometry.input_global_indices, dtype=np.int64)


def original_cell_indices(mesh: dolfinx.mesh.Mesh) -> np.ndarray:
    """(local cells,) int64: each local cell's index in the input cell array."""
    return np.asarray(mesh.topology.original_cell_index, dtype=np.int64)


def cell_dg0_space(mesh: dolfinx.mesh.Mesh, shape: tuple[int, ...] = ()) -> dolfinx.fem.FunctionSpace:
    """One value (scalar, or a tensor of ``shape``, row-major components) per cell."""
    if shape:
        element = ufl.TensorElement("DG", mesh.ufl_cell(), 0, shape=shape)
    else:
        element = ufl.FiniteElement("DG", mesh.ufl_cell(), 0)
    with quiet_jit(mesh.comm):
        return dolfinx.fem.FunctionSpace(mesh, element)


def cell_dofs(space: dolfinx.fem.FunctionSpace) -> np.ndarray:
    """(local cells, dofs per cell) int64 block-DOF indices of every local cell (of a Python
    FunctionSpace or of the C++ one a compiled form's coefficients hold, whose ``dofmap.list``
    is a method in 0.5)."""
    dofmap = space.dofmap.list
    if callable(dofmap):
        dofmap = dofmap()
    num_cells = space.mesh.topology.index_map(space.mesh.topology.dim).size_local
    return np.asarray(dofmap.array, dtype=np.int64).reshape(-1, dofmap.links(0).size)[:num_cells]


def geometry_cell_nodes(mesh: dolfinx.mesh.Mesh) -> np.ndarray:
    """(local cells, 6) int64 local geometry node indices of every local cell."""
    dofmap = mesh.geometry.dofmap
    num_cells = mesh.topology.index_map(mesh.topology.dim).size_local
    return np.asarray(dofmap.array, dtype=np.int64).reshape(-1, dofmap.links(0).size)[:num_cells]


def reference_positions(mesh: dolfinx.mesh.Mesh) -> np.ndarray:
    """(local geometry nodes, 3) reference node positions (µm)."""
    return np.asarray(mesh.geometry.x[:, :3])


def owned_size(space: dolfinx.fem.FunctionSpace) -> int:
    """Number of blocks (nodes, for P1) this rank owns."""
    return int(space.dofmap.index_map.size_local)


def global_block_indices(space: dolfinx.fem.FunctionSpace) -> np.ndarray:
    """(owned + ghost blocks,) int64 global block index of every local block."""
    im = space.dofmap.index_map
    return np.asarray(im.local_to_global(np.arange(im.size_local + im.num_ghosts, dtype=np.int32)), dtype=np.int64)


def quadrature_measure(mesh: dolfinx.mesh.Mesh, points: np.ndarray, weights: np.ndarray) -> ufl.Measure:
    """The cell measure with a given quadrature rule (points in DOLFINx's reference prism,
    (x, y) in the unit triangle, z in [0, 1]; weights summing to its volume 1/2)."""
    import logging

    # UFL hashes metadata with str(); for the arrays of a custom rule it warns that this may
    # not be safe (it is: the rule's arrays only need to tell rules apart). Silence that one.
    logging.getLogger("UFL").setLevel(logging.ERROR)
    metadata = {"quadrature_rule": "custom", "quadrature_points": np.asarray(points, float),
                "quadrature_weights": np.asarray(weights, float), "quadrature_degree": 2}
    return ufl.dx(domain=mesh, metadata=metadata)


def compile_form(form):
    """A compiled (JIT) DOLFINx form of a UFL form."""
    with quiet_jit():
        return dolfinx.fem.form(form)


def compile_expression(expr, points: np.ndarray):
    """A compiled expression evaluated at reference points (``evaluate_expression``)."""
    with quiet_jit():
        return dolfinx.fem.Expression(expr, np.asarray(points, float))


def evaluate_expression(expression, cells: np.ndarray) -> np.ndarray:
    """(cells, points * value size) values of a compiled expression on local cells (0.5's
    ``Expression.eval(cells)``; 0.7+ takes the mesh first)."""
    return expression.eval(np.asarray(cells, dtype=np.int32))


def function(space: dolfinx.fem.FunctionSpace) -> dolfinx.fem.Function:
    """A zero Function on a space."""
    return dolfinx.fem.Function(space)


def create_matrix(form) -> PETSc.Mat:
    return dolfinx.fem.petsc.create_matrix(form)


def create_vector(form) -> PETSc.Vec:
    return dolfinx.fem.petsc.create_vector(form)


def assemble_matrix_into(A: PETSc.Mat, form) -> None:
    """A = the assembled bilinear form (no boundary conditions), finalised."""
    A.zeroEntries()
    dolfinx.fem.petsc.assemble_matrix(A, form)
    A.assemble()


def assemble_vector_into(b: PETSc.Vec, form) -> None:
    """b = the assembled linear form, ghost contributions summed onto their owners."""
    with b.localForm() as local:
        local.set(0.0)
    dolfinx.fem.petsc.assemble_vector(b, form)
    b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)


def scatter_forward(function: dolfinx.fem.Function) -> None:
    """Copy owned values of a Function to the ghost copies on other ranks."""
    function.x.scatter_forward()


# --- PETSc objects that Python dropped ---------------------------------------------------------
def collect_petsc_garbage(comm: MPI.Comm) -> None:
    """Destroy the PETSc objects on ``comm`` that Python has dropped. Collective: every rank of
    ``comm`` calls it at the same point.

    petsc4py 3.18 does not destroy a PETSc object when its Python wrapper is freed: it moves it
    to PETSc's garbage list of its communicator (any communicator, COMM_SELF and 1-rank
    COMM_WORLD included; measured), because destroying a parallel object is collective and
    Python frees wrappers at different moments on different ranks. The list is emptied only by
    ``PETSc.garbage_cleanup(comm)``, which destroys the entries that every rank holds. Objects
    released with an explicit ``destroy()`` never enter it."""
    PETSc.garbage_cleanup(comm)


def petsc_garbage_count(comm: MPI.Comm) -> int:
    """The most dropped PETSc objects waiting on ``comm``'s garbage list on any rank, on every
    rank (collective; for checks and benches). petsc4py 3.18 can only print the list: rank 0
    prints the report of all ranks through PETSc's printf, which petsc4py routes to Python's
    ``sys.stdout`` (or, without that hook, to file descriptor 1); both are read back here."""
    import contextlib
    import ctypes
    import io
    import os
    import re
    import tempfile

    libc = ctypes.CDLL(None)
    sys.stdout.flush()
    libc.fflush(None)
    saved = os.dup(1)
    python_out = io.StringIO()
    with tempfile.TemporaryFile() as fd_out:
        os.dup2(fd_out.fileno(), 1)
        try:
            with contextlib.redirect_stdout(python_out):
                PETSc.garbage_view(comm)
            libc.fflush(None)
        finally:
            os.dup2(saved, 1)
            os.close(saved)
        fd_out.seek(0)
        report = python_out.getvalue() + fd_out.read().decode(errors="replace")
    counts = [int(n) for n in re.findall(r"Rank \d+:: Total entries: (\d+)", report)]
    if comm.rank == 0 and len(counts) != comm.size:
        raise RuntimeError(f"PETSc.garbage_view printed {len(counts)} entry counts for {comm.size} ranks: "
                           f"{report[:200]!r}")
    return int(comm.bcast(max(counts, default=0), root=0))


# --- entities and mesh tags ------------------------------------------------------------------
def num_local_entities(mesh: dolfinx.mesh.Mesh, dim: int) -> int:
    """Entities of dimension ``dim`` on this rank, owned and ghosts (creates them if needed)."""
    mesh.topology.create_entities(dim)
    index_map = mesh.topology.index_map(dim)
    return int(index_map.size_local + index_map.num_ghosts)


def num_owned_entities(mesh: dolfinx.mesh.Mesh, dim: int) -> int:
    """Entities of dimension ``dim`` owned by this rank (their local indices come first)."""
    mesh.topology.create_entities(dim)
    return int(mesh.topology.index_map(dim).size_local)


def entity_vertices(mesh: dolfinx.mesh.Mesh, dim: int) -> tuple[np.ndarray, np.ndarray]:
    """Vertices of every local entity of dimension ``dim`` as (offsets (n + 1,), vertices) int64:
    entity i has local vertices ``vertices[offsets[i]:offsets[i + 1]]`` (3 for a prism's
    triangle facets, 4 for its quadrilaterals)."""
    mesh.topology.create_entities(dim)
    mesh.topology.create_connectivity(dim, 0)
    adjacency = mesh.topology.connectivity(dim, 0)
    return np.asarray(adjacency.offsets, dtype=np.int64), np.asarray(adjacency.array, dtype=np.int64)


def exterior_facet_indices(mesh: dolfinx.mesh.Mesh) -> np.ndarray:
    """Local indices of the facets on the boundary of the global mesh (one cell), int64."""
    tdim = mesh.topology.dim
    mesh.topology.create_entities(tdim - 1)
    mesh.topology.create_connectivity(tdim - 1, tdim)
    return np.asarray(dolfinx.mesh.exterior_facet_indices(mesh.topology), dtype=np.int64)


def vertex_geometry_nodes(mesh: dolfinx.mesh.Mesh) -> np.ndarray:
    """(local vertices,) int64: the geometry node at each topological vertex.

    For the P1 prism geometry a cell's geometry dofs and its vertices come in the same local
    order, so the map is read off the cells."""
    tdim = mesh.topology.dim
    mesh.topology.create_connectivity(tdim, 0)
    c2v = mesh.topology.connectivity(tdim, 0)
    vertices = np.asarray(c2v.array, dtype=np.int64)
    nodes = np.asarray(mesh.geometry.dofmap.array, dtype=np.int64)
    out = np.full(num_local_entities(mesh, 0), -1, dtype=np.int64)
    out[vertices] = nodes
    return out


def make_meshtags(mesh: dolfinx.mesh.Mesh, dim: int, indices: np.ndarray, values: np.ndarray):
    """MeshTags of entities of dimension ``dim``: ``indices`` local entity indices (unique),
    ``values`` int tags of the same length; sorted here as DOLFINx requires."""
    indices = np.asarray(indices, dtype=np.int32)
    values = np.asarray(values, dtype=np.int32)
    order = np.argsort(indices, kind="stable")
    return dolfinx.mesh.meshtags(mesh, dim, indices[order], values[order])


# --- FFCx kernels and PETSc's COO assembly (morphofold.fenicsx.cell_assembly) -----------------
class CellKernel:
    """One FFCx cell kernel ``tabulate_tensor_float64(A, w, c, coordinate_dofs, NULL, NULL)``:
    its address, the Functions whose cell values it reads (in its coefficient order, ``w`` of a
    cell = their cell DOF values one after the other, block components innermost), its
    constants and the size of the tensor it adds into ``A`` per cell."""

    def __init__(self, address: int, coefficients: list, constants: np.ndarray, tensor_size: int):
        self.address = int(address)
        self.coefficients = list(coefficients)  # dolfinx.cpp.fem.Function_float64 (or Python Functions)
        self.constants = np.ascontiguousarray(constants, dtype=np.float64)
        self.tensor_size = int(tensor_size)


_ffi = None


def _address(pointer) -> int:
    """The address of a cffi function pointer. The backend's FFI, not ``cffi.FFI()``: that one
    builds a C parser at every engine build (a fraction of a second)."""
    global _ffi
    if _ffi is None:
        import _cffi_backend

        _ffi = _cffi_backend.FFI()
    return int(_ffi.cast("uintptr_t", pointer))


def _check_plain_elements(spaces) -> None:
    for space in spaces:
        if space.element.needs_dof_transformations:
            raise NotImplementedError("cell assembly packs DOF values without DOLFINx's DOF transformations: "
                                      f"not for {space.element.signature}")


def cell_kernel_of_form(form) -> CellKernel:
    """The kernel of a compiled form with one cell integral over all cells (id -1)."""
    cell = dolfinx.cpp.fem.IntegralType.cell
    if list(form.integral_types) != [cell] or list(form.integral_ids(cell)) != [-1]:
        raise NotImplementedError("cell assembly takes forms with one cell integral over all cells")
    if form.needs_facet_permutations:
        raise NotImplementedError("cell assembly passes no facet permutations")
    integral = form.ufcx_form.integrals(0)[0]  # ufcx_integral_type cell = 0
    spaces = list(form.function_spaces) + [c.function_space for c in form.coefficients]
    _check_plain_elements(spaces)
    size = 1
    for V in form.function_spaces:
        size *= V.element.space_dimension
    constants = dolfinx.cpp.fem.pack_constants(form)
    return CellKernel(_address(integral.tabulate_tensor_float64), list(form.coefficients), constants, size)


def cell_kernel_of_expression(expression) -> CellKernel:
    """The kernel of a compiled Expression without arguments: (points x value size) per cell."""
    ufcx = expression.ufcx_expression
    if expression.argument_function_space is not None:
        raise NotImplementedError("cell assembly takes expressions without arguments")
    ufl_coefficients = ufl.algorithms.extract_coefficients(expression.ufl_expression)
    coefficients = [ufl_coefficients[ufcx.original_coefficient_positions[i]] for i in range(ufcx.num_coefficients)]
    if ufcx.num_constants:
        raise NotImplementedError("cell assembly packs no constants of expressions")
    _check_plain_elements([c.function_space for c in coefficients])
    return CellKernel(_address(ufcx.tabulate_tensor_float64), coefficients, np.zeros(0),
                      ufcx.num_points * expression.value_size)


def jit_cache_dir():
    """The directory of DOLFINx's JIT cache (``XDG_CACHE_HOME``/fenics unless configured)."""
    from pathlib import Path

    import dolfinx.jit

    return Path(dolfinx.jit.get_parameters()["cache_dir"])


_libpetsc = None


def _petsc_library():
    """ctypes handle of the libpetsc that petsc4py loaded (found in /proc/self/maps)."""
    global _libpetsc
    if _libpetsc is None:
        import ctypes
        import re
        from pathlib import Path

        paths = sorted({m.group(1) for line in Path("/proc/self/maps").read_text().splitlines()
                        if (m := re.search(r"(/\S*/libpetsc[^/\s]*\.so[^/\s]*)$", line))})
        if not paths:
            raise RuntimeError("libpetsc is not mapped into this process (petsc4py not imported?)")
        lib = ctypes.CDLL(paths[0])
        lib.MatSetPreallocationCOO.argtypes = [ctypes.c_void_p, ctypes.c_int64, ctypes.c_void_p, ctypes.c_void_p]
        lib.MatSetValuesCOO.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int]
        _libpetsc = lib
    return _libpetsc


def set_preallocation_coo(A: PETSc.Mat, rows: np.ndarray, cols: np.ndarray) -> None:
    """A's nonzero pattern from COO (global) indices; negative ones are dropped, repeated ones
    summed by ``set_values_coo`` (``MatSetPreallocationCOO``). It may overwrite the index
    arrays: pass arrays of PETSc's integer type that are not needed afterwards (others are
    converted to a copy)."""
    rows = np.ascontiguousarray(rows, dtype=PETSc.IntType)
    cols = np.ascontiguousarray(cols, dtype=PETSc.IntType)
    if rows.shape != cols.shape:
        raise ValueError("rows and cols differ in length")
    err = _petsc_library().MatSetPreallocationCOO(A.handle, rows.size, rows.ctypes.data, cols.ctypes.data)
    if err:
        raise RuntimeError(f"MatSetPreallocationCOO failed with PETSc error {err}")


def set_values_coo(A: PETSc.Mat, values: np.ndarray) -> None:
    """A = the sums of ``values`` (float64, one per COO entry given to ``set_preallocation_coo``),
    assembled (``MatSetValuesCOO`` with INSERT_VALUES: every entry is replaced)."""
    if values.dtype != np.float64 or not values.flags.c_contiguous:
        raise TypeError("values must be a contiguous float64 array")
    err = _petsc_library().MatSetValuesCOO(A.handle, values.ctypes.data, int(PETSc.InsertMode.INSERT_VALUES))
    if err:
        raise RuntimeError(f"MatSetValuesCOO failed with PETSc error {err}")


# --- the adjoint's forms (morphofold.fenicsx.sensitivity) --------------------------------------
def cell_dg0_vector_space(mesh: dolfinx.mesh.Mesh, size: int) -> dolfinx.fem.FunctionSpace:
    """``size`` values per cell (DG0 vector): basix's TensorElement of 0.5 takes rank-2 shapes
    only, so a flat list of values per cell is a VectorElement."""
    element = ufl.VectorElement("DG", mesh.ufl_cell(), 0, dim=int(size))
    with quiet_jit(mesh.comm):
        return dolfinx.fem.FunctionSpace(mesh, element)
