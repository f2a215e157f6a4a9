"""Helpers shared by the figures of ``morphofold.plot``: the tissue's midline and its layer
colours (the same in the 2D figures and the 3D views), and the figure layout in inches.

The layout is computed in inches (no constrained layout: it doubles the drawing time): fixed
margins for labels, colour bar and legend, and axes boxes whose sides follow the data's aspect
so that both axes are drawn to the same scale (:func:`fit_box`). Lengths in µm.
"""

from __future__ import annotations

import numpy as np

from morphofold.mesh.prism_mesh import PrismMesh

__all__ = [
    "NAMED_LAYER_COLOURS", "LAYER_PALETTE", "layer_colours", "is_half_mesh", "midline_y_um", "new_figure",
    "add_axes", "data_limits", "fit_box",
]

#: Layer fill colours: the wing-disc layers by name, other layers from :data:`LAYER_PALETTE` in order.
NAMED_LAYER_COLOURS = {
    "basal_ecm": "#9e9e9e", "lateral_ecm": "#6f6f6f", "ecm": "#9e9e9e", "columnar": "#a8d5a2",
    "apical_actin": "#e07b6a", "actin": "#e07b6a",
}
LAYER_PALETTE = ("#a8d5a2", "#8fb3de", "#e2c36b", "#c39bd3", "#f4a582", "#80cdc1")


def layer_colours(mesh: PrismMesh) -> list[str]:
    """One fill colour (hex) per layer of the mesh, in the order of ``mesh.layer_names``."""
    out, k = [], 0
    for name in mesh.layer_names:
        if name in NAMED_LAYER_COLOURS:
            out.append(NAMED_LAYER_COLOURS[name])
        else:
            out.append(LAYER_PALETTE[k % len(LAYER_PALETTE)])
            k += 1
    return out


def is_half_mesh(mesh: PrismMesh) -> bool:
    """Whether the mesh is half of a tissue symmetric about y = 0 (it has nodes on that line)."""
    return bool(np.any(mesh.node_on_symmetry_line))


def midline_y_um(mesh: PrismMesh) -> float:
    """Reference y (µm) of the AP midline section: 0 for a half mesh, the middle of the
    reference y range otherwise."""
    if is_half_mesh(mesh):
        return 0.0
    y = mesh.positions_um[:, 1]
    return 0.5 * (float(y.min()) + float(y.max()))


def new_figure(width_in: float, height_in: float):
    """A matplotlib Figure of that size (inches) on the Agg canvas: no pyplot, no GUI."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_in, height_in))
    FigureCanvasAgg(fig)
    return fig


def add_axes(fig, left_in: float, bottom_in: float, width_in: float, height_in: float):
    """Axes at a box given in inches from the figure's lower left corner."""
    w, h = fig.get_size_inches()
    return fig.add_axes((left_in / w, bottom_in / h, width_in / w, height_in / h))


def data_limits(points: np.ndarray, pad_fraction: float = 0.03) -> tuple[float, float, float, float]:
    """(x0, x1, y0, y1) of (P, 2) points, padded by ``pad_fraction`` of the larger side."""
    (x0, y0), (x1, y1) = points.min(axis=0), points.max(axis=0)
    pad = pad_fraction * max(x1 - x0, y1 - y0, 1e-9)
    return x0 - pad, x1 + pad, y0 - pad, y1 + pad


def fit_box(limits: tuple[float, float, float, float], ax) -> tuple[float, float, float, float]:
    """Widen the x or the y range of ``limits`` so that one µm is as long along x as along y in
    the axes box (equal scale without letting matplotlib move the box or drop limits)."""
    x0, x1, y0, y1 = limits
    bbox = ax.get_position()
    w_in, h_in = ax.figure.get_size_inches()
    box_ratio = (bbox.height * h_in) / (bbox.width * w_in)  # height / width of the box
    dx, dy = x1 - x0, y1 - y0
    if dy < dx * box_ratio:
        c, dy = 0.5 * (y0 + y1), dx * box_ratio
        y0, y1 = c - dy / 2, c + dy / 2
    else:
        c, dx = 0.5 * (x0 + x1), dy / box_ratio
        x0, x1 = c - dx / 2, c + dx / 2
    return x0, x1, y0, y1
