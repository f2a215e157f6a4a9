"""``morphofold demo NAME``: run one of the demo scripts ``demos/NAME.py``; ``--list`` lists them.

Registered in morphofold.cli.main with one ``app.command``. The script runs in this process
(``main(argv)`` of the script, the same as ``python demos/NAME.py``). Exit codes as for ``run``:
2 for an unknown demo or bad input (one line), 1 for a step that failed, 130 when interrupted.
The container's entry point (install/docker-entrypoint.sh) calls
``morphofold demo NAME --out /outputs/NAME``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from morphofold.cli.common import error_message, fail, guard, resolve_data_dir
from morphofold.cli.exit_codes import EXIT_FAILED, EXIT_INPUT, EXIT_INTERRUPTED

__all__ = ["demo"]


def demo(
    name: Annotated[Optional[str], typer.Argument(metavar="NAME", help="Demo to run (see --list).", show_default=False)] = None,
    out: Annotated[Optional[Path], typer.Option("--out", "-o", help="Output folder (default outputs/NAME; an earlier "
                                                "run there is replaced).", show_default=False)] = None,
    small: Annotated[bool, typer.Option("--small", help="The small setting of the test suite (coarser / shorter).")] = False,
    data_dir: Annotated[Optional[Path], typer.Option("--data-dir", help="Data directory holding tissuefolding/ "
                                                     "(overrides MORPHOFOLD_DATA_DIR).", show_default=False)] = None,
    list_: Annotated[bool, typer.Option("--list", help="List the demos with what each shows, and exit.")] = False,
    debug: Annotated[bool, typer.Option("--debug", help="Show the Python traceback of errors.")] = False,
) -> None:
    """Run a demo: a paper figure's or a capability's scene, its pictures and numbers (demos/)."""
    from morphofold.demos import DemoNotFoundError, list_demos, load_demo

    try:
        if list_:
            demos = list_demos()
            width = max(len(d.name) for d in demos)
            for d in demos:
                typer.echo(f"{d.name:<{width}}  {d.summary}")
            return
        if name is None:
            fail("give a demo NAME (morphofold demo --list shows them)", EXIT_INPUT)
        module = load_demo(name)
    except DemoNotFoundError as exc:
        fail(str(exc), EXIT_INPUT)

    from morphofold.simulation.stepper import StepFailedError

    argv = ["--out", str(out if out is not None else Path("outputs") / name)]
    if small:
        argv.append("--small")
    data = resolve_data_dir(data_dir)
    if data is not None:
        argv += ["--data-dir", str(data)]
    try:
        guard(lambda: module.main(argv), debug=debug, context=f"demo {name}")
    except KeyboardInterrupt:
        fail(f"demo {name} interrupted; run it again to start it afresh", EXIT_INTERRUPTED)
    except StepFailedError as exc:
        fail(f"demo {name}: {error_message(exc)}", EXIT_FAILED)
