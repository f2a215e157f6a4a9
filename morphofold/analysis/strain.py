"""Accumulated elastic strain maps along DV (x) and AP (y) (specification Fig. S6B).

The strain is the **Green-Lagrange strain of the elastic part** of the deformation,

    E_e = (F_e^T F_e - I) / 2,    F_e = F F_g^-1    (multiplicative split, eq. 7),

and the map values are its normal components along the world axes: DV = E_e[x, x],
AP = E_e[y, y] (positive: stretched, negative: compressed). For a bar stretched elastically by
lambda along x, E_e[x, x] = (lambda^2 - 1) / 2 (not the engineering strain lambda - 1, nor the
log strain ln lambda; all three agree to first order).

Source of the values. Frames store ``elastic_strain`` (the same tensor, element average over the
six Gauss points, written by the runner when ``output.fields`` has it), so the maps of a run are
read from there (:func:`strain_maps_from_cell_data`). F_g is not stored in frames (only det F_g,
``growth_det``), so the strain cannot be recomputed from a frame alone; for states in memory
(a Simulation, a checkpoint with ``growth_gradients``) :func:`element_elastic_strain` computes it
from positions and F_g with the prism's shape functions, volume-weighted over the Gauss points
as the frame field is.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from morphofold.physics.prism import reference_quadrature

__all__ = [
    "StrainMaps",
    "element_elastic_strain",
    "strain_maps",
    "strain_maps_from_cell_data",
]


@dataclass(frozen=True)
class StrainMaps:
    """Per-element accumulated elastic Green-Lagrange strain along DV (x) and AP (y), (E,) each."""

    dv: np.ndarray
    ap: np.ndarray


def element_elastic_strain(
    reference_positions_um: np.ndarray,
    positions_um: np.ndarray,
    elements: np.ndarray,
    growth_gradients: np.ndarray | None = None,
) -> np.ndarray:
    """(E, 3, 3) elastic Green-Lagrange strain, volume average over the six Gauss points.

    ``growth_gradients`` (E, 3, 3) F_g per element (constant over the element, as morphofold
    stores it); None: no growth (F_e = F).
    """
    w, dN_dX = reference_quadrature(np.asarray(reference_positions_um, float)[elements])  # (E, Q), (E, Q, 6, 3)
    cur = np.asarray(positions_um, float)[elements]  # (E, 6, 3)
    F = np.einsum("eai,eqaj->eqij", cur, dN_dX)  # (E, Q, 3, 3) dx/dX
    if growth_gradients is not None:
        F = F @ np.linalg.inv(np.asarray(growth_gradients, float))[:, None]  # F_e = F F_g^-1 (eq. 7)
    E = 0.5 * (np.swapaxes(F, -1, -2) @ F - np.eye(3))  # (E, Q, 3, 3)
    return np.einsum("eq,eqij->eij", w, E) / w.sum(axis=1)[:, None, None]  # w: reference volume weights


def strain_maps(elastic_strain: np.ndarray) -> StrainMaps:
    """DV and AP maps from (E, 3, 3) or (E, 9) (row-major, as in frames) elastic strain."""
    e = np.asarray(elastic_strain, float)
    e = e.reshape(e.shape[0], 3, 3)
    return StrainMaps(dv=e[:, 0, 0].copy(), ap=e[:, 1, 1].copy())


def strain_maps_from_cell_data(cell_data: dict[str, np.ndarray]) -> StrainMaps | None:
    """The maps from a frame's cell data, or None when the frame has no ``elastic_strain``."""
    if "elastic_strain" not in cell_data:
        return None
    return strain_maps(cell_data["elastic_strain"])
