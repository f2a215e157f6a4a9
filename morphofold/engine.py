"""What the time loop needs from an engine: the interface both engines implement.

An engine turns a state into the solved state of one backward-Euler sub-step (spec sections
2.1-2.3, 2.7). The time loop (``morphofold.simulation.stepper``) owns the step control
(halving, regrowth), the state updaters around each nominal step and the reports; it calls
only the methods below, so it never knows which engine it drives:

- ``morphofold.bespoke.engine.BespokeEngine``: the bespoke reference engine (JAX kernels, SciPy
  sparse assembly and direct solvers, morphofold's own Newton).
- ``morphofold.fenicsx.engine.FenicsxEngine``: UFL forms, FFCx kernels, PETSc SNES.

Both are built from one engine-neutral ``morphofold.problem.TissueProblem``.

An engine that renumbers the input mesh (DOLFINx reorders nodes and cells and distributes
them over MPI ranks) also has ``input_numbering`` (``morphofold.io.series.InputNumbering``), the
input-mesh index of each node and element it writes; output frames carry it as point data
``input_node_id`` and cell data ``input_cell_id``. Without it the identity is written.

Growth (eq. 15-19) and the state updaters (remodelling, pinning, contact bindings) act on
NumPy arrays in the input mesh's node and element order on both engines, so the same code
serves both.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

if TYPE_CHECKING:
    from morphofold.mesh.prism_mesh import PrismMesh
    from morphofold.state import StateUpdater

__all__ = ["Engine", "SubstepResult"]


@dataclass(frozen=True)
class SubstepResult:
    """The outcome of one sub-step's nonlinear solve, on either engine."""

    converged: bool
    iterations: int  # linear solves performed
    positions_flat: np.ndarray  # (3 N,) µm, input order: the solution when converged, else the last iterate
    residual_norms: list[float]  # max-norm of the reduced residual (pN) before each solve and at the end
    update_norms: list[float]  # max-norm of each update, µm
    reason: str = ""  # why it failed ("" when converged)
    bad_elements: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))  # det Fe <= 0 or NaN
    #: seconds spent in assembly / factorization / solve (the FEniCSx engine also "*_cpu", this
    #: process's CPU s, and linear_iterations)
    timings_s: dict = field(default_factory=dict)
    damped_updates: int = 0  # Newton updates shortened (a term's step limit, or an inverted element)
    snes_reason: int = 0  # PETSc's SNESConvergedReason (FEniCSx engine; 0 on the bespoke engine)


@runtime_checkable
class Engine(Protocol):
    """A mesh with its materials, drag, constraints, growth sources and contact, ready to step."""

    mesh: "PrismMesh"
    state_updaters: tuple["StateUpdater", ...]

    def grown(self, positions_um: np.ndarray, growth_gradients: np.ndarray, t0_s: float, t1_s: float,
              extras: dict | None = None) -> np.ndarray:
        """(E, 3, 3) Fg after growing over [t0, t1] from the configuration at t0 (eq. 15-19)."""
        ...

    def solve_substep(self, previous_positions_um: np.ndarray, growth_gradients: np.ndarray, dt_s: float,
                      extras: dict | None, *, linear_solver: Any, options: Any) -> tuple[SubstepResult, dict]:
        """Solve g(x) = 0 of one backward-Euler sub-step of length dt_s from x_{n-1} with the
        given Fg; returns the result and the step's event counts (contact pairs, ...)."""
        ...

    def make_linear_solver(self, name: str) -> Any:
        """The linear solver ``solve_substep`` takes for the scenario's [solver] linear_solver
        (None where the engine brings its own)."""
        ...

    def deformation_gradient_at_centres(self, positions_um: np.ndarray) -> np.ndarray:
        """(E, 3, 3) total F = dx/dX at each element centre."""
        ...

    def fields(self, positions_um: np.ndarray, growth_gradients: np.ndarray) -> Any:
        """Per-element stress and strain (``morphofold.physics.element_fields.ElementFields``)."""
        ...
