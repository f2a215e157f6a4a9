"""The problem's parts (``morphofold.physics.terms``) in the adjoint of a sub-step, shared by both
engines' backends (``morphofold.bespoke.sensitivity``, ``morphofold.fenicsx.sensitivity``): the
parts are the same NumPy code on both, so is their part of the adjoint."""

from __future__ import annotations

import numpy as np

from morphofold.physics.terms import gathered_tangents

__all__ = ["exact_hessians", "parts_tangent_product"]


def exact_hessians(prepared_terms) -> None:
    """Switch off the PSD projection of the prepared parts that have one (the barrier's: IPC's
    clamp keeps Newton's matrix positive definite, the implicit function theorem needs the
    Hessian itself)."""
    for term in prepared_terms:
        if hasattr(term, "psd_projection"):
            import ipctk

            term.psd_projection = ipctk.PSDProjectionMethod.NONE


def parts_tangent_product(prepared, positions_flat, vector_full) -> np.ndarray:
    """(3N,) the tangent of the prepared parts (``PreparedSubstep``; all but drag, which the drag's
    pullback holds) at (3N,) positions (µm) times a full (3N,) vector, Pa·µm × its unit."""
    terms = [t for t, name in zip(prepared.terms, prepared.names) if name != "drag"]
    diagonal, block_dofs, blocks = gathered_tangents(terms, np.asarray(positions_flat, float))
    vector_full = np.asarray(vector_full, float)
    out = np.zeros_like(vector_full)
    if diagonal is not None:
        out += diagonal * vector_full
    for dofs, b in zip(block_dofs, blocks):
        np.add.at(out, dofs, np.einsum("pij,pj->pi", b, vector_full[dofs]))
    return out
