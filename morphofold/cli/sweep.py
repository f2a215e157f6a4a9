"""``morphofold sweep FILE --out DIR``: every case of a parameter sweep on dask (docs/sweeps.md).

Exit codes (morphofold.cli.exit_codes): 0 every case done, 1 some failed (see cases.csv), 2 bad
input, 130 interrupted (the running cases stop at a checkpoint; the same command continues).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from morphofold.cli.common import DataDirOption, DebugOption, QuietOption, fail, guard, print_error, resolve_data_dir
from morphofold.cli.exit_codes import EXIT_FAILED, EXIT_INTERRUPTED
from morphofold.cli.progress import sigterm_as_interrupt

__all__ = ["sweep"]


def sweep(
    file: Annotated[Path, typer.Argument(metavar="FILE", help="Sweep TOML file (docs/sweeps.md).", show_default=False)],
    out: Annotated[Path, typer.Option("--out", "-o", help="Sweep folder (created; run again to continue it).",
                                      show_default=False)],
    scheduler: Annotated[Optional[str], typer.Option("--scheduler", help="Address of a running dask scheduler, "
                                                     "tcp://HOST:PORT (docs/cluster.md).", show_default=False)] = None,
    workers: Annotated[Optional[int], typer.Option("--workers", min=1, help="Local worker processes (default: one "
                                                   "per core).", show_default=False)] = None,
    quiet: QuietOption = False,
    data_dir: DataDirOption = None,
    debug: DebugOption = False,
) -> None:
    """Run every case of a parameter sweep on dask (skips cases already done, resumes the others).

    Exit code 0 when every case is done, 1 when some failed (see cases.csv), 2 bad input, 130 interrupted.
    """
    from morphofold.sweep import load_sweep, run_sweep
    from morphofold.sweep.cli import SweepBar, report

    if scheduler is not None and workers is not None:
        fail("--workers is for the local cluster; with --scheduler the cluster's own workers run the cases")
    data = resolve_data_dir(data_dir)
    spec = guard(lambda: load_sweep(file, data_dir=data), debug=debug)
    bar = None if quiet else SweepBar(spec.name)
    try:
        with sigterm_as_interrupt():
            result = guard(lambda: run_sweep(spec, out, scheduler=scheduler, workers=workers, progress=bar), debug=debug)
    except BaseException as exc:
        if bar is not None:
            bar.close(keep=isinstance(exc, KeyboardInterrupt))
        if isinstance(exc, KeyboardInterrupt):
            typer.echo(f"interrupted; the running cases stopped at a checkpoint. Continue with the same command "
                       f"(morphofold sweep {file} --out {out})", err=True)
            raise typer.Exit(EXIT_INTERRUPTED) from None
        raise
    if bar is not None:
        bar.close(keep=True)
    if not quiet:
        report(result, out)
    if result.counts["failed"]:
        if quiet:
            print_error(f"{result.counts['failed']} of {len(result.rows)} cases failed; see {out / 'cases.csv'}")
        raise typer.Exit(EXIT_FAILED)
