"""Kymograph of the tracked folds (as the paper's Supplementary Fig. 4E): the current x (the
position across the folds, µm) of the apical midline points of each fold over time, one colour
per track (``morphofold.analysis.fold_tracks``).

Per track: its midline points at every frame it is observed in (dots; hollow where it is only
*kept* by the hysteresis distance), one line through the x of its deepest point (bridged gaps
included), a dashed segment to the survivor where it merged, and its id written at its birth.
Colours are :func:`morphofold.plot.folds.fold_colour` of the *track id* (the indentation maps
colour the region ids of one frame, which are not track ids).

Agg canvas, no pyplot (as ``morphofold.plot.tissue``); times in h, x in µm.
"""

from __future__ import annotations

import numpy as np

from morphofold.analysis.fold_tracks import DETECTED, FoldTracks
from morphofold.plot.common import add_axes, new_figure
from morphofold.plot.folds import fold_colour

__all__ = ["draw_track_kymograph", "plot_track_kymograph", "track_label"]


def track_label(tracks: FoldTracks, track_id: int) -> str:
    """Legend text of one track: id, birth and end times (h), what it merged into."""
    tr = tracks.tracks[track_id]
    t = tracks.times_h
    text = f"track {tr.track_id}: {t[tr.frames[0]]:g}-{t[tr.frames[-1]]:g} h"
    if tr.merged_into is not None:
        text += f", merged into {tr.merged_into}"
    return text


def draw_track_kymograph(ax, tracks: FoldTracks) -> list:
    """Draw the tracks on ``ax``; returns the tracks' lines (one ``Line2D`` per track, labelled
    ``track <id>: ...``)."""
    t = tracks.times_h
    lines = []
    for tr in tracks.tracks:
        colour = fold_colour(tr.track_id)
        for kind, face in ((DETECTED, colour), ("kept", "none")):
            pts = [(t[k], x) for k, o in zip(tr.frames, tr.observations) if o.kind == kind for x in o.points_x_um]
            if pts:
                p = np.asarray(pts)
                ax.scatter(p[:, 0], p[:, 1], s=4, facecolors=face, edgecolors=colour, linewidths=0.5, zorder=2)
        alive = tr.alive_frames()
        # the line through the deepest point; a bridged frame has no observation, so the line
        # joins its neighbours there
        seen = dict(zip(tr.frames, tr.observations))
        xs = [(t[k], seen[k].x_um) for k in alive if k in seen]
        (line,) = ax.plot([p[0] for p in xs], [p[1] for p in xs], color=colour, lw=1.4, marker="o", ms=2.5, zorder=3,
                          label=track_label(tracks, tr.track_id))
        lines.append(line)
        if tr.merged_into is not None and tr.merged_at is not None:
            into = tracks.tracks[tr.merged_into]
            k = tr.merged_at
            if k in into.frames:
                x_into = into.observations[into.frames.index(k)].x_um
                ax.plot([xs[-1][0], t[k]], [xs[-1][1], x_into], color=colour, lw=1.0, ls="--", zorder=3)
        ax.annotate(str(tr.track_id), xy=xs[0], xytext=(-4, 3), textcoords="offset points", ha="right",
                    fontsize=8, color=colour, fontweight="bold")
    return lines


def plot_track_kymograph(tracks: FoldTracks, *, name: str | None = None, title: str | None = None,
                         width_in: float = 7.5, height_in: float = 4.4):
    """The figure: the tracks over time with a legend (module docstring); ``name`` (the run's)
    heads the default title."""
    fig = new_figure(width_in, height_in)
    ax = add_axes(fig, 0.8, 0.6, width_in - 3.3, height_in - 1.3)
    lines = draw_track_kymograph(ax, tracks)
    ax.set_xlabel("time (h)")
    ax.set_ylabel("x, DV position of fold midline nodes (µm)")
    p = tracks.parameters
    if lines:
        ax.legend(handles=lines, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, frameon=False)
    else:
        ax.text(0.5, 0.5, "no folds at the midline", transform=ax.transAxes, ha="center", va="center")
    if tracks.times_h.size:
        pad = 0.03 * max(float(np.ptp(tracks.times_h)), 1.0)
        ax.set_xlim(tracks.times_h[0] - pad, tracks.times_h[-1] + pad)
    head = f"{name}: " if name else ""
    ax.set_title(title or f"{head}{len(lines)} fold track(s) at the midline\ndetection {p.threshold_um:g} µm, "
                          f"kept to {p.keep:g} µm (hollow dots), gaps of {p.max_gap_frames} frame(s) bridged",
                 fontsize=9)
    return fig
