"""Score heat map of a parameter sweep (the layout of Fig. S4/S5: one cell per parameter pair).

Reads the sweep folder the sweep branch writes (common contract): ``sweep.json`` with
``"parameters"`` (dotted scenario keys), ``cases.csv`` (columns ``case``, ``status``, one per
parameter, ``score_percent``, ``fold_count``, ...) and the case folders ``case-<id>/`` (normal
run output folders). The grid is spanned by the first two parameters (a single parameter gives
one row); a cell is coloured by ``score_percent`` (0 % green .. 300 % red; grey: no score), with
the score and fold count written in it. When the grid is small enough (at most
``thumbnail_limit`` cells) and a case folder has frames, the cell also shows that case's apical
indentation map at its last frame, detected again here.
"""

from __future__ import annotations

import csv
import json
import math
import os
import textwrap
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from morphofold.io.atomic import OutputDirError

__all__ = ["SWEEP_JSON", "CASES_CSV", "SweepTable", "read_sweep", "plot_sweep", "plot_sweep_dir"]

SWEEP_JSON = "sweep.json"
CASES_CSV = "cases.csv"
MAX_SCORE_PERCENT = 300.0


@dataclass(frozen=True)
class SweepTable:
    """A sweep folder's parameters and cases (rows of cases.csv as dicts of strings)."""

    path: Path
    parameters: list[str]
    cases: list[dict[str, str]]


def read_sweep(sweep_dir: str | os.PathLike[str]) -> SweepTable:
    """Read ``sweep.json`` and ``cases.csv``; OutputDirError naming the file and what is wrong."""
    path = Path(sweep_dir)
    meta_path, cases_path = path / SWEEP_JSON, path / CASES_CSV
    try:
        meta = json.loads(meta_path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise OutputDirError(f"{path}: not a sweep folder (no {SWEEP_JSON})") from None
    except json.JSONDecodeError as err:
        raise OutputDirError(f"{meta_path}: not valid JSON: {err}") from None
    params = meta.get("parameters") if isinstance(meta, dict) else None
    if not isinstance(params, list) or not params or not all(isinstance(p, str) for p in params):
        raise OutputDirError(f"{meta_path}: key 'parameters' must be a non-empty list of dotted scenario keys")
    if not cases_path.is_file():
        raise OutputDirError(f"{path}: sweep folder without {CASES_CSV}")
    with open(cases_path, newline="", encoding="utf-8") as f:
        reader = csv.DictReader(f)
        missing = [c for c in ("case", "status", *params[:2]) if c not in (reader.fieldnames or [])]
        if missing:
            raise OutputDirError(f"{cases_path}: column {missing[0]!r} missing")
        cases = list(reader)
    return SweepTable(path, list(params), cases)


def _value(text: str):
    try:
        v = float(text)
    except (TypeError, ValueError):
        return str(text)
    return v


def _axis(values: list) -> list:
    unique = sorted(set(values), key=lambda v: (isinstance(v, str), v))
    return unique


def _score(text: str | None) -> float | None:
    try:
        v = float(text) if text not in (None, "") else None
    except ValueError:
        return None
    return v if v is not None and math.isfinite(v) else None


def plot_sweep(table: SweepTable, *, thumbnails: bool = True, thumbnail_limit: int = 36, cell_in: float = 1.9):
    """The score heat map of a sweep (module docstring)."""
    from matplotlib.colors import LinearSegmentedColormap, Normalize

    from morphofold.plot.common import add_axes, new_figure

    px = table.parameters[0]
    py = table.parameters[1] if len(table.parameters) > 1 else None
    xs = _axis([_value(c[px]) for c in table.cases])
    ys = _axis([_value(c[py]) for c in table.cases]) if py else [None]
    grid = np.full((len(ys), len(xs)), np.nan)
    cell_case: dict[tuple[int, int], dict[str, str]] = {}
    for c in table.cases:
        i = ys.index(_value(c[py])) if py else 0
        j = xs.index(_value(c[px]))
        cell_case[(i, j)] = c
        s = _score(c.get("score_percent"))
        if s is not None and c.get("status") == "done":
            grid[i, j] = s
    left, right, bottom, top = 1.3, 1.4, 1.0, 0.7
    width = left + cell_in * len(xs) + right
    # the title names both parameters (long dotted keys): wrap it to the figure's width
    # (about 12 characters per inch at 11 pt) and make room for its lines
    title = textwrap.fill(f"{table.path.name}: fold-position score over {px}" + (f" × {py}" if py else ""),
                          width=max(30, int(12 * width)))
    top += 0.2 * title.count("\n")
    height = bottom + cell_in * len(ys) + top
    fig = new_figure(width, height)
    ax = add_axes(fig, left, bottom, cell_in * len(xs), cell_in * len(ys))
    cmap = LinearSegmentedColormap.from_list("score", ["#1a9850", "#fee08b", "#d73027"]).with_extremes(bad="#bdbdbd")
    norm = Normalize(0.0, MAX_SCORE_PERCENT)
    ax.imshow(np.ma.masked_invalid(grid), cmap=cmap, norm=norm, origin="lower",
                      extent=(-0.5, len(xs) - 0.5, -0.5, len(ys) - 0.5), aspect="auto",
                      alpha=0.55 if thumbnails else 1.0)
    ax.set_xticks(range(len(xs)), [f"{v:g}" if isinstance(v, float) else str(v) for v in xs])
    ax.set_yticks(range(len(ys)), [f"{v:g}" if isinstance(v, float) else str(v) for v in ys] if py else [""])
    ax.set_xlabel(px)
    ax.set_ylabel(py or "")
    show_thumbs = thumbnails and len(xs) * len(ys) <= thumbnail_limit
    for (i, j), c in cell_case.items():
        s = grid[i, j]
        status = c.get("status", "")
        label = f"{s:.0f} %" if np.isfinite(s) else (status or "no score")
        folds = c.get("fold_count", "")
        if folds not in ("", None) and status == "done":
            label += f"\n{folds} fold" + ("" if folds == "1" else "s")
        if show_thumbs and status == "done":
            _thumbnail(fig, ax, table.path / f"case-{c['case']}", j, i, len(xs), len(ys))
        ax.text(j, i - 0.5 + 0.04, label, ha="center", va="bottom", fontsize=8, zorder=5,
                bbox={"facecolor": "white", "edgecolor": "none", "alpha": 0.75, "pad": 1.0})
    for k in range(1, len(xs)):
        ax.axvline(k - 0.5, color="white", lw=1.5)
    for k in range(1, len(ys)):
        ax.axhline(k - 0.5, color="white", lw=1.5)
    cax = add_axes(fig, left + cell_in * len(xs) + 0.25, bottom, 0.2, cell_in * len(ys))
    from matplotlib.cm import ScalarMappable

    # an opaque bar even when the cells are drawn translucent under thumbnails
    fig.colorbar(ScalarMappable(norm=norm, cmap=cmap), cax=cax, label="fold-position score (%)")
    fig.suptitle(title, fontsize=11, y=1.0 - 0.15 / height, va="top")
    return fig


def _thumbnail(fig, ax, case_dir: Path, j: int, i: int, nx: int, ny: int) -> None:
    """The case's apical indentation map at its last frame inside cell (i, j); skipped quietly
    when the case folder cannot be read (the cell keeps its colour and text)."""
    from morphofold.analysis.run import analyze_time, open_run
    from morphofold.plot.folds import draw_indentation_map

    try:
        run = open_run(case_dir)
        t = analyze_time(run, len(run.frames) - 1, threshold_um=3.0, experimental=None)
        positions, _ = run.read(t.frame)
    except (OSError, ValueError):
        return
    box = ax.get_position()
    w, h = box.width / nx, box.height / ny
    inset = fig.add_axes((box.x0 + (j + 0.06) * w, box.y0 + (i + 0.22) * h, 0.88 * w, 0.72 * h))
    draw_indentation_map(inset, run.mesh, positions, t.detection, legend=False, labels=False)
    inset.set_axis_off()


def plot_sweep_dir(sweep_dir: str | os.PathLike[str], *, out_dir: str | os.PathLike[str] | None = None,
                   dpi: int = 150) -> list[Path]:
    """Read a sweep folder and write ``score_map.png`` into ``out_dir`` (default
    ``sweep_dir/pictures``)."""
    from morphofold.plot.tissue import save_figure

    table = read_sweep(sweep_dir)
    out = Path(out_dir) if out_dir is not None else table.path / "pictures"
    return [save_figure(plot_sweep(table), out / "score_map.png", dpi=dpi)]
