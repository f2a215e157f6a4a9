"""Planar compartments (e.g. notum / hinge / pouch) from the relative DV position of elements.

A rule is a list of ``(name, x_rel_upper_bound)`` pairs in increasing order of bound. An element
whose centre has relative x position ``x_rel = (x - x_min) / (x_max - x_min)`` in the tissue's
xy bounding box belongs to the first compartment whose bound exceeds ``x_rel``; the last bound
must be at least 1 (or ``math.inf``) so every element gets one. Example::

    [("notum", 0.3), ("hinge", 0.5), ("pouch", 1.0)]   # notum < 0.3 <= hinge < 0.5 <= pouch

The default rule is the single compartment ``"tissue"``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from morphofold.mesh.errors import MeshInputError

__all__ = ["CompartmentRule", "DEFAULT_COMPARTMENTS", "compartment_rule", "assign_compartments"]


@dataclass(frozen=True)
class CompartmentRule:
    """Validated compartment rule: names and increasing upper bounds of relative x."""

    names: tuple[str, ...]
    upper_bounds: tuple[float, ...]

    def __post_init__(self) -> None:
        key = "compartments"
        if len(self.names) == 0:
            raise MeshInputError(f"{key}: the rule needs at least one compartment")
        if len(self.names) != len(self.upper_bounds):
            raise MeshInputError(
                f"{key}: {len(self.names)} names but {len(self.upper_bounds)} bounds"
            )
        for i, name in enumerate(self.names):
            if not isinstance(name, str) or not name.strip():
                raise MeshInputError(
                    f"{key}[{i}]: compartment name must be a non-empty string, got {name!r}"
                )
        dup = {n for n in self.names if self.names.count(n) > 1}
        if dup:
            raise MeshInputError(
                f"{key}: compartment names must be unique, repeated: {', '.join(sorted(dup))}"
            )
        previous = 0.0
        for i, (name, bound) in enumerate(zip(self.names, self.upper_bounds)):
            if not isinstance(bound, (int, float)) or isinstance(bound, bool) or math.isnan(bound):
                raise MeshInputError(
                    f"{key}[{i}] ({name!r}): upper bound must be a number, got {bound!r}"
                )
            if bound <= previous:
                raise MeshInputError(
                    f"{key}[{i}] ({name!r}): upper bound {bound:g} must be greater than the previous "
                    f"one ({previous:g}); bounds are relative x positions in (0, 1], increasing"
                )
            if i < len(self.names) - 1 and bound >= 1.0:
                raise MeshInputError(
                    f"{key}[{i}] ({name!r}): upper bound {bound:g} >= 1 leaves the later compartments empty"
                )
            previous = bound
        if self.upper_bounds[-1] < 1.0:
            raise MeshInputError(
                f"{key}[{len(self.names) - 1}] ({self.names[-1]!r}): the last upper bound must be >= 1 "
                f"(or inf) so that every element is assigned, got {self.upper_bounds[-1]:g}"
            )

    def assign(self, x_rel: np.ndarray) -> np.ndarray:
        """Compartment index of every relative x position: (E,) -> (E,) int64."""
        bounds = np.asarray(self.upper_bounds, dtype=np.float64)
        idx = np.searchsorted(bounds, np.asarray(x_rel, dtype=np.float64), side="right")
        return np.minimum(idx, len(bounds) - 1).astype(np.int64)


DEFAULT_COMPARTMENTS = CompartmentRule(names=("tissue",), upper_bounds=(1.0,))


def compartment_rule(
    spec: CompartmentRule | Sequence[tuple[str, float]] | None,
) -> CompartmentRule:
    """Build a validated rule from ``None`` (one compartment "tissue"), a rule, or a list of
    ``(name, x_rel_upper_bound)`` pairs. Raises MeshInputError naming the faulty entry."""
    if spec is None:
        return DEFAULT_COMPARTMENTS
    if isinstance(spec, CompartmentRule):
        return spec
    if isinstance(spec, (str, bytes)) or not isinstance(spec, Sequence):
        raise MeshInputError(
            f"compartments: expected a list of (name, x_rel_upper_bound) pairs, got {spec!r}"
        )
    names, bounds = [], []
    for i, entry in enumerate(spec):
        if isinstance(entry, (str, bytes)) or not isinstance(entry, Sequence) or len(entry) != 2:
            raise MeshInputError(
                f"compartments[{i}]: expected a (name, x_rel_upper_bound) pair, got {entry!r}"
            )
        names.append(entry[0])
        bound = entry[1]
        numeric = isinstance(bound, (int, float, np.floating, np.integer)) and not isinstance(bound, bool)
        bounds.append(float(bound) if numeric else bound)  # non-numbers are reported by the rule
    return CompartmentRule(names=tuple(names), upper_bounds=tuple(bounds))


def assign_compartments(
    element_centres_xy_um: np.ndarray,
    rule: CompartmentRule,
    bbox_x_um: tuple[float, float],
) -> np.ndarray:
    """(E,) compartment index of each element from its centre x and the tissue's x range (µm)."""
    x0, x1 = bbox_x_um
    if not x1 > x0:
        raise MeshInputError(f"compartments: tissue x range [{x0:g}, {x1:g}] µm is empty")
    x_rel = (np.asarray(element_centres_xy_um)[:, 0] - x0) / (x1 - x0)  # (E,)
    return rule.assign(x_rel)
