"""Packing hard-wall potential between surface nodes (spec section 2.6.1, eq. 24-26).

Pieces, each testable alone:

- ``local_side_length_grid`` / ``packing_thresholds``: Δpack per node, 40 % (``fraction``) of the
  local average element side length on a 10 x 5 grid over the tissue's current xy bounding box.
- ``find_close_pairs``: surface node pairs (apical with apical, basal with basal) closer than
  their threshold that share no element, by a k-d tree (scipy.spatial.cKDTree, O(n log n)).
- ``packing_forces_and_blocks``: the forces of eq. (24)-(26) and their exact derivative blocks.

Choices the specification leaves open (documented here and in docs/contact.md):

- "Side length": the mean length of the six in-plane edges (basal and apical triangles) of the
  elements whose current centre lies in a grid cell; cells without an element centre use the
  tissue-wide mean. A node takes the value of the cell its xy position falls in; a pair's
  Δpack is the mean of its two nodes' values.
- Eq. (25) reads -k = 2 s_sat / Δpack, so f(d) = <m> / (1 + exp(2 s_sat (d - d0) / Δpack)):
  f -> <m> as the nodes meet, f ~ <m> / (1 + e^(2 s_sat (1 - 0.6))) = 0.018 <m> at d = Δpack
  (s_sat = 5), midpoint d0 = ``midpoint_fraction`` * Δpack (spec: "approximately 60 %").
- The spec's f'(d) = -2 <m> s_sat f (1 - f) / Δpack is written with the normalised sigmoid f/<m>;
  we use the exact derivative f'(d) = -(2 s_sat / Δpack) f (1 - f / <m>) (same thing).
- <m>: the pair's mean nodal volume (each element gives 1/6 of its grown volume, reference volume
  x det Fg, to each of its nodes) times ``force_per_volume_pa_per_um`` (pN per µm³ of nodal
  volume), the spec's "mass proportional to the volume associated to each node".
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

__all__ = [
    "local_side_length_grid",
    "packing_thresholds",
    "nodal_side_lengths",
    "element_sharing_keys",
    "find_close_pairs",
    "packing_forces_and_blocks",
    "nodal_volumes_um3",
]

GRID_SHAPE = (10, 5)  # cells along x (DV) and y (AP) of the xy bounding box (spec 2.6.1)
_IN_PLANE_EDGES = np.array([[0, 1], [1, 2], [2, 0], [3, 4], [4, 5], [5, 3]])


def _cell_index(xy: np.ndarray, lo: np.ndarray, span: np.ndarray, shape=GRID_SHAPE) -> np.ndarray:
    """(n, 2) xy positions -> (n,) flat cell index of the grid over [lo, lo + span]."""
    rel = (xy - lo) / span
    ij = np.clip((rel * np.array(shape)).astype(np.int64), 0, np.array(shape) - 1)
    return ij[:, 0] * shape[1] + ij[:, 1]


def local_side_length_grid(positions_um: np.ndarray, elements: np.ndarray, shape=GRID_SHAPE):
    """Mean in-plane element side length per cell of a grid over the current xy bounding box.

    Returns (cell values (nx*ny,) µm, lo (2,), span (2,)), the box being [lo, lo + span].
    """
    x = np.asarray(positions_um, float)
    lo = x[:, :2].min(axis=0)
    span = np.maximum(x[:, :2].max(axis=0) - lo, 1e-12)
    xe = x[elements]  # (E, 6, 3)
    edge = xe[:, _IN_PLANE_EDGES[:, 0]] - xe[:, _IN_PLANE_EDGES[:, 1]]  # (E, 6, 3)
    sides = np.sqrt(np.einsum("eki,eki->ek", edge, edge)).mean(axis=1)  # (E,)
    cell = _cell_index(xe[:, :, :2].mean(axis=1), lo, span, shape)
    ncell = shape[0] * shape[1]
    count = np.bincount(cell, minlength=ncell)
    total = np.bincount(cell, weights=sides, minlength=ncell)
    values = np.where(count > 0, total / np.maximum(count, 1), sides.mean())
    return values, lo, span


def nodal_side_lengths(positions_um: np.ndarray, elements: np.ndarray, shape=GRID_SHAPE) -> np.ndarray:
    """(N,) local average side length (µm) of the grid cell each node lies in."""
    values, lo, span = local_side_length_grid(positions_um, elements, shape)
    return values[_cell_index(np.asarray(positions_um)[:, :2], lo, span, shape)]


def packing_thresholds(positions_um: np.ndarray, elements: np.ndarray, fraction: float, shape=GRID_SHAPE) -> np.ndarray:
    """(N,) Δ per node (µm): ``fraction`` of the local average side length of the node's cell."""
    return fraction * nodal_side_lengths(positions_um, elements, shape)


def element_sharing_keys(elements: np.ndarray, num_nodes: int) -> np.ndarray:
    """Sorted unique keys i * N + j (i < j) of every node pair that shares an element."""
    a, b = np.triu_indices(elements.shape[1], k=1)
    i, j = elements[:, a].ravel(), elements[:, b].ravel()
    lo, hi = np.minimum(i, j), np.maximum(i, j)
    return np.unique(lo.astype(np.int64) * num_nodes + hi)


def find_close_pairs(
    positions_um: np.ndarray,
    groups: list[np.ndarray],
    thresholds_um: np.ndarray,
    sharing_keys: np.ndarray,
    node_group_id: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Node pairs (i < j) of the same group closer than their mean threshold, sharing no element.

    groups: node index arrays searched separately (apical nodes, basal nodes).
    thresholds_um: (N,) Δ per node; a pair's Δ is the mean of its two nodes' values.
    sharing_keys: from ``element_sharing_keys``.
    node_group_id: optional (N,) id of the binding group of each node; pairs within one group
        (already bound together) are left out.
    Returns (pairs (P, 2) int64, distances (P,) µm), sorted by distance.
    """
    n = positions_um.shape[0]
    found = []
    for nodes in groups:
        if nodes.size < 2:
            continue
        tree = cKDTree(positions_um[nodes])
        local = tree.query_pairs(float(thresholds_um[nodes].max()), output_type="ndarray")  # (p, 2)
        if local.size:
            found.append(nodes[local])
    if not found:
        return np.zeros((0, 2), np.int64), np.zeros(0)
    pairs = np.concatenate(found).astype(np.int64)
    pairs = np.sort(pairs, axis=1)
    keys = pairs[:, 0] * n + pairs[:, 1]
    pos = np.searchsorted(sharing_keys, keys)
    shares = (pos < sharing_keys.size) & (sharing_keys[np.minimum(pos, sharing_keys.size - 1)] == keys)
    d = np.linalg.norm(positions_um[pairs[:, 0]] - positions_um[pairs[:, 1]], axis=1)
    # d > 0: coincident nodes have no direction e_i (bound nodes coincide and are left out anyway)
    keep = ~shares & (d > 0) & (d < 0.5 * (thresholds_um[pairs[:, 0]] + thresholds_um[pairs[:, 1]]))
    if node_group_id is not None:
        keep &= node_group_id[pairs[:, 0]] != node_group_id[pairs[:, 1]]
    pairs, d = pairs[keep], d[keep]
    order = np.argsort(d, kind="stable")
    return pairs[order], d[order]


def nodal_volumes_um3(reference_element_volumes_um3: np.ndarray, growth_gradients: np.ndarray,
                      elements: np.ndarray, num_nodes: int) -> np.ndarray:
    """(N,) grown volume associated to each node: 1/6 of each element's V_ref det Fg (µm³)."""
    g = growth_gradients  # (E, 3, 3); explicit determinant: np.linalg.det is slower on many 3 x 3
    det = (g[:, 0, 0] * (g[:, 1, 1] * g[:, 2, 2] - g[:, 1, 2] * g[:, 2, 1])
           - g[:, 0, 1] * (g[:, 1, 0] * g[:, 2, 2] - g[:, 1, 2] * g[:, 2, 0])
           + g[:, 0, 2] * (g[:, 1, 0] * g[:, 2, 1] - g[:, 1, 1] * g[:, 2, 0]))
    vol = reference_element_volumes_um3 * det  # (E,)
    return np.bincount(elements.ravel(), weights=np.repeat(vol / 6.0, 6), minlength=num_nodes)


def packing_forces_and_blocks(
    positions_um: np.ndarray, pairs: np.ndarray, amplitude_pn: np.ndarray, threshold_um: np.ndarray,
    saturation: float, midpoint_fraction: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Forces f_i of eq. (26) on the first node of each pair and B = df_i/dx_i.

    positions_um (N, 3); pairs (P, 2); amplitude_pn (P,) <m>; threshold_um (P,) Δpack.
    f(d) = <m> / (1 + exp(2 s (d - d0) / Δ)) (eq. 24-25), f_i = f e, e = (x_i - x_j) / d, f_j = -f_i.
    B = f'(d) e e^T + f / d (I - e e^T); df_i/dx_j = -B, df_j/dx_i = -B, df_j/dx_j = B.
    Returns (f_i (P, 3) pN, B (P, 3, 3) pN/µm).
    """
    diff = positions_um[pairs[:, 0]] - positions_um[pairs[:, 1]]  # (P, 3)
    d = np.linalg.norm(diff, axis=1)  # (P,)
    e = diff / d[:, None]  # (P, 3)
    rate = 2.0 * saturation / threshold_um  # (P,) -k of eq. (25), 1/µm
    d0 = midpoint_fraction * threshold_um
    sig = 0.5 * (1.0 - np.tanh(0.5 * rate * (d - d0)))  # 1 / (1 + exp(rate (d - d0))), overflow-safe
    f = amplitude_pn * sig  # (P,)
    df = -rate * f * (1.0 - sig)  # (P,) exact f'(d)
    eet = e[:, :, None] * e[:, None, :]  # (P, 3, 3)
    B = df[:, None, None] * eet + (f / d)[:, None, None] * (np.eye(3) - eet)
    return f[:, None] * e, B
