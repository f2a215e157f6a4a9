"""The error of a run against TissueFolding's outputs, against time (``morphofold compare-tissuefolding``)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from morphofold.analysis.tissuefolding_compare import Comparison

__all__ = ["plot_comparison"]


def plot_comparison(comparison: Comparison, path: str | os.PathLike[str], *, dpi: int = 120) -> Path:
    """Max and RMS node error (µm, log scale) and TissueFolding's shape change against time (h),
    with the tolerance line (fraction × shape change); written atomically as PNG."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from morphofold.io.atomic import atomic_path

    rows = comparison.rows
    t_h = np.array([r.time_s for r in rows]) / 3600.0
    floor = comparison.floor_um
    fig = Figure(figsize=(6.4, 4.0))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    # log axes: plot zero errors (step 0) at the floor so the line stays visible
    ax.semilogy(t_h, [max(r.max_error_um, floor * 1e-3) for r in rows], "o-", label="max node error")
    ax.semilogy(t_h, [max(r.rms_error_um, floor * 1e-3) for r in rows], "s--", label="RMS node error")
    ax.semilogy(t_h, [max(r.shape_change_um, floor) for r in rows], "k:", label="TissueFolding's shape change")
    ax.semilogy(t_h, [comparison.fraction * max(r.shape_change_um, floor) for r in rows], "r-", lw=0.8,
                label=f"tolerance ({comparison.fraction:g} × shape change)")
    ax.set_xlabel("time (h)")
    ax.set_ylabel("µm (after rigid alignment)")
    ax.set_title("run vs TissueFolding: " + ("within tolerance" if comparison.passed else "above tolerance"))
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize="small")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=dpi)
    return Path(path)
