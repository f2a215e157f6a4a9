"""``morphofold run FILE --out DIR`` and ``morphofold resume DIR``: a scenario run into an output
folder, with a progress bar, one error line for bad input, and a checkpoint on Ctrl-C or SIGTERM.

Exit codes (morphofold.cli.exit_codes): 0 completed, 2 bad input, 1 a step that failed (the
last good state written), 130 interrupted. Under ``mpirun -n N`` rank 0 writes and prints
(morphofold.cli.ranks).
"""

from __future__ import annotations

import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Annotated

import typer

from morphofold.cli.common import DataDirOption, DebugOption, QuietOption, error_message, guard, print_error, resolve_data_dir
from morphofold.cli.exit_codes import EXIT_FAILED, EXIT_INTERRUPTED
from morphofold.cli.progress import progress_bar, sigterm_as_interrupt
from morphofold.cli.ranks import rank_output, rank_resume_dir

__all__ = ["run", "resume"]


def _shown(out: Path, given: Path) -> Path:
    """The output folder as the user wrote it (relative stays relative)."""
    return given if not given.is_absolute() else out


def _report(result, given_out: Path) -> None:
    from morphofold.io.summary import SUMMARY_NAME

    out = _shown(result.out_dir, given_out)
    typer.echo(
        f"Completed {result.step_index} steps to t = {result.time_s / 3600:.2f} h in {result.wall_s:.1f} s "
        f"({result.newton_iterations} Newton iterations)."
    )
    typer.echo(f"Outputs in {out}/:")
    typer.echo(f"  series.pvd, series.xdmf  time series for ParaView ({result.frames} frames)")
    typer.echo("  final.vtu                the last state")
    typer.echo(f"  {SUMMARY_NAME}, log.txt    every step: time, Newton iterations, residual, wall time")
    pictures = [p for p in result.pictures if not p.name[len("tissue_"):][:1].isdigit()]
    per_frame = len(result.pictures) - len(pictures)
    if pictures:
        typer.echo("Pictures:")
        for p in pictures:
            typer.echo(f"  {out / p.relative_to(result.out_dir)}")
        if per_frame:
            typer.echo(f"  and {per_frame} per frame: {out}/pictures/tissue_NNNNNN.png")
    for w in result.warnings:
        typer.echo(f"warning: {w}", err=True)


def _execute(call: Callable, *, out: Path, quiet: bool, debug: bool, context: str | None, label: str) -> None:
    from morphofold.simulation.stepper import StepFailedError

    try:
        with sigterm_as_interrupt(), progress_bar(quiet, label) as bar:
            result = guard(lambda: call(bar), debug=debug, context=context)
    except KeyboardInterrupt:
        import json

        try:
            totals = json.loads((out / "summary.json").read_text(encoding="utf-8"))["totals"]
        except (OSError, ValueError, KeyError):
            typer.echo("interrupted before the run started; nothing written", err=True)
            raise typer.Exit(EXIT_INTERRUPTED) from None
        t = totals.get("final_time_s") or 0.0
        typer.echo(
            f"interrupted at t = {t / 3600:.2f} h (step {totals.get('steps', 0)}); checkpoint written. "
            f"Continue with: morphofold resume {out}",
            err=True,
        )
        raise typer.Exit(EXIT_INTERRUPTED) from None
    except StepFailedError as exc:
        if debug:
            traceback.print_exception(exc)
        print_error(
            f"{error_message(exc)}; the last good state is in {out} (final.vtu, checkpoint; summary.json status 'failed')"
        )
        raise typer.Exit(EXIT_FAILED) from None
    if not quiet:
        _report(result, out)


def run(
    file: Annotated[Path, typer.Argument(metavar="FILE", help="Scenario TOML file.", show_default=False)],
    out: Annotated[Path, typer.Option("--out", "-o", help="Output folder (created; must be empty).", show_default=False)],
    overwrite: Annotated[bool, typer.Option("--overwrite", help="Replace an existing morphofold output folder.")] = False,
    quiet: QuietOption = False,
    data_dir: DataDirOption = None,
    debug: DebugOption = False,
) -> None:
    """Run a scenario: frames, checkpoints, summary and pictures go into --out."""
    from morphofold.config.loader import load_scenario
    from morphofold.simulation.runner import run_to_directory

    data = resolve_data_dir(data_dir)
    scenario = guard(lambda: load_scenario(file, data_dir=data), debug=debug)
    with rank_output(out) as rank_out:
        _execute(
            lambda bar: run_to_directory(scenario, rank_out, overwrite=overwrite or rank_out != out, progress=bar,
                                         data_dir=data, source=str(file)),
            out=rank_out, quiet=quiet or rank_out != out, debug=debug, context=str(file), label=scenario.scenario.name,
        )


def resume(
    directory: Annotated[Path, typer.Argument(metavar="DIR", help="Output folder of a stopped run.", show_default=False)],
    quiet: QuietOption = False,
    data_dir: DataDirOption = None,
    debug: DebugOption = False,
) -> None:
    """Continue a stopped run from its newest checkpoint (same result as an uninterrupted run)."""
    from morphofold.simulation.runner import resume_directory

    data = resolve_data_dir(data_dir)
    with rank_resume_dir(directory) as rank_dir:
        _execute(
            lambda bar: resume_directory(rank_dir, progress=bar, data_dir=data),
            out=rank_dir, quiet=quiet or rank_dir != directory, debug=debug, context=None, label=f"resume {directory}",
        )
