"""Fold detection (specification section 3.1, Fig. S1G) and the folds' positions at the midline.

Detection, on each chosen surface (apical by default; basal on request):

1. the exposed faces of the surface, their centroids and outward unit normals n;
2. pairs of faces whose centroids lie within ``threshold_um`` (3 µm in the paper, 6 µm for the
   loose folds of uniform growth) found with a KD-tree (``scipy.spatial.cKDTree.query_pairs``),
   whose normals are opposed (n_i . n_j < 0) *and face each other*: each normal points towards
   the other face, (c_j - c_i) . n_i > 0 and (c_i - c_j) . n_j > 0. The second condition is how
   "facing" is read here: without it the two flanks of a tight ridge (a fold of the *other*
   surface) would count too, which the paper's threshold choice is meant to avoid (section 3.1);
3. every face of the same surface whose centroid lies in the axis-aligned bounding box of the
   pair's two triangles joins the pair (Fig. S1G iii). The boxes are those of each face with
   its *nearest* facing partner: every face of every facing pair is marked anyway (step 2), and
   the boxes of the farther partners of a face add nothing on the folds tested, while their
   number grows with threshold^2 per face (300 000 pairs for a 7 600-prism sheet at 6 µm);
   ``exhaustive_boxes=True`` takes every pair's box;
4. the marked elements are extended through the tissue thickness: their whole element columns
   (Fig. S1G iv, :func:`morphofold.analysis.topology.element_columns`);
5. continuous regions are labelled by connected components (``scipy.sparse.csgraph``) of the
   graph whose edges join marked elements that share a node, and each pair with the faces of its
   box, so a pair always ends in one region. Region ids are 0, 1, 2, ... ordered by the region's
   smallest reference x.

Midline. The AP midline is the material line through y = 0 of a half domain (y >= 0) or the
middle of the reference y range of a whole one (as ``morphofold.plot.tissue.midline_profile``). A
fold *reaches the midline* when apical midline points belong to it (a point on an apical node
of one of its elements; for a whole mesh, a crossing of an apical triangle edge with the plane,
taken with the nearer of the edge's nodes). Its position is the current x of its deepest such
point (lowest z), its relative DV position

    r = (x_fold - x_min) / (x_max - x_min),

with x_min, x_max the current smallest and largest x of the apical midline profile: 0 at the
low-x tip of the tissue, 1 at the high-x tip, measured on the tissue as it is at that time. Its
depth is the water depth of the apical profile there: the lower of the highest apical points on
either side minus the fold's lowest z (µm; as ``morphofold.plot.tissue.fold_depth_um``).

Lengths in µm.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from morphofold.analysis.topology import element_columns, exposed_faces, face_normals
from morphofold.mesh.prism_mesh import NodeSurface, PrismMesh

__all__ = [
    "DEFAULT_THRESHOLD_UM",
    "LOOSE_THRESHOLD_UM",
    "FoldDetection",
    "MidlineFold",
    "detect_folds",
    "midline_apical_points",
    "midline_folds",
]

DEFAULT_THRESHOLD_UM = 3.0
LOOSE_THRESHOLD_UM = 6.0


@dataclass(frozen=True)
class FoldDetection:
    """Fold regions of one state.

    Attributes
    ----------
    element_fold:
        (E,) int64 region id of every element, -1 outside folds.
    num_folds:
        Number of regions.
    pairs:
        (K, 2) int64 element indices of the facing face pairs that seeded the regions.
    threshold_um:
        The pair distance used (µm).
    surfaces:
        The surfaces searched ("apical", "basal").
    """

    element_fold: np.ndarray
    num_folds: int
    pairs: np.ndarray
    threshold_um: float
    surfaces: tuple[str, ...] = ("apical",)

    def elements_of(self, fold_id: int) -> np.ndarray:
        """Element indices of one region."""
        return np.flatnonzero(self.element_fold == fold_id)


def _facing_pairs(centroids: np.ndarray, normals: np.ndarray, threshold_um: float) -> np.ndarray:
    pairs = cKDTree(centroids).query_pairs(threshold_um, output_type="ndarray")  # (K, 2)
    if pairs.size == 0:
        return pairs.reshape(0, 2)
    i, j = pairs[:, 0], pairs[:, 1]
    ni, nj = normals[i], normals[j]
    d = centroids[j] - centroids[i]
    opposed = np.einsum("kd,kd->k", ni, nj) < 0.0
    facing = (np.einsum("kd,kd->k", d, ni) > 0.0) & (np.einsum("kd,kd->k", d, nj) < 0.0)
    return pairs[opposed & facing]


def _nearest_partner_pairs(centroids: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    """The pairs (i, j) in which j is the nearest facing partner of i, or i of j (deduplicated)."""
    both = np.concatenate([pairs, pairs[:, ::-1]])  # (2K, 2) each pair from both ends
    dist = np.linalg.norm(centroids[both[:, 0]] - centroids[both[:, 1]], axis=1)
    order = np.lexsort((dist, both[:, 0]))  # by face, nearest first
    face = both[order, 0]
    first = np.ones(face.size, bool)
    first[1:] = face[1:] != face[:-1]
    nearest = np.sort(both[order][first], axis=1)
    return np.unique(nearest, axis=0)


def _faces_in_boxes(x, tris, centroids, boxes, threshold_um, chunk: int = 20000):
    """(members, owner): faces whose centroid lies in the axis-aligned bounding box of the two
    triangles of pair ``boxes[owner]`` (Fig. S1G iii). Candidates come from one KD-tree ball
    query per box (the ball around the box centre holds the box), tested in chunks so that
    memory stays bounded."""
    tree = cKDTree(centroids)
    tol = 1e-9 * max(threshold_um, 1.0)
    members_out, owner_out = [], []
    for start in range(0, boxes.shape[0], chunk):
        part = boxes[start:start + chunk]
        corners = x[tris[part].reshape(part.shape[0], 6)]  # (k, 6, 3)
        lo, hi = corners.min(axis=1) - tol, corners.max(axis=1) + tol
        centre, radius = 0.5 * (lo + hi), 0.5 * np.linalg.norm(hi - lo, axis=1)
        cand = tree.query_ball_point(centre, radius)
        lengths = np.fromiter(map(len, cand), np.int64, len(cand))
        flat = np.fromiter(itertools.chain.from_iterable(cand), np.int64, int(lengths.sum()))
        owner = np.repeat(np.arange(part.shape[0]), lengths)
        c = centroids[flat]
        inside = np.all((c >= lo[owner]) & (c <= hi[owner]), axis=1)
        members_out.append(flat[inside])
        owner_out.append(owner[inside] + start)
    return np.concatenate(members_out), np.concatenate(owner_out)


def detect_folds(
    mesh: PrismMesh,
    positions_um: np.ndarray | None = None,
    *,
    threshold_um: float = DEFAULT_THRESHOLD_UM,
    surfaces: tuple[str, ...] = ("apical",),
    exhaustive_boxes: bool = False,
) -> FoldDetection:
    """Fold regions of the tissue at ``positions_um`` (default: the reference positions).

    See the module docstring for the algorithm. ``threshold_um`` must be positive.
    ``exhaustive_boxes``: take the bounding box of every facing pair instead of each face's
    pair with its nearest facing partner (the same regions on the test folds, at a cost that
    grows with the number of pairs, ~ threshold^2 per face).
    """
    if not (threshold_um > 0 and np.isfinite(threshold_um)):
        raise ValueError(f"fold threshold must be a positive distance in µm, got {threshold_um!r}")
    x = mesh.positions_um if positions_um is None else np.asarray(positions_um, dtype=np.float64)
    e = mesh.num_elements
    src: list[np.ndarray] = []  # graph edges between elements
    dst: list[np.ndarray] = []
    seeds: list[np.ndarray] = []
    for surface in surfaces:
        ids, tris = exposed_faces(mesh, surface)
        if ids.size < 2:
            continue
        centroids, normals = face_normals(x, tris, surface)
        pairs = _facing_pairs(centroids, normals, threshold_um)
        if pairs.size == 0:
            continue
        seeds.append(ids[pairs])
        # every face of a facing pair is on the fold (Fig. S1G ii), joined to its partner
        src.append(ids[pairs[:, 0]])
        dst.append(ids[pairs[:, 1]])
        boxes = pairs if exhaustive_boxes else _nearest_partner_pairs(centroids, pairs)
        members, owner = _faces_in_boxes(x, tris, centroids, boxes, threshold_um)
        src.append(ids[boxes[owner, 0]])
        dst.append(ids[members])
    if not src:
        return FoldDetection(np.full(e, -1, np.int64), 0, np.zeros((0, 2), np.int64), float(threshold_um),
                             tuple(surfaces))
    src_a, dst_a = np.concatenate(src), np.concatenate(dst)
    marked = np.zeros(e, bool)
    marked[src_a] = marked[dst_a] = True
    # Fig. S1G iv: the whole column through the thickness
    column = element_columns(mesh.elements)
    marked = np.isin(column, column[marked])
    # the elements of one column belong together
    order = np.flatnonzero(marked)
    first_of_column = np.full(column.max() + 1, -1, np.int64)
    first_of_column[column[order][::-1]] = order[::-1]
    src.append(order)
    dst.append(first_of_column[column[order]])
    # marked elements sharing a node are one region: a node -> element incidence, then each
    # marked element is joined to the first marked element at each of its nodes
    m_el = np.repeat(order, 6)
    m_nodes = mesh.elements[order].ravel()
    first_at_node = np.full(mesh.num_nodes, -1, np.int64)
    first_at_node[m_nodes[::-1]] = m_el[::-1]
    src.append(m_el)
    dst.append(first_at_node[m_nodes])
    s, d = np.concatenate(src), np.concatenate(dst)
    graph = coo_matrix((np.ones(s.size), (s, d)), shape=(e, e))
    _, label = connected_components(graph, directed=False)
    regions = np.unique(label[marked])
    # ids ordered by the smallest reference x of each region (stable, readable ids)
    centres_x = mesh.positions_um[mesh.elements, 0].min(axis=1)
    start = np.array([centres_x[marked & (label == r)].min() for r in regions])
    rank = np.empty(regions.size, np.int64)
    rank[np.argsort(start, kind="stable")] = np.arange(regions.size)
    lookup = np.full(label.max() + 1, -1, np.int64)
    lookup[regions] = rank
    fold = np.where(marked, lookup[label], -1)
    return FoldDetection(fold, int(regions.size), np.concatenate(seeds), float(threshold_um), tuple(surfaces))


# ---------------------------------------------------------------------------------------------
# Midline


@dataclass(frozen=True)
class MidlineApical:
    """The apical midline line with the fold id of each point (-1: none), ordered by reference x."""

    x_um: np.ndarray
    z_um: np.ndarray
    fold: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))


def _node_fold(mesh: PrismMesh, element_fold: np.ndarray) -> np.ndarray:
    """(N,) fold id of the apical nodes of fold elements (the smallest id where two meet)."""
    out = np.full(mesh.num_nodes, np.iinfo(np.int64).max, np.int64)
    el = np.flatnonzero(element_fold >= 0)
    nodes = mesh.elements[el].ravel()
    np.minimum.at(out, nodes, np.repeat(element_fold[el], 6))
    out[out == np.iinfo(np.int64).max] = -1
    out[mesh.node_surface != NodeSurface.APICAL] = -1
    return out


def midline_cut_edges(mesh: PrismMesh) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The apical edges that the midline plane y = (y_min + y_max)/2 of the reference cuts, on a
    whole mesh: (E, 2) node pairs, (E,) fraction t of the cut from the first node, (E,) reference
    x of the cut (µm). An edge with one node on the plane counts once (from that node)."""
    ref = mesh.positions_um
    y_cut = 0.5 * (ref[:, 1].min() + ref[:, 1].max())
    tris = mesh.elements[mesh.element_has_exposed_apical_face][:, 3:]  # (F, 3) apical triangles
    edges = np.unique(np.sort(np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]]), axis=1), axis=0)
    ya, yb = ref[edges[:, 0], 1] - y_cut, ref[edges[:, 1], 1] - y_cut
    hit = (ya * yb < 0) | ((ya == 0) & (yb != 0))
    edges, ya, yb = edges[hit], ya[hit], yb[hit]
    t = ya / (ya - yb)
    ref_x = ref[edges[:, 0], 0] + t * (ref[edges[:, 1], 0] - ref[edges[:, 0], 0])
    return edges, t, ref_x


def midline_apical_points(mesh: PrismMesh, positions_um: np.ndarray, element_fold: np.ndarray | None = None) -> MidlineApical:
    """Current (x, z) of the apical midline line and each point's fold id (module docstring)."""
    ref = mesh.positions_um
    x = np.asarray(positions_um, dtype=np.float64)
    node_fold = _node_fold(mesh, np.full(mesh.num_elements, -1) if element_fold is None else element_fold)
    if np.any(mesh.node_on_symmetry_line):
        nodes = np.flatnonzero(mesh.node_on_symmetry_line & (mesh.node_surface == NodeSurface.APICAL))
        nodes = nodes[np.argsort(ref[nodes, 0], kind="stable")]
        return MidlineApical(x[nodes, 0], x[nodes, 2], node_fold[nodes])
    edges, t, ref_x = midline_cut_edges(mesh)
    cur = x[edges[:, 0]] + t[:, None] * (x[edges[:, 1]] - x[edges[:, 0]])
    near, far = np.where(t <= 0.5, edges[:, 0], edges[:, 1]), np.where(t <= 0.5, edges[:, 1], edges[:, 0])
    fold = np.where(node_fold[near] >= 0, node_fold[near], node_fold[far])
    order = np.argsort(ref_x, kind="stable")
    return MidlineApical(cur[order, 0], cur[order, 2], fold[order])


@dataclass(frozen=True)
class MidlineFold:
    """A fold where it crosses the midline: id, current x (µm), relative DV position, depth (µm)."""

    fold_id: int
    x_um: float
    relative_position: float
    depth_um: float


def midline_folds(mesh: PrismMesh, positions_um: np.ndarray, detection: FoldDetection) -> list[MidlineFold]:
    """The folds of ``detection`` that reach the midline, ordered by x (module docstring)."""
    line = midline_apical_points(mesh, positions_um, detection.element_fold)
    if line.x_um.size == 0:
        return []
    x0, x1 = float(line.x_um.min()), float(line.x_um.max())
    span = x1 - x0 if x1 > x0 else 1.0
    z = line.z_um
    left = np.maximum.accumulate(z)
    right = np.maximum.accumulate(z[::-1])[::-1]
    water = np.minimum(left, right) - z  # (P,) >= 0
    out = []
    for fid in np.unique(line.fold[line.fold >= 0]):
        idx = np.flatnonzero(line.fold == fid)
        k = idx[np.argmin(z[idx])]
        out.append(MidlineFold(int(fid), float(line.x_um[k]), float((line.x_um[k] - x0) / span), float(water[k])))
    return sorted(out, key=lambda f: f.x_um)
