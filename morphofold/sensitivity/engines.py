"""The one place of ``morphofold.sensitivity`` that imports an engine: each engine's part of the
adjoint (the factorized tangent at a converged sub-step and the pullback of its residual)."""

from __future__ import annotations

from morphofold.sensitivity.parameters import NotDifferentiableError

__all__ = ["sensitivity_backend"]


def sensitivity_backend(engine):
    """The adjoint backend of a built engine (``morphofold.bespoke.sensitivity.BespokeSensitivity``,
    ``morphofold.fenicsx.sensitivity.FenicsxSensitivity``); a NotDifferentiableError for an
    engine without one."""
    kind = type(engine).__name__
    if kind == "BespokeEngine":
        from morphofold.bespoke.sensitivity import BespokeSensitivity  # JAX is loaded already by the engine

        return BespokeSensitivity(engine)
    if kind == "FenicsxEngine":
        from morphofold.fenicsx.sensitivity import FenicsxSensitivity  # UFL and PETSc are loaded by the engine

        return FenicsxSensitivity(engine)
    raise NotDifferentiableError(f"gradients are implemented on the bespoke and FEniCSx engines, not on {kind} "
                     "(set [solver] engine = \"bespoke\" or \"fenicsx\")")
