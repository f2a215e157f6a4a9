"""Grid growth maps in TissueFolding's format: read, write, interpolate (spec section 2.4).

Format (../shared/data/tissuefolding/README.md, "growth_maps/"), whitespace separated:

1. ``gridX gridY``: grid points along x (DV) and y (AP);
2. ``gridX*gridY`` triplets ``rx ry rz`` (fraction per hour, 1/h, along the local x, y, z of the
   growth orientation), the y index running from ``gridY-1`` down to 0 in the outer loop and the
   x index 0..gridX-1 in the inner loop (the first row of values is the largest y);
3. ``gridX*gridY`` orientation angles θg about z (degrees), same ordering.

Grid point (i, j) sits at relative position (i/(gridX-1), j/(gridY-1)) of the tissue's xy
bounding box. The reader is hand-written rather than ``numpy.loadtxt`` because a malformed map
must be reported as ``FILE:LINE: what`` (the line of the first bad or missing number).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from morphofold.io.atomic import atomic_write_text

__all__ = [
    "GrowthMap",
    "GrowthMapError",
    "read_growth_map",
    "write_growth_map",
    "interpolate_growth_map",
    "quarter_turn_corners",
    "ANISOTROPY_THRESHOLD",
    "ISOTROPIC_CORNER_RULES",
    "interpolate_scalar_grid",
    "read_scalar_map",
    "write_scalar_map",
]

#: Corners whose planar aspect ratio max(rx, ry)/min(rx, ry) is below this carry no orientation
#: (README, "growth_maps/"): their weight is dropped from the angle average.
ANISOTROPY_THRESHOLD = 1.1

#: How near-isotropic corners (aspect < ANISOTROPY_THRESHOLD) enter a cell's orientation:
#: "dropped" (README: their weight is dropped from the angle mean, they are not turned);
#: "zero_angle_in_sum" (TissueFolding, found from its outputs of cases C and F, docs/verification.md):
#: they have angle 0, all angles are taken in [0, 180] (180 kept), corners after the reference corner are
#: quarter-turned as oriented ones are (rates swapped), corners before it are left alone, and the
#: turned angle (0, 90 or 180) of an isotropic corner is in the weighted sum while its weight is
#: not in the normalising sum. Only with the quarter-turn rule.
ISOTROPIC_CORNER_RULES = ("dropped", "zero_angle_in_sum")


class GrowthMapError(ValueError):
    """A malformed growth map; the message is ``FILE:LINE: what``."""

    def __init__(self, path: str, line: int | None, message: str):
        self.path, self.line = path, line
        super().__init__(f"{path}:{line}: {message}" if line else f"{path}: {message}")


@dataclass(frozen=True, eq=False)
class GrowthMap:
    """Rates and angles on a grid over the tissue's xy bounding box, indexed [i (x), j (y)]."""

    rates_per_h: np.ndarray  # (gx, gy, 3) rx, ry, rz in 1/h
    angles_deg: np.ndarray  # (gx, gy) θg about z in degrees

    def __post_init__(self) -> None:
        r, a = np.asarray(self.rates_per_h, float), np.asarray(self.angles_deg, float)
        if r.ndim != 3 or r.shape[2] != 3 or a.shape != r.shape[:2]:
            raise ValueError(f"rates (gx, gy, 3) and angles (gx, gy) expected, got {r.shape} and {a.shape}")
        if r.shape[0] < 2 or r.shape[1] < 2:
            raise ValueError(f"a growth map needs at least 2 x 2 grid points, got {r.shape[0]} x {r.shape[1]}")
        object.__setattr__(self, "rates_per_h", r)
        object.__setattr__(self, "angles_deg", a)

    @property
    def shape(self) -> tuple[int, int]:
        return self.rates_per_h.shape[0], self.rates_per_h.shape[1]

    @classmethod
    def constant(cls, rates_per_h, angle_deg: float = 0.0, shape: tuple[int, int] = (2, 2)) -> "GrowthMap":
        gx, gy = shape
        return cls(np.broadcast_to(np.asarray(rates_per_h, float), (gx, gy, 3)).copy(), np.full((gx, gy), float(angle_deg)))


def _tokens(path: str | os.PathLike[str]) -> tuple[str, list[tuple[str, int]]]:
    """(file name for messages, [(token, line number)]); GrowthMapError if it cannot be read."""
    name = str(path)
    out = []
    try:
        with open(path, encoding="utf-8", errors="replace") as f:
            for number, line in enumerate(f, start=1):
                out.extend((tok, number) for tok in line.split())
    except OSError as exc:
        raise GrowthMapError(name, None, f"cannot read: {exc.strerror or exc}") from None
    return name, out


def _finite_numbers(name: str, tokens: list[tuple[str, int]]) -> np.ndarray:
    """The tokens as floats; GrowthMapError ``FILE:LINE`` at the first that is not a finite number."""
    out = np.empty(len(tokens))
    for k, (tok, line) in enumerate(tokens):
        try:
            out[k] = float(tok)
        except ValueError:
            raise GrowthMapError(name, line, f"not a number: '{tok}'") from None
        if not np.isfinite(out[k]):
            raise GrowthMapError(name, line, f"not a finite number: '{tok}'")
    return out


def read_growth_map(path: str | os.PathLike[str]) -> GrowthMap:
    """Read a TissueFolding growth map; raises GrowthMapError ``FILE:LINE: what``."""
    name, tokens = _tokens(path)
    if not tokens:
        raise GrowthMapError(name, None, "empty file (expected 'gridX gridY' on line 1)")
    header = [t for t in tokens if t[1] == tokens[0][1]]
    if len(header) != 2:
        raise GrowthMapError(name, tokens[0][1], f"expected 'gridX gridY' (two integers), got {len(header)} value(s)")
    try:
        gx, gy = (int(t[0]) for t in header)
    except ValueError:
        raise GrowthMapError(name, header[0][1], f"grid size must be two integers, got '{header[0][0]} {header[1][0]}'") from None
    if gx < 2 or gy < 2:
        raise GrowthMapError(name, header[0][1], f"grid size must be at least 2 x 2, got {gx} x {gy}")
    body = tokens[2:]
    n = gx * gy
    need = 4 * n
    values = np.empty(len(body))
    values[: min(need, len(body))] = _finite_numbers(name, body[:need])
    if len(body) < need:
        part = "rates" if len(body) < 3 * n else "angles"
        last = body[-1][1] if body else header[0][1]
        raise GrowthMapError(
            name, last,
            f"file ends early: a {gx} x {gy} map needs {3 * n} rate values then {n} angles, "
            f"got {len(body)} values in all (missing {part})",
        )
    if len(body) > need:
        tok, line = body[need]
        raise GrowthMapError(name, line, f"unexpected extra value '{tok}' after the {n} angles of a {gx} x {gy} map")
    # File order: j from gy-1 down to 0 (outer), i from 0 to gx-1 (inner).
    rates = values[: 3 * n].reshape(gy, gx, 3)[::-1].transpose(1, 0, 2)
    angles = values[3 * n : need].reshape(gy, gx)[::-1].T
    return GrowthMap(rates.copy(), angles.copy())


def write_growth_map(growth_map: GrowthMap, path: str | os.PathLike[str]) -> Path:
    """Write in TissueFolding's layout (one line per grid row), atomically; values round-trip exactly."""
    gx, gy = growth_map.shape
    lines = [f"{gx} {gy}"]
    for j in range(gy - 1, -1, -1):
        lines.append(" ".join(repr(float(v)) for v in growth_map.rates_per_h[:, j, :].ravel()))
    for j in range(gy - 1, -1, -1):
        lines.append(" ".join(repr(float(v)) for v in growth_map.angles_deg[:, j]))
    return atomic_write_text(path, "\n".join(lines) + "\n")


def _corners(shape: tuple[int, int], rel: np.ndarray):
    """Lower-left grid indices (E, 2) and fractions (E, 2) of relative positions (clamped to [0, 1])."""
    size = np.array(shape, float) - 1.0
    u = np.clip(np.asarray(rel, float), 0.0, 1.0) * size  # (E, 2) in grid units
    i0 = np.minimum(np.floor(u).astype(np.int64), np.array(shape) - 2)  # (E, 2)
    return i0, u - i0


def _oriented(corner_rates: np.ndarray) -> np.ndarray:
    """(E, 4) corners whose planar aspect ratio max/min(|rx|, |ry|) is >= ANISOTROPY_THRESHOLD."""
    big = np.maximum(np.abs(corner_rates[..., 0]), np.abs(corner_rates[..., 1]))
    small = np.minimum(np.abs(corner_rates[..., 0]), np.abs(corner_rates[..., 1]))
    return (big >= ANISOTROPY_THRESHOLD * small) & (big > 0.0)


def _axis_in_closed_half_turn(angles_deg: np.ndarray) -> np.ndarray:
    """Angles (degrees) as axes in [0, 180]: shifted by a multiple of 180° into [0, 180),
    except that 180° itself is kept (TissueFolding's range of corner angles)."""
    angles_deg = np.asarray(angles_deg, float)
    return np.where(angles_deg == 180.0, 180.0, angles_deg % 180.0)


def quarter_turn_corners(
    corner_rates: np.ndarray, corner_angles: np.ndarray, *, isotropic_corners: str = "dropped"
) -> tuple[np.ndarray, np.ndarray]:
    """TissueFolding's rule for the four corners of a grid cell: each corner's angle is turned by
    multiples of 90° until it lies within ±45° of the reference corner's, its x and y rates
    swapped once per odd number of quarter turns (growth along θ+90° with rates (r_y, r_x) is the
    same growth). corner_rates (E, 4, 3), corner_angles (E, 4) degrees, corners in the order
    (i, j), (i+1, j), (i, j+1), (i+1, j+1) -> the same, turned.

    The reference is the first corner in that order whose aspect ratio is at least
    ANISOTROPY_THRESHOLD (the first one if none is). ``isotropic_corners`` (ISOTROPIC_CORNER_RULES)
    says what happens to the others: "dropped", they are left as they are; "zero_angle_in_sum"
    (TissueFolding), their angle becomes 0, every angle is taken in [0, 180] (180 itself kept),
    and every corner after the reference, isotropic or not, is turned, the ones before it are
    not. With either rule TissueFolding's growth tensors of cells with four oriented corners are
    reproduced; only "zero_angle_in_sum" reproduces those of cells with a near-isotropic corner
    (cases C and F, every element to its float storage, docs/verification.md)."""
    if isotropic_corners not in ISOTROPIC_CORNER_RULES:
        raise ValueError(f"isotropic_corners must be one of {ISOTROPIC_CORNER_RULES}, got {isotropic_corners!r}")
    oriented = _oriented(corner_rates)  # (E, 4)
    first = np.argmax(oriented, axis=1)  # (E,), 0 if none
    if isotropic_corners == "zero_angle_in_sum":
        # TissueFolding keeps no orientation for a near-isotropic corner (angle 0) and holds
        # angles as axes in [0, 180]: a map angle of -29° is 151°, 183.4° is 3.4°, but 180° stays
        # 180°. That decides how a 0° corner is turned (to 180°, not 0°) and so the angle sum of
        # interpolate_growth_map (cases C and F, docs/verification.md).
        corner_angles = np.where(oriented, _axis_in_closed_half_turn(corner_angles), 0.0)  # (E, 4)
        turnable = np.arange(4)[None, :] >= first[:, None]  # (E, 4): the reference and after
    else:
        turnable = oriented  # near-isotropic corners carry no orientation to turn
    ref = np.take_along_axis(corner_angles, first[:, None], axis=1)  # (E, 1)
    turns = np.where(turnable, np.round((corner_angles - ref) / 90.0), 0.0)  # (E, 4)
    angles = corner_angles - 90.0 * turns
    odd = (turns.astype(np.int64) % 2) == 1  # (E, 4)
    rates = corner_rates.copy()
    rates[..., 0] = np.where(odd, corner_rates[..., 1], corner_rates[..., 0])
    rates[..., 1] = np.where(odd, corner_rates[..., 0], corner_rates[..., 1])
    return rates, angles


def interpolate_growth_map(
    growth_map: GrowthMap, rel_xy: np.ndarray, *, method: str = "linear", corner_quarter_turns: bool = False,
    isotropic_corners: str = "dropped",
) -> tuple[np.ndarray, np.ndarray]:
    """Rates (E, 3) in 1/h and angles (E,) in degrees at relative positions ``rel_xy`` (E, 2).

    ``method`` "linear": bilinear in the four surrounding grid points; the angle is the
    bilinear-weighted mean over the corners whose aspect ratio is >= ANISOTROPY_THRESHOLD only
    (0 where none is), each corner's angle first shifted by a multiple of 180° to within 90° of
    the angle of the heaviest such corner (angles are axes). Where the corners' angles lie within
    90° of each other (the usual case) this is the plain weighted mean. ``method`` "step":
    everything from the nearest of the four corners.
    ``corner_quarter_turns``: first apply :func:`quarter_turn_corners` (TissueFolding's rule,
    ``[tissuefolding_compat] grid_corner_quarter_turns``), linear only.
    ``isotropic_corners`` "zero_angle_in_sum" (with the quarter turns; ``[tissuefolding_compat]
    grid_isotropic_corners``): TissueFolding's angle, the sum over all four corners of weight
    times turned angle (a near-isotropic corner's 0, 90 or 180) over the sum of the weights of
    the oriented corners only (0 where none is oriented).
    """
    if isotropic_corners not in ISOTROPIC_CORNER_RULES:
        raise ValueError(f"isotropic_corners must be one of {ISOTROPIC_CORNER_RULES}, got {isotropic_corners!r}")
    if isotropic_corners != "dropped" and not corner_quarter_turns:
        raise ValueError(f"isotropic_corners={isotropic_corners!r} is part of the quarter-turn rule (corner_quarter_turns=True)")
    i0, f = _corners(growth_map.shape, rel_xy)
    R, A = growth_map.rates_per_h, growth_map.angles_deg
    if method == "step":
        i = i0 + (f >= 0.5)
        return R[i[:, 0], i[:, 1]].copy(), A[i[:, 0], i[:, 1]].copy()
    if method != "linear":
        raise ValueError(f"unknown interpolation {method!r} (expected 'linear' or 'step')")
    fx, fy = f[:, 0], f[:, 1]
    weights = np.stack([(1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy], axis=1)  # (E, 4)
    offsets = ((0, 0), (1, 0), (0, 1), (1, 1))
    corner_rates = np.stack([R[i0[:, 0] + di, i0[:, 1] + dj] for di, dj in offsets], axis=1)  # (E, 4, 3)
    corner_angles = np.stack([A[i0[:, 0] + di, i0[:, 1] + dj] for di, dj in offsets], axis=1)  # (E, 4)
    oriented = _oriented(corner_rates)  # (E, 4) no planar growth anisotropy: no orientation
    if corner_quarter_turns:
        corner_rates, corner_angles = quarter_turn_corners(corner_rates, corner_angles,
                                                           isotropic_corners=isotropic_corners)
    rates = np.einsum("ek,ekc->ec", weights, corner_rates)
    w = np.where(oriented, weights, 0.0)  # (E, 4)
    den = np.sum(w, axis=1)
    if isotropic_corners == "zero_angle_in_sum":
        # TissueFolding: isotropic corners' turned angles stay in the sum, their weights are not
        # in the normaliser (reproduces its Fg of case C to 1e-9, docs/verification.md)
        num = np.sum(weights * corner_angles, axis=1)
    else:
        # θg is an axis (θ and θ + 180° are the same growth; the shipped maps hold e.g. 270 and -90):
        # bring every corner within 90° of the heaviest oriented corner before the weighted mean, so
        # that axes across the ±90° seam average to their common axis, not to the perpendicular one.
        ref = np.take_along_axis(corner_angles, np.argmax(w, axis=1)[:, None], axis=1)  # (E, 1)
        aligned = ref + (corner_angles - ref + 90.0) % 180.0 - 90.0  # (E, 4), in [ref - 90, ref + 90)
        num = np.sum(w * aligned, axis=1)
    angles = np.divide(num, den, out=np.zeros_like(num), where=den > 0.0)
    return rates, angles


def interpolate_scalar_grid(values: np.ndarray, rel_xy: np.ndarray) -> np.ndarray:
    """Bilinear value (E,) of a scalar grid ``values`` (gx, gy) at relative positions (E, 2)."""
    values = np.asarray(values, float)
    i0, f = _corners(values.shape, rel_xy)
    fx, fy = f[:, 0], f[:, 1]
    i, j = i0[:, 0], i0[:, 1]
    return ((1 - fx) * (1 - fy) * values[i, j] + fx * (1 - fy) * values[i + 1, j]
            + (1 - fx) * fy * values[i, j + 1] + fx * fy * values[i + 1, j + 1])


def read_scalar_map(path: str | os.PathLike[str]) -> np.ndarray:
    """A scalar field on a grid (gx, gy): line 1 ``gridX gridY``, then gridX*gridY values in the
    growth-map ordering (largest y row first). Used for the cell volume maps of Fig. S5F."""
    name, tokens = _tokens(path)
    if len(tokens) < 2 or tokens[0][1] != tokens[1][1] or (len(tokens) > 2 and tokens[2][1] == tokens[0][1]):
        raise GrowthMapError(name, tokens[0][1] if tokens else None, "expected 'gridX gridY' (two integers) on the first line")
    try:
        gx, gy = int(tokens[0][0]), int(tokens[1][0])
    except ValueError:
        raise GrowthMapError(name, tokens[0][1], f"grid size must be two integers, got '{tokens[0][0]} {tokens[1][0]}'") from None
    if gx < 2 or gy < 2:
        raise GrowthMapError(name, tokens[0][1], f"grid size must be at least 2 x 2, got {gx} x {gy}")
    body = tokens[2:]
    if len(body) != gx * gy:
        where = body[gx * gy][1] if len(body) > gx * gy else (body[-1][1] if body else tokens[0][1])
        raise GrowthMapError(name, where, f"a {gx} x {gy} map needs {gx * gy} values, got {len(body)}")
    return _finite_numbers(name, body).reshape(gy, gx)[::-1].T.copy()


def write_scalar_map(values: np.ndarray, path: str | os.PathLike[str]) -> Path:
    """Write a scalar grid (gx, gy) in the layout :func:`read_scalar_map` reads, atomically."""
    values = np.asarray(values, float)
    gx, gy = values.shape
    lines = [f"{gx} {gy}"] + [" ".join(repr(float(v)) for v in values[:, j]) for j in range(gy - 1, -1, -1)]
    return atomic_write_text(path, "\n".join(lines) + "\n")
