"""The contact parts of the problem (``morphofold.physics.terms``) and their registry.

``CONTACT_PARTS`` lists every contact effect that adds a part to g and K: one line each, naming
the ``[contact.<table>]`` that switches it on, the part, and what it acts on. The problem
(``TissueProblem.build``) builds the parts of the tables that are on; ``validate``, the run log
and summary.json describe them from the same line (``morphofold.simulation.effects``).

Packing (spec section 2.6.1, eq. 24-26): the pairs are searched once per sub-step at x_{n-1}
(``ContactModel.packing_terms``); at every Newton iterate the pair forces f_i (on the first
node, -f_i on the second) are external nodal forces, so they enter the residual as minus the
force, and their derivative is one 6 x 6 block [[-B, B], [B, -B]] per pair over the DOFs
(x_i, x_j) (eq. 26).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from morphofold.contact.model import ContactModel, PackingTerms
from morphofold.mesh.prism_mesh import NodeSurface, PrismMesh
from morphofold.physics.terms import SubstepContext, Tangent, Term

if TYPE_CHECKING:
    from morphofold.problem import TissueProblem

__all__ = ["PackingTerm", "PreparedPacking", "ContactPart", "CONTACT_PARTS", "contact_parts"]

_NO_PAIRS = np.zeros((0, 2), np.int64)


class PreparedPacking:
    """The packing pairs of one sub-step; forces and blocks at an iterate, kept for the last one
    (the residual and the tangent of one Newton evaluation share them)."""

    limits_step = False

    def __init__(self, packing: PackingTerms | None):
        self.packing = packing
        self.pairs = _NO_PAIRS if packing is None else packing.pairs
        self.counts = {"packing_pairs": self.num_pairs}
        self.couples_nodes = packing is not None
        if packing is not None:
            self.block_dofs = (3 * self.pairs[:, :, None] + np.arange(3)).reshape(-1, 6)  # (P, 6): x_i, then x_j
        self._last: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    @property
    def num_pairs(self) -> int:
        return int(self.pairs.shape[0])

    def _forces(self, positions_flat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self._last is None or not np.array_equal(self._last[0], positions_flat):
            f_i, B = self.packing.forces(positions_flat.reshape(-1, 3))
            self._last = (np.array(positions_flat, copy=True), f_i, B)
        return self._last[1], self._last[2]

    def residual(self, positions_flat: np.ndarray) -> np.ndarray:
        if self.packing is None:
            return np.zeros(np.shape(positions_flat))
        f_i, _ = self._forces(positions_flat)
        return -self.packing.nodal_forces(positions_flat.reshape(-1, 3), f_i)

    def tangent(self, positions_flat: np.ndarray) -> Tangent:
        if self.packing is None:
            return Tangent()
        _, B = self._forces(positions_flat)
        return Tangent(block_dofs=self.block_dofs, blocks=PackingTerms.residual_blocks(B))

    def max_step_fraction(self, positions_flat: np.ndarray, update_flat: np.ndarray) -> float:
        return 1.0


@dataclass(frozen=True, eq=False)
class PackingTerm:
    """The packing part of a problem with ``[contact.packing]``."""

    contact: ContactModel
    name: str = "packing"

    def prepare(self, context: SubstepContext) -> PreparedPacking:
        return PreparedPacking(self.contact.packing_terms(np.asarray(context.previous_positions_um, float),
                                                          context.growth_gradients, context.bindings))


def _surface_nodes(mesh: PrismMesh) -> int:
    return int(np.isin(mesh.node_surface, [NodeSurface.APICAL, NodeSurface.BASAL]).sum())


def _packing_pairs_at_start(contact: ContactModel) -> str:
    """How many packing pairs lie within Δpack on the undeformed mesh (usually none)."""
    mesh = contact.mesh
    terms = contact.packing_terms(mesh.positions_um, np.tile(np.eye(3), (mesh.num_elements, 1, 1)),
                                  np.zeros((0, 2), np.int64))
    return f"{0 if terms is None else terms.num_pairs} node pairs within Δpack at the start, eq. 24-26"


@dataclass(frozen=True)
class ContactPart:
    """One contact effect that is a part of the problem."""

    table: str  # [contact.<table>] switches it on (ContactSection.<table>)
    build: Callable[["TissueProblem", Any], Term]  # the part, from the problem and the table's settings
    touches: Callable[[PrismMesh], int]  # how many ``unit`` it acts on
    unit: str
    note: Callable[[ContactModel], str] = lambda contact: ""  # for validate / summary.json

    def is_on(self, settings) -> bool:
        table = getattr(settings, self.table, None)
        return table is not None and table is not False


def _packing(problem: "TissueProblem", settings) -> PackingTerm:
    return PackingTerm(problem.contact)


def _barrier(problem: "TissueProblem", settings) -> Term:
    from morphofold.contact.barrier import BarrierTerm  # ipctk loads only for a scene that names the barrier

    return BarrierTerm.for_problem(problem, settings)


def _boundary_triangles(mesh: PrismMesh) -> int:
    from morphofold.contact.surface import boundary_triangles

    return int(boundary_triangles(mesh.elements).shape[0])


#: the contact parts, in the order they are added to g and K (after drag and applied forces)
CONTACT_PARTS: tuple[ContactPart, ...] = (
    ContactPart("packing", _packing, _surface_nodes, "surface nodes searched each sub-step", _packing_pairs_at_start),
    ContactPart("barrier", _barrier, _boundary_triangles, "boundary triangles (each iterate: active set, CCD)"),
)


def contact_parts(problem: "TissueProblem") -> list[Term]:
    """The parts of the problem's contact tables that are on (``problem.contact`` built)."""
    settings = problem.contact.settings
    return [p.build(problem, getattr(settings, p.table)) for p in CONTACT_PARTS if p.is_on(settings)]
