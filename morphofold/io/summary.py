"""Run bookkeeping: ``summary.json`` (per-step records and totals) and ``log.txt``.

``summary.json`` is rewritten atomically whenever :meth:`RunSummary.to_json` is called (the run
loop does so at checkpoints and at the end), so it is always complete JSON. A resumed run reloads
it with :meth:`RunSummary.from_json`, drops the records after the checkpoint it resumes from
(:meth:`RunSummary.truncate_after`) and goes on appending; each start or resume is one entry of
``segments`` with its own start/end time, wall time and peak memory.

Units: times in seconds (``time_s`` simulation time, ``dt_s`` time step, ``wall_s`` wall-clock
time), memory in MiB, timestamps ISO 8601 in UTC.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from dataclasses import asdict, dataclass, field
from datetime import datetime, timezone
from importlib import metadata as importlib_metadata
from pathlib import Path
from types import TracebackType
from typing import Any, TextIO

from morphofold.io.atomic import atomic_write_text

__all__ = [
    "SUMMARY_NAME",
    "LOG_NAME",
    "StepRecord",
    "RunSummary",
    "RunLog",
    "peak_memory_mib",
    "package_version",
]

SUMMARY_NAME = "summary.json"
LOG_NAME = "log.txt"
_FORMAT = "morphofold-run-summary"
_VERSION = 1


def _utc_now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


def package_version() -> str:
    """Installed morphofold version (``"unknown"`` when running from an uninstalled tree)."""
    try:
        return importlib_metadata.version("morphofold")
    except importlib_metadata.PackageNotFoundError:
        return "unknown"


def peak_memory_mib() -> float:
    """Peak resident memory of this process so far, in MiB.

    ``resource.getrusage`` where it exists (its ``ru_maxrss`` is KiB on Linux, bytes on macOS);
    on Windows psutil's peak working set.
    """
    try:
        import resource
    except ImportError:  # Windows
        import psutil

        info = psutil.Process().memory_info()
        return float(getattr(info, "peak_wset", info.rss)) / 2**20
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / 2**20 if sys.platform == "darwin" else peak / 2**10


@dataclass(frozen=True)
class StepRecord:
    """One accepted time step.

    Attributes
    ----------
    step:
        Step number (1 for the first step of the run; continues across resumes).
    time_s:
        Simulation time at the end of the step, s.
    dt_s:
        Accepted step size, s.
    newton_iterations:
        Newton iterations of the accepted attempt.
    final_residual:
        Residual norm at convergence (solver's units).
    wall_s:
        Wall-clock time of the step including rejected attempts, s.
    halvings:
        Times the step size was halved before the step was accepted.
    counts:
        Event counts of the step by name (contact: ``packing_pairs``, ``adhesions``,
        ``collapses``; empty when the model reports none).
    """

    step: int
    time_s: float
    dt_s: float
    newton_iterations: int
    final_residual: float
    wall_s: float
    halvings: int = 0
    counts: dict = field(default_factory=dict)


class RunSummary:
    """Per-step records and totals of one run, possibly spread over several resumed segments.

    Parameters
    ----------
    scenario_hash:
        Hash of the resolved scenario (computed by the caller); resuming checks it.
    version:
        morphofold version to record (default: the installed one).

    Creating a summary starts its first segment (start time now, wall clock running).
    """

    def __init__(self, *, scenario_hash: str, version: str | None = None) -> None:
        self.scenario_hash = str(scenario_hash)
        self.package_version = version if version is not None else package_version()
        self.records: list[StepRecord] = []
        self.segments: list[dict[str, Any]] = []
        #: the effects the run simulates (``morphofold.simulation.effects.RunEffect.as_dict``)
        self.effects: list[dict[str, Any]] = []
        #: what computes the run (``morphofold.io.provenance.collect_provenance``)
        self.provenance: dict[str, Any] = {}
        self.status = "running"
        self._start_segment(resumed_from_time_s=None)

    # --- segments --------------------------------------------------------------------------
    def _start_segment(self, *, resumed_from_time_s: float | None) -> None:
        self._t0: float | None = time.perf_counter()  # None: no segment running in this process
        self.segments.append(
            {
                "started_at": _utc_now(),
                "ended_at": None,
                "wall_s": 0.0,
                "peak_memory_mib": peak_memory_mib(),
                "resumed_from_time_s": resumed_from_time_s,
                "package_version": self.package_version,
            }
        )

    def _update_segment(self) -> None:
        if self._t0 is None:
            return  # a reloaded or finished summary: its segments are history
        seg = self.segments[-1]
        seg["wall_s"] = time.perf_counter() - self._t0
        seg["peak_memory_mib"] = max(seg["peak_memory_mib"], peak_memory_mib())
        seg["ended_at"] = _utc_now()

    def set_provenance(self, record: dict[str, Any]) -> None:
        """Record what computes the current segment (engine, solver, ranks, versions): in the
        segment, and as the summary's ``provenance`` (the latest segment's)."""
        self.provenance = dict(record)
        self.segments[-1]["provenance"] = dict(record)

    @property
    def started_at(self) -> str:
        """Start of the first segment (ISO 8601, UTC)."""
        return self.segments[0]["started_at"]

    @property
    def ended_at(self) -> str | None:
        """End of the last segment as last recorded (None before any save or finish)."""
        return self.segments[-1]["ended_at"]

    # --- records ---------------------------------------------------------------------------
    def record_step(
        self,
        *,
        time_s: float,
        dt_s: float,
        newton_iterations: int,
        final_residual: float,
        wall_s: float,
        halvings: int = 0,
        step: int | None = None,
        counts: dict | None = None,
    ) -> StepRecord:
        """Append the record of one accepted step and return it.

        ``step`` defaults to the last record's step + 1 (1 for the first); an explicit one must
        be larger than the last.
        """
        last_step = self.records[-1].step if self.records else 0
        if step is None:
            step = last_step + 1
        elif step <= last_step:
            raise ValueError(f"step {step} is not after the last recorded step {last_step}")
        values = {"time_s": time_s, "dt_s": dt_s, "final_residual": final_residual}
        for name, v in {**values, "wall_s": wall_s}.items():
            if not math.isfinite(float(v)):
                raise ValueError(f"step record {name} must be finite, got {v}")
        if self.records and float(time_s) <= self.records[-1].time_s:
            raise ValueError(
                f"step time {time_s!r} s is not after the last recorded "
                f"{self.records[-1].time_s!r} s (after a resume, call truncate_after first)"
            )
        rec = StepRecord(
            step=int(step),
            time_s=float(time_s),
            dt_s=float(dt_s),
            newton_iterations=int(newton_iterations),
            final_residual=float(final_residual),
            wall_s=float(wall_s),
            halvings=int(halvings),
            counts={str(k): int(v) for k, v in (counts or {}).items()},
        )
        self.records.append(rec)
        return rec

    def truncate_after(self, time_s: float) -> int:
        """Drop records of steps ending after ``time_s`` (s); return how many were dropped."""
        keep = [r for r in self.records if r.time_s <= float(time_s)]
        dropped = len(self.records) - len(keep)
        self.records = keep
        return dropped

    def totals(self) -> dict[str, Any]:
        """Totals over all records and segments (current segment measured up to now)."""
        self._update_segment()
        return {
            "steps": len(self.records),
            "final_time_s": self.records[-1].time_s if self.records else None,
            "wall_s": sum(s["wall_s"] for s in self.segments),
            "step_wall_s": sum(r.wall_s for r in self.records),
            "newton_iterations": sum(r.newton_iterations for r in self.records),
            "halvings": sum(r.halvings for r in self.records),
            "peak_memory_mib": max(s["peak_memory_mib"] for s in self.segments),
            "segments": len(self.segments),
        }

    def finish(self, status: str = "completed") -> None:
        """Mark the run ended (``"completed"``, ``"failed"``, ``"interrupted"``, ...)."""
        self.status = status
        self._update_segment()
        self._t0 = None

    # --- (de)serialisation -----------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """The JSON document as a dictionary (updates the current segment's times first)."""
        totals = self.totals()
        return {
            "format": _FORMAT,
            "version": _VERSION,
            "package_version": self.package_version,
            "scenario_hash": self.scenario_hash,
            "status": self.status,
            "started_at": self.started_at,
            "ended_at": self.ended_at,
            "units": {
                "time_s": "s", "dt_s": "s", "wall_s": "s", "peak_memory_mib": "MiB",
                "timestamps": "ISO 8601, UTC",
            },
            "totals": totals,
            "provenance": self.provenance,
            "effects": self.effects,
            "segments": self.segments,
            # an empty ``counts`` is left out, so runs without counted events keep the old records
            "steps": [{k: v for k, v in asdict(r).items() if k != "counts" or v} for r in self.records],
        }

    def to_json(self, path: str | os.PathLike[str]) -> Path:
        """Write the summary (conventionally ``out_dir / "summary.json"``) atomically."""
        text = json.dumps(self.to_dict(), indent=1, allow_nan=False) + "\n"
        return atomic_write_text(path, text)

    @classmethod
    def from_json(
        cls,
        path: str | os.PathLike[str],
        *,
        scenario_hash: str | None = None,
        resume_from_time_s: float | None = None,
    ) -> "RunSummary":
        """Reload a summary to extend it on resume.

        Parameters
        ----------
        path:
            A ``summary.json`` written by :meth:`to_json`.
        scenario_hash:
            If given, must equal the stored hash (a resumed run must use the same scenario).
        resume_from_time_s:
            If given, the records after this time are dropped (see :meth:`truncate_after`) and a
            new segment is started, marked as resumed from it.

        Raises
        ------
        ValueError
            Not a morphofold summary, or the scenario hash differs.
        """
        path = Path(path)
        try:
            doc = json.loads(path.read_text(encoding="utf-8"))
        except json.JSONDecodeError as err:
            raise ValueError(f"{path}: not valid JSON: {err}") from None
        if not isinstance(doc, dict) or doc.get("format") != _FORMAT:
            raise ValueError(f"{path}: not a morphofold run summary")
        if scenario_hash is not None and doc["scenario_hash"] != scenario_hash:
            raise ValueError(
                f"{path}: written for scenario hash {doc['scenario_hash']}, but this run's "
                f"scenario hashes to {scenario_hash}; resume only with the same scenario"
            )
        self = cls.__new__(cls)
        self.scenario_hash = doc["scenario_hash"]
        self.package_version = package_version()
        self.records = [StepRecord(**r) for r in doc["steps"]]
        self.segments = list(doc["segments"])
        self.effects = list(doc.get("effects", []))
        self.provenance = dict(doc.get("provenance", {}))
        self.status = doc["status"]
        # Reloaded segments are history; timing only runs in a new (resumed) segment.
        self._t0 = None
        if resume_from_time_s is not None:
            self.truncate_after(resume_from_time_s)
            self.status = "running"
            self._start_segment(resumed_from_time_s=float(resume_from_time_s))
        return self


class RunLog:
    """Append-only ``log.txt``: one timestamped line per message, flushed at once.

    Parameters
    ----------
    path:
        The log file (conventionally ``out_dir / "log.txt"``); appended to, so a resumed run
        continues the same log.
    echo:
        Optional stream that receives the same lines (e.g. ``sys.stderr``).
    """

    def __init__(self, path: str | os.PathLike[str], *, echo: TextIO | None = None) -> None:
        self.path = Path(path)
        self.echo = echo
        # Line-buffered text: every line reaches the OS as soon as it is written, so a crash
        # or kill loses at most the line being written.
        self._file: TextIO | None = open(self.path, "a", encoding="utf-8", buffering=1)

    def write(self, message: str, *, level: str = "INFO") -> None:
        """Log ``message``; each of its lines gets the timestamp and level prefix."""
        if self._file is None:
            raise RuntimeError(f"log {self.path} is closed")
        stamp = _utc_now()
        for line in str(message).splitlines() or [""]:
            text = f"{stamp} {level:<7} {line}\n"
            self._file.write(text)
            self._file.flush()
            if self.echo is not None:
                self.echo.write(text)
                self.echo.flush()

    def warning(self, message: str) -> None:
        """``write(message, level="WARNING")``."""
        self.write(message, level="WARNING")

    def close(self) -> None:
        """Close the file (idempotent)."""
        if self._file is not None:
            self._file.close()
            self._file = None

    def __enter__(self) -> "RunLog":
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
