"""The one timing helper of the bench scripts: the median wall time of repeated calls."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from typing import Any


def median_time(fn: Callable[[], Any], repeats: int, *, warm_up: bool = False) -> tuple[float, Any]:
    """(median wall seconds of ``repeats`` calls of ``fn``, the last call's result); with
    ``warm_up`` one untimed call first (a process's first picture compiles shaders, loads fonts)."""
    if warm_up:
        fn()
    times, out = [], None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return float(statistics.median(times)), out
