"""Growth increments of eq. (15) with the in-plane rigid-rotation correction of eq. (16)-(19).

    Fg_{t+dt} = R_er R_gr diag(exp(r_x dt), exp(r_y dt), exp(r_z dt)) R_gr^T R_er^T Fg_t     (15)

Fg maps the reference configuration to the grown one, so growth is expressed in the element's
material frame. R_gr is the rotation about z by the growth orientation angle theta_g. R_er
undoes the element's current rigid rotation about z: if the tissue around an element has turned
it by theta_z about z, growth that should follow a world direction must be applied along the
material direction R_z(-theta_z) of it. Only the z part is removed: the tilt of the
apical-basal axis is ignored (Fig. S1B), so planar growth never becomes apical-basal growth.

theta_z is read from the polar rotation R_rigid = V U^T of F = V P U^T (eq. 16-17) written as
R_rigid = R_x(theta_x) R_y(theta_y) R_z(theta_z) (eq. 19) with right-handed active rotations;
then R_rigid[0,0] = cos(theta_y) cos(theta_z) and R_rigid[0,1] = -cos(theta_y) sin(theta_z), so
theta_z = atan2(-R[0,1], R[0,0]). (Eq. 18 prints atan2(R(0,1), R(0,0)), i.e. it uses the
transposed, passive convention; the physical rule it implements — keep growing along the world
axis after a rotation about z — is what tests/verification/test_growth_rotation.py asserts.)
Plain NumPy: this runs once per step on (E, 3, 3) arrays, outside the Newton loop.
"""

from __future__ import annotations

import numpy as np

__all__ = ["rotation_z", "polar_rotation", "rigid_rotation_angle_z", "growth_increment"]


def rotation_z(angle_rad: np.ndarray) -> np.ndarray:
    """Active rotations about z: (...,) -> (..., 3, 3)."""
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    out = np.zeros(np.shape(angle_rad) + (3, 3))
    out[..., 0, 0] = c
    out[..., 0, 1] = -s
    out[..., 1, 0] = s
    out[..., 1, 1] = c
    out[..., 2, 2] = 1.0
    return out


def polar_rotation(F: np.ndarray) -> np.ndarray:
    """R_rigid = V U^T from the SVD F = V P U^T (eq. 16-17), (..., 3, 3)."""
    V, _, Ut = np.linalg.svd(F)
    R = V @ Ut
    # det F > 0 for every valid element, so R is a proper rotation; guard round-off anyway.
    flip = np.linalg.det(R) < 0
    if np.any(flip):
        V = V.copy()
        V[flip, :, -1] *= -1
        R = V @ Ut
    return R


def rigid_rotation_angle_z(F: np.ndarray) -> np.ndarray:
    """theta_z (rad) of the rigid rotation of F, eq. (18)-(19); (..., 3, 3) -> (...,)."""
    R = polar_rotation(F)
    return np.arctan2(-R[..., 0, 1], R[..., 0, 0])


def growth_increment(
    rates_per_s: np.ndarray,
    orientation_rad: np.ndarray,
    duration_s: np.ndarray | float,
    rotation_angle_z_rad: np.ndarray | None = None,
) -> np.ndarray:
    """The multiplicative increment of eq. (15): (E, 3, 3).

    Parameters
    ----------
    rates_per_s: (E, 3) growth rates (1/s) along the local x, y, z of the growth orientation.
    orientation_rad: (E,) theta_g about z.
    duration_s: growth time within the step (s), scalar or (E,).
    rotation_angle_z_rad: (E,) current rigid rotation of each element about z (theta_z), or None.
    """
    rates = np.asarray(rates_per_s, float)
    stretch = np.exp(rates * np.reshape(np.asarray(duration_s, float), (-1, 1)))  # (E, 3)
    angle = np.asarray(orientation_rad, float)
    if rotation_angle_z_rad is not None:
        # R_er R_gr = R_z(-theta_z) R_z(theta_g) = R_z(theta_g - theta_z)
        angle = angle - np.asarray(rotation_angle_z_rad, float)
    R = rotation_z(np.broadcast_to(angle, rates.shape[:1]))  # (E, 3, 3)
    return np.einsum("eij,ej,ekj->eik", R, stretch, R)
