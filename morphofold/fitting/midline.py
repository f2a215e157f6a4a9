"""The apical midline as a fixed linear map of the node positions, for objectives with gradients.

The midline of the analysis (``morphofold.analysis.folds.midline_apical_points``, spec section
3.2) is a material line: the apical nodes on the symmetry line y = 0 of a half domain, or, on a
whole domain, the crossings of the apical triangle edges with the plane through the middle of
the reference y range. Each crossing lies at a fraction t of its edge that the *reference*
positions fix, so every midline point is

    p_k = (1 - t_k) x[a_k] + t_k x[b_k]        (a_k = b_k, t_k = 0 on a half domain),

linear in the current node positions x (µm): its gradient is the same map transposed
(:meth:`MidlineMap.scatter`). Points are ordered by their reference x, as in the analysis.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from morphofold.analysis.folds import midline_cut_edges
from morphofold.mesh.prism_mesh import NodeSurface, PrismMesh

__all__ = ["MidlineMap", "midline_map"]


@dataclass(frozen=True)
class MidlineMap:
    """Midline points p_k = (1 - t_k) x[a_k] + t_k x[b_k], ordered by reference x.

    Attributes
    ----------
    a, b:
        (P,) int64 node indices of each point's edge (equal on a half domain).
    t:
        (P,) fraction along the edge (0 on a half domain).
    reference_x_um:
        (P,) reference x of each point (µm), increasing.
    num_nodes:
        N, the number of mesh nodes.
    """

    a: np.ndarray
    b: np.ndarray
    t: np.ndarray
    reference_x_um: np.ndarray
    num_nodes: int

    @property
    def num_points(self) -> int:
        return int(self.a.size)

    def points(self, positions_um: np.ndarray) -> np.ndarray:
        """(P, 3) current midline points (µm) from (N, 3) node positions."""
        x = np.asarray(positions_um, dtype=np.float64)
        w = self.t[:, None]  # (P, 1)
        return (1.0 - w) * x[self.a] + w * x[self.b]

    def scatter(self, point_gradient: np.ndarray) -> np.ndarray:
        """(N, 3) gradient w.r.t. the node positions of a function whose gradient w.r.t. the
        midline points is ``point_gradient`` (P, 3): the transposed map."""
        g = np.asarray(point_gradient, dtype=np.float64)
        out = np.zeros((self.num_nodes, 3))
        w = self.t[:, None]  # (P, 1)
        np.add.at(out, self.a, (1.0 - w) * g)
        np.add.at(out, self.b, w * g)
        return out


def midline_map(mesh: PrismMesh) -> MidlineMap:
    """The apical midline of ``mesh`` (module docstring); ValueError when it has no point."""
    ref = mesh.positions_um
    if np.any(mesh.node_on_symmetry_line):
        nodes = np.flatnonzero(mesh.node_on_symmetry_line & (mesh.node_surface == NodeSurface.APICAL))
        nodes = nodes[np.argsort(ref[nodes, 0], kind="stable")]
        out = MidlineMap(nodes, nodes, np.zeros(nodes.size), ref[nodes, 0].copy(), mesh.num_nodes)
    else:
        # the same edges and fractions as morphofold.analysis.folds.midline_apical_points
        edges, t, ref_x = midline_cut_edges(mesh)
        order = np.argsort(ref_x, kind="stable")
        out = MidlineMap(edges[order, 0], edges[order, 1], t[order], ref_x[order], mesh.num_nodes)
    if out.num_points == 0:
        raise ValueError(f"{mesh.source}: the mesh has no apical midline point")
    return out
