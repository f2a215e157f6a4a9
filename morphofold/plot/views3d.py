"""3D pictures of the tissue with pyvista (VTK), rendered off screen.

Views (:data:`VIEWS`), each one PNG-sized image:

* ``"apical"``: the apical surface seen obliquely from above, coloured by a field (height z,
  von Mises stress, volume growth det F_g, elastic strain along DV or AP: :data:`FIELDS`); the
  lateral and basal sides in grey, so the thickness and a fold's groove are visible;
* ``"section"``: the tissue cut along the AP midline (the symmetry plane y = 0 of a half mesh,
  the material plane through the middle of the reference y range of a whole one; as
  :func:`morphofold.plot.tissue.midline_profile`) seen from the cut side, every face coloured
  by its element's layer;
* ``"basal"``: the basal surface seen obliquely from below, coloured by the field;
* ``"folds"``: the apical surface with each fold region (``morphofold.analysis.folds``) in its
  colour (:func:`morphofold.plot.folds.fold_colour`, the same as in the indentation map and the
  kymograph), the rest grey.

A half mesh (y >= 0) is drawn with its mirror image, except in the section view, which looks at
the cut. Comparability over a time series: a :class:`ViewSpec`, computed once from all the
states to be drawn (:meth:`ViewSpec.from_states`), fixes the camera (from the bounds of every
state, parallel projection), the colour map and the scalar range; every frame drawn with it
has the same framing and the same colour scale.

Off screen: with no ``DISPLAY`` on Linux, VTK is told to open its EGL window directly
(``VTK_DEFAULT_OPENGL_WINDOW=vtkEGLRenderWindow``, set in this process only when the user has
not set it), which renders with the GPU's EGL or with Mesa's software renderer; no X server is
needed. :class:`TissueRenderer` keeps one plotter (one OpenGL context) for all its pictures:
building a render window costs more than drawing a small mesh in it.

Lengths in µm, times in s (shown in h), stresses in Pa.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field as dataclass_field, replace
from pathlib import Path

import numpy as np

from morphofold.io.vtk import installed_vtk_wedge_order
from morphofold.mesh.prism_mesh import PrismMesh

__all__ = [
    "FIELDS",
    "VIEWS",
    "FieldInfo",
    "ViewSpec",
    "TissueRenderer",
    "prism_grid",
    "midline_cut",
    "field_values",
    "tile",
    "save_png",
    "save_tissue_picture",
    "save_animation",
]

SECONDS_PER_HOUR = 3600.0
VIEWS = ("apical", "section", "basal", "folds")
DEFAULT_WINDOW = (960, 600)  # pixels (width, height) of one view
_TISSUE_GREY = (0.80, 0.80, 0.80)
# Some ambient light: faces seen at a grazing angle (the apical surface behind the section,
# the sides) stay visible instead of going black under the headlight.
_MATERIAL = {"ambient": 0.35, "diffuse": 0.65, "specular": 0.0}
_BACKGROUND = "white"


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


def _prefer_egl_without_display() -> None:
    """With no X/Wayland display on Linux, have VTK open its EGL window directly (instead of
    trying X first, which warns and then falls back to EGL): process-local, and only when the
    user has not chosen a window class."""
    if sys.platform.startswith("linux") and not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
        os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")


# ---------------------------------------------------------------------------------------------
# Geometry


def prism_grid(mesh: PrismMesh, positions_um: np.ndarray | None = None,
               cell_data: Mapping[str, np.ndarray] | None = None):
    """A ``pyvista.UnstructuredGrid`` of VTK wedges for ``mesh`` at ``positions_um``.

    The connectivity is permuted with :func:`morphofold.io.vtk.installed_vtk_wedge_order` (the
    one place that knows VTK's wedge orders: VTK 9.7 changed it), so VTK's cell volumes are
    positive for positive prisms. The grid carries cell data ``layer``, ``compartment`` and any
    ``cell_data`` arrays given.
    """
    import pyvista as pv

    positions = mesh.positions_um if positions_um is None else np.asarray(positions_um, dtype=float)
    cells = mesh.elements[:, installed_vtk_wedge_order()]  # (E, 6) VTK node order
    grid = pv.UnstructuredGrid({pv.CellType.WEDGE: cells.astype(np.int64)}, np.asarray(positions, float))
    grid.cell_data["layer"] = mesh.element_layer.astype(np.int32)
    grid.cell_data["compartment"] = mesh.element_compartment.astype(np.int32)
    for name, values in (cell_data or {}).items():
        grid.cell_data[name] = np.asarray(values).reshape(mesh.num_elements, -1).squeeze()
    return grid


@dataclass(frozen=True)
class _Faces:
    """Boundary faces of the prism mesh, on the original node indices (computed once)."""

    apical: np.ndarray  # (A, 3) outward (+z) apical triangles
    apical_element: np.ndarray  # (A,)
    basal: np.ndarray  # (B, 3) outward (-z) basal triangles
    basal_element: np.ndarray  # (B,)
    lateral: np.ndarray  # (L, 4) outward side quads on the outline
    lateral_element: np.ndarray  # (L,)
    cut: np.ndarray  # (C, 4) side quads on the symmetry plane y = 0 (empty for a whole mesh)
    cut_element: np.ndarray  # (C,)


def _boundary_faces(mesh: PrismMesh) -> _Faces:
    el = mesh.elements
    ap = np.flatnonzero(mesh.element_has_exposed_apical_face)
    ba = np.flatnonzero(mesh.element_has_exposed_basal_face)
    # side quads (a, b, b+3, a+3): outward for a counter-clockwise base (normal (b - a) x z)
    quads = np.concatenate([el[:, [a, b, b + 3, a + 3]] for a, b in ((0, 1), (1, 2), (2, 0))])  # (3E, 4)
    owner = np.tile(np.arange(mesh.num_elements), 3)
    _, inverse, count = np.unique(np.sort(quads, axis=1), axis=0, return_inverse=True, return_counts=True)
    boundary = count[inverse.ravel()] == 1
    on_cut = np.all(mesh.node_on_symmetry_line[quads], axis=1) & boundary
    side = boundary & ~on_cut
    return _Faces(el[ap, 3:], ap, el[ba][:, [0, 2, 1]], ba, quads[side], owner[side], quads[on_cut], owner[on_cut])


def _is_half(mesh: PrismMesh) -> bool:
    return bool(np.any(mesh.node_on_symmetry_line))


def _cut_y(mesh: PrismMesh) -> float:
    from morphofold.plot.tissue import _cut_y as cut_y

    return cut_y(mesh)


def _polydata(points: np.ndarray, faces: Sequence[np.ndarray]):
    """PolyData of ``points`` with the given face blocks ((k, 3) triangles, (k, 4) quads)."""
    import pyvista as pv

    flat = [np.column_stack([np.full(len(f), f.shape[1]), f]).ravel() for f in faces if len(f)]
    return pv.PolyData(points, np.concatenate(flat) if flat else np.zeros(0, np.int64))


def _mirrored(points: np.ndarray, blocks: list[np.ndarray]) -> tuple[np.ndarray, list[np.ndarray]]:
    """Points with their mirror image about y = 0 appended, and each face block twice (the
    copy reversed, so that its normals still point outwards)."""
    n = points.shape[0]
    pts = np.concatenate([points, points * np.array([1.0, -1.0, 1.0])])
    return pts, [np.concatenate([b, b[:, ::-1] + n]) for b in blocks]


def midline_cut(mesh: PrismMesh, positions_um: np.ndarray | None = None, *, faces: _Faces | None = None):
    """The tissue on the kept side of the AP midline, cut open there: ``(surface, on_cut, layer)``.

    ``surface`` is a ``pyvista.PolyData`` of the boundary of the tissue with reference
    y >= the cut (y = 0 for a half mesh, the middle of the reference y range otherwise) at
    ``positions_um``; ``on_cut`` (F,) marks its faces on the cut, ``layer`` (F,) the layer of
    the element each face belongs to. The cut is a *material* section, as in
    :func:`morphofold.plot.tissue.midline_profile`: the reference grid is clipped, the current
    positions travel along as point data (interpolated linearly on the cut edges) and the
    pieces are moved there.
    """
    positions = mesh.positions_um if positions_um is None else np.asarray(positions_um, dtype=float)
    if _is_half(mesh):
        f = faces or _boundary_faces(mesh)
        blocks = [(f.cut, f.cut_element, True), (f.apical, f.apical_element, False),
                  (f.basal, f.basal_element, False), (f.lateral, f.lateral_element, False)]
        blocks = [b for b in blocks if len(b[0])]
        poly = _polydata(positions, [b[0] for b in blocks])  # faces kept in this order
        owner = np.concatenate([b[1] for b in blocks])
        on_cut = np.concatenate([np.full(len(b[0]), b[2]) for b in blocks])
        return poly, on_cut, mesh.element_layer[owner]
    y_cut = _cut_y(mesh)
    grid = prism_grid(mesh)
    grid.point_data["current"] = positions
    piece = grid.clip(normal=(0.0, -1.0, 0.0), origin=(0.0, y_cut, 0.0), invert=True)
    poly = piece.extract_surface(algorithm=None)
    span = float(np.ptp(mesh.positions_um[:, 1])) + 1.0
    on_cut = np.abs(np.asarray(poly.cell_centers().points)[:, 1] - y_cut) < 1e-9 * span
    poly.points = np.asarray(poly.point_data["current"])
    return poly, on_cut, np.asarray(poly.cell_data["layer"])


# ---------------------------------------------------------------------------------------------
# Fields and the view spec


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
        mirror = _is_half(mesh) if mirror is None else bool(mirror)
        faces = _boundary_faces(mesh)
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


# ---------------------------------------------------------------------------------------------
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


def _camera(view: str, spec: ViewSpec, bounds: tuple[float, ...] | None = None):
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


# ---------------------------------------------------------------------------------------------
# Rendering


def _hex_rgb(colour: str) -> tuple[float, float, float]:
    colour = colour.lstrip("#")
    return tuple(int(colour[i:i + 2], 16) / 255.0 for i in (0, 2, 4))


def _darker(colour: str) -> tuple[float, float, float]:
    """A colour darkened enough to be read as text on white (the pale layer colours)."""
    return tuple(0.7 * c for c in _hex_rgb(colour))


def _time_text(name: str | None, time_s: float | None) -> str:
    parts = [p for p in (name, None if time_s is None else f"t = {time_s / SECONDS_PER_HOUR:.2f} h") if p]
    return "  -  ".join(parts)


@dataclass
class TissueRenderer:
    """Renders the views of one mesh with one off-screen plotter, reused for every picture.

    ``spec`` fixes camera, colour map and scalar ranges; set :attr:`spec` again to change them.
    Call :meth:`close` (or use it as a context manager) to free the OpenGL context.
    """

    mesh: PrismMesh
    spec: ViewSpec
    _faces: _Faces = dataclass_field(init=False, repr=False)
    _plotter: object = dataclass_field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        self._faces = _boundary_faces(self.mesh)

    def __enter__(self) -> TissueRenderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        if self._plotter is not None:
            self._plotter.close()
            self._plotter = None

    # --- plotter -------------------------------------------------------------------------------
    def _fresh_plotter(self):
        import pyvista as pv

        w, h = self.spec.window_size
        p = self._plotter
        if p is None or tuple(p.window_size) != (w, h):
            self.close()
            _prefer_egl_without_display()
            p = pv.Plotter(off_screen=True, window_size=(w, h), lighting="none")
            p.set_background(_BACKGROUND)
            self._plotter = p
        else:
            p.clear()  # also removes the lights
        # one headlight, the same for a new and a reused plotter: faces turned to the viewer
        # keep the colours of the colour bar, faces turned away get darker
        p.add_light(pv.Light(light_type="headlight"))
        return p

    def _set_camera(self, p, view: str, bounds=None) -> None:
        position, focal, up, scale, clipping = _camera(view, self.spec, bounds)
        p.enable_parallel_projection()
        p.camera_position = [position, focal, up]
        p.camera.parallel_scale = scale
        p.camera.clipping_range = clipping

    def _font(self, size: float) -> int:
        """A font size for a 600-pixel-high window, scaled to this window's height."""
        return max(6, int(round(size * self.spec.window_size[1] / 600)))

    def _scalar_bar(self, title: str) -> dict:
        return dict(title=title, vertical=True, position_x=0.85, position_y=0.2, width=0.05, height=0.55,
                    title_font_size=self._font(15), label_font_size=self._font(14), n_labels=5, fmt="%.3g",
                    color="black")

    def _text(self, p, view_title: str, name: str | None, time_s: float | None) -> None:
        head = _time_text(name, time_s)
        if head:
            p.add_text(head, position="upper_left", font_size=self._font(12), color="black")
        b = np.asarray(self.spec.bounds)
        size = "camera framing a box of {:.0f} x {:.0f} x {:.0f} µm (x, y, z)".format(*(b[1::2] - b[0::2]))
        p.add_text(f"{view_title}\n{size}", position="lower_left", font_size=self._font(9), color="black")
        axes = p.add_axes(color="black", xlabel="x DV", ylabel="y AP", zlabel="z", line_width=3,
                          viewport=(0.0, 0.05, 0.25, 0.32), label_size=(0.4, 0.16))
        # every view looks along y (the folds' grooves), so the y arrow points into the screen,
        # near the z arrow, and their labels overlapped ("yzAP"): y's label goes left of its tip
        k = self.spec.window_size[1] / 600
        axes.GetYAxisCaptionActor2D().SetPosition(-48 * k, -6 * k)

    # --- the views -----------------------------------------------------------------------------
    def image(self, view: str, positions_um: np.ndarray, cell_data: Mapping[str, np.ndarray] | None = None, *,
              time_s: float | None = None, name: str | None = None, element_fold: np.ndarray | None = None,
              fold_threshold_um: float | None = None) -> np.ndarray:
        """(height, width, 3) uint8 RGB picture of ``view`` (:data:`VIEWS`) of the tissue at
        ``positions_um``; ``cell_data`` holds the per-element fields, ``element_fold`` the
        (E,) fold region of every element (-1 outside folds) for the ``"folds"`` view, found
        with ``fold_threshold_um`` (shown in its title)."""
        positions = np.asarray(positions_um, float)
        if self._plotter is not None:
            # pyvista renders after every added actor once a plotter has rendered: five renders
            # per picture on a reused plotter instead of one
            self._plotter.suppress_rendering = True
        if view == "apical" or view == "basal":
            p = self._surface_view(view, positions, cell_data)
        elif view == "section":
            p = self._section_view(positions)
        elif view == "folds":
            if element_fold is None:
                raise ValueError("the 'folds' view needs element_fold (from morphofold.analysis.folds.detect_folds)")
            p = self._folds_view(positions, np.asarray(element_fold))
        else:
            raise ValueError(f"unknown view {view!r}; choose one of {', '.join(VIEWS)}")
        titles = {
            "apical": "apical surface from above" + (" (half mesh and its mirror image)" if self.spec.mirror else ""),
            "basal": "basal surface from below" + (" (half mesh and its mirror image)" if self.spec.mirror else ""),
            "section": self._section_title(),
            "folds": "fold regions on the apical surface" + (
                "" if fold_threshold_um is None else f" (facing apical faces within {fold_threshold_um:g} µm)"),
        }
        self._text(p, titles[view], name, time_s)
        bounds = self._view_bounds(view)
        self._set_camera(p, view, bounds)
        # pyvista renders by itself only for the first screenshot of a plotter; later ones
        # would grab the previous picture without this render
        p.suppress_rendering = False
        p.render()
        return np.asarray(p.screenshot(return_img=True))[:, :, :3].copy()

    def _section_title(self) -> str:
        if _is_half(self.mesh):
            return "cut along the midline (y = 0, the symmetry plane), layers"
        return f"cut along the midline (reference y = {_cut_y(self.mesh):.3g} µm), layers"

    def _blocks(self, positions: np.ndarray, blocks: list[np.ndarray]):
        if self.spec.mirror:
            return _mirrored(positions, blocks)
        return positions, blocks

    def _surface_view(self, view: str, positions: np.ndarray, cell_data):
        f, spec = self._faces, self.spec
        p = self._fresh_plotter()
        coloured, coloured_el = (f.apical, f.apical_element) if view == "apical" else (f.basal, f.basal_element)
        rest = [f.lateral, f.basal if view == "apical" else f.apical]
        if not spec.mirror:
            rest.append(f.cut)
        pts, (surface,) = self._blocks(positions, [coloured])
        poly = _polydata(pts, [surface])
        values = field_values(self.mesh, positions, cell_data, spec.field)
        label = spec.info.label
        if spec.field == "height":
            poly.point_data["values"] = np.concatenate([values, values]) if spec.mirror else values
            label = ("apical " if view == "apical" else "basal ") + label
        else:
            per_face = values[coloured_el]
            poly.cell_data["values"] = np.concatenate([per_face, per_face]) if spec.mirror else per_face
        clim = spec.clim if view == "apical" else spec.basal_clim
        p.add_mesh(poly, scalars="values", cmap=spec.info.cmap, clim=clim, **_MATERIAL,
                   scalar_bar_args=self._scalar_bar(label))
        for bar in p.scalar_bars.values():  # room between the title and the top label
            bar.SetVerticalTitleSeparation(int(10 * spec.window_size[1] / 600))
        pts, other = self._blocks(positions, [b for b in rest if len(b)])
        if other:
            p.add_mesh(_polydata(pts, other), color=_TISSUE_GREY, **_MATERIAL)
        return p

    def _folds_view(self, positions: np.ndarray, element_fold: np.ndarray):
        from morphofold.plot.folds import fold_colour

        f = self._faces
        p = self._fresh_plotter()
        fold = element_fold[f.apical_element]
        rgb = np.tile(np.asarray(_TISSUE_GREY), (fold.size, 1))
        ids = [int(i) for i in np.unique(fold[fold >= 0])]
        for fid in ids:
            rgb[fold == fid] = _hex_rgb(fold_colour(fid))
        pts, (surface,) = self._blocks(positions, [f.apical])
        poly = _polydata(pts, [surface])
        poly.cell_data["rgb"] = (255 * (np.concatenate([rgb, rgb]) if self.spec.mirror else rgb)).astype(np.uint8)
        p.add_mesh(poly, scalars="rgb", rgb=True, **_MATERIAL)
        rest = [f.lateral, f.basal] + ([] if self.spec.mirror else [f.cut])
        pts, other = self._blocks(positions, [b for b in rest if len(b)])
        p.add_mesh(_polydata(pts, other), color=(0.65, 0.65, 0.65), **_MATERIAL)
        labels = [[f"fold {fid}", fold_colour(fid)] for fid in ids] or [["no folds", "#a6a6a6"]]
        self._legend(p, labels)
        return p

    def _section_view(self, positions: np.ndarray):
        from morphofold.plot.tissue import _layer_colours

        mesh = self.mesh
        p = self._fresh_plotter()
        palette = np.array([_hex_rgb(c) for c in _layer_colours(mesh)])
        poly, on_cut, layer = midline_cut(mesh, positions, faces=self._faces)
        # the cut in the layers' colours, the tissue behind it paler
        rgb = np.where(on_cut[:, None], palette[layer], 0.45 * palette[layer] + 0.55)
        poly.cell_data["rgb"] = (255 * rgb).astype(np.uint8)
        p.add_mesh(poly, scalars="rgb", rgb=True, **_MATERIAL)
        shown = np.unique(mesh.element_layer)
        self._legend(p, [[mesh.layer_names[k], _layer_colours(mesh)[k]] for k in shown[::-1]])
        return p

    def _legend(self, p, labels: list[list[str]]) -> None:
        """Labels in their colours, one under the other, at the upper right (VTK's legend box
        sized its text past the window's edge)."""
        w, h = self.spec.window_size
        k = h / 600
        font = self._font(12)
        longest = max(len(t) for t, _ in labels)
        x = w - int(1.1 * font * longest) - 10  # VTK's Arial: about 1.05 font sizes per character
        for i, (text, colour) in enumerate(labels):
            p.add_text(text, position=(x, h - int(62 * k) - int(2.0 * font * i)), font_size=font,
                       color=_darker(colour))

    def _view_bounds(self, view: str) -> tuple[float, ...]:
        """The spec's box, for the section view the kept half of it (y >= the cut)."""
        b = list(self.spec.bounds)
        if view == "section":
            b[2] = max(b[2], _cut_y(self.mesh))
        return tuple(b)

    def sheet(self, positions_um: np.ndarray, cell_data: Mapping[str, np.ndarray] | None = None, *,
              time_s: float | None = None, name: str | None = None, element_fold: np.ndarray | None = None,
              fold_threshold_um: float | None = None,
              views: Sequence[str] = ("apical", "section", "basal", "folds")) -> np.ndarray:
        """Several views tiled two per row (one image); ``"folds"`` is left out without
        ``element_fold``."""
        views = [v for v in views if v != "folds" or element_fold is not None]
        images = [self.image(v, positions_um, cell_data, time_s=time_s, name=name, element_fold=element_fold,
                             fold_threshold_um=fold_threshold_um) for v in views]
        return tile(images, columns=2 if len(images) > 1 else 1)


def tile(images: Sequence[np.ndarray], *, columns: int = 2) -> np.ndarray:
    """Images of one size tiled row by row (white where a row is short)."""
    h, w, c = images[0].shape
    rows = -(-len(images) // columns)
    out = np.full((rows * h, columns * w, c), 255, dtype=np.uint8)
    for k, img in enumerate(images):
        r, q = divmod(k, columns)
        out[r * h:(r + 1) * h, q * w:(q + 1) * w] = img
    return out


# ---------------------------------------------------------------------------------------------
# Files


def save_png(image: np.ndarray, path: str | os.PathLike[str]) -> Path:
    """Write an (H, W, 3) uint8 image as PNG, atomically; create the folder if needed."""
    from PIL import Image

    from morphofold.io.atomic import atomic_path

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        Image.fromarray(np.ascontiguousarray(image)).save(tmp, format="PNG")
    return path


def save_tissue_picture(
    path: str | os.PathLike[str],
    mesh: PrismMesh,
    positions_um: np.ndarray | None = None,
    *,
    time_s: float | None = None,
    name: str | None = None,
    cell_data: Mapping[str, np.ndarray] | None = None,
    field: str = "height",
    views: Sequence[str] = ("apical", "section", "basal"),
    element_fold: np.ndarray | None = None,
    spec: ViewSpec | None = None,
    window_size: tuple[int, int] = DEFAULT_WINDOW,
) -> Path:
    """The 3D views of one state tiled into one PNG at ``path`` (atomically).

    Without ``spec`` the camera and the colour range are those of this state alone; pass one
    :class:`ViewSpec` for pictures of a time series that should be comparable.
    """
    positions = mesh.positions_um if positions_um is None else np.asarray(positions_um, float)
    spec = spec or ViewSpec.from_states(mesh, [(positions, cell_data)], field=field, window_size=window_size)
    with TissueRenderer(mesh, spec) as renderer:
        image = renderer.sheet(positions, cell_data, time_s=time_s, name=name, element_fold=element_fold,
                               views=views)
    return save_png(image, path)


def save_animation(
    path: str | os.PathLike[str],
    mesh: PrismMesh,
    states: Sequence[tuple[float, np.ndarray, Mapping[str, np.ndarray] | None]],
    *,
    name: str | None = None,
    field: str = "height",
    view: str = "apical",
    frame_duration_s: float = 0.4,
    window_size: tuple[int, int] = (720, 450),
) -> Path:
    """An animated GIF of ``view`` over ``states`` (``(time_s, positions_um, cell_data)``),
    one spec (camera, colour range) for all frames. Written with Pillow (no ffmpeg needed)."""
    from PIL import Image

    from morphofold.io.atomic import atomic_path

    if not states:
        raise ValueError("save_animation needs at least one state")
    if view not in ("apical", "basal", "section"):
        raise ValueError(f"an animation shows the apical, basal or section view, not {view!r}")
    path = Path(path)
    if path.suffix.lower() != ".gif":
        raise ValueError(f"{path}: animations are written as GIF (the file name must end in .gif)")
    spec = ViewSpec.from_states(mesh, [(x, c) for _, x, c in states], field=field, window_size=window_size)
    with TissueRenderer(mesh, spec) as renderer:
        frames = [Image.fromarray(renderer.image(view, x, c, time_s=t, name=name)) for t, x, c in states]
    path.parent.mkdir(parents=True, exist_ok=True)
    # one palette for all frames (from the last, most varied one) keeps the colours steady
    palette = frames[-1].quantize(colors=255, method=Image.Quantize.MEDIANCUT)
    frames = [f.quantize(palette=palette, dither=Image.Dither.NONE) for f in frames]
    with atomic_path(path) as tmp:
        frames[0].save(tmp, format="GIF", save_all=True, append_images=frames[1:],
                       duration=int(round(1000 * frame_duration_s)), loop=0)
    return path
