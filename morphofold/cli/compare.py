"""``morphofold compare-tissuefolding``: a run against TissueFolding's own outputs, node by node.

Registered in morphofold.cli.main with one ``app.command``. The comparison itself is
morphofold.analysis.tissuefolding_compare (rigid Kabsch alignment per step, tolerance relative
to TissueFolding's own shape change). Exit codes: 0 within the tolerance at every compared
step, 1 above it, 2 bad input (a missing or malformed file: one line naming it).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from morphofold.cli.common import fail
from morphofold.cli.exit_codes import EXIT_ABOVE_TOLERANCE, EXIT_INPUT

__all__ = ["compare_tissuefolding", "EXIT_ABOVE_TOLERANCE", "EXIT_INPUT"]


def compare_tissuefolding(
    run_dir: Annotated[Path, typer.Argument(metavar="RUN_DIR", help="A morphofold run folder (series.pvd + frames).",
                                            show_default=False)],
    reference_dir: Annotated[Path, typer.Argument(metavar="REFERENCE_DIR",
                                                  help="TissueFolding's outputs: a folder with positions.csv "
                                                       "(step,time_s,node_id,x,y,z), or that file.",
                                                  show_default=False)],
    tolerance_fraction: Annotated[float, typer.Option("--tolerance-fraction", min=0.0,
                                                      help="Allowed max node error as a fraction of "
                                                           "TissueFolding's shape change at each step.")] = 0.01,
    plot: Annotated[Optional[Path], typer.Option("--plot", help="Write a PNG of the errors against time.",
                                                 show_default=False)] = None,
) -> None:
    """Per-step max / RMS node error after rigid alignment against TissueFolding's positions.

    Steps are matched by time (the run's output frames at TissueFolding's step times); nodes by
    each frame's input_node_id. Exit 0 within the tolerance, 1 above it, 2 bad input.
    """
    from rich.console import Console
    from rich.table import Table

    from morphofold.analysis.tissuefolding_compare import ComparisonInputError, compare_run_with_reference

    try:
        comparison = compare_run_with_reference(run_dir, reference_dir, fraction=tolerance_fraction)
    except (ComparisonInputError, OSError, ValueError) as exc:
        fail(str(exc))
    table = Table(title=f"{run_dir} vs TissueFolding {reference_dir}")
    for name in ("step", "time (h)", "max error (µm)", "RMS error (µm)", "TF shape change (µm)", "max / change"):
        table.add_column(name, justify="right")
    for r in comparison.rows:
        ratio = r.ratio(comparison.floor_um)
        style = "red" if ratio > comparison.fraction else None
        table.add_row(str(r.step), f"{r.time_s / 3600:.3f}", f"{r.max_error_um:.3e}", f"{r.rms_error_um:.3e}",
                      f"{r.shape_change_um:.3e}", f"{ratio:.2e}", style=style)
    console = Console(width=120)
    console.print(table)
    verdict = "within" if comparison.passed else "ABOVE"
    console.print(f"worst max error / shape change = {comparison.worst_ratio:.3e}: {verdict} the tolerance "
                  f"{comparison.fraction:g} ({len(comparison.rows)} steps compared)")
    if plot is not None:
        from morphofold.plot.compare import plot_comparison

        try:
            plot_comparison(comparison, plot)
        except OSError as exc:
            fail(f"{plot}: cannot write ({exc.strerror or exc})")
        console.print(f"wrote {plot}")
    if not comparison.passed:
        raise typer.Exit(EXIT_ABOVE_TOLERANCE)
