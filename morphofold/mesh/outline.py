"""Planar tissue outlines: TissueFolding outline files and generated shapes.

An :class:`Outline` is a closed simple polygon in the xy plane (x along DV, y along AP), stored
counter-clockwise without repeating its first point. File outlines are in the file's units
(image pixels) until :func:`scale_outline` maps them to µm; generated ones are in µm.

Reading a traced outline (:func:`read_outline`)
------------------------------------------------
The shipped contours were traced from images pixel by pixel, and they carry three tracing
artefacts that are repaired, in this order, before the outline is checked:

1. repeated consecutive points (and a last point equal to the first) are dropped;
2. spikes, where the trace turns straight back on itself (a 180 degree turn at a point), lose
   their tip point (``72hrDiscOutline`` lines 968-972 step down, back up past the start and
   down again along x = 878);
3. an overshoot, where the trace passes its starting point again near the end of the file, is
   cut at the first revisit of the start (``48hrDiscOutline`` lines 1036-1040 retrace lines
   1-2). Only a tail of at most :data:`OVERSHOOT_FRACTION` of the points is cut this way; an
   earlier revisit is a self-touching outline and is reported as such.

Then the outline must be *closed*: the gap from the last point back to the first may be at most
:data:`CLOSURE_GAP_FACTOR` times the typical point spacing (the median distance between
consecutive points). Traced contours stop a few pixels short of their start (6.3 px at a 2 px
spacing in ``48hrDiscOutline``, 12.2 px in ``72hrDiscOutline``), whereas an outline with a piece
missing has a gap of many spacings. Finally it must not be self-intersecting (no two edges
cross, touch or overlap, other than consecutive edges at their shared point).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from morphofold.mesh.errors import MeshInputError

__all__ = [
    "CLOSURE_GAP_FACTOR",
    "OVERSHOOT_FRACTION",
    "Outline",
    "read_outline",
    "ellipse_outline",
    "circle_outline",
    "rectangle_outline",
    "scale_outline",
    "half_outline",
    "resample_outline",
    "find_self_intersections",
]

#: Largest accepted closing gap of a file outline, in units of its median point spacing.
CLOSURE_GAP_FACTOR = 8.0
#: Largest fraction of a file outline's points that may be cut as an overshoot past its start.
OVERSHOOT_FRACTION = 0.05


@dataclass(frozen=True, eq=False)
class Outline:
    """A closed, simple, counter-clockwise polygon.

    Attributes
    ----------
    points:
        (N, 2) float64 vertices (file units, pixels, for a file outline before scaling; µm
        otherwise), counter-clockwise, the first point not repeated at the end.
    source:
        Where it came from, for error messages (file name or generator).
    corners:
        (K,) int64 sorted vertex indices that resampling must keep (rectangle corners, the ends
        of a symmetry cut). Smooth or traced outlines have none.
    symmetry_edges:
        (N,) bool; edge i runs from ``points[i]`` to ``points[(i + 1) % N]``. True where the
        edge lies on the y = 0 symmetry line of a half domain.
    line_numbers:
        (N,) int64 file line of each vertex (-1 for vertices made by clipping), or None for a
        generated outline.
    """

    points: np.ndarray
    source: str
    corners: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    symmetry_edges: np.ndarray = None  # type: ignore[assignment]
    line_numbers: np.ndarray | None = None

    def __post_init__(self) -> None:
        pts = np.ascontiguousarray(self.points, dtype=np.float64)
        object.__setattr__(self, "points", pts)
        object.__setattr__(self, "corners", np.unique(np.asarray(self.corners, dtype=np.int64)))
        if pts.ndim != 2 or pts.shape[1] != 2 or pts.shape[0] < 3:
            raise MeshInputError(f"{self.source}: outline points must be (N >= 3, 2), got {pts.shape}")
        if not np.all(np.isfinite(pts)):
            raise MeshInputError(f"{self.source}: outline points contain NaN or infinity")
        if self.symmetry_edges is None:
            object.__setattr__(self, "symmetry_edges", np.zeros(pts.shape[0], dtype=bool))
        sym = np.asarray(self.symmetry_edges, dtype=bool)
        object.__setattr__(self, "symmetry_edges", sym)
        if sym.shape != (pts.shape[0],):
            raise MeshInputError(f"{self.source}: symmetry_edges must have shape ({pts.shape[0]},)")
        if self.corners.size and (self.corners[0] < 0 or self.corners[-1] >= pts.shape[0]):
            raise MeshInputError(f"{self.source}: corner index out of range 0..{pts.shape[0] - 1}")

    @property
    def num_points(self) -> int:
        return int(self.points.shape[0])

    @property
    def is_half_domain(self) -> bool:
        """True for an outline cut at y = 0 (it has symmetry-line edges)."""
        return bool(self.symmetry_edges.any())

    def area(self) -> float:
        """Enclosed area (shoelace formula), in squared units of ``points``; > 0 (CCW)."""
        return _signed_area(self.points)

    def perimeter(self) -> float:
        """Length of the closed boundary, in units of ``points``."""
        return float(np.linalg.norm(np.roll(self.points, -1, axis=0) - self.points, axis=1).sum())

    def bounding_box(self) -> tuple[np.ndarray, np.ndarray]:
        """(min xy, max xy) of the vertices."""
        return self.points.min(axis=0), self.points.max(axis=0)


# --- geometry helpers ------------------------------------------------------------------------
def _signed_area(p: np.ndarray) -> float:
    q = np.roll(p, -1, axis=0)
    return 0.5 * float(np.sum(p[:, 0] * q[:, 1] - q[:, 0] * p[:, 1]))


def _orient(p: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Twice the signed area of triangles (p, q, r): > 0 counter-clockwise. Arrays (..., 2)."""
    return (q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1]) - (q[..., 1] - p[..., 1]) * (
        r[..., 0] - p[..., 0]
    )


def _on_segment(p: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """r inside the bounding box of segment pq (with orient(p, q, r) == 0: on the segment)."""
    return (
        (np.minimum(p[..., 0], q[..., 0]) <= r[..., 0])
        & (r[..., 0] <= np.maximum(p[..., 0], q[..., 0]))
        & (np.minimum(p[..., 1], q[..., 1]) <= r[..., 1])
        & (r[..., 1] <= np.maximum(p[..., 1], q[..., 1]))
    )


def find_self_intersections(points: np.ndarray, *, max_pairs: int = 10) -> np.ndarray:
    """Pairs of edges of the closed polygon that cross, touch or overlap.

    Edge i joins ``points[i]`` and ``points[(i + 1) % N]``. Consecutive edges may share their
    common point but must not fold back onto each other. Hand-written because none of the
    project's dependencies tests polygon simplicity (gmsh may mesh a crossing polygon without
    complaint, as Triangle, the generator before it, silently inserted crossing points); edges
    are sorted by their smallest x so only pairs whose x ranges overlap are tested, which keeps
    the test near-linear for outlines.

    Parameters
    ----------
    points:
        (N, 2) vertices, N >= 3.
    max_pairs:
        Stop after finding this many pairs.

    Returns
    -------
    (M, 2) int64 array of edge index pairs (i < j), M <= max_pairs; empty if simple.
    """
    p = np.asarray(points, dtype=np.float64)
    n = p.shape[0]
    a, b = p, np.roll(p, -1, axis=0)  # (N, 2) edge starts and ends
    found: list[np.ndarray] = []

    # Consecutive edges i, i+1 overlap when the path turns back by 180 degrees at their joint.
    c = np.roll(p, -2, axis=0)
    back = (_orient(a, b, c) == 0) & (np.sum((b - a) * (c - b), axis=1) < 0)
    idx = np.flatnonzero(back)
    if idx.size:
        found.append(np.sort(np.stack([idx, (idx + 1) % n], axis=1), axis=1))

    xmin = np.minimum(a[:, 0], b[:, 0])
    xmax = np.maximum(a[:, 0], b[:, 0])
    ymin = np.minimum(a[:, 1], b[:, 1])
    ymax = np.maximum(a[:, 1], b[:, 1])
    order = np.argsort(xmin, kind="stable")
    xs = xmin[order]
    hi = np.searchsorted(xs, xmax[order], side="right")  # candidates: sorted ranks r+1 .. hi-1
    counts = np.maximum(hi - np.arange(1, n + 1), 0)
    chunk = 2_000_000
    start = 0
    while start < n and sum(len(f) for f in found) < max_pairs:
        # Take enough consecutive ranks to have about `chunk` candidate pairs.
        csum = np.cumsum(counts[start:])
        stop = start + max(1, int(np.searchsorted(csum, chunk, side="right")))
        cnt = counts[start:stop]
        total = int(cnt.sum())
        if total:
            r = np.repeat(np.arange(start, stop), cnt)  # (P,) rank of the first edge
            offset = np.arange(total) - np.repeat(np.cumsum(cnt) - cnt, cnt)
            i, j = order[r], order[r + 1 + offset]  # (P,) edge indices
            keep = (ymin[i] <= ymax[j]) & (ymin[j] <= ymax[i])
            keep &= ((i + 1) % n != j) & ((j + 1) % n != i)  # consecutive pairs done above
            i, j = i[keep], j[keep]
            a1, b1, a2, b2 = a[i], b[i], a[j], b[j]
            o1, o2 = _orient(a1, b1, a2), _orient(a1, b1, b2)
            o3, o4 = _orient(a2, b2, a1), _orient(a2, b2, b1)
            hit = ((o1 * o2 < 0) & (o3 * o4 < 0)) | (
                ((o1 == 0) & _on_segment(a1, b1, a2))
                | ((o2 == 0) & _on_segment(a1, b1, b2))
                | ((o3 == 0) & _on_segment(a2, b2, a1))
                | ((o4 == 0) & _on_segment(a2, b2, b1))
            )
            if hit.any():
                found.append(np.sort(np.stack([i[hit], j[hit]], axis=1), axis=1))
        start = stop
    if not found:
        return np.zeros((0, 2), dtype=np.int64)
    pairs = np.unique(np.concatenate(found).astype(np.int64), axis=0)
    return pairs[:max_pairs]


# --- reading files ---------------------------------------------------------------------------
def read_outline(path: str | os.PathLike) -> Outline:
    """Read a TissueFolding outline file (line 1: number of points; then ``index x y``).

    The traced contour is repaired and checked as described in the module docstring.
    Coordinates stay in the file's units (pixels); scale with :func:`scale_outline`.

    Raises
    ------
    MeshInputError
        ``file:line: what is wrong`` for a malformed line, a point count that does not match
        the header, an outline that is not closed, or one that intersects itself.
    """
    path = Path(path)
    name = str(path)
    lines = path.read_text().splitlines()
    if not lines or not lines[0].strip():
        raise MeshInputError(f"{name}:1: expected the number of points on line 1")
    head = lines[0].split()
    if len(head) != 1 or not _is_int(head[0]):
        raise MeshInputError(
            f"{name}:1: expected one integer (the number of points), got {lines[0].strip()!r}"
        )
    declared = int(head[0])
    if declared < 3:
        raise MeshInputError(
            f"{name}:1: an outline needs at least 3 points, header says {declared}"
        )

    coords: list[tuple[float, float]] = []
    line_no: list[int] = []
    last_content = 1
    for k, line in enumerate(lines[1:], start=2):
        tokens = line.split()
        if not tokens:
            continue
        if last_content != k - 1 and coords:
            raise MeshInputError(f"{name}:{k - 1}: blank line inside the point list")
        last_content = k
        if len(tokens) != 3:
            raise MeshInputError(f"{name}:{k}: expected 'index x y' (3 values), got {len(tokens)}")
        if not _is_int(tokens[0]):
            raise MeshInputError(f"{name}:{k}: point index {tokens[0]!r} is not an integer")
        if int(tokens[0]) != len(coords) + 1:
            raise MeshInputError(
                f"{name}:{k}: point index {int(tokens[0])}, expected {len(coords) + 1} (points are numbered 1..N in order)"
            )
        try:
            x, y = float(tokens[1]), float(tokens[2])
        except ValueError:
            raise MeshInputError(
                f"{name}:{k}: coordinates {tokens[1]!r} {tokens[2]!r} are not numbers"
            ) from None
        if not (np.isfinite(x) and np.isfinite(y)):
            raise MeshInputError(f"{name}:{k}: coordinates must be finite, got {x} {y}")
        coords.append((x, y))
        line_no.append(k)
    if len(coords) != declared:
        raise MeshInputError(
            f"{name}:1: header says {declared} points but the file has {len(coords)}"
        )

    pts, lns = _repair_trace(np.array(coords), np.array(line_no, dtype=np.int64))
    _check_closed_and_simple(pts, lns, name)
    if _signed_area(pts) < 0:
        pts, lns = pts[::-1].copy(), lns[::-1].copy()
    return Outline(points=pts, source=name, line_numbers=lns)


def _is_int(token: str) -> bool:
    try:
        int(token)
    except ValueError:
        return False
    return True


def _drop_repeats(p: np.ndarray, ln: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    keep = np.ones(p.shape[0], dtype=bool)
    keep[1:] = np.any(p[1:] != p[:-1], axis=1)
    p, ln = p[keep], ln[keep]
    while p.shape[0] > 1 and np.all(p[-1] == p[0]):  # explicit closure
        p, ln = p[:-1], ln[:-1]
    return p, ln


def _repair_trace(p: np.ndarray, ln: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Remove the tracing artefacts listed in the module docstring."""
    p, ln = _drop_repeats(p, ln)
    # Spikes: the path turns straight back (180 degrees) at p[i]; dropping the tip p[i] leaves
    # the path along the same line. Few per file, so one at a time.
    for _ in range(p.shape[0]):
        if p.shape[0] < 4:
            break
        prev, nxt = np.roll(p, 1, axis=0), np.roll(p, -1, axis=0)
        tip = np.flatnonzero((_orient(prev, p, nxt) == 0) & (np.sum((p - prev) * (nxt - p), axis=1) < 0))
        if tip.size == 0:
            break
        p, ln = np.delete(p, tip[0], axis=0), np.delete(ln, tip[0])
        p, ln = _drop_repeats(p, ln)
    # Overshoot past the start near the end of the trace.
    n = p.shape[0]
    revisit = np.flatnonzero(np.all(p[1:] == p[0], axis=1)) + 1
    if revisit.size and n - revisit[0] <= max(3, OVERSHOOT_FRACTION * n):
        p, ln = p[: revisit[0]], ln[: revisit[0]]
    return p, ln


def _check_closed_and_simple(p: np.ndarray, ln: np.ndarray, name: str) -> None:
    if p.shape[0] < 3:
        raise MeshInputError(f"{name}: fewer than 3 distinct points")
    spacing = np.linalg.norm(np.diff(p, axis=0), axis=1)
    typical = float(np.median(spacing))
    gap = float(np.linalg.norm(p[-1] - p[0]))
    if gap > CLOSURE_GAP_FACTOR * typical:
        raise MeshInputError(
            f"{name}:{ln[-1]}: outline is not closed: the gap from the last point (line {ln[-1]}) "
            f"back to the first (line {ln[0]}) is {gap:.4g}, more than {CLOSURE_GAP_FACTOR:g} times "
            f"the typical point spacing {typical:.4g}"
        )
    pairs = find_self_intersections(p, max_pairs=1)
    if pairs.size:
        i, j = (int(v) for v in pairs[0])
        n = p.shape[0]
        raise MeshInputError(
            f"{name}:{ln[j]}: outline is self-intersecting: the edge from line {ln[j]} to line "
            f"{ln[(j + 1) % n]} meets the edge from line {ln[i]} to line {ln[(i + 1) % n]}"
        )
    if abs(_signed_area(p)) == 0.0:
        raise MeshInputError(f"{name}: outline encloses no area")


# --- generated shapes ------------------------------------------------------------------------
def ellipse_outline(
    semi_axis_x_um: float = 1.0, semi_axis_y_um: float = 1.0, *, num_points: int = 4096
) -> Outline:
    """Ellipse centred at the origin, as a fine polygon (resampling picks the mesh spacing).

    ``num_points`` is rounded up to a multiple of 4 so that the four axis ends are vertices;
    with the default 4096 the polygon's area is within 4e-7 (relative) of pi a b.
    """
    _positive(semi_axis_x_um, "semi_axis_x_um")
    _positive(semi_axis_y_um, "semi_axis_y_um")
    n = max(8, -(-int(num_points) // 4) * 4)
    theta = 2.0 * np.pi * np.arange(n) / n  # (N,)
    pts = np.stack([semi_axis_x_um * np.cos(theta), semi_axis_y_um * np.sin(theta)], axis=1)
    q = n // 4  # exact axis ends, so the bounding box is exact
    pts[0], pts[q], pts[2 * q], pts[3 * q] = (
        (semi_axis_x_um, 0.0),
        (0.0, semi_axis_y_um),
        (-semi_axis_x_um, 0.0),
        (0.0, -semi_axis_y_um),
    )
    return Outline(points=pts, source=f"ellipse({semi_axis_x_um:g} x {semi_axis_y_um:g} µm semi-axes)")


def circle_outline(radius_um: float = 1.0, *, num_points: int = 4096) -> Outline:
    """Circle of the given radius (µm) centred at the origin."""
    out = ellipse_outline(radius_um, radius_um, num_points=num_points)
    return Outline(points=out.points, source=f"circle(radius {radius_um:g} µm)")


def rectangle_outline(length_x_um: float = 1.0, width_y_um: float = 1.0) -> Outline:
    """Axis-aligned rectangle centred at the origin; its four corners are kept by resampling."""
    _positive(length_x_um, "length_x_um")
    _positive(width_y_um, "width_y_um")
    hx, hy = 0.5 * length_x_um, 0.5 * width_y_um
    pts = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
    source = f"rectangle({length_x_um:g} x {width_y_um:g} µm)"
    return Outline(points=pts, source=source, corners=np.arange(4))


def _positive(value: float, key: str) -> None:
    if not (np.isfinite(value) and value > 0):
        raise MeshInputError(f"{key} must be a positive finite number, got {value!r}")


# --- transformations -------------------------------------------------------------------------
def scale_outline(outline: Outline, *, length_x_um: float, width_y_um: float) -> Outline:
    """Scale x and y independently so the bounding box is exactly
    [-length_x_um/2, length_x_um/2] x [-width_y_um/2, width_y_um/2] (DV length, AP width, µm).

    The extreme vertices are set to the box edges exactly, so round-off cannot shrink the box.
    Scale the full outline first, then cut it with :func:`half_outline`.
    """
    _positive(length_x_um, "length_x_um")
    _positive(width_y_um, "width_y_um")
    if outline.is_half_domain:
        raise MeshInputError(
            f"{outline.source}: scale the full outline before cutting it to a half domain"
        )
    p = outline.points
    lo, hi = p.min(axis=0), p.max(axis=0)
    extent = hi - lo
    if np.any(extent <= 0):
        raise MeshInputError(f"{outline.source}: outline has zero extent in x or y")
    target = np.array([length_x_um, width_y_um], dtype=np.float64)
    q = (p - 0.5 * (lo + hi)) * (target / extent)  # (N, 2)
    for axis in (0, 1):
        q[p[:, axis] == lo[axis], axis] = -0.5 * target[axis]
        q[p[:, axis] == hi[axis], axis] = 0.5 * target[axis]
    return Outline(
        points=q,
        source=f"{outline.source} scaled to {length_x_um:g} x {width_y_um:g} µm",
        corners=outline.corners,
        line_numbers=outline.line_numbers,
    )


def half_outline(outline: Outline) -> Outline:
    """The part y >= 0 of the outline (half domain); the cut along y = 0 becomes the symmetry line.

    The outline must cross the line y = 0 so that the part y >= 0 is one piece whose boundary
    meets y = 0 along a single stretch (e.g. a disc centred on the DV axis); otherwise
    MeshInputError. The ends of the cut become corners (kept by resampling).
    """
    p = outline.points
    n = p.shape[0]
    y = p[:, 1]
    if not np.any(y < 0):
        raise MeshInputError(
            f"{outline.source}: no part of the outline lies below y = 0; nothing to cut"
        )
    if not np.any(y > 0):
        raise MeshInputError(f"{outline.source}: no part of the outline lies above y = 0")
    q = np.roll(p, -1, axis=0)  # (N, 2) edge ends
    yq = q[:, 1]
    inside = y >= 0
    cross = ((y > 0) & (yq < 0)) | ((y < 0) & (yq > 0))
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(cross, y / (y - yq), 0.0)
    xcut = p[:, 0] + t * (q[:, 0] - p[:, 0])
    # Sutherland-Hodgman against one half plane: edge i emits its start if inside, then its
    # crossing point; row-major masking keeps that order.
    slots = np.stack([p, np.stack([xcut, np.zeros(n)], axis=1)], axis=1)  # (N, 2, 2)
    mask = np.stack([inside, cross], axis=1)  # (N, 2)
    out = slots[mask]  # (M, 2)
    old_index = np.stack([np.arange(n), np.full(n, -1)], axis=1)[mask]  # (M,)
    lines = None
    if outline.line_numbers is not None:
        lines = np.where(old_index >= 0, outline.line_numbers[np.maximum(old_index, 0)], -1)

    on_line = out[:, 1] == 0.0
    sym = on_line & np.roll(on_line, -1)  # (M,) edge m on y = 0
    # Count separate runs of symmetry edges (cyclically).
    runs = int(np.sum(sym & ~np.roll(sym, 1))) if not sym.all() else 1
    if runs != 1:
        raise MeshInputError(
            f"{outline.source}: the part y >= 0 meets the line y = 0 in {runs} separate stretches; "
            "a half domain needs a shape that crosses y = 0 exactly twice"
        )
    run_vertices = np.flatnonzero(sym | np.roll(sym, 1))
    old_corners = np.flatnonzero(np.isin(old_index, outline.corners) & (old_index >= 0))
    result = Outline(
        points=out,
        source=f"{outline.source}, half y >= 0",
        corners=np.concatenate([run_vertices, old_corners]),
        symmetry_edges=sym,
        line_numbers=lines,
    )
    if find_self_intersections(result.points, max_pairs=1).size:
        raise MeshInputError(f"{result.source}: the cut outline is not a simple polygon")
    return result


def resample_outline(outline: Outline, spacing_um: float) -> Outline:
    """Resample the boundary to points about ``spacing_um`` apart along its length.

    The boundary is split at the kept vertices (the outline's corners and the first vertex of
    least and greatest x and y, so the bounding box survives) and every piece is divided into
    ``max(1, round(length / spacing))`` equal arc-length parts. The result must still be a
    simple polygon (MeshInputError if the spacing is too coarse for the shape).
    """
    _positive(spacing_um, "target_side_um")
    p = outline.points
    n = p.shape[0]
    extremes = [np.argmin(p[:, 0]), np.argmax(p[:, 0]), np.argmin(p[:, 1]), np.argmax(p[:, 1])]
    keep = np.unique(np.concatenate([outline.corners, np.asarray(extremes, dtype=np.int64)]))
    closed = np.vstack([p, p[:1]])  # (N+1, 2)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(closed, axis=0), axis=1))])  # (N+1,)
    perimeter = s[-1]
    sk = s[keep]  # (K,) arc length at kept vertices
    lengths = np.diff(np.concatenate([sk, [sk[0] + perimeter]]))  # (K,)
    parts = np.maximum(1, np.rint(lengths / spacing_um)).astype(np.int64)  # (K,)
    piece = np.repeat(np.arange(keep.size), parts)  # (M,)
    local = np.arange(piece.size) - np.repeat(np.cumsum(parts) - parts, parts)  # (M,)
    t = sk[piece] + lengths[piece] * local / parts[piece]
    t = np.where(t >= perimeter, t - perimeter, t)
    out = np.stack([np.interp(t, s, closed[:, 0]), np.interp(t, s, closed[:, 1])], axis=1)
    at_kept = local == 0
    out[at_kept] = p[keep]  # exact kept vertices, whatever interp's round-off
    # A piece lies on the symmetry line only if it is one whole symmetry edge.
    next_keep = np.roll(keep, -1)
    sym_piece = outline.symmetry_edges[keep] & (next_keep == (keep + 1) % n)  # (K,)
    sym = sym_piece[piece]
    out[sym, 1] = 0.0
    out[np.roll(sym, 1), 1] = 0.0  # the end point of the last edge of a run
    if out.shape[0] < 3:
        raise MeshInputError(
            f"{outline.source}: target side {spacing_um:g} µm is too coarse (fewer than 3 boundary points)"
        )
    result = Outline(
        points=out,
        source=outline.source,
        corners=np.flatnonzero(at_kept),
        symmetry_edges=sym,
    )
    if find_self_intersections(out, max_pairs=1).size:
        raise MeshInputError(
            f"{outline.source}: resampling at {spacing_um:g} µm makes the boundary cross itself; use a smaller target side"
        )
    return result
