"""Growth of a whole tissue over one step (eq. 15-19): the engine-neutral part both engines share.

Both the bespoke engine (``morphofold.bespoke.model.TissueModel``) and the FEniCSx engine
(``morphofold.fenicsx.engine.FenicsxEngine``) keep Fg as a NumPy (E, 3, 3) array in the input
mesh's element order and grow it here, once per sub-step, outside the Newton loop:

    Fg_{t+dt} = R_er R_gr diag(exp(r dt)) R_gr^T R_er^T Fg_t                          (eq. 15)

with each element's rigid rotation about z (R_er, eq. 16-19) read from its total F = dx/dX at
the element centre (xi = eta = 1/3, zeta = 0).
"""

from __future__ import annotations

import numpy as np

from morphofold.growth.base import GrowthContext, GrowthSource
from morphofold.growth.pinning import PINNED_REL_POSITIONS_KEY
from morphofold.mesh.prism_mesh import PrismMesh
from morphofold.physics.growth_kinematics import growth_increment, rigid_rotation_angle_z
from morphofold.physics.prism import shape_function_gradients_np

__all__ = ["TissueGrowth"]


class TissueGrowth:
    """The growth sources of a mesh and the centre kinematics they need.

    Parameters
    ----------
    mesh: the prism mesh (reference positions in µm).
    growth_sources: GrowthSource objects, applied in order each step.
    """

    def __init__(self, mesh: PrismMesh, growth_sources=()):
        self.mesh = mesh
        self.growth_sources: tuple[GrowthSource, ...] = tuple(growth_sources)
        centre = shape_function_gradients_np(np.array([[1 / 3, 1 / 3, 0.0]]))[0]  # (6, 3) dN_a/dxi
        X = mesh.positions_um[mesh.elements]  # (E, 6, 3)
        J = np.einsum("ai,eaj->eji", centre, X)  # (E, 3, 3) dX/dxi at the centre
        self._centre_grad = np.einsum("ai,eij->eaj", centre, np.linalg.inv(J))  # (E, 6, 3) dN_a/dX

    def deformation_gradient_at_centres(self, positions_um: np.ndarray) -> np.ndarray:
        """Total F = dx/dX at each element centre, (E, 3, 3)."""
        return np.einsum("eai,eaj->eij", positions_um[self.mesh.elements], self._centre_grad)

    def element_centres_relative(self, positions_um: np.ndarray) -> np.ndarray:
        """(E, 2) element centres relative to the current xy bounding box of the tissue."""
        lo = positions_um[:, :2].min(axis=0)
        span = np.maximum(positions_um[:, :2].max(axis=0) - lo, 1e-300)
        centres = positions_um[self.mesh.elements].mean(axis=1)[:, :2]
        return (centres - lo) / span

    def grown(self, positions_um: np.ndarray, growth_gradients: np.ndarray, t0_s: float, t1_s: float,
              extras: dict | None = None) -> np.ndarray:
        """Fg after growing over [t0, t1] from the configuration at t0 (eq. 15-19).

        ``extras`` (TissueState.extras) supplies pinned relative positions to grid maps."""
        if not self.growth_sources:
            return growth_gradients
        pinned = None if extras is None else extras.get(PINNED_REL_POSITIONS_KEY)
        ctx = GrowthContext(t0_s, t1_s, self.mesh.num_elements, self.element_centres_relative(positions_um),
                            element_centres_um=positions_um[self.mesh.elements].mean(axis=1),
                            pinned_centres_rel=pinned)
        theta_z = None
        fg = growth_gradients
        for source in self.growth_sources:
            planar = source.growth(ctx)
            if planar is None:
                continue
            if theta_z is None:
                theta_z = rigid_rotation_angle_z(self.deformation_gradient_at_centres(positions_um))
            inc = growth_increment(planar.rates_per_s, planar.orientation_rad, planar.duration_s, theta_z)
            fg = inc @ fg
        return fg
