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
- Entities and tags: ``topology.create_entities`` / ``create_connectivity`` and
  ``topology.connectivity(d, 0)`` (an AdjacencyList_int32; prism facets have 3 or 4 vertices),
  ``dolfinx.mesh.exterior_facet_indices(topology)`` and
  ``dolfinx.mesh.meshtags(mesh, dim, indices, values)`` with sorted int32 indices.
- ``FunctionSpace(mesh, element)`` (0.6+ renamed to ``functionspace``) and
  ``mesh.geometry.input_global_indices`` / ``mesh.topology.original_cell_index`` for the
  input node and cell indices.
"""

from __future__ import annotations

import numpy as np

import dolfinx
import dolfinx.cpp
import dolfinx.fem
import dolfinx.mesh
import ufl
from mpi4py import MPI

__all__ = [
    "DOLFINX_VERSION",
    "REQUIRED_DOLFINX",
    "create_prism_mesh",
    "vector_p1_space",
    "input_node_indices",
    "original_cell_indices",
    "check_version",
    "num_local_entities",
    "num_owned_entities",
    "entity_vertices",
    "exterior_facet_indices",
    "vertex_geometry_nodes",
    "make_meshtags",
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


def vector_p1_space(mesh: dolfinx.mesh.Mesh) -> dolfinx.fem.FunctionSpace:
    """The P1 vector (displacement/position) space on a mesh."""
    return dolfinx.fem.FunctionSpace(mesh, ufl.VectorElement("Lagrange", mesh.ufl_cell(), 1))


def input_node_indices(mesh: dolfinx.mesh.Mesh) -> np.ndarray:
    """(local geometry nodes,) int64: each local geometry node's index in the input arrays."""
    return np.asarray(mesh.geometry.input_global_indices, dtype=np.int64)


def original_cell_indices(mesh: dolfinx.mesh.Mesh) -> np.ndarray:
    """(local cells,) int64: each local cell's index in the input cell array."""
    return np.asarray(mesh.topology.original_cell_index, dtype=np.int64)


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
