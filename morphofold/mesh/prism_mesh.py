"""The one mesh data model of morphofold: a layered mesh of 6-node prisms.

Node order inside an element is the same everywhere in morphofold (specification Fig. S1H):
nodes 0-2 are the basal triangle, nodes 3-5 the apical triangle directly above them
(node 3 above node 0, 4 above 1, 5 above 2), and the basal triangle is counter-clockwise
seen from the apical side, so that the reference Jacobian ``det(dX/dxi)`` is positive at every
Gauss point. An element for which it is not is *inverted*: that is an error, never a sign flip.

All lengths are in micrometres (µm).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

__all__ = [
    "NodeSurface",
    "ElementPlacement",
    "PrismMesh",
    "InvertedElementError",
    "element_placement_from_nodes",
    "reference_jacobian_determinants",
]


class NodeSurface(IntEnum):
    """Where a node sits through the tissue thickness (TissueFolding's ``tissuePlacement`` codes)."""

    BASAL = 0
    APICAL = 1
    MID = 2


class ElementPlacement(IntEnum):
    """Where an element sits through the thickness, by TissueFolding's node rule (data README).

    apical: has an apical node and no basal node; basal: has a basal node and no apical node;
    middle otherwise (also an element spanning the whole thickness).
    """

    BASAL = 0
    APICAL = 1
    MIDDLE = 2


class InvertedElementError(ValueError):
    """An element has a non-positive reference Jacobian determinant (wrong node order or a
    degenerate prism)."""

    def __init__(self, element_ids: np.ndarray, source: str = "mesh"):
        self.element_ids = np.asarray(element_ids)
        shown = ", ".join(str(int(e)) for e in self.element_ids[:10])
        more = "" if self.element_ids.size <= 10 else f" (+{self.element_ids.size - 10} more)"
        super().__init__(
            f"{source}: {self.element_ids.size} inverted or degenerate prism(s) "
            f"(det J <= 0; nodes 0-2 must be the basal triangle, counter-clockwise seen from "
            f"apical, 3-5 the apical one): elements {shown}{more}"
        )


def element_placement_from_nodes(elements: np.ndarray, node_surface: np.ndarray) -> np.ndarray:
    """Element placement by TissueFolding's node rule. Returns (num_elements,) int8."""
    surfaces = node_surface[elements]  # (E, 6)
    has_apical = np.any(surfaces == NodeSurface.APICAL, axis=1)
    has_basal = np.any(surfaces == NodeSurface.BASAL, axis=1)
    placement = np.full(elements.shape[0], ElementPlacement.MIDDLE, dtype=np.int8)
    placement[has_apical & ~has_basal] = ElementPlacement.APICAL
    placement[has_basal & ~has_apical] = ElementPlacement.BASAL
    return placement


def reference_jacobian_determinants(positions: np.ndarray, elements: np.ndarray) -> np.ndarray:
    """det(dX/dxi) at the six Gauss points of every prism: (num_elements, 6).

    Plain NumPy (no JAX) so mesh construction and import never need the physics kernels; the
    formula is the same as ``morphofold.physics.prism`` (shape-function derivatives of Table 1).
    """
    from morphofold.physics.prism import GAUSS_POINTS, shape_function_gradients_np

    dN = shape_function_gradients_np(GAUSS_POINTS)  # (Q, 6, 3) d N_a / d (xi, eta, zeta)
    X = positions[elements]  # (E, 6, 3)
    J = np.einsum("qai,eaj->eqji", dN, X)  # (E, Q, 3, 3): J[j, i] = dX_j / dxi_i
    return np.linalg.det(J)


@dataclass(frozen=True, eq=False)
class PrismMesh:
    """A prism mesh with the tags every later stage needs.

    Attributes
    ----------
    positions_um:
        (num_nodes, 3) float64 reference positions in µm. x is the DV axis, y the AP axis,
        z the apical-basal axis (apical at larger z for generated meshes).
    elements:
        (num_elements, 6) int64 node indices; see the module docstring for the order.
    node_surface:
        (num_nodes,) int8 ``NodeSurface`` code: basal, apical or mid.
    node_on_circumference:
        (num_nodes,) bool: node on the lateral outer boundary of the tissue.
    node_on_symmetry_line:
        (num_nodes,) bool: node on the y = 0 plane of a half-domain mesh (its y is fixed).
    element_layer:
        (num_elements,) int index into ``layer_names`` (e.g. "basal_ecm", "columnar", "apical_actin").
    layer_names:
        Names of the layers, basal to apical.
    element_compartment:
        (num_elements,) int index into ``compartment_names`` (e.g. notum / hinge / pouch).
    compartment_names:
        Names of the planar compartments.
    element_placement:
        (num_elements,) int8 ``ElementPlacement`` by the TissueFolding node rule.
    node_columns:
        (num_columns, nodes_per_column) int64 node indices, basal to apical, of the node columns
        that share x, y in the reference mesh; -1 pads short columns. Only the columns of
        circumference nodes are needed (no-bending boundary condition, Fig. S1F), but extruded
        meshes store all of them.
    node_tissue_type:
        (num_nodes,) int8 TissueFolding tissueType (0 columnar, 1 peripodial, 2 linker).
    source:
        Where the mesh came from (file name or generator description) for error messages.
    """

    positions_um: np.ndarray
    elements: np.ndarray
    node_surface: np.ndarray
    node_on_circumference: np.ndarray
    node_on_symmetry_line: np.ndarray
    element_layer: np.ndarray
    layer_names: tuple[str, ...]
    element_compartment: np.ndarray
    compartment_names: tuple[str, ...]
    element_placement: np.ndarray
    node_columns: np.ndarray
    node_tissue_type: np.ndarray = field(default=None)  # type: ignore[assignment]
    source: str = "mesh"

    def __post_init__(self) -> None:
        if self.node_tissue_type is None:
            object.__setattr__(
                self, "node_tissue_type", np.zeros(self.positions_um.shape[0], dtype=np.int8)
            )

    # --- sizes -----------------------------------------------------------------------------
    @property
    def num_nodes(self) -> int:
        return int(self.positions_um.shape[0])

    @property
    def num_elements(self) -> int:
        return int(self.elements.shape[0])

    @property
    def num_dofs(self) -> int:
        return 3 * self.num_nodes

    # --- derived tags ----------------------------------------------------------------------
    @property
    def element_has_exposed_apical_face(self) -> np.ndarray:
        """(E,) bool: the apical triangle (nodes 3-5) lies on the apical surface."""
        return np.all(self.node_surface[self.elements[:, 3:]] == NodeSurface.APICAL, axis=1)

    @property
    def element_has_exposed_basal_face(self) -> np.ndarray:
        """(E,) bool: the basal triangle (nodes 0-2) lies on the basal surface."""
        return np.all(self.node_surface[self.elements[:, :3]] == NodeSurface.BASAL, axis=1)

    def layer_mask(self, *names: str) -> np.ndarray:
        """(E,) bool mask of elements in any of the named layers (KeyError on unknown names)."""
        ids = [self._index(self.layer_names, n, "layer") for n in names]
        return np.isin(self.element_layer, ids)

    def compartment_mask(self, *names: str) -> np.ndarray:
        """(E,) bool mask of elements in any of the named compartments."""
        ids = [self._index(self.compartment_names, n, "compartment") for n in names]
        return np.isin(self.element_compartment, ids)

    @staticmethod
    def _index(names: tuple[str, ...], name: str, what: str) -> int:
        try:
            return names.index(name)
        except ValueError:
            raise KeyError(f"unknown {what} {name!r}; known: {', '.join(names)}") from None

    def element_centres_um(self) -> np.ndarray:
        """(E, 3) reference element centroids (mean of the six nodes)."""
        return self.positions_um[self.elements].mean(axis=1)

    # --- checks ----------------------------------------------------------------------------
    def check(self) -> "PrismMesh":
        """Validate shapes, index ranges and orientation; raise ValueError / InvertedElementError."""
        n, e = self.num_nodes, self.num_elements
        if self.positions_um.ndim != 2 or self.positions_um.shape[1] != 3:
            raise ValueError(f"{self.source}: node positions must be (num_nodes, 3)")
        if self.elements.ndim != 2 or self.elements.shape[1] != 6:
            raise ValueError(f"{self.source}: elements must be (num_elements, 6)")
        if e == 0:
            raise ValueError(f"{self.source}: mesh has no elements")
        if self.elements.min() < 0 or self.elements.max() >= n:
            raise ValueError(f"{self.source}: element node index out of range 0..{n - 1}")
        for name, arr, size in (
            ("node_surface", self.node_surface, n),
            ("node_on_circumference", self.node_on_circumference, n),
            ("node_on_symmetry_line", self.node_on_symmetry_line, n),
            ("element_layer", self.element_layer, e),
            ("element_compartment", self.element_compartment, e),
            ("element_placement", self.element_placement, e),
        ):
            if arr.shape != (size,):
                raise ValueError(f"{self.source}: {name} must have shape ({size},), got {arr.shape}")
        if not np.all(np.isfinite(self.positions_um)):
            raise ValueError(f"{self.source}: node positions contain NaN or infinity")
        det = reference_jacobian_determinants(self.positions_um, self.elements)
        bad = np.flatnonzero(np.any(det <= 0.0, axis=1))
        if bad.size:
            raise InvertedElementError(bad, self.source)
        return self
