"""The tissue's boundary surface as an IPC Toolkit collision mesh (``ipctk.CollisionMesh``).

The surface is every prism face that belongs to one element only: apical and basal triangles,
and the lateral quads (split into two triangles each) of the tissue's rim. Two things make the
collision mesh differ from the prism mesh's own node set:

- Bindings (adhesion, collapse, spec 2.6.2): a bound node is its master, so the faces of both
  sides share the master's vertex (adjacent primitives, never a barrier between them); faces
  that become degenerate (two vertices merged by a collapse) are dropped. The surface is rebuilt
  for every new binding set.
- Half meshes (nodes on the y = 0 symmetry line, their y fixed): the mirror half is tissue too,
  so the collision mesh holds the surface and its mirror image y -> -y, sharing the vertices on
  y = 0; the lateral faces on y = 0 lie inside the whole tissue and are left out. A fold that
  reaches the plane then meets its own mirror image, as it would meet the other half of the
  disc. (A plane barrier (``CollisionMesh.planes``) is no alternative: the nodes on y = 0 sit on
  the plane, at distance 0, where the barrier is infinite.)

Collision vertex c is full node ``vertex_node[c]`` with its components multiplied by
``vertex_sign[c]`` ((1, 1, 1), or (1, -1, 1) for a mirror vertex), a linear map S from the full
positions, so gradients and Hessians go back as Sᵀ g and Sᵀ H S.
"""

from __future__ import annotations

import ipctk
import numpy as np

__all__ = ["boundary_triangles", "binding_representatives", "CollisionSurface"]

# prism faces in the node order of Fig. S1H (0-2 basal, 3-5 apical above them)
_TRIANGLES = np.array([[0, 2, 1], [3, 4, 5]])
_QUADS = np.array([[0, 1, 4, 3], [1, 2, 5, 4], [2, 0, 3, 5]])
_MIRROR = np.array([1.0, -1.0, 1.0])


def _faces_once(faces: np.ndarray) -> np.ndarray:
    """(k,) bool: the face (rows of node indices) occurs once in the list (a boundary face)."""
    keys = np.sort(faces, axis=1)
    _, inverse, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    return counts[inverse.reshape(-1)] == 1


def boundary_triangles(elements: np.ndarray) -> np.ndarray:
    """(T, 3) int64 triangles of the faces that belong to one prism only (full node numbering):
    apical and basal triangles, and each lateral quad (a, b, c, d) as (a, b, c), (a, c, d)."""
    el = np.asarray(elements, np.int64)
    tri = el[:, _TRIANGLES].reshape(-1, 3)
    quad = el[:, _QUADS].reshape(-1, 4)
    tri, quad = tri[_faces_once(tri)], quad[_faces_once(quad)]
    split = np.concatenate([quad[:, [0, 1, 2]], quad[:, [0, 2, 3]]])
    return np.concatenate([tri, split])


def binding_representatives(bindings: np.ndarray, num_nodes: int) -> np.ndarray:
    """(N,) the node each node is welded onto: its master for a bound slave (followed through
    chains of bindings), itself otherwise."""
    rep = np.arange(num_nodes, dtype=np.int64)
    pairs = np.asarray(bindings, np.int64).reshape(-1, 2)
    if pairs.size:
        rep[pairs[:, 1]] = pairs[:, 0]
        for _ in range(num_nodes):  # chains are short (a node is bound once); stops at the fixpoint
            nxt = rep[rep]
            if np.array_equal(nxt, rep):
                break
            rep = nxt
    return rep


class CollisionSurface:
    """The collision mesh of one binding set, with its map to and from the full DOFs."""

    def __init__(self, reference_um: np.ndarray, elements: np.ndarray, on_symmetry_line: np.ndarray | None,
                 bindings: np.ndarray | None = None):
        N = reference_um.shape[0]
        sym = np.zeros(N, bool) if on_symmetry_line is None else np.asarray(on_symmetry_line, bool)
        self.mirrored = bool(sym.any())
        tri = boundary_triangles(elements)
        if self.mirrored:  # the lateral faces on y = 0 are inside the whole tissue
            tri = tri[~np.all(sym[tri], axis=1)]
        rep = binding_representatives(np.zeros((0, 2)) if bindings is None else bindings, N)
        tri = rep[tri]
        ok = (tri[:, 0] != tri[:, 1]) & (tri[:, 1] != tri[:, 2]) & (tri[:, 0] != tri[:, 2])
        tri = tri[ok]
        _, first = np.unique(np.sort(tri, axis=1), axis=0, return_index=True)
        tri = tri[np.sort(first)]  # merged duplicates dropped, order kept
        nodes = np.unique(tri)
        index = np.full(N, -1, np.int64)
        index[nodes] = np.arange(nodes.size)
        faces = index[tri]
        vertex_node, vertex_sign = nodes, np.ones((nodes.size, 3))
        if self.mirrored:
            off = ~sym[nodes]  # vertices on y = 0 are shared by both halves
            mirror_index = np.arange(nodes.size)
            mirror_index[off] = nodes.size + np.arange(int(off.sum()))
            faces = np.concatenate([faces, mirror_index[faces][:, ::-1]])
            vertex_node = np.concatenate([nodes, nodes[off]])
            vertex_sign = np.concatenate([vertex_sign, np.tile(_MIRROR, (int(off.sum()), 1))])
        self.vertex_node = vertex_node  # (Nc,) full node of each collision vertex
        self.vertex_sign = vertex_sign  # (Nc, 3) +-1 per component
        self.vertex_dofs = 3 * vertex_node[:, None] + np.arange(3)  # (Nc, 3) full DOFs
        self.num_nodes = N
        self.faces = np.ascontiguousarray(faces, np.int32)
        self.edges = ipctk.edges(self.faces)
        rest = self.vertices(reference_um)
        self.mesh = ipctk.CollisionMesh(rest, self.edges, self.faces)
        e = rest[self.edges[:, 0]] - rest[self.edges[:, 1]]
        self.mean_edge_length_um = float(np.linalg.norm(e, axis=1).mean())

    @property
    def num_vertices(self) -> int:
        return int(self.vertex_node.size)

    def vertices(self, positions_um: np.ndarray) -> np.ndarray:
        """(Nc, 3) collision vertex positions (µm) from the (N, 3) or (3N,) full positions."""
        x = np.asarray(positions_um, float).reshape(-1, 3)
        return np.asfortranarray(x[self.vertex_node] * self.vertex_sign)

    def to_full(self, collision_vector: np.ndarray) -> np.ndarray:
        """(3N,) Sᵀ v of a (3 Nc,) vector on the collision vertices (gradients)."""
        v = np.asarray(collision_vector).reshape(-1, 3) * self.vertex_sign
        out = np.zeros((self.num_nodes, 3))
        np.add.at(out, self.vertex_node, v)
        return out.reshape(-1)
