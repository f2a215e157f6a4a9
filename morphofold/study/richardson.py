"""Richardson extrapolation and convergence orders of a quantity q(h) over a ladder's runs."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["PLAUSIBLE_ORDER_FACTOR", "solved_order", "richardson_limit", "fitted_order"]


#: A Richardson order solved from three runs is trusted within this factor of the knob's expected
#: order; outside it the runs are not yet in the asymptotic range (or the quantity jumps between
#: meshes, as a fold depth does when the fold's elements change), and the expected order is used.
PLAUSIBLE_ORDER_FACTOR = 2.0


def solved_order(h: np.ndarray, q: np.ndarray) -> float:
    """The order p of q(h) = q_inf + C h^p through the three finest runs (h decreasing):
    (q1 - q2)/(q2 - q3) = (h1^p - h2^p)/(h2^p - h3^p), searched in [0.05, 8]; NaN with fewer than
    three runs, when they are not monotone, or when no p in the range fits."""
    h, q = np.asarray(h, float), np.asarray(q, float)
    if h.size < 3:
        return math.nan
    (h1, h2, h3), (q1, q2, q3) = h[-3:], q[-3:]
    ratio = (q1 - q2) / (q2 - q3) if q2 != q3 else math.inf
    if not (ratio > 0 and math.isfinite(ratio)):
        return math.nan

    def f(pp):
        return (h1**pp - h2**pp) / (h2**pp - h3**pp) - ratio

    from scipy.optimize import brentq

    lo, hi = 0.05, 8.0
    if f(lo) * f(hi) >= 0:
        return math.nan
    return float(brentq(f, lo, hi, xtol=1e-12))


def richardson_limit(h: np.ndarray, q: np.ndarray, expected_order: float) -> tuple[float, float]:
    """(limit, order) of q(h) = q_inf + C h^p from the runs (h decreasing), extrapolated from the
    two finest with the order :func:`solved_order` gives when it lies within
    :data:`PLAUSIBLE_ORDER_FACTOR` of ``expected_order``, else with ``expected_order`` (two runs;
    runs not monotone; an order such as 5.8 for linear prisms, whose error is O(h^2), would
    shrink the error bar to nothing); one run: itself, NaN."""
    h, q = np.asarray(h, float), np.asarray(q, float)
    if h.size == 1:
        return float(q[-1]), math.nan
    p = solved_order(h, q)
    if not (expected_order / PLAUSIBLE_ORDER_FACTOR <= p <= expected_order * PLAUSIBLE_ORDER_FACTOR):
        p = expected_order
    h2, h3 = h[-2], h[-1]
    q2, q3 = q[-2], q[-1]
    limit = q3 - (q2 - q3) * h3**p / (h2**p - h3**p)
    return float(limit), float(p)


def fitted_order(h, err) -> float:
    """Least-squares slope of log|err| against log h (NaN with fewer than two usable points)."""
    h, err = np.asarray(h, float), np.abs(np.asarray(err, float))
    ok = np.isfinite(err) & (err > 0)
    if ok.sum() < 2:
        return math.nan
    return float(np.polyfit(np.log(h[ok]), np.log(err[ok]), 1)[0])
