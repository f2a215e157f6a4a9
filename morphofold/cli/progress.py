"""What a long command shows and how it stops: the progress bar of a run (rich, on stderr) and
SIGTERM handled as Ctrl-C (a job manager stopping a run: checkpoint, then exit 130)."""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Callable, Iterator

__all__ = ["RunProgressBar", "progress_bar", "sigterm_as_interrupt"]


def _clock(seconds: float) -> str:
    seconds = max(0, int(round(seconds)))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}"


class RunProgressBar:
    """A rich progress bar fed by the runner's RunProgress events (on stderr)."""

    def __init__(self, label: str):
        from rich.console import Console
        from rich.progress import BarColumn, Progress, SpinnerColumn, TextColumn

        self.console = Console(stderr=True)
        self.progress = Progress(
            SpinnerColumn(),
            TextColumn("[bold]{task.description}"),
            BarColumn(bar_width=30),
            TextColumn("{task.fields[sim]}"),
            TextColumn("{task.fields[steps]}"),
            TextColumn("{task.fields[newton]}"),
            TextColumn("wall {task.fields[wall]}"),
            TextColumn("ETA {task.fields[eta]}"),
            console=self.console,
            transient=False,
        )
        self.task = self.progress.add_task(
            label, total=None, sim="building mesh and model", steps="", newton="", wall="0:00:00", eta="-"
        )
        self.progress.start()

    def __call__(self, p) -> None:
        done = p.time_s - p.segment_start_time_s
        left = p.end_s - p.time_s
        eta = _clock(p.wall_s * left / done) if done > 0 and p.event != "end" else ("0:00:00" if p.event == "end" else "-")
        newton = "" if p.newton_iterations is None else f"Newton {p.newton_iterations}" + (
            f" ({p.halvings} halvings)" if p.halvings else ""
        )
        self.progress.update(
            self.task,
            total=p.num_steps,
            completed=p.step_index,
            sim=f"t = {p.time_s / 3600:.2f}/{p.end_s / 3600:.2f} h",
            steps=f"step {p.step_index}/{p.num_steps}",
            newton=newton,
            wall=_clock(p.wall_s),
            eta=eta,
        )

    def close(self, *, keep: bool) -> None:
        """Stop; ``keep=False`` erases the bar (after an error, so that the error is the one
        line on stderr)."""
        self.progress.live.transient = not keep
        self.progress.stop()


@contextlib.contextmanager
def progress_bar(quiet: bool, label: str) -> Iterator[Callable | None]:
    """A RunProgressBar (None when ``quiet``), erased if the command ends in an error."""
    if quiet:
        yield None
        return
    bar = RunProgressBar(label)
    try:
        yield bar
    except BaseException:
        bar.close(keep=False)
        raise
    bar.close(keep=True)


@contextlib.contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """SIGTERM (a job manager stopping the run) stops like Ctrl-C: checkpoint, then exit."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
