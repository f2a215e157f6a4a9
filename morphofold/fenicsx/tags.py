"""A morphofold :class:`~morphofold.mesh.prism_mesh.PrismMesh` as a DOLFINx mesh with MeshTags.

The same function serves gmsh meshes and TissueFolding ``.mesh`` files (both are PrismMesh
objects with the same tag semantics). Tags:

- cells: ``layer`` (value = index into ``layer_names``), ``compartment`` (index into
  ``compartment_names``), ``placement`` (:class:`~morphofold.mesh.prism_mesh.ElementPlacement`);
- facets (:class:`FacetMarker`): the apical and basal triangles (all three vertices on that
  surface) and the lateral quadrilaterals on the outer boundary, split into symmetry line (all
  four vertices on y = 0 of a half domain) and circumference (all four on the circumference);
  only exterior facets are tagged, so a triangle inside the tissue whose vertices all lie on
  the apical surface cannot be mistaken for a face of it;
- vertices: ``surface`` (:class:`~morphofold.mesh.prism_mesh.NodeSurface` of every vertex),
  ``symmetry_line`` and ``circumference`` (value 1 on the vertices carrying the flag; a vertex
  may carry both, at the ends of a symmetry cut).

The input order stays available: ``vertex_input_node`` and ``geometry_input_node`` give the
PrismMesh node index of each local vertex / geometry node, ``cell_input_element`` the element
index of each local cell. In parallel every rank passes the whole PrismMesh (the tags are looked
up by input index); the mesh itself is read on rank ``root``.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np
from mpi4py import MPI

from morphofold.fenicsx import dolfinx_compat as compat
from morphofold.mesh.prism_mesh import NodeSurface, PrismMesh

__all__ = ["FacetMarker", "TaggedPrismMesh", "tagged_prism_mesh"]


class FacetMarker(IntEnum):
    """Values of the facet MeshTags."""

    BASAL = 1
    APICAL = 2
    SYMMETRY_LINE = 3
    CIRCUMFERENCE = 4


@dataclass(frozen=True, eq=False)
class TaggedPrismMesh:
    """A DOLFINx prism mesh with the PrismMesh's tags as MeshTags (see the module docstring)."""

    mesh: object  # dolfinx.mesh.Mesh
    cell_layer: object  # MeshTags, dim 3
    cell_compartment: object
    cell_placement: object
    facets: object  # MeshTags, dim 2, FacetMarker values
    vertex_surface: object  # MeshTags, dim 0
    vertex_symmetry_line: object
    vertex_circumference: object
    layer_names: tuple[str, ...]
    compartment_names: tuple[str, ...]
    vertex_input_node: np.ndarray  # (local vertices,) int64
    geometry_input_node: np.ndarray  # (local geometry nodes,) int64
    cell_input_element: np.ndarray  # (local cells,) int64


def tagged_prism_mesh(prism_mesh: PrismMesh, comm: MPI.Comm = MPI.COMM_WORLD, *, root: int = 0) -> TaggedPrismMesh:
    """Build the DOLFINx mesh of ``prism_mesh`` (node order 0-2 basal, 3-5 apical, checked
    orientation) and its cell, facet and vertex MeshTags."""
    mesh = compat.create_prism_mesh(prism_mesh.positions_um, prism_mesh.elements, comm, root=root)
    tdim = mesh.topology.dim

    cells = compat.original_cell_indices(mesh)[: compat.num_local_entities(mesh, tdim)]  # (C,)
    local_cells = np.arange(cells.size)

    def cell_tags(values: np.ndarray):
        return compat.make_meshtags(mesh, tdim, local_cells, values[cells])

    vertex_node = compat.input_node_indices(mesh)[compat.vertex_geometry_nodes(mesh)]  # (V,)
    local_vertices = np.arange(vertex_node.size)

    def flagged_vertices(flags: np.ndarray):
        on = flags[vertex_node]
        return compat.make_meshtags(mesh, 0, local_vertices[on], np.ones(int(on.sum())))

    facets = compat.exterior_facet_indices(mesh)  # (F,) local facet indices
    offsets, vertices = compat.entity_vertices(mesh, tdim - 1)
    counts = (offsets[1:] - offsets[:-1])[facets]  # (F,) 3 or 4
    markers = np.zeros(facets.size, dtype=np.int32)
    for corners in (3, 4):
        sel = np.flatnonzero(counts == corners)
        start = offsets[facets[sel]]
        nodes = vertex_node[vertices[start[:, None] + np.arange(corners)[None, :]]]  # (F_k, corners)
        surface = prism_mesh.node_surface[nodes]
        if corners == 3:
            markers[sel[np.all(surface == NodeSurface.BASAL, axis=1)]] = FacetMarker.BASAL
            markers[sel[np.all(surface == NodeSurface.APICAL, axis=1)]] = FacetMarker.APICAL
        else:
            symmetry = np.all(prism_mesh.node_on_symmetry_line[nodes], axis=1)
            circumference = np.all(prism_mesh.node_on_circumference[nodes], axis=1) & ~symmetry
            markers[sel[symmetry]] = FacetMarker.SYMMETRY_LINE
            markers[sel[circumference]] = FacetMarker.CIRCUMFERENCE
    tagged = markers > 0

    return TaggedPrismMesh(
        mesh=mesh,
        cell_layer=cell_tags(prism_mesh.element_layer),
        cell_compartment=cell_tags(prism_mesh.element_compartment),
        cell_placement=cell_tags(prism_mesh.element_placement),
        facets=compat.make_meshtags(mesh, tdim - 1, facets[tagged], markers[tagged]),
        vertex_surface=compat.make_meshtags(mesh, 0, local_vertices, prism_mesh.node_surface[vertex_node]),
        vertex_symmetry_line=flagged_vertices(prism_mesh.node_on_symmetry_line),
        vertex_circumference=flagged_vertices(prism_mesh.node_on_circumference),
        layer_names=prism_mesh.layer_names,
        compartment_names=prism_mesh.compartment_names,
        vertex_input_node=vertex_node,
        geometry_input_node=compat.input_node_indices(mesh),
        cell_input_element=cells,
    )
