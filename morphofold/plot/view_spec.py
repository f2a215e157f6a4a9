"""What a 3D picture shows and from where: the fields it colours by, the :class:`ViewSpec`
(camera box, colour map and ranges shared by every frame of a time series) and the cameras
(parallel projection, direction fixed per view, scale fitted to the spec's bounds).

Lengths in µm, stresses in Pa.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, replace

import numpy as np

from morphofold.mesh.prism_mesh import PrismMesh
from morphofold.plot.common import is_half_mesh
from morphofold.plot.mesh3d import boundary_faces

__all__ = ["DEFAULT_WINDOW", "FIELDS", "FieldInfo", "ViewSpec", "camera", "field_values"]

DEFAULT_WINDOW = (960, 600)  # pixels (width, height) of one view


@dataclass(frozen=True)
class FieldInfo:
    """How a field is coloured: its colour-bar label (with unit), colour map, and whether its
    range is symmetric about 0 (a strain)."""

    label: str
    cmap: str
    symmetric: bool = False


#: Fields the apical and basal views colour by. ``height`` is the node z (µm); the others are
#: per element, from a frame's cell data (``docs/outputs.md``) or ``Simulation.fields()``.
FIELDS: dict[str, FieldInfo] = {
    "height": FieldInfo("height z (µm)", "viridis"),
    "von_mises": FieldInfo("von Mises stress (Pa)", "magma"),
    "growth_det": FieldInfo("volume growth det Fg (-)", "cividis"),
    "strain_dv": FieldInfo("elastic strain along DV, Exx (-)", "RdBu_r", symmetric=True),
    "strain_ap": FieldInfo("elastic strain along AP, Eyy (-)", "RdBu_r", symmetric=True),
}
# Range of a per-element field: these percentiles over all frames (a few distorted elements at
# a fold or at the rim would otherwise wash the picture out, as in plot.folds.STRAIN_PERCENTILE).
_CELL_PERCENTILES = (0.5, 99.5)
_MIN_HEIGHT_SPAN_UM = 0.5  # a flat surface gets this span, not a round-off-sized one


def field_values(mesh: PrismMesh, positions_um: np.ndarray, cell_data: Mapping[str, np.ndarray] | None,
                 name: str) -> np.ndarray:
    """(N,) node heights for ``"height"``, else the (E,) per-element values of field ``name``.

    The per-element fields come from a frame's cell data (``von_mises``, ``growth_det``,
    ``elastic_strain``) or from ``Simulation.fields()``; ValueError naming the missing array.
    """
    if name not in FIELDS:
        raise ValueError(f"unknown picture field {name!r}; choose one of {', '.join(FIELDS)}")
    if name == "height":
        return np.asarray(positions_um, float)[:, 2]
    cell = cell_data or {}
    source = "elastic_strain" if name.startswith("strain_") else name
    if source not in cell:
        have = ", ".join(sorted(cell)) or "none"
        raise ValueError(f"field {name!r} needs the element data {source!r} (add it to output.fields); "
                         f"the frame has: {have}")
    values = np.asarray(cell[source], float)
    if source == "elastic_strain":
        e = values.reshape(values.shape[0], 3, 3)
        values = e[:, 0, 0] if name == "strain_dv" else e[:, 1, 1]
    return values.reshape(-1)


@dataclass(frozen=True)
class ViewSpec:
    """Camera, colour map and scalar range shared by every frame of a time series.

    Attributes
    ----------
    field:
        Key of :data:`FIELDS` that the apical and basal views colour by.
    clim:
        (low, high) colour range of the apical view; for ``height`` the range of the apical
        z over all states (µm), for a per-element field over all its values.
    basal_clim:
        The same for the basal view (for ``height``: of the basal z).
    bounds:
        (x0, x1, y0, y1, z0, z1) of every state drawn (with the mirror image of a half mesh;
        µm): the cameras frame this box, so the framing is the same in every frame.
    mirror:
        Draw the mirror image of a half mesh (y < 0).
    window_size:
        (width, height) of one view in pixels.
    """

    field: str
    clim: tuple[float, float]
    basal_clim: tuple[float, float]
    bounds: tuple[float, float, float, float, float, float]
    mirror: bool
    window_size: tuple[int, int] = DEFAULT_WINDOW

    @property
    def info(self) -> FieldInfo:
        return FIELDS[self.field]

    @classmethod
    def from_states(cls, mesh: PrismMesh, states: Iterable[tuple[np.ndarray, Mapping[str, np.ndarray] | None]], *,
                    field: str = "height", window_size: tuple[int, int] = DEFAULT_WINDOW,
                    mirror: bool | None = None, margin: float = 0.0) -> ViewSpec:
        """The spec of a series of ``(positions_um, cell_data)`` states (all frames of a run).

        ``margin``: widen the bounds by this fraction of their largest side and the scalar
        ranges by this fraction of their span (room for states not yet computed, as in the
        pictures a run writes while it runs).
        """
        if field not in FIELDS:
            raise ValueError(f"unknown picture field {field!r}; choose one of {', '.join(FIELDS)}")
        mirror = is_half_mesh(mesh) if mirror is None else bool(mirror)
        faces = boundary_faces(mesh)
        apical_nodes = np.unique(faces.apical)
        basal_nodes = np.unique(faces.basal)
        lo = np.full(3, np.inf)
        hi = np.full(3, -np.inf)
        apical, basal = [], []
        for positions, cell in states:
            positions = np.asarray(positions, float)
            lo = np.minimum(lo, positions.min(axis=0))
            hi = np.maximum(hi, positions.max(axis=0))
            values = field_values(mesh, positions, cell, field)
            if field == "height":
                apical.append(values[apical_nodes])
                basal.append(values[basal_nodes])
            else:
                apical.append(values[faces.apical_element])
                basal.append(values[faces.basal_element])
        if not apical:
            raise ValueError("ViewSpec.from_states needs at least one state")
        if mirror:
            lo[1], hi[1] = min(lo[1], -hi[1]), max(hi[1], -lo[1])
        pad = margin * float(np.max(hi - lo))
        bounds = tuple(float(v) for v in np.column_stack([lo - pad, hi + pad]).ravel())
        info = FIELDS[field]
        return cls(field, _range(np.concatenate(apical), field, info, margin),
                   _range(np.concatenate(basal), field, info, margin), bounds, mirror,
                   (int(window_size[0]), int(window_size[1])))

    def covers(self, mesh: PrismMesh, positions_um: np.ndarray, cell_data: Mapping[str, np.ndarray] | None = None
               ) -> bool:
        """Whether a state lies inside the bounds and its field inside the ranges."""
        other = ViewSpec.from_states(mesh, [(positions_um, cell_data)], field=self.field, mirror=self.mirror)
        b, o = np.asarray(self.bounds), np.asarray(other.bounds)
        inside = np.all(o[0::2] >= b[0::2] - 1e-9) and np.all(o[1::2] <= b[1::2] + 1e-9)
        return bool(inside and _within(other.clim, self.clim) and _within(other.basal_clim, self.basal_clim))

    def widened_to(self, other: ViewSpec) -> ViewSpec:
        """This spec with its box replaced by the union with ``other``'s where ``other``'s box
        sticks out of it, and likewise each colour range; the parts ``other`` fits in are kept
        (a run's frame pictures widen only what a new state needs)."""
        b, o = np.asarray(self.bounds), np.asarray(other.bounds)
        inside = np.all(o[0::2] >= b[0::2]) and np.all(o[1::2] <= b[1::2])
        joined = self.union(other)
        return replace(self, bounds=self.bounds if inside else joined.bounds,
                       clim=self.clim if _within(other.clim, self.clim) else joined.clim,
                       basal_clim=self.basal_clim if _within(other.basal_clim, self.basal_clim) else joined.basal_clim)

    def union(self, other: ViewSpec) -> ViewSpec:
        """The smallest spec that covers both (same field and window)."""
        b, o = np.asarray(self.bounds), np.asarray(other.bounds)
        bounds = np.column_stack([np.minimum(b[0::2], o[0::2]), np.maximum(b[1::2], o[1::2])]).ravel()
        return replace(self, bounds=tuple(float(v) for v in bounds), clim=_join(self.clim, other.clim),
                       basal_clim=_join(self.basal_clim, other.basal_clim))


def _range(values: np.ndarray, field: str, info: FieldInfo, margin: float) -> tuple[float, float]:
    values = values[np.isfinite(values)]
    if values.size == 0:
        return (0.0, 1.0)
    if field == "height":
        lo, hi = float(values.min()), float(values.max())
        min_span = _MIN_HEIGHT_SPAN_UM
    else:
        lo, hi = (float(v) for v in np.percentile(values, _CELL_PERCENTILES))
        min_span = 1e-6 * max(abs(lo), abs(hi), 1.0)
    if info.symmetric:
        m = max(abs(lo), abs(hi), min_span / 2)
        lo, hi = -m, m
    if hi - lo < min_span:
        c = 0.5 * (lo + hi)
        lo, hi = c - min_span / 2, c + min_span / 2
    pad = margin * (hi - lo)
    lo, hi = lo - pad, hi + pad
    # ends that are round-off away from 0 (a stress-free element, a basal surface at z = 0)
    # show as 0, not as 1e-13 on the colour bar
    lo, hi = (0.0 if abs(v) < 1e-6 * (hi - lo) else v for v in (lo, hi))
    return (lo, hi)


def _within(inner: tuple[float, float], outer: tuple[float, float]) -> bool:
    return inner[0] >= outer[0] - 1e-12 * abs(outer[0]) and inner[1] <= outer[1] + 1e-12 * abs(outer[1])


def _join(a: tuple[float, float], b: tuple[float, float]) -> tuple[float, float]:
    return (min(a[0], b[0]), max(a[1], b[1]))


# Cameras: parallel projection, direction fixed per view, scale fitted to the spec's bounds

# Direction from the focal point to the camera: the apical views look from the -y side (the
# fold grooves of the wing disc run along AP, so one looks along them), 40 deg above the sheet;
# the basal view 40 deg below it; the section view looks at the cut (from -y), 20 deg above.
_VIEW_DIRECTIONS = {
    "apical": (-0.35, -1.0, 0.95),
    "folds": (-0.35, -1.0, 0.95),
    "basal": (-0.35, -1.0, -0.95),
    "section": (-0.12, -1.0, 0.12),
}
_FILL = 0.86  # fraction of the window the bounding box fills (room for titles and the colour bar)


def camera(view: str, spec: ViewSpec, bounds: tuple[float, ...] | None = None):
    """(position, focal point, view up, parallel scale, clipping range) framing the box."""
    b = np.asarray(spec.bounds if bounds is None else bounds, float)
    lo, hi = b[0::2], b[1::2]
    centre = 0.5 * (lo + hi)
    d = np.asarray(_VIEW_DIRECTIONS[view], float)
    d /= np.linalg.norm(d)
    up = np.array([0.0, 0.0, 1.0]) - d[2] * d
    up /= np.linalg.norm(up)
    right = np.cross(-d, up)  # screen x (camera looks along -d)
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]) - centre
    half_w = float(np.max(np.abs(corners @ right)))
    half_h = float(np.max(np.abs(corners @ up)))
    w, h = spec.window_size
    scale = max(half_h, half_w * h / w, 1e-6) / _FILL
    diagonal = float(np.linalg.norm(hi - lo)) + 1.0
    distance = 4.0 * diagonal
    # an explicit clipping range: VTK's automatic one, from the props' bounds, clipped the near
    # side of the tissue away in the views from below
    clipping = (distance - diagonal, distance + diagonal)
    return tuple(centre + distance * d), tuple(centre), tuple(up), scale, clipping
