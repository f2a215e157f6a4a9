"""The growth sources' dependence on the positions x_{n-1} a sub-step's growth is read at, pulled back.

A source's planar rates r (E, 3) 1/s and orientations θ_g (E,) rad may depend on the positions
the sub-step starts from (spec section 2.4 and 2.8, "Update bounding box and relative element
positions"):

- a ring source (``morphofold.growth.ring``) through each element centre's in-plane distance
  d = |c_e − centre| to its centre: r = clip((r_out − d)/(r_out − r_in), 0, 1) · rates / 3600 s/h,
  so ∂r/∂c_e = −rates/3600/(r_out − r_in) · (c_e − centre)/d inside the ring (r_in < d < r_out)
  and 0 on the plateau and outside;
- a grid map read at the current relative positions ρ_e = (c_e − lo)/(hi − lo) in the tissue's xy
  bounding box (``TissueGrowth.element_centres_relative``; lo, hi the extreme node coordinates,
  lo_y = −hi_y for a mirrored half box) through the map's bilinear interpolation and the
  bilinear scale, volume and control grids (``morphofold.growth.gridmap``);
- a pinned grid map through the same relative positions, taken at the pin's time (the caller
  carries their cotangent back to that sub-step: ``relative_positions_pullback``).

Each is exact almost everywhere: the map's cell, which corners are oriented, the heaviest corner
the angles are aligned to and the extreme nodes of the bounding box are held as they are at
x_{n-1} (piecewise constant in x); the rates then are polynomials in the fractions of the cell,
differentiated by JAX (``_grid_jax``, a re-expression of ``interpolate_growth_map`` checked
equal to it in tests/verification/test_gradients_combined.py), the ring and the box by hand.
A clone (``ScaledGrowth``) multiplies its inner source's rates by a factor of the durations
only, so its inner source is pulled back with the scaled cotangent. A uniform source does not
depend on x.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from morphofold.growth.base import GrowthContext
from morphofold.growth.gridmap import _corners, _oriented, quarter_turn_corners

__all__ = ["SourcePositionCotangents", "source_position_pullback", "relative_positions_pullback",
           "grid_rates_and_angles_jax", "POSITION_DEPENDENT", "POSITION_FREE"]

try:  # jax >= 0.6 spells the scoped switch jax.enable_x64
    _enable_x64 = jax.enable_x64
except AttributeError:  # jax 0.4.x
    from jax.experimental import enable_x64 as _enable_x64

SECONDS_PER_HOUR = 3600.0
#: source classes whose rates depend on x_{n-1} (pulled back here)
POSITION_DEPENDENT = ("RingGrowth", "GridGrowth")
#: source classes whose rates do not (a clone wraps one of either kind)
POSITION_FREE = ("UniformGrowth",)


@dataclass
class SourcePositionCotangents:
    """Cotangents of one sub-step's growth with respect to what the sources read of x_{n-1}."""

    centres_um: np.ndarray  # (E, 3) of the element centres c_e (µm)
    relative: np.ndarray  # (E, 2) of the current relative positions ρ_e
    pinned: np.ndarray  # (E, 2) of the pinned relative positions (taken at the pin's time)


def source_position_pullback(source, context: GrowthContext, rates_bar: np.ndarray, angles_bar: np.ndarray,
                             out: SourcePositionCotangents, *, pinned: bool = True) -> None:
    """Add to ``out`` the pullback of Σ r̄·r + θ̄·θ_g of ``source`` at the sub-step of ``context``
    (``rates_bar`` (E, 3) per 1/s, ``angles_bar`` (E,) per rad); ``pinned`` False: not that of
    pinned maps (their pins do not depend on the parameters)."""
    kind = type(source).__name__
    if hasattr(source, "inner"):  # a clone: rates times a factor of the durations only
        source_position_pullback(source.inner, context, rates_bar * _clone_factor(source, context)[:, None],
                                 angles_bar, out, pinned=pinned)
    elif kind == "RingGrowth":
        out.centres_um[:, :2] += _ring_centre_bar(source, context, rates_bar)
    elif kind == "GridGrowth":
        if source.pinned and not pinned:
            return
        rel_bar = _grid_relative_bar(source, source.positions(context), rates_bar, angles_bar)
        if source.pinned:
            out.pinned += rel_bar
        else:
            out.relative += rel_bar
    elif kind not in POSITION_FREE:
        raise TypeError(f"{source.name}: no position pullback for a {kind} source")


def _clone_factor(source, context: GrowthContext) -> np.ndarray:
    """(E,) the factor ``ScaledGrowth.growth`` multiplies its inner source's rates by."""
    planar = source.inner.growth(context)
    d = np.asarray(planar.duration_s, float)
    overlap = context.active_s(source.start_s, source.end_s)
    if overlap <= 0.0 or not np.any(source.element_mask):
        return np.ones_like(d)
    both = np.where(source.element_mask, np.minimum(d, overlap), 0.0)
    return np.divide(d + (source.multiplier - 1.0) * both, d, out=np.ones_like(d), where=d > 0.0)


def _ring_centre_bar(source, context: GrowthContext, rates_bar: np.ndarray) -> np.ndarray:
    """(E, 2) cotangent of the element centres' x, y through the ring profile (module docstring)."""
    offset = context.element_centres_um[:, :2] - np.asarray(source.centre_um, float)  # (E, 2)
    d = np.linalg.norm(offset, axis=1)
    inside = (d > source.inner_radius_um) & (d < source.outer_radius_um)
    width = source.outer_radius_um - source.inner_radius_um
    # d factor / d d = −1/width in the ring; the rates are factor · rates_per_h / 3600
    factor_bar = rates_bar @ (np.asarray(source.rates_per_h, float) / SECONDS_PER_HOUR)  # (E,)
    d_bar = np.where(inside, -factor_bar / width, 0.0)
    return d_bar[:, None] * np.divide(offset, d[:, None], out=np.zeros_like(offset), where=d[:, None] > 0.0)


def _map_corner_data(source, i0: np.ndarray, f: np.ndarray):
    """What ``interpolate_growth_map`` holds fixed in a cell: the corners' (turned) rates (E, 4, 3),
    their angles as averaged (E, 4) degrees and their weights' mask in the angle's denominator (E, 4)."""
    R, A = source.growth_map.rates_per_h, source.growth_map.angles_deg
    offsets = ((0, 0), (1, 0), (0, 1), (1, 1))
    corner_rates = np.stack([R[i0[:, 0] + di, i0[:, 1] + dj] for di, dj in offsets], axis=1)
    corner_angles = np.stack([A[i0[:, 0] + di, i0[:, 1] + dj] for di, dj in offsets], axis=1)
    oriented = _oriented(corner_rates)
    if source.corner_quarter_turns:
        corner_rates, corner_angles = quarter_turn_corners(corner_rates, corner_angles,
                                                           isotropic_corners=source.isotropic_corners)
    if source.isotropic_corners == "zero_angle_in_sum":
        return corner_rates, corner_angles, np.ones(oriented.shape), oriented.astype(float)
    fx, fy = f[:, 0], f[:, 1]
    weights = np.stack([(1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy], axis=1)
    w = np.where(oriented, weights, 0.0)
    ref = np.take_along_axis(corner_angles, np.argmax(w, axis=1)[:, None], axis=1)  # the heaviest oriented corner
    aligned = ref + (corner_angles - ref + 90.0) % 180.0 - 90.0
    return corner_rates, aligned, oriented.astype(float), oriented.astype(float)


def _bilinear_jax(values: np.ndarray, rel, i0: np.ndarray):
    """Bilinear value (E,) of a scalar grid at ``rel`` (E, 2): ``interpolate_scalar_grid`` in JAX,
    in the cells ``i0`` (E, 2) (those of the positions it is linearised at)."""
    f = jnp.clip(rel, 0.0, 1.0) * (np.array(values.shape, float) - 1.0) - i0
    fx, fy = f[:, 0], f[:, 1]
    i, j = i0[:, 0], i0[:, 1]
    return ((1 - fx) * (1 - fy) * values[i, j] + fx * (1 - fy) * values[i + 1, j]
            + (1 - fx) * fy * values[i, j + 1] + fx * fy * values[i + 1, j + 1])


def grid_rates_and_angles_jax(source, rel_numpy: np.ndarray):
    """(function of ρ (E, 2) -> (rates (E, 3) 1/h, angles (E,) degrees), ρ as a JAX array):
    ``GridGrowth.rates_and_angles`` with the pieces held at ``rel_numpy`` (module docstring)."""
    shape = source.growth_map.shape
    i0, f0 = _corners(shape, rel_numpy)
    size = np.array(shape, float) - 1.0
    if source.interpolation == "step":
        i = i0 + (f0 >= 0.5)
        step_rates = source.growth_map.rates_per_h[i[:, 0], i[:, 1]]
        step_angles = source.growth_map.angles_deg[i[:, 0], i[:, 1]]
    else:
        corner_rates, corner_angles, numerator_mask, denominator_mask = _map_corner_data(source, i0, f0)
    scalar_grids = [np.asarray(g, float) for g in (source.volume_field, source.control) if g is not None]
    scalar_cells = [_corners(g.shape, rel_numpy)[0] for g in scalar_grids]

    def rates_and_angles(rel):
        if source.interpolation == "step":
            rates, angles = jnp.asarray(step_rates), jnp.asarray(step_angles)
        else:
            f = jnp.clip(rel, 0.0, 1.0) * size - i0
            fx, fy = f[:, 0], f[:, 1]
            weights = jnp.stack([(1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy], axis=1)
            rates = jnp.einsum("ek,ekc->ec", weights, corner_rates)
            den = jnp.sum(weights * denominator_mask, axis=1)
            num = jnp.sum(weights * numerator_mask * corner_angles, axis=1)
            angles = jnp.where(den > 0.0, num / jnp.where(den > 0.0, den, 1.0), 0.0)
        if source.isotropic:
            planar = 0.5 * (rates[:, 0] + rates[:, 1])
            rates = jnp.stack([planar, planar, rates[:, 2]], axis=1)
            angles = jnp.zeros_like(angles)
        factor = jnp.full(rel.shape[0], float(source.scale))
        for values, cells in zip(scalar_grids, scalar_cells):  # the volume field, the control grid
            factor = factor * _bilinear_jax(values, rel, cells)
        return rates * factor[:, None], angles

    return rates_and_angles


def _grid_relative_bar(source, rel: np.ndarray, rates_bar: np.ndarray, angles_bar: np.ndarray) -> np.ndarray:
    """(E, 2) cotangent of the relative positions a grid map is read at."""
    with _enable_x64(True):
        function = grid_rates_and_angles_jax(source, np.asarray(rel, float))
        _, pullback = jax.vjp(function, jnp.asarray(rel, jnp.float64))
        # rates in 1/h -> 1/s, angles in degrees -> rad
        (rel_bar,) = pullback((jnp.asarray(rates_bar / SECONDS_PER_HOUR), jnp.asarray(np.deg2rad(angles_bar))))
        return np.asarray(rel_bar)


def relative_positions_pullback(growth, positions_um: np.ndarray, rel_bar: np.ndarray) -> np.ndarray:
    """(N, 3) x̄ of ``TissueGrowth.element_centres_relative`` at ``positions_um`` for the cotangent
    ``rel_bar`` (E, 2): ρ = (c − lo)/s, s = hi − lo, so ∂ρ/∂c = 1/s, ∂ρ/∂lo = (ρ − 1)/s,
    ∂ρ/∂hi = −ρ/s, with lo, hi the coordinates of the extreme nodes (the first of tied ones:
    ties of nodes moving alike, such as mirror images, give the same gradient either way)."""
    if growth.rules.frame_axis_nodes is not None:
        raise ValueError("the tissue frame's rotation (rotation_frame_basal_axis) is not differentiated")
    mesh = growth.mesh
    x = np.asarray(positions_um, float)
    rel = growth.element_centres_relative(x)
    lo_node, hi_node = np.argmin(x[:, :2], axis=0), np.argmax(x[:, :2], axis=0)
    lo, hi = x[lo_node, [0, 1]], x[hi_node, [0, 1]]
    if growth.rules.map_box_mirrored_y:
        lo = np.array([lo[0], -hi[1]])
    span = np.maximum(hi - lo, 1e-300)
    centre_bar = rel_bar / span  # (E, 2)
    lo_bar = np.sum(rel_bar * (rel - 1.0), axis=0) / span
    hi_bar = -np.sum(rel_bar * rel, axis=0) / span
    if growth.rules.map_box_mirrored_y:
        hi_bar[1] -= lo_bar[1]  # lo_y = −hi_y
        lo_bar[1] = 0.0
    out = np.zeros_like(x)
    out[:, :2] += centres_pullback(mesh.elements, x.shape[0], centre_bar)
    np.add.at(out, (lo_node, [0, 1]), lo_bar)
    np.add.at(out, (hi_node, [0, 1]), hi_bar)
    return out


def centres_pullback(elements: np.ndarray, num_nodes: int, centre_bar: np.ndarray) -> np.ndarray:
    """(N, k) x̄ of the element centres c_e = mean of the element's nodes for the cotangent (E, k)."""
    out = np.zeros((num_nodes, centre_bar.shape[1]))
    share = centre_bar / elements.shape[1]
    for a in range(elements.shape[1]):
        np.add.at(out, elements[:, a], share)
    return out
