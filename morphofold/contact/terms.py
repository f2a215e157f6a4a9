"""Packing (spec section 2.6.1, eq. 24-26) as a part of the problem (``morphofold.physics.terms``).

The pairs are searched once per sub-step at x_{n-1} (``ContactModel.packing_terms``); at every
Newton iterate the pair forces f_i (on the first node, -f_i on the second) are external nodal
forces, so they enter the residual as minus the force, and their derivative is one 6 x 6 block
[[-B, B], [B, -B]] per pair over the DOFs (x_i, x_j) (eq. 26).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from morphofold.contact.model import ContactModel, PackingTerms
from morphofold.physics.terms import SubstepContext, Tangent

__all__ = ["PackingTerm", "PreparedPacking"]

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
