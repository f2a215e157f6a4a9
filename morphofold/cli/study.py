"""``morphofold study accuracy SCENE``: what accuracy costs in time (morphofold.study.accuracy).

Registered in morphofold.cli.main with one ``app.add_typer``. Bad input (a missing or malformed
scene or ladder) is one line on stderr and exit code 2, like the other commands.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from morphofold.cli.common import fail

__all__ = ["app"]

app = typer.Typer(name="study", help="Studies of one scene over many settings.", no_args_is_help=True)


@app.command("accuracy")
def accuracy(
    scene: Annotated[Path, typer.Argument(metavar="SCENE", help="Scenario TOML file.", show_default=False)],
    ladder: Annotated[Optional[Path], typer.Option("--ladder", help="Ladder TOML (bench/accuracy/*.toml; "
                      "docs/accuracy.md); default: time step, Newton tolerance and engine.", show_default=False)] = None,
    out: Annotated[Path, typer.Option("--out", "-o", help="Study folder: study.csv, pareto.png, study.md.")] = Path(
        "outputs/accuracy"),
    quick: Annotated[bool, typer.Option("--quick", help="At most the 3 finest rungs of each knob, all runs in this "
                     "process (peak memory is then the process's high-water mark).")] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="Print nothing but errors.")] = False,
) -> None:
    """Run SCENE over a ladder of settings; error against the analytic or Richardson reference,
    wall time, Newton iterations, peak memory; Pareto plot and convergence orders."""
    from morphofold.config.errors import ScenarioError
    from morphofold.study.accuracy import LadderError, default_ladder, load_ladder, run_study

    try:
        spec = load_ladder(ladder, scene) if ladder is not None else default_ladder(scene)
        run_study(spec, out, quick=quick, in_process=quick, progress=None if quiet else typer.echo)
    except (ScenarioError, LadderError, OSError) as exc:
        fail(str(exc))
    if not quiet:
        typer.echo((out / "study.md").read_text(encoding="utf-8"))
        typer.echo(f"wrote {out / 'study.csv'}, {out / 'pareto.png'}, {out / 'study.md'}")
