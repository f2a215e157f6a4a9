"""Surfaces and element columns of a prism mesh, from its connectivity alone.

The fold analysis needs three things about a mesh: which element faces are exposed on the
apical and on the basal surface, their current normals, and which elements are stacked on top
of each other (the columns through the tissue thickness, along which a fold region is extended,
specification Fig. S1G iv). All three follow from the element connectivity: an element's apical
triangle (nodes 3-5) is exposed unless it is the basal triangle (nodes 0-2) of the element above
it. This also lets a frame read from a VTU file, which carries no node tags, be analysed
(:func:`mesh_from_frame`).

Normals. The basal triangle (nodes 0-2) is counter-clockwise seen from the apical side, and so
is the apical one (nodes 3-5) above it, so ``(p1 - p0) x (p2 - p0)`` points apically for both.
The *outward* normal of the apical surface is that vector, the outward normal of the basal
surface its opposite.

Lengths in µm.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from morphofold.mesh.prism_mesh import NodeSurface, PrismMesh, element_placement_from_nodes

__all__ = [
    "SURFACES",
    "exposed_faces",
    "face_normals",
    "element_columns",
    "mesh_from_frame",
]

#: The two surfaces that folds are detected on.
SURFACES = ("apical", "basal")


def _face_keys(tris: np.ndarray) -> np.ndarray:
    return np.sort(tris, axis=1)


def _exposed_by_topology(elements: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(E,) bool apical-exposed and basal-exposed, by matching the triangles of stacked elements."""
    top = _face_keys(elements[:, 3:])
    bottom = _face_keys(elements[:, :3])
    e = elements.shape[0]
    both = np.concatenate([top, bottom])  # (2E, 3)
    _, inverse, counts = np.unique(both, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    shared = counts[inverse] > 1  # the triangle is the top of one element and the bottom of another
    return ~shared[:e], ~shared[e:]


def exposed_faces(mesh: PrismMesh, surface: str) -> tuple[np.ndarray, np.ndarray]:
    """Elements with a face on ``surface`` ("apical" or "basal") and those faces' node triples.

    Returns
    -------
    elements:
        (F,) int64 element indices.
    triangles:
        (F, 3) int64 node indices of the exposed triangle, counter-clockwise seen from apical.
    """
    if surface == "apical":
        ids = np.flatnonzero(mesh.element_has_exposed_apical_face)
        return ids, mesh.elements[ids, 3:]
    if surface == "basal":
        ids = np.flatnonzero(mesh.element_has_exposed_basal_face)
        return ids, mesh.elements[ids, :3]
    raise ValueError(f"unknown surface {surface!r}; use one of {', '.join(SURFACES)}")


def face_normals(positions_um: np.ndarray, triangles: np.ndarray, surface: str) -> tuple[np.ndarray, np.ndarray]:
    """Centroids (F, 3) µm and outward unit normals (F, 3) of the surface triangles."""
    p = positions_um[triangles]  # (F, 3, 3)
    centroids = p.mean(axis=1)
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])  # (F, 3) points apically (module docstring)
    if surface == "basal":
        n = -n
    length = np.linalg.norm(n, axis=1, keepdims=True)
    return centroids, n / np.where(length > 0, length, 1.0)


def element_columns(elements: np.ndarray) -> np.ndarray:
    """(E,) int64 column id of every element: elements stacked through the thickness (the apical
    triangle of one is the basal triangle of the next) share an id."""
    e = elements.shape[0]
    top = _face_keys(elements[:, 3:])
    bottom = _face_keys(elements[:, :3])
    both = np.concatenate([top, bottom])
    _, inverse = np.unique(both, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    # element i (top face) -- element j (bottom face) when the two faces are the same triangle
    face_of_top, face_of_bottom = inverse[:e], inverse[e:]
    owner_bottom = np.full(inverse.max() + 1, -1, dtype=np.int64)
    owner_bottom[face_of_bottom] = np.arange(e)
    above = owner_bottom[face_of_top]  # (E,) element whose bottom is my top, or -1
    i = np.flatnonzero(above >= 0)
    graph = coo_matrix((np.ones(i.size), (i, above[i])), shape=(e, e))
    _, label = connected_components(graph, directed=False)
    return label.astype(np.int64)


def mesh_from_frame(
    reference_positions_um: np.ndarray,
    elements: np.ndarray,
    *,
    half_domain: bool | None = None,
    element_layer: np.ndarray | None = None,
    layer_names: tuple[str, ...] | None = None,
    element_compartment: np.ndarray | None = None,
    compartment_names: tuple[str, ...] | None = None,
    source: str = "frame",
) -> PrismMesh:
    """A PrismMesh with the tags the analysis and the pictures need, from a frame's arrays.

    Node surfaces come from the connectivity (nodes of exposed apical / basal triangles); the
    symmetry line is the set of nodes at reference y = 0 when the mesh is a half domain.
    ``half_domain=None`` decides that from the geometry: no node below y = 0 and nodes on it.
    Circumference and node columns are not needed by the analysis and are left empty.
    """
    ref = np.asarray(reference_positions_um, dtype=np.float64)
    elements = np.asarray(elements, dtype=np.int64)
    n, e = ref.shape[0], elements.shape[0]
    apical, basal = _exposed_by_topology(elements)
    surface = np.full(n, NodeSurface.MID, dtype=np.int8)
    surface[elements[basal, :3].ravel()] = NodeSurface.BASAL
    surface[elements[apical, 3:].ravel()] = NodeSurface.APICAL
    size = float(np.ptp(ref[:, :2], axis=0).max()) if n else 1.0
    tol = 1e-9 * max(size, 1.0)
    on_zero = np.abs(ref[:, 1]) <= tol
    if half_domain is None:
        half_domain = bool(ref[:, 1].min() >= -tol and on_zero.sum() >= 2)
    layer = np.zeros(e, np.int64) if element_layer is None else np.asarray(element_layer, np.int64).reshape(-1)
    names = layer_names or tuple(f"layer {k}" for k in range(int(layer.max()) + 1))
    if len(names) <= int(layer.max()):
        names = tuple(names) + tuple(f"layer {k}" for k in range(len(names), int(layer.max()) + 1))
    comp = np.zeros(e, np.int64) if element_compartment is None else np.asarray(element_compartment, np.int64).reshape(-1)
    cnames = compartment_names or tuple(f"compartment {k}" for k in range(int(comp.max()) + 1))
    return PrismMesh(
        positions_um=ref,
        elements=elements,
        node_surface=surface,
        node_on_circumference=np.zeros(n, bool),
        node_on_symmetry_line=on_zero & bool(half_domain),
        element_layer=layer,
        layer_names=tuple(names),
        element_compartment=comp,
        compartment_names=tuple(cnames),
        element_placement=element_placement_from_nodes(elements, surface),
        node_columns=np.zeros((0, 0), np.int64),
        source=source,
    )
