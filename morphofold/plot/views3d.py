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

The tissue's pyvista geometry (prism grid, boundary faces, midline cut) is
:mod:`morphofold.plot.mesh3d`; the fields, the :class:`ViewSpec` and the cameras are
:mod:`morphofold.plot.view_spec`; this module draws the views and writes the files.

Lengths in µm, times in s (shown in h), stresses in Pa.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from dataclasses import field as dataclass_field
from pathlib import Path

import numpy as np

from morphofold.mesh.prism_mesh import PrismMesh
from morphofold.plot.common import is_half_mesh, layer_colours, midline_y_um
from morphofold.plot.mesh3d import (
    BoundaryFaces,
    boundary_faces,
    midline_cut,
    mirrored,
    polydata,
    prism_grid,
)
from morphofold.plot.view_spec import DEFAULT_WINDOW, FIELDS, FieldInfo, ViewSpec, camera, field_values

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
_TISSUE_GREY = (0.80, 0.80, 0.80)
# Some ambient light: faces seen at a grazing angle (the apical surface behind the section,
# the sides) stay visible instead of going black under the headlight.
_MATERIAL = {"ambient": 0.35, "diffuse": 0.65, "specular": 0.0}
_BACKGROUND = "white"


def _prefer_egl_without_display() -> None:
    """With no X/Wayland display on Linux, have VTK open its EGL window directly (instead of
    trying X first, which warns and then falls back to EGL): process-local, and only when the
    user has not chosen a window class."""
    if sys.platform.startswith("linux") and not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
        os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")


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
    _faces: BoundaryFaces = dataclass_field(init=False, repr=False)
    _plotter: object = dataclass_field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        self._faces = boundary_faces(self.mesh)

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

    def _setcamera(self, p, view: str, bounds=None) -> None:
        position, focal, up, scale, clipping = camera(view, self.spec, bounds)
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
        self._setcamera(p, view, bounds)
        # pyvista renders by itself only for the first screenshot of a plotter; later ones
        # would grab the previous picture without this render
        p.suppress_rendering = False
        p.render()
        return np.asarray(p.screenshot(return_img=True))[:, :, :3].copy()

    def _section_title(self) -> str:
        if is_half_mesh(self.mesh):
            return "cut along the midline (y = 0, the symmetry plane), layers"
        return f"cut along the midline (reference y = {midline_y_um(self.mesh):.3g} µm), layers"

    def _blocks(self, positions: np.ndarray, blocks: list[np.ndarray]):
        if self.spec.mirror:
            return mirrored(positions, blocks)
        return positions, blocks

    def _surface_view(self, view: str, positions: np.ndarray, cell_data):
        f, spec = self._faces, self.spec
        p = self._fresh_plotter()
        coloured, coloured_el = (f.apical, f.apical_element) if view == "apical" else (f.basal, f.basal_element)
        rest = [f.lateral, f.basal if view == "apical" else f.apical]
        if not spec.mirror:
            rest.append(f.cut)
        pts, (surface,) = self._blocks(positions, [coloured])
        poly = polydata(pts, [surface])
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
            p.add_mesh(polydata(pts, other), color=_TISSUE_GREY, **_MATERIAL)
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
        poly = polydata(pts, [surface])
        poly.cell_data["rgb"] = (255 * (np.concatenate([rgb, rgb]) if self.spec.mirror else rgb)).astype(np.uint8)
        p.add_mesh(poly, scalars="rgb", rgb=True, **_MATERIAL)
        rest = [f.lateral, f.basal] + ([] if self.spec.mirror else [f.cut])
        pts, other = self._blocks(positions, [b for b in rest if len(b)])
        p.add_mesh(polydata(pts, other), color=(0.65, 0.65, 0.65), **_MATERIAL)
        labels = [[f"fold {fid}", fold_colour(fid)] for fid in ids] or [["no folds", "#a6a6a6"]]
        self._legend(p, labels)
        return p

    def _section_view(self, positions: np.ndarray):
        mesh = self.mesh
        p = self._fresh_plotter()
        palette = np.array([_hex_rgb(c) for c in layer_colours(mesh)])
        poly, on_cut, layer = midline_cut(mesh, positions, faces=self._faces)
        # the cut in the layers' colours, the tissue behind it paler
        rgb = np.where(on_cut[:, None], palette[layer], 0.45 * palette[layer] + 0.55)
        poly.cell_data["rgb"] = (255 * rgb).astype(np.uint8)
        p.add_mesh(poly, scalars="rgb", rgb=True, **_MATERIAL)
        shown = np.unique(mesh.element_layer)
        self._legend(p, [[mesh.layer_names[k], layer_colours(mesh)[k]] for k in shown[::-1]])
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
            b[2] = max(b[2], midline_y_um(self.mesh))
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
