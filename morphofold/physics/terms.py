"""The problem-parts protocol (TERMS_PROTOCOL.md): what one part of a sub-step's nonlinear problem
(drag, applied forces, packing, the IPC barrier, ...) gives an engine. Engine-neutral: imports
neither engine. Only the protocol's dataclasses and Protocols live here (the ipc21 branch's copy;
the core branch owns this module)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Mapping, Protocol

import numpy as np

if TYPE_CHECKING:
    from morphofold.constraints import ReducedDofs

__all__ = ["SubstepContext", "Tangent", "PreparedTerm", "Term"]


@dataclass(frozen=True)
class SubstepContext:
    """What a term may read when it is prepared for one backward-Euler sub-step."""

    previous_positions_um: np.ndarray  # (N, 3) x_{n-1}, input node order
    growth_gradients: np.ndarray  # (E, 3, 3) Fg of the sub-step
    dt_s: float
    extras: Mapping  # the state's extras (contact bindings, ...)
    bindings: np.ndarray  # (k, 2) int64 (master, slave) node pairs bound this sub-step
    constraints: "ReducedDofs"  # the sub-step's reduced DOFs (after the bindings)


@dataclass(frozen=True)
class Tangent:
    """d(residual)/dx of one term, in input DOF numbering (3*node + component)."""

    diagonal: np.ndarray | None = None  # (3N,) Pa·µm, or None
    block_dofs: np.ndarray | None = None  # (P, k) int64 input DOFs coupled by each block
    blocks: np.ndarray | None = None  # (P, k, k) Pa·µm, symmetric


class PreparedTerm(Protocol):
    counts: dict  # event counts for the step report / summary (e.g. {"packing_pairs": 12})

    def residual(self, positions_flat: np.ndarray) -> np.ndarray:
        """(3N,) pN added to g(x) (a force-like term enters as minus the force; an energy term
        as +dE/dx)."""

    def tangent(self, positions_flat: np.ndarray) -> Tangent:
        """d residual / dx at the iterate. block_dofs MAY CHANGE from one call to the next within a
        sub-step (the barrier's active set); the engine must handle a changed block pattern."""

    def max_step_fraction(self, positions_flat: np.ndarray, update_flat: np.ndarray) -> float:
        """Largest alpha in (0, 1] such that x + alpha*update is admissible (IPC's CCD); 1.0 for
        terms without such a limit. Engines apply the minimum over terms to EVERY Newton update
        before the inversion back-tracking, so every iterate is admissible."""


class Term(Protocol):
    name: str

    def prepare(self, context: SubstepContext) -> PreparedTerm: ...
