"""``morphofold fit FILE --out DIR``: fit the [fit] parameters of a scene (L-BFGS-B on the
gradients of ``morphofold.sensitivity``), a progress bar and one line per iteration, resumable.

Run the same command again after Ctrl-C, SIGTERM or a kill: the stored runs are replayed
(``morphofold.fitting.driver``) and the fit goes on from the first new one. Exit codes: 0 done
(converged or at maxiter), 2 bad input, 1 a run that failed, 130 interrupted. Under ``mpirun``
rank 0 writes and prints.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from morphofold.cli.common import DataDirOption, DebugOption, QuietOption, fail, guard, resolve_data_dir
from morphofold.cli.exit_codes import EXIT_INTERRUPTED
from morphofold.cli.gradient import ENGINES
from morphofold.cli.progress import sigterm_as_interrupt
from morphofold.cli.ranks import rank_output

__all__ = ["fit"]


class _FitProgress:
    """A rich bar over the iterations and one printed line per iteration (stderr)."""

    def __init__(self, label: str, maxiter: int, keys: list[str]):
        from rich.console import Console
        from rich.progress import BarColumn, Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

        self.keys = keys
        self.console = Console(stderr=True)
        self.progress = Progress(SpinnerColumn(), TextColumn("[bold]{task.description}"), BarColumn(bar_width=30),
                                 TextColumn("iteration {task.completed}/{task.total}"), TextColumn("{task.fields[runs]}"),
                                 TimeElapsedColumn(), console=self.console, transient=False)
        self.task = self.progress.add_task(label, total=maxiter, runs="")
        self.runs = 0
        self.started = False

    def on_start(self, resumed: bool, stored: int) -> None:
        # shown once the scene, the objective and the folder are known to be good, so that bad
        # input is the one line on stderr
        self.progress.start()
        self.started = True
        if resumed:
            self.console.print(f"resuming: {stored} stored runs are replayed", soft_wrap=True)

    def on_evaluation(self, ev, replayed: bool) -> None:
        self.runs += 1
        self.progress.update(self.task, runs=f"run {self.runs}" + (" (replayed)" if replayed else f" {ev.wall_s:.1f} s"))

    def on_iteration(self, row) -> None:
        values = "  ".join(f"{k} = {row.values[k]:.6g}" for k in self.keys[:4])
        more = f"  (+{len(self.keys) - 4} more)" if len(self.keys) > 4 else ""
        self.console.print(f"iteration {row.iteration:3d}  J = {row.objective:.6e}  |pg| = {row.projected_gradient:.2e}  "
                           f"runs {row.evaluations}{'  replayed' if row.replayed else ''}  {values}{more}",
                           soft_wrap=True)  # one line, however narrow the terminal
        self.progress.update(self.task, completed=row.iteration)

    def close(self, *, keep: bool = True) -> None:
        """Stop; ``keep=False`` erases the bar (after an error, so that the error is the one line)."""
        if self.started:
            self.progress.live.transient = not keep
            self.progress.stop()


def fit(
    file: Annotated[Path, typer.Argument(metavar="FILE", help="Scenario TOML file with a [fit] section.", show_default=False)],
    out: Annotated[Path, typer.Option(
        "--out", "-o", help="Fit folder (created; an earlier fit of the same scene there is resumed).", show_default=False
    )],
    overwrite: Annotated[bool, typer.Option("--overwrite", help="Start again in a folder holding another fit.")] = False,
    engine: Annotated[Optional[str], typer.Option(
        "--engine", help="Engine of the runs and gradients: bespoke or fenicsx (default: \\[fit] engine, else the "
        "scene's \\[solver] engine). It is part of the fit: a folder fitted on the other engine is another fit.",
        show_default=False)] = None,
    quiet: QuietOption = False,
    data_dir: DataDirOption = None,
    debug: DebugOption = False,
) -> None:
    """Fit the [fit] parameters of a scene to its objective; outputs go into --out."""
    from morphofold.config.loader import load_scenario
    from morphofold.fitting.session import fit_scene

    if engine not in (None, *ENGINES):
        fail(f"--engine {engine}: not an engine (bespoke or fenicsx)")
    data = resolve_data_dir(data_dir)
    scene = guard(lambda: load_scenario(file, data_dir=data), debug=debug)
    if engine is not None and scene.fit is not None:
        scene = scene.model_copy(update={"fit": scene.fit.model_copy(update={"engine": engine})})
    with rank_output(out) as rank_out:
        show = not quiet and rank_out == out
        bar = _FitProgress(scene.scenario.name, scene.fit.optimizer.maxiter, scene.fit.keys) if show and scene.fit else None
        try:
            with sigterm_as_interrupt():
                result, written = guard(
                    lambda: fit_scene(scene, rank_out, source=str(file), overwrite=overwrite or rank_out != out,
                                      data_dir=data, base_dir=file.parent,
                                      on_start=bar.on_start if bar else None,
                                      on_iteration=bar.on_iteration if bar else None,
                                      on_evaluation=bar.on_evaluation if bar else None),
                    debug=debug, context=str(file))
        except KeyboardInterrupt:
            if bar:
                bar.close()
            typer.echo(f"interrupted; every finished run is kept in {out}. Continue with: morphofold fit {file} --out {out}",
                       err=True)
            raise typer.Exit(EXIT_INTERRUPTED) from None
        except BaseException:
            if bar:
                bar.close(keep=False)
            raise
        if bar:
            bar.close()
    if show:
        state = "converged" if result.converged else "stopped"
        typer.echo(f"Fit {state} after {max(len(result.rows) - 1, 0)} iterations ({result.evaluations} runs, "
                   f"{result.replayed} replayed): J = {result.objective:.6e} ({result.message})")
        for key, value in result.values.items():
            typer.echo(f"  {key} = {value:.8g}")
        typer.echo(f"Outputs in {out}/:")
        for p in written:
            typer.echo(f"  {p.name}")
