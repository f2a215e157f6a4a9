"""State updaters for the basement membrane: ECM remodelling and force-relaxation events.

Both change Fg between nominal steps through the StateUpdater hooks of either engine
(:class:`morphofold.engine.Engine`); the physics is in
:mod:`morphofold.physics.remodelling`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from morphofold.engine import Engine
from morphofold.physics.prism import reference_quadrature
from morphofold.physics.remodelling import (
    intermediate_normals,
    reference_normals,
    relaxation_factor,
    remodelling_increment,
)
from morphofold.state import TissueState

__all__ = ["ECMRemodelling", "ForceRelaxation"]


@dataclass(frozen=True, eq=False)
class ECMRemodelling:
    """Remodelling of the selected (ECM) elements with half-life ``half_life_s`` (eq. 20-23).

    Runs in ``before_step``: the specification's algorithm (section 2.8) computes the increments
    F^r from the configuration at the start of the step, before the Newton solve. Fr multiplies
    Fg before this step's growth increment is applied (the stepper grows Fg inside the step),
    where eq. 23 puts it after; the two orders differ only by the commutator of two increments
    of order Δt each (nothing when they are coaxial, e.g. isotropic growth).
    """

    element_mask: np.ndarray  # (E,) bool
    half_life_s: float
    name: str = "ecm_remodelling"
    #: where F is taken: "centre" (the element's centre), or "first_gauss_point" (the first point
    #: of the 6-point rule, spec Table 2: ξ = η = 1/6, ζ = −1/√3; TissueFolding's choice,
    #: [tissuefolding_compat] remodelling_strain_point)
    strain_point: str = "centre"

    def __post_init__(self) -> None:
        relaxation_factor(1.0, self.half_life_s)  # validates the half-life
        if self.strain_point not in ("centre", "first_gauss_point"):
            raise ValueError(f"strain_point must be 'centre' or 'first_gauss_point', got {self.strain_point!r}")

    def _deformation_gradients(self, model: Engine, positions_um: np.ndarray, ids: np.ndarray) -> np.ndarray:
        """(M, 3, 3) total F = dx/dX of the elements ``ids`` at the strain point."""
        if self.strain_point == "centre":
            return model.deformation_gradient_at_centres(positions_um)[ids]
        elements = model.mesh.elements[ids]  # (M, 6)
        _, dN_dX = reference_quadrature(model.mesh.positions_um[elements])  # (M, Q, 6, 3)
        return np.einsum("mai,maj->mij", np.asarray(positions_um, float)[elements], dN_dX[:, 0])

    def before_step(self, model: Engine, state: TissueState, dt_s: float) -> TissueState:
        ids = np.flatnonzero(self.element_mask)
        if ids.size == 0:
            return state
        fg = state.growth_gradients
        F = self._deformation_gradients(model, state.positions_um, ids)  # (M, 3, 3)
        fe = F @ np.linalg.inv(fg[ids])  # (M, 3, 3) Fe = F Fg^-1 (eq. 7)
        N = reference_normals(model.mesh.positions_um, model.mesh.elements[ids])  # (M, 3)
        n = intermediate_normals(fg[ids], N)  # (M, 3)
        fr = remodelling_increment(fe, n, relaxation_factor(dt_s, self.half_life_s))
        new = fg.copy()
        new[ids] = fr @ fg[ids]  # eq. 23
        return TissueState(state.time_s, state.step_index, state.positions_um, new, state.extras)

    def after_step(self, model: Engine, previous: TissueState, state: TissueState) -> TissueState:
        return state


@dataclass(frozen=True, eq=False)
class ForceRelaxation:
    """Relax all accumulated forces at given times (Fig. S6B): Fg ← Fe Fg = F.

    An event at time t applies at the start of the first nominal step that starts at or after
    t (to within 1e-9 of the step), so at t itself when t is on a step boundary. Events already
    applied are recorded in ``extras["force_relaxation.applied"]`` (one flag per event) so a
    resumed run does not apply them again. Positions are not changed; F is taken at the element
    centre (exact for elements deformed affinely, see :mod:`morphofold.physics.remodelling`).
    """

    times_s: tuple[float, ...]
    element_mask: np.ndarray | None = None  # (E,) bool; None: every element

    EXTRA_KEY = "force_relaxation.applied"

    def before_step(self, model: Engine, state: TissueState, dt_s: float) -> TissueState:
        times = np.asarray(self.times_s, float)
        applied = state.extras.get(self.EXTRA_KEY)
        if applied is None or applied.shape != times.shape:
            applied = np.zeros(times.shape, dtype=bool)
        due = ~applied & (times <= state.time_s + 1e-9 * dt_s)
        if not due.any():
            return state
        F = model.deformation_gradient_at_centres(state.positions_um)  # (E, 3, 3) = Fe Fg
        fg = state.growth_gradients.copy()
        mask = np.ones(model.mesh.num_elements, dtype=bool) if self.element_mask is None else self.element_mask
        fg[mask] = F[mask]
        relaxed = TissueState(state.time_s, state.step_index, state.positions_um, fg, state.extras)
        return relaxed.with_extras(**{self.EXTRA_KEY: applied | due})

    def after_step(self, model: Engine, previous: TissueState, state: TissueState) -> TissueState:
        return state
