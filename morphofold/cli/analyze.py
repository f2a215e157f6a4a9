"""``morphofold analyze DIR`` (fold detection and scores of a run, section 3 of the spec) and
``morphofold plot DIR`` (pictures of a run, or a sweep's score map). Bad input: one line on
stderr, exit code 2."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from morphofold.cli.common import DebugOption, fail, guard

__all__ = ["analyze", "plot"]


def _floats(text: str | None, what: str) -> tuple[float, ...] | None:
    """Comma-separated numbers of an option, or exit 2 with one line."""
    if text is None:
        return None
    from morphofold.analysis.score import parse_positions

    try:
        return parse_positions(text)
    except ValueError as exc:
        fail(f"{what} {exc}")


ExperimentalOption = Annotated[
    Optional[str],
    typer.Option("--experimental", help="Relative DV positions (0..1) of the experimental folds, e.g. 0.3,0.5,0.7; "
                 "gives the fold-position score.", show_default=False),
]
ThresholdOption = Annotated[
    Optional[float],
    typer.Option("--threshold-um", help="Fold detection distance (µm; default: the scenario's "
                 "analysis.fold_distance_um, else 3; 6 for loose folds).", show_default=False),
]
TimesOption = Annotated[
    Optional[str],
    typer.Option("--times", help="Simulation times in hours, e.g. 64,72,84 (nearest frames).", show_default=False),
]


def _threshold(directory: Path, given: float | None) -> float:
    from morphofold.analysis.run import open_run

    if given is not None:
        return given
    return open_run(directory).fold_distance_um or 3.0



def analyze(
    directory: Annotated[Path, typer.Argument(metavar="DIR", help="Output folder of a run (finished or running).",
                                              show_default=False)],
    experimental: ExperimentalOption = None,
    threshold_um: ThresholdOption = None,
    times: TimesOption = None,
    debug: DebugOption = False,
) -> None:
    """Detect the folds (section 3.1), score their midline positions (3.2): DIR/folds.csv, summary.json."""
    from morphofold.analysis.run import analyze_run, write_analysis

    exp = _floats(experimental, "--experimental")
    at = _floats(times, "--times")
    threshold = guard(lambda: _threshold(directory, threshold_um), debug=debug)
    result = guard(lambda: analyze_run(directory, experimental_positions=exp, threshold_um=threshold, times_h=at),
                    debug=debug)
    csv_path, _ = guard(lambda: write_analysis(result), debug=debug)
    tracked = result.tracks.alive_counts
    for i, t in enumerate(result.times):
        where = ", ".join(f"{f.relative_position:.3f}" for f in t.folds) or "-"
        score = "" if t.score is None else f"; score {t.score.score_percent:.1f} %"
        typer.echo(f"t = {t.time_h:7.2f} h: {t.detection.num_folds} fold region(s), {len(t.folds)} at the midline "
                   f"(relative DV positions {where}){score}; {tracked[i]} tracked")
    for line in result.tracks_text():
        typer.echo(line)
    from morphofold.io.provenance import provenance_caption, read_provenance

    if caption := provenance_caption(read_provenance(directory)):  # engine, ranks, versions
        typer.echo(caption)
    typer.echo(f"wrote {csv_path} and the 'analysis' entry of {directory / 'summary.json'}")



def plot(
    directory: Annotated[Path, typer.Argument(metavar="DIR", help="Output folder of a run, or a sweep folder "
                                              "(with sweep.json).", show_default=False)],
    times: TimesOption = None,
    out: Annotated[Optional[Path], typer.Option("--out", "-o", help="Picture folder (default DIR/pictures).",
                                                show_default=False)] = None,
    experimental: ExperimentalOption = None,
    threshold_um: ThresholdOption = None,
    field: Annotated[str, typer.Option("--field", help="What the 3D apical and basal views are coloured by: height, "
                                       "von_mises, growth_det, strain_dv or strain_ap.")] = "height",
    animation: Annotated[Optional[Path], typer.Option("--animation", help="Also write a GIF of the apical surface "
                                                      "over every frame to this file (.gif).",
                                                      show_default=False)] = None,
    debug: DebugOption = False,
) -> None:
    """Pictures of a run (3D views, indentation map, strain, kymograph, summary) or a sweep's score map."""
    exp = _floats(experimental, "--experimental")
    at = _floats(times, "--times")
    if (directory / "sweep.json").is_file():
        from morphofold.plot.sweep import plot_sweep_dir

        written = guard(lambda: plot_sweep_dir(directory, out_dir=out), debug=debug)
    else:
        from morphofold.plot.run import plot_run

        threshold = guard(lambda: _threshold(directory, threshold_um), debug=debug)
        written = guard(lambda: plot_run(directory, times_h=at, out_dir=out, experimental_positions=exp,
                                          threshold_um=threshold, field=field, animation=animation), debug=debug)
    for path in written:
        typer.echo(str(path))
