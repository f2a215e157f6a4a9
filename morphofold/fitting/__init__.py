"""Fitting growth and material parameters to observations: objectives of the final positions with
exact gradients (``objectives``, the smooth fold positions of ``fold_measure`` on the midline of
``midline``), the ``--objective`` spec (``specs``), the L-BFGS-B driver with its resumable
evaluations (``driver``), its outputs (``outputs``) and one ``morphofold fit`` (``session``).
The runs and their adjoints are ``morphofold.sensitivity``'s; docs/fitting.md."""

from morphofold.fitting.objectives import AlignedPositions, FoldPositions, GridSmoothness, MidlineProfile, ObjectiveSum
from morphofold.fitting.specs import objective_from_mesh, objective_from_spec

__all__ = ["AlignedPositions", "MidlineProfile", "FoldPositions", "GridSmoothness", "ObjectiveSum",
           "objective_from_spec", "objective_from_mesh"]
