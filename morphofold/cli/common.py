"""What every ``morphofold`` command shares: bad input as one line on stderr and exit code 2,
the data directory option, and the options --quiet and --debug."""

from __future__ import annotations

import os
import sys
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, NoReturn, Optional, TypeVar

import typer

from morphofold.cli.exit_codes import EXIT_INPUT

__all__ = [
    "one_line", "error_message", "print_error", "fail", "input_failure", "is_input_error", "guard",
    "resolve_data_dir", "DataDirOption", "DebugOption", "QuietOption",
]

T = TypeVar("T")

# Modules whose ValueErrors describe bad input (as opposed to a bug elsewhere).
INPUT_MODULES = ("morphofold.config", "morphofold.mesh", "morphofold.datadir", "morphofold.io", "morphofold.simulation.setup",
                 "morphofold.analysis", "morphofold.plot.run")


# ---------------------------------------------------------------------------------------------
# Errors


def one_line(text: str) -> str:
    """The text with its whitespace (newlines included) collapsed to single spaces."""
    return " ".join(str(text).split())


def _raised_in(exc: BaseException) -> str:
    """Module of the innermost morphofold frame of the exception's traceback ('' if none)."""
    name = ""
    tb = exc.__traceback__
    while tb is not None:
        module = tb.tb_frame.f_globals.get("__name__", "")
        if module.startswith("morphofold."):
            name = module
        tb = tb.tb_next
    return name


def is_input_error(exc: BaseException) -> bool:
    """Whether an exception describes bad input (exit 2) rather than a bug (traceback, exit 1)."""
    from morphofold.config.errors import ScenarioError
    from morphofold.io.atomic import OutputDirError
    from morphofold.io.checkpoint import CheckpointError
    from morphofold.mesh.errors import MeshInputError
    from morphofold.mesh.prism_mesh import InvertedElementError

    known: tuple[type[BaseException], ...] = (
        ScenarioError, MeshInputError, InvertedElementError, OutputDirError, CheckpointError, OSError,
    )
    if "morphofold.io.tissuefolding.parser" in sys.modules:
        known += (sys.modules["morphofold.io.tissuefolding.parser"].ModelInputError,)
    if isinstance(exc, known):
        return True
    # ValueError: a check of the input. ArithmeticError (overflow, division by zero): numbers
    # of the input out of the range the module can handle, reported as such.
    return isinstance(exc, (ValueError, ArithmeticError)) and _raised_in(exc).startswith(INPUT_MODULES)


def error_message(exc: BaseException) -> str:
    """The one-line message of an error (an OSError as "FILE: reason")."""
    if isinstance(exc, OSError) and exc.filename is not None and exc.strerror:
        return f"{exc.filename}: {exc.strerror.lower()}"
    text = one_line(str(exc)) or type(exc).__name__
    if isinstance(exc, ArithmeticError):
        return (f"a value of the input is out of the range {_raised_in(exc)} can handle "
                f"({type(exc).__name__}: {text}); --debug shows where")
    return text


def print_error(message: str) -> None:
    """``error: MESSAGE`` on stderr, on one line."""
    typer.echo(f"error: {one_line(message)}", err=True)


def fail(message: str, code: int = EXIT_INPUT) -> NoReturn:
    """Print ``message`` as the one error line and exit with ``code``."""
    print_error(message)
    raise typer.Exit(code)


def input_failure(exc: BaseException, *, debug: bool, context: str | None = None) -> NoReturn:
    """Bad input: its one line (the traceback too with ``debug``) and exit code 2."""
    if debug:
        traceback.print_exception(exc)
    message = error_message(exc)
    if context and context not in message:
        message += f" (scenario {context})"
    print_error(message)
    raise typer.Exit(EXIT_INPUT)


def guard(fn: Callable[[], T], *, debug: bool, context: str | None = None) -> T:
    """Call ``fn``; bad input becomes one line on stderr and exit code 2. Anything else
    propagates (a bug: Python prints the traceback, exit code 1)."""
    if debug:  # --debug: the JIT compiler's lines on the console too
        from morphofold.compiler_output import show_details
        show_details()
    try:
        return fn()
    except (typer.Exit, KeyboardInterrupt):
        raise
    except Exception as exc:
        if is_input_error(exc):
            input_failure(exc, debug=debug, context=context)
        raise


def resolve_data_dir(option: Path | None) -> Path | None:
    """The data directory the command passes on: ``--data-dir``, else MORPHOFOLD_DATA_DIR; both
    override the scenario's ``scenario.data_dir`` key; with neither, the key, then
    ``../shared/data`` apply (``morphofold.datadir``). A ``--data-dir`` that does not exist: exit 2."""
    from morphofold.datadir import ENV_VAR

    env = os.environ.get(ENV_VAR)
    if option is not None:
        folder, named = option.expanduser(), f"--data-dir {option}"
    elif env:
        folder, named = Path(env).expanduser(), f"{ENV_VAR}={env}"
        if not folder.is_dir():
            return None  # matters only to a scene that reads data: the loader says what to mount
    else:
        return None
    if not folder.is_dir():
        fail(f"{named}: data directory not found")
    return folder


DataDirOption = Annotated[
    Optional[Path],
    typer.Option(
        "--data-dir",
        help="Data directory holding tissuefolding/ (overrides MORPHOFOLD_DATA_DIR and the scenario's data_dir).",
        show_default=False,
    ),
]
DebugOption = Annotated[bool, typer.Option("--debug", help="Show the Python traceback of errors.")]
QuietOption = Annotated[bool, typer.Option("--quiet", "-q", help="Print nothing but errors.")]
