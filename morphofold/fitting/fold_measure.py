"""A smooth fold-position measure on the apical midline, with its exact gradient.

The analysis places a fold at the current x of its deepest apical midline point and reports its
relative DV position r = (x_fold - x_min) / (x_max - x_min) (spec section 3.2,
``morphofold.analysis.folds``). Which points belong to a fold comes from the facing-faces
detector of section 3.1: a discrete choice, and the deepest point an argmin, so neither has a
gradient. The measure here replaces both by smooth stand-ins:

1. **Windows.** The K observed positions r_1 < ... < r_K split the midline into K windows at
   the midpoints (r_k + r_{k+1}) / 2 of neighbouring observations, in the *reference* relative
   coordinate rho = (X - X_min) / (X_max - X_min) of each midline point (a material label, the
   same at every evaluation, so the assignment of points to windows never jumps). Window k
   holds the fold matched to observation k (the role of the assignment of section 3.2).
2. **Soft deepest point.** In window k, a soft-argmin of the apical height z with temperature
   tau (µm) gives the fold's x:

       p_i = exp(-(z_i - min z) / tau) / sum_j exp(-(z_j - min z) / tau),   s_k = sum_i p_i x_i.

   As tau -> 0 it is the x of the window's deepest point, the detector's fold x, wherever
   the window's deepest point is the bottom of the detected fold and no other point lies
   within a few tau of its height (away from ties). Larger tau averages over the trough's
   bottom (smoother in the parameters; the default 0.5 µm is a fraction of an element side).
3. **Relative position** r_k = (s_k - x_min) / (x_max - x_min) with x_min, x_max the smallest
   and largest current x of the midline points, as in the analysis (piecewise smooth: the
   gradient goes to the extreme points, the tissue's tips, which do not change on a run).

Gradient (exact, per window, w.r.t. the midline points): ds_k/dx_i = p_i and
ds_k/dz_i = -p_i (x_i - s_k) / tau; then dr_k/ds_k = 1/L, dr_k/dx_min = (s_k - x_max)/L^2,
dr_k/dx_max = -(s_k - x_min)/L^2 with L = x_max - x_min.

Lengths in µm; relative positions dimensionless in [0, 1].
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from morphofold.fitting.midline import MidlineMap

__all__ = ["DEFAULT_TEMPERATURE_UM", "SoftFoldPositions"]

DEFAULT_TEMPERATURE_UM = 0.5


@dataclass(frozen=True)
class SoftFoldPositions:
    """The smooth relative DV positions of K folds, one per window (module docstring).

    Build with :meth:`for_observations`; :meth:`evaluate` gives r (K,) and dr/dpoints
    (K, P, 3) for the (P, 3) midline points.
    """

    window: np.ndarray  # (P,) int: the window of each midline point, 0 .. K-1
    num_folds: int
    temperature_um: float

    @classmethod
    def for_observations(cls, midline: MidlineMap, observed: Sequence[float], *,
                         temperature_um: float = DEFAULT_TEMPERATURE_UM) -> "SoftFoldPositions":
        """Windows split at the midpoints of the sorted observed positions (each in [0, 1])."""
        r = np.sort(np.asarray(observed, dtype=np.float64))
        if r.size == 0:
            raise ValueError("no observed fold position")
        if not (temperature_um > 0 and np.isfinite(temperature_um)):
            raise ValueError(f"the temperature must be a positive length in µm, got {temperature_um!r}")
        ref = midline.reference_x_um
        span = ref.max() - ref.min()
        rho = (ref - ref.min()) / (span if span > 0 else 1.0)  # (P,) reference relative position
        cuts = 0.5 * (r[1:] + r[:-1])  # (K-1,)
        window = np.searchsorted(cuts, rho, side="right")
        empty = [k for k in range(r.size) if not np.any(window == k)]
        if empty:
            raise ValueError(f"no midline point in the window of the fold observed at r = {r[empty[0]]:g}")
        return cls(window.astype(np.int64), int(r.size), float(temperature_um))

    def evaluate(self, points_um: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(r, dr): relative positions (K,) and their gradient (K, P, 3) w.r.t. the points."""
        pts = np.asarray(points_um, dtype=np.float64)
        x, z = pts[:, 0], pts[:, 2]  # (P,)
        i_lo, i_hi = int(np.argmin(x)), int(np.argmax(x))
        x_lo, x_hi = x[i_lo], x[i_hi]
        length = x_hi - x_lo
        r = np.zeros(self.num_folds)
        jac = np.zeros((self.num_folds, x.size, 3))
        for k in range(self.num_folds):
            idx = np.flatnonzero(self.window == k)
            zk = z[idx]
            w = np.exp(-(zk - zk.min()) / self.temperature_um)
            p = w / w.sum()  # (n,) soft-argmin weights
            s = float(p @ x[idx])
            r[k] = (s - x_lo) / length
            jac[k, idx, 0] += p / length
            jac[k, idx, 2] += -p * (x[idx] - s) / self.temperature_um / length
            jac[k, i_lo, 0] += (s - x_hi) / length**2
            jac[k, i_hi, 0] += -(s - x_lo) / length**2
        return r, jac
