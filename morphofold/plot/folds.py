"""Pictures of the fold analysis: apical indentation map (Fig. 3Aii), strain maps (Fig. S6B),
kymograph (Fig. S4E).

Same conventions as ``morphofold.plot.tissue`` (Agg canvas, no pyplot; µm; a half domain is drawn
with its mirror image). Each fold region has one colour, :func:`fold_colour` of its id, in every
picture, so the indentation map, the kymograph and the summary sheet agree.
"""

from __future__ import annotations

import numpy as np

from morphofold.analysis.folds import FoldDetection
from morphofold.analysis.run import Kymograph
from morphofold.analysis.strain import StrainMaps
from morphofold.analysis.topology import element_columns
from morphofold.mesh.prism_mesh import PrismMesh
from morphofold.plot.common import add_axes, data_limits, fit_box, is_half_mesh, midline_y_um, new_figure

__all__ = [
    "fold_colour",
    "draw_indentation_map",
    "plot_indentation_map",
    "plot_strain_maps",
    "plot_kymograph",
    "column_mean",
]

# Qualitative colours (matplotlib tab10 without its grey, which is the tissue's colour here).
_FOLD_COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2",
                 "#bcbd22", "#17becf", "#393b79", "#e7ba52", "#843c39")
_TISSUE = "#d9d9d9"
STRAIN_PERCENTILE = 99.0  # colour range of the strain maps: this percentile of |strain|
_OUTLINE = "#4d4d4d"


def fold_colour(fold_id: int) -> str:
    """The colour of fold region ``fold_id`` (cycles after 12)."""
    return _FOLD_COLOURS[int(fold_id) % len(_FOLD_COLOURS)]


def _apical_polygons(mesh: PrismMesh, positions: np.ndarray, mirror: bool):
    """(element ids, (F, 3, 2) apical triangles in x-y), mirrored copies appended when asked,
    ordered by increasing height: a folded surface overlaps itself seen from above, and drawing
    the lowest triangles first (painter's order) shows the surface a viewer above sees, the same
    on both sides of the symmetry line."""
    ids = np.flatnonzero(mesh.element_has_exposed_apical_face)
    corners = positions[mesh.elements[ids, 3:]]
    tri, height = corners[:, :, :2], corners[:, :, 2].mean(axis=1)
    if mirror:
        ids = np.concatenate([ids, ids])
        tri = np.concatenate([tri, tri * np.array([1.0, -1.0])])
        height = np.concatenate([height, height])
    order = np.argsort(height, kind="stable")
    return ids[order], tri[order]


def _outline_segments(mesh: PrismMesh, positions: np.ndarray, mirror: bool) -> np.ndarray:
    """(B, 2, 2) boundary edges of the apical surface seen from above (the tissue outline)."""
    ids = np.flatnonzero(mesh.element_has_exposed_apical_face)
    tris = mesh.elements[ids, 3:]
    edges = np.sort(np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]]), axis=1)
    unique, count = np.unique(edges, axis=0, return_counts=True)
    boundary = unique[count == 1]
    if mirror:  # the symmetry line is inside the whole tissue, not part of its outline
        on = mesh.node_on_symmetry_line
        boundary = boundary[~(on[boundary[:, 0]] & on[boundary[:, 1]])]
    seg = positions[boundary][:, :, :2]
    if mirror:
        seg = np.concatenate([seg, seg * np.array([1.0, -1.0])])
    return seg


def draw_indentation_map(ax, mesh: PrismMesh, positions: np.ndarray, detection: FoldDetection, *,
                         mirror: bool | None = None, legend: bool = True, labels: bool = True) -> list:
    """Draw the apical indentation map on ``ax``; returns the fold artists (one per fold)."""
    from matplotlib.collections import LineCollection, PolyCollection

    mirror = is_half_mesh(mesh) if mirror is None else mirror
    ids, tri = _apical_polygons(mesh, positions, mirror)
    fold = detection.element_fold[ids]
    # edges in the face colour hide the hairline seams between neighbouring triangles
    ax.add_collection(PolyCollection(tri[fold < 0], facecolors=_TISSUE, edgecolors=_TISSUE, linewidths=0.3, zorder=1))
    artists = []
    for fid in range(detection.num_folds):
        sel = fold == fid
        if not np.any(sel):
            continue
        art = PolyCollection(tri[sel], facecolors=fold_colour(fid), edgecolors=fold_colour(fid), linewidths=0.2,
                             zorder=2, label=f"fold {fid}")
        ax.add_collection(art)
        artists.append(art)
    ax.add_collection(LineCollection(_outline_segments(mesh, positions, mirror), colors=_OUTLINE, linewidths=0.8,
                                     zorder=3))
    x0, x1, y0, y1 = fit_box(data_limits(tri.reshape(-1, 2)), ax)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.axhline(midline_y_um(mesh), color="black", lw=0.6, ls="--", alpha=0.6, zorder=4)
    if labels:
        ax.set_xlabel("x, DV axis (µm)")
        ax.set_ylabel("y, AP axis (µm)")
    if legend and artists:
        ax.legend(handles=artists, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    if labels and detection.num_folds == 0:
        # an empty map says why: a fold is where surface faces face each other (Fig. S1G), and a
        # shallow valley has none, however deep its indentation
        surfaces = " or ".join(detection.surfaces)
        ax.text(0.5, 0.5, f"no fold: no facing {surfaces} faces\nwithin {detection.threshold_um:.3g} µm",
                transform=ax.transAxes, ha="center", va="center", fontsize=8, color=_OUTLINE, zorder=5)
    return artists


def plot_indentation_map(mesh: PrismMesh, positions: np.ndarray, detection: FoldDetection, *,
                         title: str | None = None, width_in: float = 7.0):
    """The tissue outline seen from above, each fold region in its own colour (Fig. 3Aii)."""
    mirror = is_half_mesh(mesh)
    xy = positions[:, :2] if not mirror else np.concatenate([positions[:, :2], positions[:, :2] * [1, -1]])
    x0, x1, y0, y1 = data_limits(xy)
    left, right, bottom, top = 0.8, 1.1, 0.6, 0.75
    plot_w = width_in - left - right
    plot_h = float(np.clip(plot_w * (y1 - y0) / (x1 - x0), 1.0, 2.0 * plot_w))
    fig = new_figure(width_in, bottom + plot_h + top)
    ax = add_axes(fig, left, bottom, plot_w, plot_h)
    draw_indentation_map(ax, mesh, positions, detection, mirror=mirror)
    n = detection.num_folds
    ax.set_title(title or f"apical indentation map: {n} fold region{'s' if n != 1 else ''}"
                 f" (threshold {detection.threshold_um:g} µm)", fontsize=10)
    return fig


def column_mean(mesh: PrismMesh, values: np.ndarray) -> np.ndarray:
    """(E,) mean of ``values`` over each element's column through the thickness."""
    col = element_columns(mesh.elements)
    total = np.bincount(col, weights=np.asarray(values, float))
    count = np.bincount(col)
    return (total / count)[col]


def plot_strain_maps(mesh: PrismMesh, positions: np.ndarray, maps: StrainMaps, *, title: str | None = None,
                     width_in: float = 7.0):
    """Accumulated elastic strain along DV (x) and AP (y), column means, seen from above."""
    from matplotlib.collections import PolyCollection
    from matplotlib.colors import Normalize

    mirror = is_half_mesh(mesh)
    ids, tri = _apical_polygons(mesh, positions, mirror)
    dv, ap = column_mean(mesh, maps.dv)[ids], column_mean(mesh, maps.ap)[ids]
    # a symmetric range over the 99th percentile of |strain|: a few distorted elements (at a
    # fold, at the rim) would otherwise wash the map out; the bar's arrows say when it clips
    magnitude = np.abs(np.concatenate([dv, ap]))
    lim = float(max(np.percentile(magnitude, STRAIN_PERCENTILE), 1e-6))
    clipped = bool(magnitude.max() > lim)
    norm = Normalize(-lim, lim)
    x0, x1, y0, y1 = data_limits(tri.reshape(-1, 2))
    left, right, bottom, top, gap = 0.8, 1.25, 0.6, 0.6, 0.75
    plot_w = width_in - left - right
    plot_h = float(np.clip(plot_w * (y1 - y0) / (x1 - x0), 0.9, 2.0 * plot_w))
    height = bottom + 2 * plot_h + gap + top
    fig = new_figure(width_in, height)
    art = None
    for k, (vals, what) in enumerate(((dv, "DV (x)"), (ap, "AP (y)"))):
        ax = add_axes(fig, left, bottom + (1 - k) * (plot_h + gap), plot_w, plot_h)
        art = PolyCollection(tri, array=vals, cmap="RdBu_r", norm=norm, edgecolors="face", linewidths=0.1)
        ax.add_collection(art)
        xa, xb, ya, yb = fit_box((x0, x1, y0, y1), ax)
        ax.set_xlim(xa, xb)
        ax.set_ylim(ya, yb)
        ax.set_xlabel("x, DV axis (µm)")
        ax.set_ylabel("y, AP axis (µm)")
        ax.set_title(f"elastic strain along {what}", fontsize=10)
    cax = add_axes(fig, left + plot_w + 0.2, bottom, 0.18, 2 * plot_h + gap)
    fig.colorbar(art, cax=cax, label="Green-Lagrange elastic strain (–), column mean",
                 extend="both" if clipped else "neither")
    fig.suptitle(title or "accumulated elastic strain", fontsize=11, y=1.0 - 0.1 / height)
    return fig


def plot_kymograph(kymo: Kymograph, *, title: str | None = None, width_in: float = 6.0, height_in: float = 4.0):
    """x (DV) positions of the apical nodes of each fold over time (Fig. S4E)."""
    fig = new_figure(width_in, height_in)
    ax = add_axes(fig, 0.8, 0.6, width_in - 2.0, height_in - 1.05)
    handles = []
    for fid, x in zip(kymo.fold_ids, kymo.x_um):
        if x.size == 0:
            continue
        t = np.repeat(kymo.times_h[:, None], x.shape[1], axis=1)
        handles.append(ax.scatter(t.ravel(), x.ravel(), s=3, color=fold_colour(fid), label=f"fold {fid}",
                                  linewidths=0))
    ax.axvline(kymo.reference_time_h, color="black", lw=0.6, ls="--")
    ax.set_xlabel("time (h)")
    ax.set_ylabel("x, DV position of fold nodes (µm)")
    if handles:
        ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False,
                  markerscale=3)
    else:
        ax.text(0.5, 0.5, "no folds", transform=ax.transAxes, ha="center", va="center")
    ax.set_title(title or f"kymograph of the folds found at t = {kymo.reference_time_h:.2f} h", fontsize=10)
    return fig
