"""The problem's parts: force-like terms that both engines add to the elastic residual g(x) and
tangent K of one backward-Euler sub-step, without knowing what they are.

A ``Term`` is built once per run. Before each sub-step's Newton loop the engine calls
``Term.prepare(SubstepContext)`` (x_{n-1}, Fg, dt, the state's extras, the sub-step's bindings
and reduced DOFs); the ``PreparedTerm`` it returns gives, at any Newton iterate x (full (3N,)
positions in input DOF numbering 3 * node + component, µm):

- ``residual(x)``: (3N,) pN added to g(x) (a force enters as minus the force, an energy as +dE/dx);
- ``tangent(x)``: d residual / dx as a ``Tangent``: a (3N,) diagonal and/or dense blocks that
  couple a few DOFs each (node pairs, point-triangle stencils), in input DOF numbering; the
  engine maps them to its reduced unknowns (Pᵀ C P);
- ``max_step_fraction(x, dx)``: the largest alpha in (0, 1] such that x + alpha dx is admissible
  (a barrier's continuous collision check); both engines shorten every Newton update by the
  minimum over the terms, before the back-tracking of an update that inverts an element;
- ``counts``: event counts for the step report and summary.json.

The first parts: drag (eq. 14, here), applied nodal forces (here) and packing (eq. 24-26,
``morphofold.contact.terms``). The protocol imports neither engine.

Optional attributes of a prepared term: ``limits_step`` (default True): False for a term that
never limits the step, so that the FEniCSx engine need not gather the update to ask it;
``couples_nodes`` (default True): False for a term whose tangent never has blocks, so that the
FEniCSx engine assembles K_r in the element pattern alone.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Protocol

import numpy as np

if TYPE_CHECKING:
    from morphofold.constraints import ReducedDofs

__all__ = [
    "SubstepContext", "Tangent", "PreparedTerm", "Term", "DragTerm", "AppliedForcesTerm", "term_limits_step",
    "term_couples_nodes", "gathered_tangents",
]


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

    @property
    def has_blocks(self) -> bool:
        return self.block_dofs is not None and self.block_dofs.size > 0


class PreparedTerm(Protocol):
    counts: dict  # event counts for the step report / summary (e.g. {"packing_pairs": 12})

    def residual(self, positions_flat: np.ndarray) -> np.ndarray:
        """(3N,) pN added to g(x) (a force-like term enters as minus the force; an energy term
        as +dE/dx)."""
        ...

    def tangent(self, positions_flat: np.ndarray) -> Tangent:
        """d residual / dx at the iterate. block_dofs may change from one call to the next within a
        sub-step (an active set); the engines cache the extended sparsity by the block_dofs bytes."""
        ...

    def max_step_fraction(self, positions_flat: np.ndarray, update_flat: np.ndarray) -> float:
        """Largest alpha in (0, 1] such that x + alpha*update is admissible; 1.0 for terms without
        such a limit."""
        ...


class Term(Protocol):
    name: str

    def prepare(self, context: SubstepContext) -> PreparedTerm: ...


def term_limits_step(prepared: PreparedTerm) -> bool:
    """Whether the engines must ask ``prepared.max_step_fraction`` (``limits_step``, default True)."""
    return bool(getattr(prepared, "limits_step", True))


def term_couples_nodes(prepared: PreparedTerm) -> bool:
    """Whether ``prepared``'s tangent may have blocks (``couples_nodes``, default True)."""
    return bool(getattr(prepared, "couples_nodes", True))


def gathered_tangents(prepared_terms, positions_flat: np.ndarray):
    """The parts' tangents at x as each engine adds them: (the summed diagonal (3N,) Pa·µm or
    None, [block_dofs (P, k) int64 of each part with blocks], [its blocks (P, k, k)])."""
    diagonal, block_dofs, blocks = None, [], []
    for term in prepared_terms:
        t = term.tangent(positions_flat)
        if t.diagonal is not None:
            diagonal = np.array(t.diagonal, float) if diagonal is None else diagonal + t.diagonal
        if t.has_blocks:
            block_dofs.append(np.ascontiguousarray(t.block_dofs, np.int64))
            blocks.append(np.asarray(t.blocks, float))
    return diagonal, block_dofs, blocks


@dataclass(frozen=True, eq=False)
class _PreparedDrag:
    """c/dt (x - x_{n-1}) of one sub-step: a constant diagonal tangent."""

    diagonal: np.ndarray  # (3N,) c_i / dt per DOF, Pa µm
    reference_positions_flat: np.ndarray  # (3N,) X
    previous_displacements_flat: np.ndarray  # (3N,) x_{n-1} - X
    counts: dict = field(default_factory=dict)
    limits_step: bool = False
    couples_nodes: bool = False

    def residual(self, positions_flat: np.ndarray) -> np.ndarray:
        # x - x_{n-1} as the difference of the displacements u = x - X: the form in which the
        # FEniCSx engine holds its iterate (u), so its sums are those of its own unknowns
        return self.diagonal * ((positions_flat - self.reference_positions_flat) - self.previous_displacements_flat)

    def tangent(self, positions_flat: np.ndarray) -> Tangent:
        return Tangent(diagonal=self.diagonal)

    def max_step_fraction(self, positions_flat: np.ndarray, update_flat: np.ndarray) -> float:
        return 1.0


@dataclass(frozen=True, eq=False)
class DragTerm:
    """External drag (spec eq. 14) by backward Euler: residual c_i (x_i - x_{n-1,i}) / dt, with
    the nodal drag coefficients c_i (Pa s µm) at x_{n-1} from ``drag_coefficients``."""

    drag_coefficients: Callable[[np.ndarray], np.ndarray]  # (N, 3) positions -> (N,) Pa s µm
    reference_positions_um: np.ndarray  # (N, 3) X
    name: str = "drag"

    def prepare(self, context: SubstepContext) -> _PreparedDrag:
        x_prev = np.asarray(context.previous_positions_um, float)
        c = self.drag_coefficients(x_prev)
        X = np.asarray(self.reference_positions_um, float).reshape(-1)
        return _PreparedDrag(np.repeat(c / context.dt_s, 3), X, x_prev.reshape(-1) - X)


@dataclass(frozen=True, eq=False)
class _PreparedForces:
    minus_forces_flat: np.ndarray  # (3N,) -f, pN
    counts: dict = field(default_factory=dict)
    limits_step: bool = False
    couples_nodes: bool = False

    def residual(self, positions_flat: np.ndarray) -> np.ndarray:
        return self.minus_forces_flat

    def tangent(self, positions_flat: np.ndarray) -> Tangent:
        return Tangent()

    def max_step_fraction(self, positions_flat: np.ndarray, update_flat: np.ndarray) -> float:
        return 1.0


@dataclass(frozen=True, eq=False)
class AppliedForcesTerm:
    """Constant nodal forces f (N, 3) in pN (= Pa µm²): residual -f, no tangent."""

    forces_pn: np.ndarray
    name: str = "applied_forces"

    def prepare(self, context: SubstepContext) -> _PreparedForces:
        return _PreparedForces(-np.asarray(self.forces_pn, float).reshape(-1))
