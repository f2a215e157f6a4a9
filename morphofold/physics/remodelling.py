"""Basement-membrane remodelling (specification section 2.5, eq. 20-23) and force relaxation.

Plain vectorised NumPy: these run once per nominal step, outside the Newton loop.

Remodelling: the elastic Green strain E = (Feᵀ Fe − I)/2 of an element (Fe = F Fg⁻¹) is
restricted to the plane of the tissue, decomposed there into principal stretches
F_kk = sqrt(2 e_k + 1) (eq. 20), and each stretch relaxes towards 1 with half-life t½:

    F_kk(t + Δt) = 1 + (F_kk(t) − 1) · (1/2)^(Δt / t½)                                 (eq. 21)

(the specification prints eq. 21 without the "1 +", which would send every stretch to 0). The
remodelling increment grows the reference by the ratio that makes the elastic stretch take
exactly that value, F_kk(t) / F_kk(t + Δt), along the eigenvectors, and leaves the normal
direction alone, so the membrane is never thinned (no remodelling in the apical-basal axis):

    Fr = V diag(F_11(t)/F_11(t+Δt), F_22(t)/F_22(t+Δt), 1) Vᵀ,     Fg ← Fr Fg          (eq. 22-23)

Eq. 22 as printed has the inverse ratio F(t+Δt)/F(t); with Fe = F Fg⁻¹ that would make the
elastic stretch grow (F_kk² / F_kk(t+Δt)) instead of relax, contradicting eq. 21 and Fig. 5C, so
the ratio is taken the way round that realises eq. 21. det Fr ≠ 1: remodelling adds or removes
material (no volume conservation), as the specification says.

"In plane" is the plane of the element in the intermediate (grown, stress-free) configuration
in which Ce = Feᵀ Fe lives: its normal is n ∝ Fg⁻ᵀ N, with N the element's reference
apical-basal axis (basal-triangle centroid to apical-triangle centroid). For the flat meshes of
the paper with in-plane growth, N = n = z and the plane is the x-y plane of E, as in the
specification; the general form keeps the rule frame-independent once Fg holds a rotation
(after force relaxation, Fg = F).

Force relaxation (Fig. S6B): Fg ← Fe Fg = F, so the element is stress-free in its current shape.
Fg is one tensor per element, so the relaxation is exact for elements whose F is uniform (any
affine deformation of the element); the intra-element variation of F of a bent prism is left.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "reference_normals",
    "intermediate_normals",
    "in_plane_basis",
    "remodelling_increment",
    "relaxation_factor",
]


def relaxation_factor(dt_s: float, half_life_s: float) -> float:
    """(1/2)^(Δt / t½): the fraction of (F_kk − 1) left after one step (eq. 21)."""
    if not half_life_s > 0:
        raise ValueError(f"remodelling half-life must be > 0 s (got {half_life_s!r})")
    return 0.5 ** (float(dt_s) / float(half_life_s))


def reference_normals(reference_positions_um: np.ndarray, elements: np.ndarray) -> np.ndarray:
    """(E, 3) unit apical-basal axis N of each reference element (basal to apical centroid)."""
    X = reference_positions_um[elements]  # (E, 6, 3)
    axis = X[:, 3:].mean(axis=1) - X[:, :3].mean(axis=1)  # (E, 3)
    return axis / np.linalg.norm(axis, axis=1, keepdims=True)


def intermediate_normals(growth_gradients: np.ndarray, reference_normals_: np.ndarray) -> np.ndarray:
    """(E, 3) unit normal of the tissue plane in the intermediate configuration, ∝ Fg⁻ᵀ N.

    Tangent vectors map with Fg, so the normal of the mapped plane maps with the cofactor Fg⁻ᵀ.
    """
    n = np.linalg.solve(np.swapaxes(growth_gradients, 1, 2), reference_normals_[..., None])[..., 0]  # (E, 3)
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def in_plane_basis(normals: np.ndarray) -> np.ndarray:
    """(E, 3, 2) orthonormal tangent vectors t1, t2 (columns) of the planes with these normals.

    t1 is the x axis projected on the plane (the y axis where the normal is close to x), so for
    the flat meshes the basis is exactly (x, y).
    """
    E = normals.shape[0]
    seed = np.zeros((E, 3))
    near_x = np.abs(normals[:, 0]) > 0.9
    seed[~near_x, 0] = 1.0
    seed[near_x, 1] = 1.0
    t1 = seed - np.sum(seed * normals, axis=1, keepdims=True) * normals
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    t2 = np.cross(normals, t1)
    return np.stack([t1, t2], axis=2)


def remodelling_increment(elastic_gradients: np.ndarray, normals: np.ndarray, factor: float) -> np.ndarray:
    """(E, 3, 3) remodelling increments Fr of eq. 20-22.

    Parameters
    ----------
    elastic_gradients: (E, 3, 3) Fe = F Fg⁻¹ of the remodelling elements.
    normals: (E, 3) unit normals of their planes in the intermediate configuration.
    factor: (1/2)^(Δt / t½), see :func:`relaxation_factor`.
    """
    C = np.einsum("eki,ekj->eij", elastic_gradients, elastic_gradients)  # (E, 3, 3) Ce
    green = 0.5 * (C - np.eye(3))  # (E, 3, 3) E
    T = in_plane_basis(normals)  # (E, 3, 2)
    green_2d = np.einsum("eia,eij,ejb->eab", T, green, T)  # (E, 2, 2) in-plane block of E
    e_k, q = np.linalg.eigh(green_2d)  # (E, 2), (E, 2, 2)
    stretch = np.sqrt(2.0 * e_k + 1.0)  # (E, 2) eq. 20; 2e+1 > 0 as Ce is positive definite
    relaxed = 1.0 + (stretch - 1.0) * factor  # (E, 2) eq. 21
    ratio = stretch / relaxed  # (E, 2) growth of the reference along each principal axis
    V = np.einsum("eia,eak->eik", T, q)  # (E, 3, 2) principal axes in 3D
    return np.eye(3) + np.einsum("eik,ek,ejk->eij", V, ratio - 1.0, V)  # eq. 22 (normal: 1)
