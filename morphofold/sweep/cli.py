"""``morphofold sweep FILE --out DIR``: the command's display (one rich bar for the cases) and
its summary; the command itself is morphofold.cli.sweep."""

from __future__ import annotations

import time
from pathlib import Path

import typer

from morphofold.sweep.runner import SweepProgress, SweepResult

__all__ = ["SweepBar", "report"]


class SweepBar:
    """One rich progress bar over the cases: done / failed / running, elapsed and ETA (on stderr).

    The ETA is the cases left at the rate cases have finished in this run so far (cases done
    before it are not counted: they took no time here); '-' until the first one finishes.
    """

    def __init__(self, label: str):
        from rich.console import Console
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

        self.console = Console(stderr=True)
        self.progress = Progress(
            SpinnerColumn(), TextColumn("[bold]{task.description}"), BarColumn(bar_width=30), MofNCompleteColumn(),
            TextColumn("{task.fields[states]}"), TimeElapsedColumn(), TextColumn("ETA {task.fields[eta]}"),
            console=self.console, transient=False,
        )
        self.task = self.progress.add_task(label, total=None, states="starting workers", eta="-")
        self.t0 = time.monotonic()
        self.progress.start()

    def __call__(self, p: SweepProgress) -> None:
        finished = p.done + p.failed
        new = finished - p.skipped
        left = p.total - finished
        elapsed = time.monotonic() - self.t0
        if p.event == "end" or left == 0:
            eta = "0:00:00"
        elif new > 0:
            seconds = elapsed / new * left
            eta = f"{int(seconds // 3600)}:{int(seconds % 3600 // 60):02d}:{int(seconds % 60):02d}"
        else:
            eta = "-"
        states = f"[green]{p.done} done[/] [red]{p.failed} failed[/] [yellow]{p.running} running[/] {p.pending} pending"
        self.progress.update(self.task, total=p.total, completed=finished, states=states, eta=eta)

    def close(self, *, keep: bool) -> None:
        self.progress.live.transient = not keep
        self.progress.stop()


def report(result: SweepResult, shown_out: Path) -> None:
    counts = result.counts
    typer.echo(
        f"Sweep: {counts['done']} done, {counts['failed']} failed of {len(result.rows)} cases"
        + (f" ({result.skipped} done before, not run again)" if result.skipped else "") + "."
    )
    typer.echo(f"Results in {shown_out}/: cases.csv, sweep.json, log.txt; one run folder per case, case-<id>/")
    for row in result.rows:
        if row.status == "failed":
            typer.echo(f"  case {row.case} failed: {row.message}", err=True)
    for w in result.warnings:
        typer.echo(f"warning: {w}", err=True)
