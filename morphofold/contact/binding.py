"""Node binding for surface adhesion and elemental collapse (spec section 2.6.2, Fig. S1D-E).

Both bind two nodes through the master-slave mechanism of eq. (27)-(30): the nodes move to
their mid-point and the second node of a pair becomes the slave of the first (x_slave = x_master,
all three components). This module finds the pairs and moves the nodes; the constraint itself
is applied by ``constraints_with_bindings`` (``TissueProblem.reduced_for``).

- Adhesion: surface nodes (apical with apical, basal with basal) that share no element and are
  closer than the adhesion threshold (same rule as Δpack, ``packing.packing_thresholds``).
- Collapse: the two end nodes of an element edge (3 basal, 3 apical, 3 lateral edges) closer than
  ``fraction`` (10 %) of their reference distance.

A pair is accepted only if no element of either node would flip (det F <= 0 at a Gauss point)
after the move; a rejected adhesion pair is left to the packing potential. A node is bound at
most once (a node already in a contact binding is skipped). Where one node of the pair carries a
constraint of the boundary conditions (fixed DOFs, a no-bending column), the free node moves onto
it instead of both to the mid-point and becomes its slave, so the constraint stays satisfied;
pairs of two constrained nodes are not bound.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

__all__ = ["NodeElements", "min_det_f", "element_edges", "collapse_candidates", "bind_pairs", "binding_groups"]

# prism edges: basal triangle, apical triangle, lateral (node numbering of Fig. S1H)
_EDGES = np.array([[0, 1], [1, 2], [2, 0], [3, 4], [4, 5], [5, 3], [0, 3], [1, 4], [2, 5]])


class NodeElements:
    """Node -> incident elements lookup (CSR of the node-element incidence)."""

    def __init__(self, elements: np.ndarray, num_nodes: int):
        E = elements.shape[0]
        inc = sp.csr_matrix(
            (np.ones(elements.size, dtype=np.int8), (elements.ravel(), np.repeat(np.arange(E), elements.shape[1]))),
            shape=(num_nodes, E),
        )
        self._indptr, self._indices = inc.indptr, inc.indices

    def of(self, *nodes: int) -> np.ndarray:
        return np.unique(np.concatenate([self._indices[self._indptr[n]: self._indptr[n + 1]] for n in nodes]))


def min_det_f(positions_um: np.ndarray, elements: np.ndarray, shape_gradients_ref: np.ndarray, ids: np.ndarray) -> np.ndarray:
    """(len(ids),) smallest det F = det(dx/dX) over the Gauss points of the given elements."""
    x = positions_um[elements[ids]]  # (k, 6, 3)
    F = np.einsum("kai,kqaj->kqij", x, shape_gradients_ref[ids])  # (k, Q, 3, 3)
    return np.linalg.det(F).min(axis=1)


def element_edges(elements: np.ndarray) -> np.ndarray:
    """(n_edges, 2) unique node pairs (i < j) of the prism edges of the mesh."""
    edges = np.sort(elements[:, _EDGES].reshape(-1, 2), axis=1)
    return np.unique(edges.astype(np.int64), axis=0)


def _squared_lengths(positions_um: np.ndarray, edges: np.ndarray) -> np.ndarray:
    d = positions_um[edges[:, 0]] - positions_um[edges[:, 1]]
    return np.einsum("ki,ki->k", d, d)


def collapse_candidates(positions_um: np.ndarray, reference_um: np.ndarray, edges: np.ndarray, fraction: float,
                        reference_squared_lengths: np.ndarray | None = None):
    """Edges (from ``element_edges``) whose current length is below ``fraction`` of the reference one.

    Returns (pairs (k, 2), lengths (k,) µm) sorted by length relative to the reference.
    """
    ref2 = _squared_lengths(reference_um, edges) if reference_squared_lengths is None else reference_squared_lengths
    cur2 = _squared_lengths(positions_um, edges)
    close = cur2 < fraction**2 * ref2
    if not np.any(close):
        return np.zeros((0, 2), np.int64), np.zeros(0)
    order = np.argsort(cur2[close] / ref2[close], kind="stable")
    return edges[close][order], np.sqrt(cur2[close][order])


def bind_pairs(
    positions_um: np.ndarray, candidates: np.ndarray, eligible: np.ndarray, node_elements: NodeElements,
    elements: np.ndarray, shape_gradients_ref: np.ndarray, constrained: np.ndarray | None = None,
    admissible=None,
) -> tuple[np.ndarray, np.ndarray]:
    """Accept candidate pairs in order: both nodes eligible and unused, no element flips.

    Each accepted pair (master, slave) moves both nodes to their mid-point, or the free node onto
    the ``constrained`` one (its master). Hand-written greedy loop: acceptance depends on the
    moves already made, and the candidates per step are few.
    ``admissible(x, pairs)``: optional further test of the moved positions with the pairs
    accepted so far plus the candidate (the IPC barrier's: the welded surface stays
    intersection-free).
    Returns (new positions (N, 3), accepted pairs (k, 2) int64 as (master, slave)).
    """
    x = np.array(positions_um, dtype=float)
    free = np.array(eligible, dtype=bool)
    fixed = np.zeros(x.shape[0], dtype=bool) if constrained is None else constrained
    accepted = []
    for i, j in candidates.tolist():
        if not (free[i] and free[j]) or (fixed[i] and fixed[j]):
            continue
        if fixed[j]:
            i, j = j, i  # the constrained node is the master and stays where it is
        ids = node_elements.of(i, j)
        old_i, old_j = x[i].copy(), x[j].copy()
        mid = old_i if fixed[i] else 0.5 * (old_i + old_j)
        x[i] = x[j] = mid
        if np.all(min_det_f(x, elements, shape_gradients_ref, ids) > 0) and (
                admissible is None or admissible(x, accepted + [(i, j)])):
            accepted.append((i, j))
            free[i] = free[j] = False
        else:  # would flip an element: undo (adhesion falls back on packing)
            x[i], x[j] = old_i, old_j
    if not accepted:
        return positions_um, np.zeros((0, 2), np.int64)  # unchanged: the same array (see ContactModel)
    return x, np.array(accepted, dtype=np.int64).reshape(-1, 2)


def binding_groups(pairs: np.ndarray, num_nodes: int) -> np.ndarray:
    """(N,) connected-component id of every node in the graph of the bound pairs."""
    if pairs.size == 0:
        return np.arange(num_nodes)
    g = sp.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(num_nodes, num_nodes))
    return connected_components(g, directed=False)[1]
