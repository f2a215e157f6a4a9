"""Fold-position score (specification section 3.2).

The detected folds that reach the midline, with relative DV positions r_sim in [0, 1] (see
``morphofold.analysis.folds``: 0 at the low-x tip of the apical midline profile, 1 at the high-x
tip, at the analysed time), are matched one to one with the experimental relative positions
r_exp so that the summed deviation is smallest (``scipy.optimize.linear_sum_assignment``).

* Deviation of a matched fold, in percent: ``100 * |r_sim - r_exp|``, the distance as a
  percentage of the tissue's DV length at the midline (at most 100 %, since both lie in [0, 1]).
* An experimental fold without a simulated partner (fewer simulated folds) counts 100 %.
* The score is the sum over the experimental folds: 0 % for a perfect match, at most
  100 % per experimental fold (300 % for the paper's three folds).
* Simulated folds left over are *extra* folds: reported, not penalised (section 3.2).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

__all__ = ["MISSING_FOLD_PERCENT", "FoldScore", "fold_position_score", "parse_positions"]

MISSING_FOLD_PERCENT = 100.0


@dataclass(frozen=True)
class FoldScore:
    """Result of :func:`fold_position_score`.

    Attributes
    ----------
    score_percent:
        Sum of the deviations of every experimental fold (%).
    matched:
        For each experimental fold, the index of its simulated partner or -1 (missing).
    deviations_percent:
        For each experimental fold, its deviation (%; 100 for a missing one).
    extra:
        Indices of the simulated folds not matched to any experimental one.
    """

    score_percent: float
    matched: tuple[int, ...]
    deviations_percent: tuple[float, ...]
    extra: tuple[int, ...]

    @property
    def missing_count(self) -> int:
        return sum(1 for m in self.matched if m < 0)


def _check_relative(values: Sequence[float], what: str) -> np.ndarray:
    arr = np.asarray(list(values), dtype=np.float64).reshape(-1)
    bad = ~np.isfinite(arr) | (arr < 0.0) | (arr > 1.0)
    if np.any(bad):
        raise ValueError(f"{what}: relative DV positions must lie in [0, 1], got {arr[bad][0]!r}")
    return arr


def fold_position_score(simulated: Sequence[float], experimental: Sequence[float]) -> FoldScore:
    """Score relative fold positions ``simulated`` against ``experimental`` (module docstring)."""
    sim = _check_relative(simulated, "simulated fold positions")
    exp = _check_relative(experimental, "experimental fold positions")
    if exp.size == 0:
        raise ValueError("experimental fold positions: give at least one relative DV position")
    matched = np.full(exp.size, -1, np.int64)
    dev = np.full(exp.size, MISSING_FOLD_PERCENT)
    if sim.size:
        cost = 100.0 * np.abs(exp[:, None] - sim[None, :])  # (M, S) %
        rows, cols = linear_sum_assignment(cost)
        matched[rows] = cols
        dev[rows] = cost[rows, cols]
    extra = tuple(int(k) for k in np.setdiff1d(np.arange(sim.size), matched[matched >= 0]))
    return FoldScore(float(dev.sum()), tuple(int(m) for m in matched), tuple(float(d) for d in dev), extra)


def parse_positions(text: str) -> tuple[float, ...]:
    """``"0.3,0.5,0.7"`` -> (0.3, 0.5, 0.7); ValueError naming the bad item otherwise."""
    items = [s.strip() for s in str(text).split(",")]
    if not items or any(s == "" for s in items):
        raise ValueError(f"{text!r}: give comma-separated numbers, e.g. 0.3,0.5,0.7")
    out = []
    for s in items:
        try:
            out.append(float(s))
        except ValueError:
            raise ValueError(f"{text!r}: {s!r} is not a number") from None
    return tuple(out)
