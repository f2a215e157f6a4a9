"""Growth of a whole tissue over one step (eq. 15-19): the engine-neutral part both engines share.

Both the bespoke engine (``morphofold.bespoke.engine.BespokeEngine``) and the FEniCSx engine
(``morphofold.fenicsx.engine.FenicsxEngine``) keep Fg as a NumPy (E, 3, 3) array in the input
mesh's element order and grow it here, once per sub-step, outside the Newton loop:

    Fg_{t+dt} = R_er R_gr diag(exp(r dt)) R_gr^T R_er^T Fg_t                          (eq. 15)

with each element's rigid rotation about z (R_er, eq. 16-19) read from its total F = dx/dX at
the element centre (xi = eta = 1/3, zeta = 0). ``GrowthRules`` (morphofold.growth.rules) switch
on TissueFolding's own choices where a scene asks for them ([tissuefolding_compat]): the growth
window rule, the rotation-correction threshold and frame, the mirrored map box of half meshes,
elements without z growth.
"""

from __future__ import annotations

import numpy as np

from morphofold.growth.base import GrowthContext, GrowthSource
from morphofold.growth.pinning import PINNED_REL_POSITIONS_KEY
from morphofold.growth.rules import GrowthRules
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
    rules: GrowthRules (default: the specification's).
    """

    def __init__(self, mesh: PrismMesh, growth_sources=(), rules: GrowthRules | None = None):
        self.mesh = mesh
        self.growth_sources: tuple[GrowthSource, ...] = tuple(growth_sources)
        self.rules = rules if rules is not None else GrowthRules()
        centre = shape_function_gradients_np(np.array([[1 / 3, 1 / 3, 0.0]]))[0]  # (6, 3) dN_a/dxi
        X = mesh.positions_um[mesh.elements]  # (E, 6, 3)
        J = np.einsum("ai,eaj->eji", centre, X)  # (E, 3, 3) dX/dxi at the centre
        self._centre_grad = np.einsum("ai,eij->eaj", centre, np.linalg.inv(J))  # (E, 6, 3) dN_a/dX

    def deformation_gradient_at_centres(self, positions_um: np.ndarray) -> np.ndarray:
        """Total F = dx/dX at each element centre, (E, 3, 3)."""
        return np.einsum("eai,eaj->eij", positions_um[self.mesh.elements], self._centre_grad)

    def tissue_frame_rotation(self, positions_um: np.ndarray) -> np.ndarray:
        """(3, 3) rotation into the frame growth is measured in: the identity, or with
        GrowthRules.frame_axis_nodes (i, j) the least rotation that turns x_j - x_i onto +x
        (TissueFolding turns the tissue so at the start of every step)."""
        nodes = self.rules.frame_axis_nodes
        if nodes is None:
            return np.eye(3)
        from scipy.spatial.transform import Rotation

        axis = positions_um[nodes[1]] - positions_um[nodes[0]]
        rotation, _ = Rotation.align_vectors([[1.0, 0.0, 0.0]], [axis])
        return rotation.as_matrix()

    def element_centres_relative(self, positions_um: np.ndarray) -> np.ndarray:
        """(E, 2) element centres relative to the current xy bounding box of the tissue (in the
        frame of :meth:`tissue_frame_rotation`)."""
        if self.rules.frame_axis_nodes is not None:
            positions_um = positions_um @ self.tissue_frame_rotation(positions_um).T
        lo = positions_um[:, :2].min(axis=0)
        hi = positions_um[:, :2].max(axis=0)
        if self.rules.map_box_mirrored_y:
            lo = np.array([lo[0], -hi[1]])  # the half y >= 0 of a box symmetric about y = 0
        span = np.maximum(hi - lo, 1e-300)
        centres = positions_um[self.mesh.elements].mean(axis=1)[:, :2]
        return (centres - lo) / span

    def grown(self, positions_um: np.ndarray, growth_gradients: np.ndarray, t0_s: float, t1_s: float,
              extras: dict | None = None) -> np.ndarray:
        """Fg after growing over [t0, t1] from the configuration at t0 (eq. 15-19).

        ``extras`` (TissueState.extras) supplies pinned relative positions to grid maps."""
        if not self.growth_sources:
            return growth_gradients
        rules = self.rules
        pinned = None if extras is None else extras.get(PINNED_REL_POSITIONS_KEY)
        ctx = GrowthContext(t0_s, t1_s, self.mesh.num_elements, self.element_centres_relative(positions_um),
                            element_centres_um=positions_um[self.mesh.elements].mean(axis=1),
                            pinned_centres_rel=pinned, window_rule=rules.window_rule)
        theta_z = None
        fg = growth_gradients
        for source in self.growth_sources:
            planar = source.growth(ctx)
            if planar is None:
                continue
            if theta_z is None:
                F = self.deformation_gradient_at_centres(positions_um)  # (E, 3, 3)
                if rules.frame_axis_nodes is not None:
                    # rotations measured in TissueFolding's frame (it turns the tissue every step)
                    F = self.tissue_frame_rotation(positions_um) @ F
                theta_z = rigid_rotation_angle_z(F)  # (E,) eq. 16-19
                if rules.rotation_correction_min_deg > 0.0:
                    # TissueFolding corrects only elements turned about z by more than a threshold
                    theta_z = np.where(np.degrees(np.abs(theta_z)) > rules.rotation_correction_min_deg, theta_z, 0.0)
            rates = planar.rates_per_s  # (E, 3)
            if rules.no_z_growth is not None:  # e.g. TissueFolding's actin row: in-plane growth only
                rates = np.where(rules.no_z_growth[:, None] & (np.arange(3) == 2), 0.0, rates)
            inc = growth_increment(rates, planar.orientation_rad, planar.duration_s, theta_z)
            fg = inc @ fg
        return fg
