"""The pictures of one run's output folder: what ``morphofold plot DIR`` draws for a run.

For each chosen time (default: the first, middle and last frames):

* ``tissue_at_<t>h.png``: the 3D views of ``morphofold.plot.views3d`` (pyvista), two per row:
  the apical surface coloured by ``field`` (default height z), the cut along the midline with
  its layers, the basal surface from below, and the fold regions; one camera, colour map and
  scalar range for all the times (computed from every frame of the run), so the pictures of
  one run compare frame to frame;
* ``indentation_at_<t>h.png``: the apical indentation map (Fig. 3Aii);
* ``strain_at_<t>h.png``: elastic strain along DV and AP (Fig. S6B), when the frames have
  ``elastic_strain``;

and once: ``kymograph.png`` (the folds tracked over every frame, Fig. S4E,
``morphofold.plot.fold_tracks``) and ``summary.png``
(three times side by side: top view, cross-section, indentation map; the fold count and the
score in the titles); on request (``animation``) a GIF of the apical surface over every frame.
Each picture carries a small line saying what computed the run (engine, linear solver, MPI
ranks, versions: ``morphofold.plot.caption``), from the run's ``summary.json``.
The indentation and strain maps, the kymograph and the summary sheet stay matplotlib charts.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from morphofold.analysis.folds import DEFAULT_THRESHOLD_UM
from morphofold.analysis.run import RunFolder, TimeAnalysis, analyze_time, open_run, track_run
from morphofold.analysis.strain import strain_maps_from_cell_data
from morphofold.io.provenance import provenance_caption, read_provenance
from morphofold.plot.caption import caption_figure, caption_image
from morphofold.plot.common import add_axes, data_limits, is_half_mesh, new_figure
from morphofold.plot.fold_tracks import plot_track_kymograph
from morphofold.plot.folds import draw_indentation_map, plot_indentation_map, plot_strain_maps
from morphofold.plot.tissue import draw_section, draw_top_view, midline_profile, save_figure, section_points

__all__ = ["default_frames", "plot_run", "plot_summary_sheet", "run_view_spec", "save_run_animation"]


def default_frames(run: RunFolder, times_h: Sequence[float] | None) -> list[int]:
    """Frame numbers of ``times_h`` (nearest frames), default the first, middle and last."""
    if times_h:
        return sorted({run.frame_for(float(t)) for t in times_h})
    n = len(run.frames)
    return sorted({0, (n - 1) // 2, n - 1})


def _score_text(t: TimeAnalysis) -> str:
    text = f"{len(t.folds)} fold(s) at the midline"
    if t.score is not None:
        text += f", score {t.score.score_percent:.0f} %"
    return text


def plot_summary_sheet(run: RunFolder, analyses: Sequence[TimeAnalysis], *, width_in: float = 13.0):
    """Top view (height), midline section and indentation map at (up to) three times."""
    analyses = list(analyses)[-3:] if len(analyses) > 3 else list(analyses)
    mesh = run.mesh
    mirror = is_half_mesh(mesh)
    pos = [run.read(t.frame)[0] for t in analyses]
    xy = np.concatenate([p[:, :2] for p in pos])
    if mirror:
        xy = np.concatenate([xy, xy * [1, -1]])
    tx0, tx1, ty0, ty1 = data_limits(xy)
    profiles = [midline_profile(mesh, p) for p in pos]
    sec = data_limits(np.concatenate([section_points(pr) for pr in profiles]))
    ncol = len(analyses)
    left, gap_x, right = 0.8, 1.25, 0.9
    col_w = (width_in - left - right - (ncol - 1) * gap_x) / ncol
    h_top = float(np.clip(col_w * (ty1 - ty0) / (tx1 - tx0), 0.8, 1.5 * col_w))
    h_sec = float(np.clip(col_w * (sec[3] - sec[2]) / (sec[1] - sec[0]), 0.6, col_w))
    bottom, gap_y, top = 0.55, 0.75, 0.95
    height = bottom + 2 * h_top + h_sec + 2 * gap_y + top
    fig = new_figure(width_in, height)
    for c, (t, p, pr) in enumerate(zip(analyses, pos, profiles)):
        x_left = left + c * (col_w + gap_x)
        ax_top = add_axes(fig, x_left, bottom + h_top + h_sec + 2 * gap_y, col_w, h_top)
        cax = add_axes(fig, x_left + col_w + 0.05, bottom + h_top + h_sec + 2 * gap_y, 0.1, h_top)
        draw_top_view(fig, ax_top, cax, mesh, p, mirror=mirror, cell_values=None, cell_label=None)
        cax.tick_params(labelsize=7)
        cax.yaxis.label.set_fontsize(7)
        ax_top.set_title(f"t = {t.time_h:.2f} h: from above", fontsize=9)
        ax_sec = add_axes(fig, x_left, bottom + h_top + gap_y, col_w, h_sec)
        draw_section(ax_sec, mesh, pr, sec)
        for f in t.folds:
            ax_sec.axvline(f.x_um, color="black", lw=0.5, ls=":")
        ax_sec.set_xlabel("x, DV axis (µm)", fontsize=8)
        ax_sec.set_title("midline cross-section", fontsize=9)
        ax_map = add_axes(fig, x_left, bottom, col_w, h_top)
        draw_indentation_map(ax_map, mesh, p, t.detection, mirror=mirror, legend=False)
        ax_map.set_title(f"indentation map: {_score_text(t)}", fontsize=9)
        for ax in (ax_top, ax_sec, ax_map):
            ax.tick_params(labelsize=7)
            ax.xaxis.label.set_fontsize(8)
            ax.yaxis.label.set_fontsize(8)
    final = analyses[-1]
    score = "no experimental positions given" if final.score is None else (
        f"fold-position score {final.score.score_percent:.1f} % at {final.time_h:.2f} h "
        f"({final.score.missing_count} missing, {len(final.score.extra)} extra)")
    fig.suptitle(f"{run.name}: {score}", fontsize=12, y=1.0 - 0.15 / height)
    return fig


def run_view_spec(run: RunFolder, *, field: str = "height", window_size: tuple[int, int] | None = None):
    """The :class:`~morphofold.plot.views3d.ViewSpec` of every frame of ``run``: one camera and
    one scalar range for all its 3D pictures."""
    from morphofold.plot.views3d import DEFAULT_WINDOW, ViewSpec

    states = (run.read(k) for k in range(len(run.frames)))
    return ViewSpec.from_states(run.mesh, states, field=field, window_size=window_size or DEFAULT_WINDOW)


def save_run_animation(run_dir: str | os.PathLike[str], path: str | os.PathLike[str], *, field: str = "height",
                       frame_duration_s: float = 0.4) -> Path:
    """An animated GIF of the apical surface over every frame of the run at ``run_dir``."""
    from morphofold.plot.views3d import save_animation

    run = open_run(run_dir)
    states = [(f.time_s, *run.read(k)) for k, f in enumerate(run.frames)]
    return save_animation(path, run.mesh, states, name=run.name, field=field, frame_duration_s=frame_duration_s)


def _stamp(time_h: float) -> str:
    return f"{time_h:.2f}h"


def plot_run(
    run_dir: str | os.PathLike[str],
    *,
    times_h: Sequence[float] | None = None,
    out_dir: str | os.PathLike[str] | None = None,
    experimental_positions: Sequence[float] | None = None,
    threshold_um: float = DEFAULT_THRESHOLD_UM,
    dpi: int = 150,
    field: str = "height",
    animation: str | os.PathLike[str] | None = None,
) -> list[Path]:
    """Draw the pictures of a run folder (module docstring) into ``out_dir`` (default
    ``run_dir/pictures``); returns the files written. ``field``: what the 3D apical and basal
    views are coloured by (``morphofold.plot.views3d.FIELDS``); ``animation``: also write a GIF
    of the apical surface over all frames at this path."""
    from morphofold.analysis.run import _check_experimental
    from morphofold.plot.views3d import FIELDS, TissueRenderer, save_png

    run = open_run(run_dir)
    caption = provenance_caption(read_provenance(run.path))  # engine, ranks, versions
    experimental = _check_experimental(experimental_positions)
    out = Path(out_dir) if out_dir is not None else run.path / "pictures"
    if field not in FIELDS:
        raise ValueError(f"unknown picture field {field!r}; choose one of {', '.join(FIELDS)}")
    if animation is not None and Path(animation).suffix.lower() != ".gif":
        raise ValueError(f"--animation {animation}: animations are written as GIF (the name must end in .gif)")
    frames = default_frames(run, times_h)
    analyses = [analyze_time(run, k, threshold_um=threshold_um, experimental=experimental) for k in frames]
    try:  # reads every frame: fails here, before any picture, on a field the frames lack
        spec = run_view_spec(run, field=field)
    except ValueError as exc:
        raise ValueError(f"{run.path}: {exc}") from None
    written: list[Path] = []
    renderer = TissueRenderer(run.mesh, spec)
    for t in analyses:
        positions, cell = run.read(t.frame)
        stamp = _stamp(t.time_h)
        image = renderer.sheet(positions, cell, time_s=t.time_h * 3600.0, name=run.name,
                               element_fold=t.detection.element_fold, fold_threshold_um=threshold_um)
        written.append(save_png(caption_image(image, caption), out / f"tissue_at_{stamp}.png"))
        fig = plot_indentation_map(run.mesh, positions, t.detection)
        fig.suptitle(f"{run.name} — t = {t.time_h:.2f} h: {_score_text(t)}", fontsize=11)
        written.append(save_figure(caption_figure(fig, caption), out / f"indentation_at_{stamp}.png", dpi=dpi))
        maps = strain_maps_from_cell_data(cell)
        if maps is not None:
            fig = plot_strain_maps(run.mesh, positions, maps, title=f"{run.name} — t = {t.time_h:.2f} h: "
                                                                    "accumulated elastic strain")
            written.append(save_figure(caption_figure(fig, caption), out / f"strain_at_{stamp}.png", dpi=dpi))
    tracks = track_run(run, range(len(run.frames)), threshold_um=threshold_um)
    written.append(save_figure(caption_figure(plot_track_kymograph(tracks, name=run.name), caption),
                               out / "kymograph.png", dpi=dpi))
    written.append(save_figure(caption_figure(plot_summary_sheet(run, analyses), caption), out / "summary.png", dpi=dpi))
    renderer.close()
    if animation is not None:
        written.append(save_run_animation(run.path, animation, field=field))
    return written
