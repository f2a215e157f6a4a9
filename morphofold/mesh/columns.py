"""Node columns and planar boundaries of layered prism meshes read from files."""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

__all__ = ["group_node_columns", "planar_boundary_edges"]


def group_node_columns(positions_um: np.ndarray, tol_um: float) -> tuple[np.ndarray, np.ndarray]:
    """Group nodes that share (x, y) within ``tol_um`` into columns ordered by z.

    Nodes closer than the tolerance in xy are linked and the connected groups are the columns,
    so a column is not split by where a rounding grid would fall.

    Returns
    -------
    columns:
        (C, M) int64 node indices, lowest z first, -1 padding columns shorter than the longest.
    column_of_node:
        (N,) int64 column index of every node.
    """
    n = positions_um.shape[0]
    pairs = cKDTree(positions_um[:, :2]).query_pairs(tol_um, output_type="ndarray")  # (K, 2)
    graph = coo_matrix((np.ones(pairs.shape[0]), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    n_col, label = connected_components(graph, directed=False)
    label = label.astype(np.int64)
    order = np.lexsort((positions_um[:, 2], label))  # by column, then by z
    sizes = np.bincount(label, minlength=n_col)
    start = np.cumsum(sizes) - sizes
    rank = np.arange(n) - start[label[order]]
    columns = np.full((n_col, int(sizes.max())), -1, dtype=np.int64)
    columns[label[order], rank] = order
    return columns, label


def planar_boundary_edges(triangles_in_columns: np.ndarray) -> np.ndarray:
    """Boundary edges of the planar triangulation given as column-index triangles.

    Every prism row repeats the same planar triangle; duplicates are merged first, then an edge
    used by exactly one planar triangle is on the boundary. Returns (B, 2) column-index pairs.
    """
    tri = np.unique(np.sort(triangles_in_columns, axis=1), axis=0)  # (T, 3)
    edges = np.sort(np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [0, 2]]]), axis=1)
    unique, count = np.unique(edges, axis=0, return_counts=True)
    return unique[count == 1]
