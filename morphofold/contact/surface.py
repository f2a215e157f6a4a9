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

__all__ = ["boundary_triangles", "surface_triangles", "binding_representatives", "CollisionSurface",
           "BindingSurfaceCheck"]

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


def _symmetry(on_symmetry_line: np.ndarray | None, num_nodes: int) -> np.ndarray:
    return np.zeros(num_nodes, bool) if on_symmetry_line is None else np.asarray(on_symmetry_line, bool)


def surface_triangles(elements: np.ndarray, on_symmetry_line: np.ndarray | None) -> np.ndarray:
    """(T, 3) the collision surface's triangles in full node numbering, before welding: the
    boundary triangles less, on a half mesh, the lateral faces on y = 0 (inside the whole tissue)."""
    tri = boundary_triangles(elements)
    if on_symmetry_line is not None and np.any(on_symmetry_line):
        tri = tri[~np.all(np.asarray(on_symmetry_line, bool)[tri], axis=1)]
    return tri


def _welded(triangles: np.ndarray, representatives: np.ndarray) -> np.ndarray:
    """The triangles with every node replaced by its representative, degenerate ones dropped."""
    tri = representatives[triangles]
    return tri[(tri[:, 0] != tri[:, 1]) & (tri[:, 1] != tri[:, 2]) & (tri[:, 0] != tri[:, 2])]


class CollisionSurface:
    """The collision mesh of one binding set, with its map to and from the full DOFs."""

    def __init__(self, reference_um: np.ndarray, elements: np.ndarray, on_symmetry_line: np.ndarray | None,
                 bindings: np.ndarray | None = None, *, triangles: np.ndarray | None = None):
        """``triangles``: ``surface_triangles(elements, on_symmetry_line)`` when the caller has it
        (it is the costly part of a rebuild)."""
        N = reference_um.shape[0]
        sym = _symmetry(on_symmetry_line, N)
        self.mirrored = bool(sym.any())
        tri = surface_triangles(elements, sym) if triangles is None else triangles
        rep = binding_representatives(np.zeros((0, 2)) if bindings is None else bindings, N)
        tri = _welded(tri, rep)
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


class BindingSurfaceCheck:
    """Does a binding's move leave the welded surface intersection-free? (``bind_pairs``'s
    ``admissible`` with [contact.barrier], ``ContactModel``.)

    Built once per binding update from the positions before it and the bindings held. When that
    surface is intersection-free, each candidate is checked locally: a binding moves its two nodes
    onto one point and welds the slave's faces onto the master, so every face that moves or
    changes its vertices holds the master; any new crossing has one of these faces (or, on a half
    mesh, their mirror images, which cross the mirror of whatever they cross) on one side and a
    face whose bounding box overlaps theirs on the other. The test is IPC's ``has_intersections``
    on that patch (the master's faces, the faces and mirror faces near them), so a candidate is
    refused exactly when the whole welded surface would intersect: the faces left out are the
    previous accepted state's, intersection-free by induction. When the surface before the update
    already intersects, every candidate gets the whole-surface test instead.
    """

    def __init__(self, reference_um: np.ndarray, elements: np.ndarray, on_symmetry_line: np.ndarray | None,
                 held: np.ndarray, positions_um: np.ndarray, *, triangles: np.ndarray | None = None,
                 held_surface: CollisionSurface | None = None):
        self._reference, self._elements = reference_um, elements
        N = reference_um.shape[0]
        self._sym = _symmetry(on_symmetry_line, N)
        self._triangles = surface_triangles(elements, self._sym) if triangles is None else triangles
        self._held = np.asarray(held, np.int64).reshape(-1, 2)
        self._start = (held_surface, np.asarray(positions_um, float))
        self._starts_clean: bool | None = None
        self.patch_faces: list[int] = []  # faces of each local test (for the bench and tests)

    @property
    def starts_clean(self) -> bool:
        """Whether the surface before the update (the held bindings) is intersection-free; tested
        at the first candidate (most steps have none)."""
        if self._starts_clean is None:
            surface, x = self._start
            surface = surface or CollisionSurface(self._reference, self._elements, self._sym, self._held,
                                                  triangles=self._triangles)
            self._starts_clean = not ipctk.has_intersections(surface.mesh, surface.vertices(x))
        return self._starts_clean

    def admits(self, positions_um: np.ndarray, accepted) -> bool:
        """True if the surface welded with the held bindings, the ``accepted`` ones and the
        candidate (the last of ``accepted``, as (master, slave)) is intersection-free at
        ``positions_um`` (the candidate's move made)."""
        x = np.asarray(positions_um, float).reshape(-1, 3)
        pairs = np.concatenate([self._held, np.asarray(accepted, np.int64).reshape(-1, 2)])
        if not self.starts_clean:
            whole = CollisionSurface(self._reference, self._elements, self._sym, pairs, triangles=self._triangles)
            return not ipctk.has_intersections(whole.mesh, whole.vertices(x))
        rep = binding_representatives(pairs, x.shape[0])
        tri = _welded(self._triangles, rep)
        moved = np.any(tri == rep[pairs[-1, 0]], axis=1)
        if not moved.any():  # two interior nodes (a collapse inside the tissue): no face changes
            return True
        corners = x[tri]  # (T, 3, 3)
        lo, hi = corners.min(axis=1), corners.max(axis=1)
        pad = 1e-9 * float(np.abs(x).max())
        box_lo, box_hi = lo[moved].min(axis=0) - pad, hi[moved].max(axis=0) + pad
        near = np.all((hi >= box_lo) & (lo <= box_hi), axis=1)
        keys = [tri[near]]  # vertex key: the node, or N + node for the mirror image of a node off y = 0
        if self._sym.any():
            mlo, mhi = lo * _MIRROR, hi * _MIRROR  # y bounds swap under y -> -y
            mlo[:, 1], mhi[:, 1] = -hi[:, 1], -lo[:, 1]
            mirror_near = np.all((mhi >= box_lo) & (mlo <= box_hi), axis=1)
            m = tri[mirror_near][:, ::-1]
            keys.append(np.where(self._sym[m], m, m + x.shape[0]))
        patch = np.concatenate(keys)
        _, first = np.unique(np.sort(patch, axis=1), axis=0, return_index=True)
        patch = patch[np.sort(first)]
        vertex_keys, faces = np.unique(patch, return_inverse=True)
        faces = np.ascontiguousarray(faces.reshape(-1, 3), np.int32)
        N = x.shape[0]
        V = x[vertex_keys % N] * np.where((vertex_keys >= N)[:, None], _MIRROR, 1.0)
        V = np.asfortranarray(V)
        self.patch_faces.append(int(faces.shape[0]))
        return not ipctk.has_intersections(ipctk.CollisionMesh(V, ipctk.edges(faces), faces), V)
