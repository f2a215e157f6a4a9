"""Gradients of a run with respect to named scene parameters (the discrete adjoint, engine-neutral
driver): ``gradient_of_run``, the parameter keys (``parameter_value``, ``with_parameters``) and
the objective protocol (``Objective``, ``TargetPositions``). docs/fitting.md describes them."""

from morphofold.sensitivity.adjoint import GradientResult, gradient_of_run
from morphofold.sensitivity.objective import Objective, ObjectiveSpecError, TargetPositions, objective_from_spec
from morphofold.sensitivity.parameters import NotDifferentiableError, ParameterError, parameter_value, with_parameters

__all__ = [
    "GradientResult", "gradient_of_run", "Objective", "ObjectiveSpecError", "TargetPositions", "objective_from_spec",
    "NotDifferentiableError", "ParameterError", "parameter_value", "with_parameters",
]
