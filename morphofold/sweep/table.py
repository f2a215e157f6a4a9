"""The sweep folder's tables: ``cases.csv`` (and ``cases.parquet`` when pyarrow is importable)
and ``sweep.json``, rewritten atomically whenever a case changes state.

Columns of ``cases.csv`` (the contract with ``morphofold plot``; documented in docs/sweeps.md)::

    case, status, <one column per swept key, named by its dotted key>, wall_s, steps,
    newton_iterations_mean, fold_count, fold_relative_positions, score_percent, message

``status`` is done / failed / running / pending. Arrays (a swept vector, the fold positions)
are written as semicolon-separated numbers; an empty cell is a value not known (a case not run
yet, an analysis that is not available).
"""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from morphofold.io.atomic import atomic_write_bytes, atomic_write_text

__all__ = [
    "CASES_CSV",
    "CASES_PARQUET",
    "SWEEP_JSON",
    "STATUSES",
    "RESULT_COLUMNS",
    "CaseRow",
    "columns",
    "read_cases_csv",
    "write_tables",
    "format_cell",
]

CASES_CSV = "cases.csv"
CASES_PARQUET = "cases.parquet"
SWEEP_JSON = "sweep.json"
STATUSES = ("done", "failed", "running", "pending")
RESULT_COLUMNS = (
    "wall_s", "steps", "newton_iterations_mean", "fold_count", "fold_relative_positions", "score_percent", "message",
)
_FORMAT = "morphofold-sweep"
_VERSION = 1


@dataclass
class CaseRow:
    """One row of cases.csv (None: not known)."""

    case: str
    status: str
    parameters: dict[str, Any]
    wall_s: float | None = None
    steps: int | None = None
    newton_iterations_mean: float | None = None
    fold_count: int | None = None
    fold_relative_positions: list[float] | None = None
    score_percent: float | None = None
    message: str = ""
    extra: dict[str, Any] = field(default_factory=dict)  # not in the table (e.g. the analysis dict)

    def results(self) -> dict[str, Any]:
        return {name: getattr(self, name) for name in RESULT_COLUMNS}


def columns(parameters: tuple[str, ...] | list[str]) -> list[str]:
    """The header of cases.csv for these swept keys."""
    return ["case", "status", *parameters, *RESULT_COLUMNS]


def format_cell(value: Any) -> str:
    """A value as a CSV cell: '' for None, floats with repr (round-trips exactly), arrays
    semicolon-separated, booleans true/false."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return ";".join(format_cell(v) for v in value)
    return " ".join(str(value).split())  # one line


def _utc_now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


def _csv_text(parameters: tuple[str, ...], rows: list[CaseRow]) -> str:
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(columns(parameters))
    for r in rows:
        writer.writerow([r.case, r.status, *(format_cell(r.parameters.get(k)) for k in parameters),
                         *(format_cell(v) for v in r.results().values())])
    return buf.getvalue()


def _parquet_bytes(parameters: tuple[str, ...], rows: list[CaseRow]) -> bytes | None:
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return None
    # Parameters as the CSV writes them (a swept key may hold numbers in one case and arrays in
    # another); results typed.
    table = pa.table({
        "case": pa.array([r.case for r in rows], pa.string()),
        "status": pa.array([r.status for r in rows], pa.string()),
        **{k: pa.array([format_cell(r.parameters.get(k)) for r in rows], pa.string()) for k in parameters},
        "wall_s": pa.array([r.wall_s for r in rows], pa.float64()),
        "steps": pa.array([r.steps for r in rows], pa.int64()),
        "newton_iterations_mean": pa.array([r.newton_iterations_mean for r in rows], pa.float64()),
        "fold_count": pa.array([r.fold_count for r in rows], pa.int64()),
        "fold_relative_positions": pa.array([r.fold_relative_positions for r in rows], pa.list_(pa.float64())),
        "score_percent": pa.array([r.score_percent for r in rows], pa.float64()),
        "message": pa.array([r.message for r in rows], pa.string()),
    })
    buf = pa.BufferOutputStream()
    pq.write_table(table, buf)
    return buf.getvalue().to_pybytes()


def write_tables(out: Path, doc: dict[str, Any], parameters: tuple[str, ...], rows: list[CaseRow]) -> None:
    """Rewrite cases.csv (+ cases.parquet) and sweep.json atomically; ``doc`` is sweep.json's
    fixed part (its counts and case states are filled in here)."""
    atomic_write_text(out / CASES_CSV, _csv_text(parameters, rows))
    parquet = _parquet_bytes(parameters, rows)
    if parquet is not None:
        atomic_write_bytes(out / CASES_PARQUET, parquet)
    counts = {s: sum(r.status == s for r in rows) for s in STATUSES}
    full = {
        "format": _FORMAT,
        "version": _VERSION,
        **doc,
        "updated_at": _utc_now(),
        "counts": counts,
        "tables": [CASES_CSV] + ([CASES_PARQUET] if parquet is not None else []),
        "cases": [
            {"case": r.case, "folder": f"case-{r.case}", "status": r.status, "parameters": r.parameters}
            for r in rows
        ],
    }
    atomic_write_text(out / SWEEP_JSON, json.dumps(_json_safe(full), indent=1, allow_nan=False) + "\n")


def _json_safe(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    return value


def _parse_float(text: str) -> float | None:
    return float(text) if text != "" else None


def _parse_int(text: str) -> int | None:
    return int(text) if text != "" else None


def read_cases_csv(path: Path, parameters: tuple[str, ...]) -> dict[str, CaseRow]:
    """The rows of an existing cases.csv by case id (parameters kept as text; the caller uses
    the sweep file's values). Missing file or other columns: ``{}`` (nothing to carry over)."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError:
        return {}
    reader = csv.DictReader(io.StringIO(text))
    if reader.fieldnames != columns(parameters):
        return {}
    rows: dict[str, CaseRow] = {}
    for rec in reader:
        try:
            positions = rec["fold_relative_positions"]
            rows[rec["case"]] = CaseRow(
                case=rec["case"], status=rec["status"], parameters={k: rec[k] for k in parameters},
                wall_s=_parse_float(rec["wall_s"]), steps=_parse_int(rec["steps"]),
                newton_iterations_mean=_parse_float(rec["newton_iterations_mean"]),
                fold_count=_parse_int(rec["fold_count"]),
                fold_relative_positions=[float(x) for x in positions.split(";")] if positions else None,
                score_percent=_parse_float(rec["score_percent"]), message=rec["message"] or "",
            )
        except (ValueError, KeyError):
            continue  # a row this version cannot read: the case is simply run again
    return rows
