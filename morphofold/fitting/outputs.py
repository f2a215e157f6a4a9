"""What ``morphofold fit`` writes into its folder besides the evaluations: the convergence table
(CSV) and plot, the fitted scene (TOML), the growth map of the fit against the truth, and
``fit.json`` (what was fitted, the scenario hash, the result). Each file is written atomically.

The growth map is the mean planar area growth rate r_x + r_y (1/h) of each element over the
run's time span, summed over the scene's growth sources (as ``morphofold.simulation.setup``
builds them), on the reference mesh seen from the apical side: true, fitted, and their
difference; where the fitted keys are control values of grid maps, their control grids too
(true and fitted values along the grid's rows).
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from morphofold.config.loader import dump_scenario_toml, scenario_hash
from morphofold.config.schema import Scenario
from morphofold.fitting.driver import FitResult, IterationRow
from morphofold.io.atomic import atomic_write_bytes, atomic_write_text

__all__ = ["FIT_JSON", "CONVERGENCE_CSV", "CONVERGENCE_PNG", "FITTED_TOML", "GROWTH_MAP_PNG", "convergence_csv_text",
           "write_fit_record", "write_outputs", "mean_planar_growth_per_h", "control_grids"]

FIT_JSON = "fit.json"
CONVERGENCE_CSV = "convergence.csv"
CONVERGENCE_PNG = "convergence.png"
FITTED_TOML = "fitted.toml"
GROWTH_MAP_PNG = "growth_map.png"


def convergence_csv_text(rows: Sequence[IterationRow], keys: Sequence[str]) -> str:
    """One line per iteration: iteration, evaluations, objective, projected_gradient, the values."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["iteration", "evaluations", "objective", "projected_gradient", *keys])
    for r in rows:
        w.writerow([r.iteration, r.evaluations, repr(r.objective), repr(r.projected_gradient),
                    *(repr(r.values[k]) for k in keys)])
    return buf.getvalue()


def write_fit_record(out: Path, scene: Scenario, source: str, status: str, result: FitResult | None = None,
                     extra: dict | None = None) -> Path:
    """``fit.json``: the scene's hash and [fit] section, the status and (when done) the result."""
    record: dict = {
        "format": "morphofold-fit",
        "scene": source,
        "scenario_hash": scenario_hash(scene),
        "fit": scene.fit.model_dump(mode="json") if scene.fit is not None else None,
        "status": status,
    }
    if result is not None:
        record["result"] = {"values": result.values, "objective": result.objective if math.isfinite(result.objective) else None,
                            "iterations": len(result.rows) - 1, "evaluations": result.evaluations,
                            "replayed": result.replayed, "converged": result.converged, "message": result.message}
    record.update(extra or {})
    path = out / FIT_JSON
    atomic_write_text(path, json.dumps(record, indent=2) + "\n")
    return path


def _png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    return buf.getvalue()


def convergence_figure(rows: Sequence[IterationRow], truth: dict[str, float] | None):
    """J and the projected gradient per iteration (log scales); with a truth, the relative L2
    error of the parameters too."""
    from morphofold.plot.common import new_figure

    panels = 3 if truth else 2
    fig = new_figure(4.0 * panels, 3.2)
    it = [r.iteration for r in rows]
    axes = [fig.add_subplot(1, panels, i + 1) for i in range(panels)]
    axes[0].semilogy(it, [max(r.objective, 1e-300) for r in rows], "o-")
    axes[0].set(xlabel="iteration", ylabel="objective J", title="objective")
    axes[1].semilogy(it, [max(r.projected_gradient, 1e-300) for r in rows], "o-", color="C1")
    axes[1].set(xlabel="iteration", ylabel="max |projected dJ/du|", title="projected gradient (scaled)")
    if truth:
        keys = list(truth)
        t = np.array([truth[k] for k in keys])
        err = [np.linalg.norm(np.array([r.values[k] for k in keys]) - t) / max(np.linalg.norm(t), 1e-300) for r in rows]
        axes[2].semilogy(it, np.maximum(err, 1e-300), "o-", color="C2")
        axes[2].set(xlabel="iteration", ylabel="|v - v_true| / |v_true|", title="parameters against the truth")
    for ax in axes:
        ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    return fig


def mean_planar_growth_per_h(scene: Scenario, mesh) -> np.ndarray:
    """(E,) mean of r_x + r_y (1/h) of every element over the run's time span, summed over the
    growth sources, evaluated on the reference mesh."""
    from morphofold.growth.base import GrowthContext
    from morphofold.simulation.setup import growth_sources

    t0, t1 = scene.time.start_s, scene.time.end_s
    x = mesh.positions_um
    centres = x[mesh.elements].mean(axis=1)  # (E, 3)
    lo, hi = x[:, :2].min(axis=0), x[:, :2].max(axis=0)
    rel = (centres[:, :2] - lo) / np.maximum(hi - lo, 1e-300)
    # a pinned map reads the positions pinned at the start: the reference ones
    ctx = GrowthContext(t0, t1, mesh.num_elements, rel, element_centres_um=centres, pinned_centres_rel=rel)
    total = np.zeros(mesh.num_elements)
    for source in growth_sources(scene, mesh):
        planar = source.growth(ctx)
        if planar is not None:
            total += (planar.rates_per_s[:, 0] + planar.rates_per_s[:, 1]) * planar.duration_s * 3600.0 / (t1 - t0)
    return total


def control_grids(scene: Scenario, keys: Sequence[str]) -> dict[int, np.ndarray]:
    """{i: (k, m) control grid of ``growth[i]``} for the grid maps whose control values are among
    ``keys`` (``growth[i].control[a,b]``), as ``scene`` holds them."""
    from morphofold.sensitivity.parameters import parse_key

    out = {}
    for key in keys:
        path = parse_key(key)
        if len(path) == 5 and path[0] == "growth" and path[2] == "control" and path[1] not in out:
            out[path[1]] = np.asarray(scene.growth[path[1]].control, float)
    return out


def growth_map_figure(mesh, true_map: np.ndarray, fitted_map: np.ndarray,
                      grids: dict[int, tuple[np.ndarray, np.ndarray]] | None = None):
    """Three top views of the apical faces: the true map, the fitted one, fitted - true (1/h);
    with ``grids`` ({i: (true (k, m), fitted (k, m))}), below them the control values of each
    grid along the relative x of its rows, one line per column (relative y), true and fitted."""
    from matplotlib.tri import Triangulation

    from morphofold.plot.common import new_figure

    top = np.flatnonzero(mesh.element_has_exposed_apical_face)
    tris = mesh.elements[top][:, 3:]  # (F, 3) apical triangles
    x = mesh.positions_um
    tri = Triangulation(x[:, 0], x[:, 1], tris)
    lo, hi = x[:, :2].min(axis=0), x[:, :2].max(axis=0)
    # a long strip gets one map per row (side by side they would be slivers), anything else a row of three
    stacked = (hi[0] - lo[0]) > 3.0 * (hi[1] - lo[1])
    map_rows, map_cols = (3, 1) if stacked else (1, 3)
    map_height = 0.45 + 9.0 * (hi[1] - lo[1]) / (hi[0] - lo[0]) if stacked else 3.6
    heights = [map_height] * map_rows + ([3.4] if grids else [])
    fig = new_figure(13.0 if not stacked else 9.0, sum(heights) + 0.3)
    spec = fig.add_gridspec(len(heights), map_cols, height_ratios=heights)
    vmin, vmax = float(min(true_map[top].min(), fitted_map[top].min())), float(max(true_map[top].max(), fitted_map[top].max()))
    diff = fitted_map[top] - true_map[top]
    dmax = float(max(np.abs(diff).max(), 1e-12))
    for i, (values, title, kw) in enumerate([
        (true_map[top], "true growth (r_x + r_y, 1/h)", {"vmin": vmin, "vmax": vmax, "cmap": "viridis"}),
        (fitted_map[top], "fitted growth (1/h)", {"vmin": vmin, "vmax": vmax, "cmap": "viridis"}),
        (diff, "fitted - true (1/h)", {"vmin": -dmax, "vmax": dmax, "cmap": "RdBu_r"}),
    ]):
        ax = fig.add_subplot(spec[i, 0] if stacked else spec[0, i])
        pc = ax.tripcolor(tri, facecolors=values, edgecolors="none", **kw)
        for true_grid, _ in (grids or {}).values():  # the control grid's nodes over the box
            k, m = true_grid.shape
            gx, gy = np.meshgrid(np.linspace(lo[0], hi[0], k), np.linspace(lo[1], hi[1], m), indexing="ij")
            ax.plot(gx.ravel(), gy.ravel(), "+", color="r", ms=7, mew=1.2, clip_on=False)
        ax.set_aspect("equal")
        ax.set(title=title + (" + control nodes" if grids and i == 0 else ""), xlabel="x (µm)", ylabel="y (µm)")
        fig.colorbar(pc, ax=ax, shrink=0.9 if stacked else 0.8, pad=0.02)
    if grids:
        ax = fig.add_subplot(spec[len(heights) - 1, :])
        for n, (index, (true_grid, fitted_grid)) in enumerate(grids.items()):
            k, m = true_grid.shape
            x_rel = np.linspace(0.0, 1.0, k)
            for b in range(m):
                color = f"C{(n * m + b) % 10}"
                y_rel = b / (m - 1) if m > 1 else 0.0
                ax.plot(x_rel, true_grid[:, b], "-", color=color, lw=3, alpha=0.45,
                        label=f"growth[{index}] true, y_rel = {y_rel:g}")
                ax.plot(x_rel, fitted_grid[:, b], "o--", color=color, mfc="none",
                        label=f"growth[{index}] fitted, y_rel = {y_rel:g}")
        ax.set(xlabel="relative x of the control grid's rows (DV)", ylabel="control value (rate multiplier)",
               title="control grid: true (thick) and fitted (circles)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    return fig


def write_outputs(out: Path, scene: Scenario, result: FitResult, *, with_parameters, data_dir=None) -> list[Path]:
    """The fitted scene, the convergence table and plot, and (with a truth) the growth map."""
    assert scene.fit is not None
    keys = scene.fit.keys
    written = []
    fitted = with_parameters(scene, result.values)
    header = (f"# fitted by morphofold fit: J = {result.objective:.6g} after {max(len(result.rows) - 1, 0)} iterations "
              f"({result.evaluations} runs)\n")
    path = out / FITTED_TOML
    atomic_write_text(path, header + dump_scenario_toml(fitted))
    written.append(path)
    path = out / CONVERGENCE_CSV
    atomic_write_text(path, convergence_csv_text(result.rows, keys))
    written.append(path)
    truth = {p.key: p.truth for p in scene.fit.parameters} if scene.fit.has_truth else None
    if result.rows:
        path = out / CONVERGENCE_PNG
        atomic_write_bytes(path, _png(convergence_figure(result.rows, truth)))
        written.append(path)
    if truth is not None:
        from morphofold.simulation.setup import build_mesh

        mesh = build_mesh(scene, data_dir=data_dir)
        true_map = mean_planar_growth_per_h(with_parameters(scene, truth), mesh)
        fitted_map = mean_planar_growth_per_h(fitted, mesh)
        true_scene = with_parameters(scene, truth)
        grids = {i: (g, control_grids(fitted, keys)[i]) for i, g in control_grids(true_scene, keys).items()}
        path = out / GROWTH_MAP_PNG
        atomic_write_bytes(path, _png(growth_map_figure(mesh, true_map, fitted_map, grids)))
        written.append(path)
    return written
