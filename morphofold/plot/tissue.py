"""Pictures of a tissue: the apical surface seen from above and the midline cross-section.

Matplotlib with the Agg renderer only (``matplotlib.figure.Figure`` + ``FigureCanvasAgg``): no
GUI, no pyplot state, safe in a headless run, a worker process or a test.

* Top view: the apical surface coloured by its height z (or by a per-element field). The paper
  simulates half of the disc (y >= 0, symmetric about y = 0); the mirrored half is drawn too, so
  the picture shows the whole tissue.
* Cross-section: the tissue cut along the DV axis at the AP midline (y = 0 for a half mesh,
  the middle of the y range otherwise), layers filled in their colours, the apical surface
  drawn on top: the view in which folds are seen. The cut is a *material* section: the tissue
  that was on the midline at the start, wherever it has moved since.
* Timeline: cross-sections at several times, one under the other.

Lengths are in µm, times in seconds in the API and shown in hours.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from morphofold.mesh.prism_mesh import NodeSurface, PrismMesh
from morphofold.plot.common import add_axes, data_limits, fit_box, is_half_mesh, layer_colours, midline_y_um, new_figure

__all__ = [
    "MidlineProfile",
    "midline_profile",
    "fold_depth_um",
    "plot_tissue",
    "plot_timeline",
    "save_figure",
    "save_tissue_picture",
    "draw_top_view",
    "draw_section",
    "section_points",
]

SECONDS_PER_HOUR = 3600.0
_APICAL_LINE = "#b2182b"
_BASAL_LINE = "#2166ac"
# Quad faces of a prism's lateral sides: basal edge (a, b) and the apical nodes above them.
_LATERAL_EDGES = ((0, 1), (1, 2), (2, 0))
# The nine edges of a prism: basal triangle, apical triangle, vertical edges.
_PRISM_EDGES = ((0, 1), (1, 2), (2, 0), (3, 4), (4, 5), (5, 3), (0, 3), (1, 4), (2, 5))


# ---------------------------------------------------------------------------------------------
# Midline section


@dataclass(frozen=True)
class MidlineProfile:
    """Apical and basal surface lines of the midline cross-section.

    Points are ordered along the tissue by their *reference* x, so a fold that overhangs keeps
    its order. ``y_um`` is the material cut: y = 0 for a half mesh, the middle of the reference
    y range otherwise.
    """

    y_um: float
    apical_x_um: np.ndarray  # (P,)
    apical_z_um: np.ndarray  # (P,)
    basal_x_um: np.ndarray  # (Q,)
    basal_z_um: np.ndarray  # (Q,)
    polygons_xz_um: list[np.ndarray]  # cross-section pieces, each (k, 2) in (x, z)
    polygon_layers: np.ndarray  # (len(polygons),) layer index of each piece


def _surface_line_on_plane(mesh: PrismMesh, positions: np.ndarray, surface: NodeSurface, y_cut: float):
    """(x, z) of the surface's material line at reference y = y_cut, ordered by reference x."""
    ref = mesh.positions_um
    if is_half_mesh(mesh):
        nodes = np.flatnonzero(mesh.node_on_symmetry_line & (mesh.node_surface == surface))
        order = np.argsort(ref[nodes, 0], kind="stable")
        nodes = nodes[order]
        return positions[nodes, 0], positions[nodes, 2]
    # Whole mesh: cross the surface triangles' edges with the plane y = y_cut (reference).
    if surface == NodeSurface.APICAL:
        tris = mesh.elements[mesh.element_has_exposed_apical_face][:, 3:]
    else:
        tris = mesh.elements[mesh.element_has_exposed_basal_face][:, :3]
    edges = np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]])
    edges = np.unique(np.sort(edges, axis=1), axis=0)
    ya, yb = ref[edges[:, 0], 1] - y_cut, ref[edges[:, 1], 1] - y_cut
    crossing = (ya * yb < 0) | ((ya == 0) & (yb != 0))
    edges, ya, yb = edges[crossing], ya[crossing], yb[crossing]
    t = ya / (ya - yb)  # (k,) parameter along the edge
    ref_x = ref[edges[:, 0], 0] + t * (ref[edges[:, 1], 0] - ref[edges[:, 0], 0])
    cur = positions[edges[:, 0]] + t[:, None] * (positions[edges[:, 1]] - positions[edges[:, 0]])
    order = np.argsort(ref_x, kind="stable")
    return cur[order, 0], cur[order, 2]


def _section_polygons(mesh: PrismMesh, positions: np.ndarray, y_cut: float):
    """Pieces of the material cross-section at reference y = y_cut, as (x, z) polygons."""
    ref = mesh.positions_um
    polygons: list[np.ndarray] = []
    layers: list[int] = []
    if is_half_mesh(mesh):
        on = mesh.node_on_symmetry_line
        for a, b in _LATERAL_EDGES:
            quad = mesh.elements[:, [a, b, b + 3, a + 3]]  # (E, 4)
            hit = np.all(on[quad], axis=1)
            for e in np.flatnonzero(hit):
                polygons.append(positions[quad[e]][:, [0, 2]])
                layers.append(int(mesh.element_layer[e]))
        return polygons, np.asarray(layers, dtype=np.int64)
    y = ref[mesh.elements, 1] - y_cut  # (E, 6)
    hit = (y.min(axis=1) < 0) & (y.max(axis=1) > 0)
    for e in np.flatnonzero(hit):
        nodes = mesh.elements[e]
        pts_ref, pts_cur = [], []
        for i, j in _PRISM_EDGES:
            yi, yj = y[e, i], y[e, j]
            if (yi < 0) != (yj < 0):
                t = yi / (yi - yj)
                pts_ref.append(ref[nodes[i]] + t * (ref[nodes[j]] - ref[nodes[i]]))
                pts_cur.append(positions[nodes[i]] + t * (positions[nodes[j]] - positions[nodes[i]]))
        if len(pts_ref) < 3:
            continue
        pr = np.asarray(pts_ref)[:, [0, 2]]
        # The reference prism is convex: order the points around their centre there.
        angle = np.arctan2(pr[:, 1] - pr[:, 1].mean(), pr[:, 0] - pr[:, 0].mean())
        polygons.append(np.asarray(pts_cur)[np.argsort(angle)][:, [0, 2]])
        layers.append(int(mesh.element_layer[e]))
    return polygons, np.asarray(layers, dtype=np.int64)


def midline_profile(mesh: PrismMesh, positions_um: np.ndarray | None = None) -> MidlineProfile:
    """The midline cross-section of the tissue at ``positions_um`` (default: the reference).

    For a half mesh the section is the symmetry plane y = 0 (its nodes keep y = 0); for a whole
    mesh it is the material plane through the middle of the reference y range.
    """
    positions = mesh.positions_um if positions_um is None else np.asarray(positions_um, dtype=float)
    y_cut = midline_y_um(mesh)
    ax, az = _surface_line_on_plane(mesh, positions, NodeSurface.APICAL, y_cut)
    bx, bz = _surface_line_on_plane(mesh, positions, NodeSurface.BASAL, y_cut)
    polygons, layers = _section_polygons(mesh, positions, y_cut)
    return MidlineProfile(y_cut, ax, az, bx, bz, polygons, layers)


def fold_depth_um(profile: MidlineProfile | np.ndarray) -> float:
    """Depth of the deepest dip of the apical midline profile (µm; 0 for a profile with none).

    For each interior point, the dip is how far it lies below the lower of the highest points
    on its left and on its right (the water a trough would hold): a fold, an indentation of the
    apical surface, gives a positive depth; a dome, a flat or a tilted surface gives 0.
    """
    z = profile.apical_z_um if isinstance(profile, MidlineProfile) else np.asarray(profile, float)
    if z.size < 3:
        return 0.0
    left = np.maximum.accumulate(z)
    right = np.maximum.accumulate(z[::-1])[::-1]
    return float(np.max(np.minimum(left, right) - z))


# ---------------------------------------------------------------------------------------------
# Figures
#
# The layout in inches (morphofold.plot.common): fixed margins for labels, colour bar and
# legend, and axes boxes whose sides follow the data's aspect.

_LEFT_IN, _RIGHT_IN, _TOP_IN, _BOTTOM_IN = 0.85, 1.25, 0.55, 0.95
_GAP_IN = 0.8  # between the top view and the section: x label and title


def _time_label(time_s: float | None) -> str:
    return "" if time_s is None else f"t = {time_s / SECONDS_PER_HOUR:.2f} h"


def _title(name: str | None, time_s: float | None) -> str:
    return "  —  ".join(p for p in (name, _time_label(time_s)) if p)


def draw_top_view(fig, ax, cax, mesh: PrismMesh, positions: np.ndarray, *, mirror: bool, cell_values, cell_label):
    """Draw the apical surface at ``positions`` (µm) from above into ``ax`` (colour bar in
    ``cax``): coloured by height z, or by ``cell_values`` (E,) labelled ``cell_label``; with its
    mirror image about y = 0 if ``mirror``; the midline section marked by a dashed line."""
    from matplotlib.tri import Triangulation

    exposed = mesh.element_has_exposed_apical_face
    tris = mesh.elements[exposed][:, 3:]  # (T, 3) apical triangles
    points = positions
    values_cell = None if cell_values is None else np.asarray(cell_values, float)[exposed]
    if mirror:
        n = points.shape[0]
        points = np.concatenate([points, points * np.array([1.0, -1.0, 1.0])])
        tris = np.concatenate([tris, tris[:, ::-1] + n])
        if values_cell is not None:
            values_cell = np.concatenate([values_cell, values_cell])
    # Painter's order: higher triangles are drawn last, so a fold that overhangs shows its top.
    order = np.argsort(points[tris, 2].mean(axis=1), kind="stable")
    tris = tris[order]
    tri = Triangulation(points[:, 0], points[:, 1], tris)
    if values_cell is None:
        z = points[np.unique(tris), 2]  # colour range of the apical surface only
        lo, hi = float(z.min()), float(z.max())
        if hi - lo < 0.5:  # a flat surface: no colour contrast from round-off-sized heights
            c = 0.5 * (lo + hi)
            lo, hi = c - 0.25, c + 0.25
        art = ax.tripcolor(tri, points[:, 2], shading="gouraud", cmap="viridis", vmin=lo, vmax=hi)
        label = "apical height z (µm)"
    else:
        art = ax.tripcolor(tri, facecolors=values_cell[order], cmap="magma", edgecolors="none")
        label = cell_label or "value"
    bar = fig.colorbar(art, cax=cax, label=label)
    bar.formatter.set_useOffset(False)
    x0, x1, y0, y1 = fit_box(data_limits(points[np.unique(tris)][:, :2]), ax)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_xlabel("x, DV axis (µm)")
    ax.set_ylabel("y, AP axis (µm)")
    ax.axhline(midline_y_um(mesh), color="white", lw=0.8, ls="--", alpha=0.8)
    ax.set_title("apical surface from above" + (" (simulated half and its mirror image)" if mirror else ""),
                 fontsize=10)


def section_points(profile: MidlineProfile) -> np.ndarray:
    """All (x, z) points (µm) of a midline section, for its axis limits."""
    parts = [np.column_stack([profile.apical_x_um, profile.apical_z_um]),
             np.column_stack([profile.basal_x_um, profile.basal_z_um]), *profile.polygons_xz_um]
    parts = [p for p in parts if p.size]
    return np.concatenate(parts) if parts else np.zeros((1, 2))


def _section_legend(fig, mesh: PrismMesh, profiles: Sequence[MidlineProfile]) -> None:
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    shown = np.unique(np.concatenate([p.polygon_layers for p in profiles]))
    colours = layer_colours(mesh)
    handles = [Patch(facecolor=colours[k], label=mesh.layer_names[k]) for k in shown]
    handles += [
        Line2D([], [], color=_APICAL_LINE, lw=1.4, label="apical surface"),
        Line2D([], [], color=_BASAL_LINE, lw=1.0, label="basal surface"),
    ]
    fig.legend(handles=handles, loc="lower center", bbox_to_anchor=(0.5, 0.0), ncol=len(handles),
               fontsize=8, frameon=False)


def draw_section(ax, mesh: PrismMesh, profile: MidlineProfile, limits: tuple[float, float, float, float]) -> None:
    """Draw a midline section into ``ax``: layers filled in their colours, the basal and apical
    lines on top, within ``limits`` (x0, x1, z0, z1; µm) widened to equal scale."""
    from matplotlib.collections import PolyCollection

    if profile.polygons_xz_um:
        palette = layer_colours(mesh)
        colours = [palette[k] for k in profile.polygon_layers]
        # edges in the face colour hide the hairline seams between neighbouring pieces
        ax.add_collection(
            PolyCollection(profile.polygons_xz_um, facecolors=colours, edgecolors=colours, linewidths=0.4)
        )
    ax.plot(profile.basal_x_um, profile.basal_z_um, color=_BASAL_LINE, lw=1.0)
    ax.plot(profile.apical_x_um, profile.apical_z_um, color=_APICAL_LINE, lw=1.4)
    x0, x1, z0, z1 = fit_box(limits, ax)
    ax.set_xlim(x0, x1)
    ax.set_ylim(z0, z1)
    ax.set_ylabel("z (µm)")


def plot_tissue(
    mesh: PrismMesh,
    positions_um: np.ndarray | None = None,
    *,
    time_s: float | None = None,
    name: str | None = None,
    cell_values: np.ndarray | None = None,
    cell_label: str | None = None,
    mirror: bool | None = None,
    width_in: float = 9.0,
):
    """A figure of the tissue: (a) the apical surface from above, (b) the midline cross-section.

    Parameters
    ----------
    mesh:
        The reference mesh (its tags give the surfaces, layers and symmetry line).
    positions_um:
        (N, 3) current node positions (default: the reference).
    time_s:
        Simulation time, shown in hours in the title.
    name:
        Scenario name for the title.
    cell_values, cell_label:
        (E,) per-element values to colour the top view by (e.g. ``von_mises_pa``) and the colour
        bar's label with its unit; default: colour by apical height z.
    mirror:
        Draw the mirrored half y < 0 in the top view; default: when the mesh is a half domain.
    width_in:
        Figure width in inches (the height follows the tissue's shape).

    Returns
    -------
    matplotlib.figure.Figure
        Save it with :func:`save_figure`.
    """
    positions = mesh.positions_um if positions_um is None else np.asarray(positions_um, dtype=float)
    mirror = is_half_mesh(mesh) if mirror is None else bool(mirror)
    profile = midline_profile(mesh, positions)
    top_xy = positions[:, :2] if not mirror else np.concatenate([positions[:, :2], positions[:, :2] * [1, -1]])
    tx0, tx1, ty0, ty1 = data_limits(top_xy)
    sec = data_limits(section_points(profile))
    plot_w = width_in - _LEFT_IN - _RIGHT_IN
    h_top = float(np.clip(plot_w * (ty1 - ty0) / (tx1 - tx0), 1.0, 2.0 * plot_w))
    h_sec = float(np.clip(plot_w * (sec[3] - sec[2]) / (sec[1] - sec[0]), 0.9, 2.0 * plot_w))
    height = _BOTTOM_IN + h_sec + _GAP_IN + h_top + _TOP_IN
    fig = new_figure(width_in, height)
    # fig.axes: [top view, section, colour bar]
    ax_top = add_axes(fig, _LEFT_IN, _BOTTOM_IN + h_sec + _GAP_IN, plot_w, h_top)
    ax_sec = add_axes(fig, _LEFT_IN, _BOTTOM_IN, plot_w, h_sec)
    cax = add_axes(fig, _LEFT_IN + plot_w + 0.15, _BOTTOM_IN + h_sec + _GAP_IN, 0.18, h_top)
    draw_top_view(fig, ax_top, cax, mesh, positions, mirror=mirror, cell_values=cell_values, cell_label=cell_label)
    draw_section(ax_sec, mesh, profile, sec)
    where = "y = 0, the symmetry line" if is_half_mesh(mesh) else f"y = {profile.y_um:.3g} µm"
    ax_sec.set_title(f"cross-section along the midline ({where})", fontsize=10)
    ax_sec.set_xlabel("x, DV axis (µm)")
    _section_legend(fig, mesh, [profile])
    fig.suptitle(_title(name, time_s) or "tissue", fontsize=12, y=1.0 - 0.12 / height)
    return fig


def plot_timeline(
    mesh: PrismMesh,
    snapshots: Sequence[tuple[float, np.ndarray]],
    *,
    name: str | None = None,
    width_in: float = 9.0,
):
    """Midline cross-sections at several times, one under the other, on the same scale.

    ``snapshots`` are ``(time_s, positions_um)`` pairs in time order.
    """
    if not snapshots:
        raise ValueError("plot_timeline needs at least one snapshot")
    profiles = [(t, midline_profile(mesh, p)) for t, p in snapshots]
    x0, x1, z0, z1 = data_limits(np.concatenate([section_points(pr) for _, pr in profiles]))
    plot_w = width_in - _LEFT_IN - 0.3
    row_h = float(np.clip(plot_w * (z1 - z0) / (x1 - x0), 0.8, plot_w))
    gap = 0.2
    height = _BOTTOM_IN + len(profiles) * row_h + (len(profiles) - 1) * gap + _TOP_IN
    fig = new_figure(width_in, height)
    for k, (t, pr) in enumerate(profiles):
        ax = add_axes(fig, _LEFT_IN, _BOTTOM_IN + (len(profiles) - 1 - k) * (row_h + gap), plot_w, row_h)
        draw_section(ax, mesh, pr, (x0, x1, z0, z1))
        ax.text(0.01, 0.95, _time_label(t), transform=ax.transAxes, va="top", fontsize=9,
                bbox={"facecolor": "white", "edgecolor": "none", "alpha": 0.7, "pad": 1.5})
        if k == len(profiles) - 1:
            ax.set_xlabel("x, DV axis (µm)")
        else:
            ax.tick_params(labelbottom=False)
    _section_legend(fig, mesh, [pr for _, pr in profiles])
    fig.suptitle((f"{name}: " if name else "") + "cross-section along the midline over time", fontsize=12,
                 y=1.0 - 0.12 / height)
    return fig


def save_figure(fig, path: str | os.PathLike[str], *, dpi: int = 130) -> Path:
    """Save a figure as PNG atomically (temporary file + rename); create the folder if needed."""
    from morphofold.io.atomic import atomic_path

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=dpi)
    return path


def save_tissue_picture(
    path: str | os.PathLike[str],
    mesh: PrismMesh,
    positions_um: np.ndarray | None = None,
    *,
    dpi: int = 130,
    **kwargs,
) -> Path:
    """:func:`plot_tissue` saved as a PNG at ``path`` (atomically)."""
    return save_figure(plot_tissue(mesh, positions_um, **kwargs), path, dpi=dpi)
