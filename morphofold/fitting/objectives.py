"""Objectives of the final node positions, each with its exact gradient (NumPy).

Every objective has ``value_and_gradient(positions_um) -> (J, dJ/dx)`` on the final positions
((N, 3) µm, input node order; the gradient (N, 3)), the structural interface of
``morphofold.sensitivity.objective.Objective``; terms of the parameters themselves come from
``parameter_term(values) -> (J, {key: dJ/dvalue})``. Lengths in µm, so J of the position and
profile objectives is in µm² (times the weight) and that of the fold positions dimensionless.

- :class:`AlignedPositions`: mean squared distance of the nodes to a target's after the best
  rigid motion (Kabsch). The gradient is by the envelope theorem: the alignment minimises J
  over the rotation R and translation t, so at the optimum dJ/dR and dJ/dt vanish on the
  rotation manifold and dJ/dx_i = (2 w / n) R^T (R x_i + t - y_i), the partial derivative at
  fixed (R, t). It holds where the optimum is unique (the cross-covariance's two smallest
  singular values distinct); tests check it against central differences.
- :class:`MidlineProfile`: mean squared height difference between the apical midline points
  and a target profile z_target(x) (the monotone cubic, PCHIP, through the target's points: C1
  and without the overshoot of a cubic spline at steep walls; x clamped to the target's range,
  so the value is continuous where a point leaves it). A height function
  of x: for dents and open folds, not for overhanging walls (use the positions then).
- :class:`FoldPositions`: sum of squared differences between the smooth fold positions of
  :mod:`morphofold.fitting.fold_measure` and the observed relative DV positions.
- :class:`GridSmoothness`: a parameter term, sum of squared differences of neighbouring values
  of control grids (k x m parameters, row-major), to keep a fitted map smooth.
- :class:`ObjectiveSum`: the sum of several, each with its weight already applied.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import PchipInterpolator

from morphofold.fitting.fold_measure import DEFAULT_TEMPERATURE_UM, SoftFoldPositions
from morphofold.fitting.midline import MidlineMap

__all__ = ["AlignedPositions", "MidlineProfile", "FoldPositions", "GridSmoothness", "ObjectiveSum", "kabsch",
           "objective_from_spec"]


def kabsch(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R, t): the proper rotation and translation minimising sum |R x_i + t - y_i|^2."""
    xm, ym = x.mean(axis=0), y.mean(axis=0)
    h = (x - xm).T @ (y - ym)  # (3, 3) cross-covariance
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(vt.T @ u.T)) or 1.0  # a reflection is not a rigid motion
    rot = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    return rot, ym - rot @ xm


@dataclass(frozen=True)
class AlignedPositions:
    """w / n * sum_i |R x_i + t - y_i|^2 over the chosen nodes, (R, t) the Kabsch alignment."""

    target_um: np.ndarray  # (N, 3)
    weight: float = 1.0
    nodes: np.ndarray | None = None  # (n,) node indices; None: all

    def value_and_gradient(self, positions_um: np.ndarray) -> tuple[float, np.ndarray]:
        x_all = np.asarray(positions_um, dtype=np.float64)
        if x_all.shape != self.target_um.shape:
            raise ValueError(f"positions of shape {x_all.shape}, the target has {self.target_um.shape}")
        sel = slice(None) if self.nodes is None else self.nodes
        x, y = x_all[sel], self.target_um[sel]
        rot, t = kabsch(x, y)
        e = x @ rot.T + t - y  # (n, 3) residuals after alignment
        n = x.shape[0]
        grad = np.zeros_like(x_all)
        grad[sel] = (2.0 * self.weight / n) * e @ rot  # envelope theorem: (R, t) held at the optimum
        return float(self.weight * np.sum(e * e) / n), grad


@dataclass(frozen=True)
class MidlineProfile:
    """w / P * sum_k (z_k - z_target(clamp(x_k)))^2 over the P apical midline points."""

    midline: MidlineMap
    target_x_um: np.ndarray  # (M,) (sorted and merged on construction)
    target_z_um: np.ndarray  # (M,)
    weight: float = 1.0

    def __post_init__(self) -> None:
        # points of the same x (a whole mesh's cut through a node row meets each node on
        # several edges) are one point, at their mean height
        x = np.asarray(self.target_x_um, dtype=np.float64)
        z = np.asarray(self.target_z_um, dtype=np.float64)
        order = np.argsort(x, kind="stable")
        x, z = x[order], z[order]
        new = np.concatenate([[True], np.diff(x) > 1e-9 * max(1.0, float(np.ptp(x)))])
        group = np.cumsum(new) - 1
        x = x[new]
        z = np.bincount(group, weights=z) / np.bincount(group)
        if x.size < 2:
            raise ValueError("a target profile needs at least 2 points of different x")
        object.__setattr__(self, "target_x_um", x)
        object.__setattr__(self, "target_z_um", z)
        object.__setattr__(self, "_spline", PchipInterpolator(x, z))

    def value_and_gradient(self, positions_um: np.ndarray) -> tuple[float, np.ndarray]:
        pts = self.midline.points(positions_um)  # (P, 3)
        lo, hi = self.target_x_um[0], self.target_x_um[-1]
        xc = np.clip(pts[:, 0], lo, hi)
        inside = (pts[:, 0] > lo) & (pts[:, 0] < hi)
        spline = self._spline  # type: ignore[attr-defined]
        e = pts[:, 2] - spline(xc)  # (P,) height differences (µm)
        p = pts.shape[0]
        g = np.zeros_like(pts)
        g[:, 2] = 2.0 * self.weight * e / p
        g[:, 0] = np.where(inside, -2.0 * self.weight * e * spline(xc, 1) / p, 0.0)
        return float(self.weight * np.sum(e * e) / p), self.midline.scatter(g)


@dataclass(frozen=True)
class FoldPositions:
    """w * sum_k (r_k - r_obs_k)^2, r_k the smooth fold positions (``fold_measure``)."""

    midline: MidlineMap
    observed: tuple[float, ...]
    weight: float = 1.0
    temperature_um: float = DEFAULT_TEMPERATURE_UM

    def __post_init__(self) -> None:
        bad = [r for r in self.observed if not (0.0 <= r <= 1.0)]
        if bad:
            raise ValueError(f"an observed relative position must lie in [0, 1], got {bad[0]:g}")
        measure = SoftFoldPositions.for_observations(self.midline, self.observed, temperature_um=self.temperature_um)
        object.__setattr__(self, "_measure", measure)

    @property
    def measure(self) -> SoftFoldPositions:
        return self._measure  # type: ignore[attr-defined]

    def positions(self, positions_um: np.ndarray) -> np.ndarray:
        """The smooth relative positions (K,) of the folds, in the order of the sorted observations."""
        return self.measure.evaluate(self.midline.points(positions_um))[0]

    def value_and_gradient(self, positions_um: np.ndarray) -> tuple[float, np.ndarray]:
        r, jac = self.measure.evaluate(self.midline.points(positions_um))  # (K,), (K, P, 3)
        d = r - np.sort(np.asarray(self.observed, dtype=np.float64))
        g = np.einsum("k,kpd->pd", 2.0 * self.weight * d, jac)
        return float(self.weight * np.sum(d * d)), self.midline.scatter(g)


@dataclass(frozen=True)
class GridSmoothness:
    """w * sum over neighbouring values (along both grid axes) of (v_a - v_b)^2.

    ``grids``: each a (keys, (k, m)) with the k*m parameter keys in row-major order. Acts on the
    parameters only (its position gradient is zero).
    """

    grids: tuple[tuple[tuple[str, ...], tuple[int, int]], ...]
    weight: float
    num_nodes: int

    def __post_init__(self) -> None:
        for keys, (k, m) in self.grids:
            if k < 1 or m < 1 or len(keys) != k * m:
                raise ValueError(f"a {k} x {m} control grid needs {k * m} parameter keys, got {len(keys)}")

    def value_and_gradient(self, positions_um: np.ndarray) -> tuple[float, np.ndarray]:
        return 0.0, np.zeros((self.num_nodes, 3))

    def parameter_term(self, values: Mapping[str, float]) -> tuple[float, dict[str, float]]:
        total = 0.0
        grad: dict[str, float] = {}
        for keys, (k, m) in self.grids:
            missing = [key for key in keys if key not in values]
            if missing:
                raise ValueError(f"control grid parameter '{missing[0]}' is not among the fitted parameters")
            v = np.array([values[key] for key in keys], dtype=np.float64).reshape(k, m)
            g = np.zeros_like(v)
            dx, dy = np.diff(v, axis=0), np.diff(v, axis=1)  # (k-1, m), (k, m-1)
            total += float(np.sum(dx * dx) + np.sum(dy * dy))
            g[1:, :] += 2 * dx
            g[:-1, :] -= 2 * dx
            g[:, 1:] += 2 * dy
            g[:, :-1] -= 2 * dy
            for key, gv in zip(keys, g.ravel()):
                grad[key] = grad.get(key, 0.0) + self.weight * float(gv)
        return self.weight * total, grad


@dataclass(frozen=True)
class ObjectiveSum:
    """The sum of objectives (their weights applied by each) and of their parameter terms."""

    parts: tuple

    def value_and_gradient(self, positions_um: np.ndarray) -> tuple[float, np.ndarray]:
        total, grad = 0.0, None
        for part in self.parts:
            j, g = part.value_and_gradient(positions_um)
            total += j
            grad = g if grad is None else grad + g
        return total, grad

    def parameter_term(self, values: Mapping[str, float]) -> tuple[float, dict[str, float]]:
        total = 0.0
        grad: dict[str, float] = {}
        for part in self.parts:
            if hasattr(part, "parameter_term"):
                j, g = part.parameter_term(values)
                total += j
                for key, v in g.items():
                    grad[key] = grad.get(key, 0.0) + v
        return total, grad


def sum_of(parts: Sequence) -> object:
    """One objective: the part itself when there is one, else their :class:`ObjectiveSum`."""
    return parts[0] if len(parts) == 1 else ObjectiveSum(tuple(parts))


def objective_from_spec(spec: str, scene, *, data_dir=None, base_dir=None):
    """The objective of an ``--objective`` spec (``morphofold.fitting.specs``, where it lives;
    named here too, beside the objectives it builds)."""
    from morphofold.fitting.specs import objective_from_spec as from_spec

    return from_spec(spec, scene, data_dir=data_dir, base_dir=base_dir)
