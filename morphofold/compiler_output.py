"""What a just-in-time compilation shows: one line on the console, the compiler's own lines in the
run's log (and on the console with ``--debug``).

A first run compiles the FEniCSx engine's forms to C (FFCx, then cffi and the C compiler through
setuptools). Each compilation logs the compiler's command lines (``running build_ext``, ``gcc
...``) through Python's root logger; on a console they are noise between the progress bar and
the result. :func:`capturing` takes them for the duration of a compilation: the first one of
the process prints ``compiling WHAT, once: ~5 s`` (stderr, rank 0), and the lines are kept until
the run's log is open (:func:`take_details`, written there at DEBUG level). With
:func:`show_details` (the CLI's ``--debug``) they also go to stderr as they come.

This module knows nothing of DOLFINx; which compilations to wrap, and why their output takes
that path, is ``morphofold.fenicsx.dolfinx_compat``.
"""

from __future__ import annotations

import contextlib
import logging
import sys
import time
from collections.abc import Iterator

__all__ = ["capturing", "show_details", "take_details", "write_details", "NOTICE"]

#: The one console line of a first compilation (``what``: e.g. "the FEniCSx forms"). ~5 s: the
#: default demo's forms on one core (measured with an empty cache; see README).
NOTICE = "compiling {what}, once: ~5 s (cached for later runs; the compiler's lines go to the run's log.txt)"

_state = {"announced": False, "debug": False}
_details: list[str] = []


def show_details(on: bool = True) -> None:
    """Also write the compiler's lines to stderr as they come (``--debug``)."""
    _state["debug"] = bool(on)


def take_details() -> list[str]:
    """The compiler lines captured since the last call (and forget them): for the run's log."""
    out = list(_details)
    _details.clear()
    return out


def write_details(log) -> None:
    """Write the captured compiler lines into a run's log (a ``RunLog``) at DEBUG level."""
    for line in take_details():
        log.write(line, level="DEBUG")


class _Capture(logging.Handler):
    def __init__(self, what: str, announce: bool):
        super().__init__(level=logging.DEBUG)
        self.what = what
        self.announce = announce
        self.records = 0

    def emit(self, record: logging.LogRecord) -> None:
        try:
            line = f"{record.name}: {record.getMessage()}"
        except Exception:  # a record whose arguments do not format: keep its raw message
            line = f"{record.name}: {record.msg!r}"
        if self.records == 0 and self.announce and not _state["announced"] and not _state["debug"]:
            _state["announced"] = True
            print(NOTICE.format(what=self.what), file=sys.stderr, flush=True)
        self.records += 1
        _details.append(line)
        if _state["debug"]:
            print(line, file=sys.stderr, flush=True)


@contextlib.contextmanager
def capturing(what: str, *, announce: bool = True) -> Iterator[None]:
    """Route the root logger's records to the capture during a compilation of ``what``.

    The root logger's handlers are swapped for the capture and restored afterwards (its level is
    left alone: setuptools lowers it to INFO itself while it builds, and restores it).
    ``announce``: False on ranks other than 0 (only rank 0 prints)."""
    root = logging.getLogger()
    saved = root.handlers[:]
    capture = _Capture(what, announce)
    root.handlers = [capture]
    started = time.perf_counter()
    try:
        yield
    finally:
        root.handlers = saved
        if capture.records:
            _details.append(f"compiled {what} in {time.perf_counter() - started:.1f} s")
