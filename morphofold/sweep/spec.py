"""Sweep files: a base scenario plus the parameters to vary, expanded into cases.

A sweep file is TOML (the full syntax is in ``docs/sweeps.md``)::

    [sweep]
    name = "stiffness-drag"               # optional, default: the file name
    base = "../demos/default.toml"      # path relative to the sweep file, or [base] inline
    experimental_positions = [0.42, 0.65]  # optional, passed to the fold-position score

    [grid]                                 # cartesian product of the arrays ...
    "materials.0.youngs_modulus_pa" = [400.0, 800.0, 1600.0]
    "drag.apical_pa_s_per_um" = [8000.0, 16000.0]

    # ... or an explicit list of cases (one of [grid] or [[cases]]):
    # [[cases]]
    # "materials.0.youngs_modulus_pa" = 400.0
    # "drag.apical_pa_s_per_um" = 8000.0

In ``[[cases]]`` each case sets the keys it names; a key a case leaves out keeps the base's value
(its cell in cases.csv is empty). Parameter keys are dotted paths into the scenario; an integer part indexes an array of tables
(``growth.0.rates_per_h``; ``growth[0].rates_per_h`` is accepted and written as the former).
Unquoted dotted keys (``drag.apical_pa_s_per_um = [...]``, which TOML reads as nested tables)
mean the same. A parameter ``..._h`` replaces a ``..._s`` key of the base (and vice versa), so a
base written in seconds can be swept in hours.

Every problem of the sweep file is one line naming the file and the key (:class:`SweepError`);
a case whose resolved scenario does not validate is not an error of the sweep file: it becomes
a case with ``error`` set, reported failed, and the other cases run.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
import os
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from morphofold.config.errors import ScenarioError
from morphofold.config.loader import scenario_from_dict
from morphofold.config.schema import Scenario, format_value
from morphofold.config.toml_io import read_toml_file, toml_error_message

__all__ = [
    "assign_dotted", "SweepError", "SweepCase", "SweepSpec", "load_sweep", "sweep_from_dict", "case_id", "normalize_key"]

#: Hex digits of the parameter hash in a case id.
ID_HASH_DIGITS = 8
#: Refuse sweeps larger than this (a grid of a few long arrays multiplies quickly).
MAX_CASES = 100_000

_SWEEP_KEYS = {"name", "base", "experimental_positions", "description"}
_TOP_KEYS = {"sweep", "base", "grid", "cases"}
_PART = re.compile(r"[A-Za-z_][A-Za-z0-9_-]*|\d+")


class SweepError(ScenarioError):
    """A sweep file that cannot be used: one line naming the file, the key and what is wrong
    (same shape as :class:`~morphofold.config.errors.ScenarioError`, of which it is a kind, so the
    CLI reports it as bad input, exit code 2)."""


@dataclass(frozen=True)
class SweepCase:
    """One case of a sweep.

    ``parameters`` maps each swept dotted key to its value; ``scenario`` is the validated
    resolved scenario, or None when it did not validate (then ``error`` holds the one-line
    validation message and the case is reported failed without running).
    """

    index: int
    id: str
    parameters: dict[str, Any]
    scenario: Scenario | None
    error: str | None = None

    @property
    def folder(self) -> str:
        return f"case-{self.id}"


@dataclass(frozen=True)
class SweepSpec:
    """A parsed sweep file: the base, the swept keys (in file order) and the expanded cases."""

    source: str
    name: str
    base: str  # the base scenario file (absolute), or "<inline>" for a [base] table
    base_raw: dict[str, Any]
    mode: str  # "grid" or "cases"
    parameters: tuple[str, ...]
    cases: tuple[SweepCase, ...]
    experimental_positions: tuple[float, ...] | None = None
    description: str = ""
    data_dir: str | None = field(default=None)


# ---------------------------------------------------------------------------------------------
# Keys and ids


def normalize_key(key: str) -> list[str | int]:
    """Split a dotted parameter key into parts (ints for array indices); ValueError if malformed.

    ``"growth.0.rates_per_h"`` and ``"growth[0].rates_per_h"`` give ``["growth", 0, "rates_per_h"]``.
    """
    text = re.sub(r"\[(\d+)\]", r".\1", key.strip())
    parts = text.split(".")
    if not parts or any(not _PART.fullmatch(p) for p in parts):
        raise ValueError("not a dotted scenario key (parts of letters, digits, '_' or '-', array indices as .0 or [0])")
    if parts[0].isdigit():
        raise ValueError("a key cannot start with an array index")
    return [int(p) if p.isdigit() else p for p in parts]


def _key_text(parts: list[str | int]) -> str:
    return ".".join(str(p) for p in parts)


def _canonical(value: Any) -> Any:
    # 400 and 400.0 are the same parameter for the scenario (floats); keep ints as written only
    # where the difference is invisible to the hash: use JSON of floats for numbers.
    if isinstance(value, bool) or isinstance(value, str):
        return value
    if isinstance(value, (int, float)):
        return float(value)
    if isinstance(value, (list, tuple)):
        return [_canonical(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _canonical(v) for k, v in value.items()}
    return value


def case_id(index: int, parameters: dict[str, Any], width: int = 3) -> str:
    """``<index>-<hash>``: the 0-based position in the sweep, zero padded to ``width``, and the
    first 8 hex digits of the SHA-256 of the parameters (canonical JSON, keys sorted, numbers
    as floats), e.g. ``003-5d41402a``. Equal parameters give the equal hash on every machine;
    the index keeps folders in sweep order."""
    text = json.dumps(_canonical(parameters), sort_keys=True, separators=(",", ":"), ensure_ascii=False)
    digest = hashlib.sha256(text.encode()).hexdigest()[:ID_HASH_DIGITS]
    return f"{index:0{width}d}-{digest}"


# ---------------------------------------------------------------------------------------------
# Loading


def load_sweep(path: str | os.PathLike[str], *, data_dir: str | os.PathLike[str] | None = None) -> SweepSpec:
    """Read a sweep file, resolve its base and expand and validate its cases.

    Raises
    ------
    SweepError
        One line: unreadable file, TOML syntax, unknown or malformed key, a base that does not
        load, a parameter path that does not exist in the base, an empty grid.
    """
    raw = read_toml_file(path, what="sweep file", error=SweepError)
    return sweep_from_dict(raw, str(path), base_dir=Path(path).parent, data_dir=data_dir)


def sweep_from_dict(
    raw: dict[str, Any],
    source: str = "<sweep>",
    *,
    base_dir: str | os.PathLike[str] | None = None,
    data_dir: str | os.PathLike[str] | None = None,
) -> SweepSpec:
    """:func:`load_sweep` of an already parsed sweep file (``base_dir``: the folder relative
    base paths are taken from; default the working folder)."""
    base_dir = Path(base_dir) if base_dir is not None else Path.cwd()
    unknown = sorted(set(raw) - _TOP_KEYS)
    if unknown:
        raise SweepError(source, "(a sweep file has [sweep], [base], [grid] or [[cases]])", key=unknown[0], unknown_key=True)
    table = raw.get("sweep", {})
    if not isinstance(table, dict):
        raise SweepError(source, f"must be a table (got {format_value(table)})", key="sweep")
    for k in table:
        if k not in _SWEEP_KEYS:
            raise SweepError(source, f"(known: {', '.join(sorted(_SWEEP_KEYS))})", key=f"sweep.{k}", unknown_key=True)
    name = table.get("name", Path(source).stem or "sweep")
    if not isinstance(name, str) or not name:
        raise SweepError(source, f"must be a non-empty string (got {format_value(name)})", key="sweep.name")
    description = table.get("description", "")
    if not isinstance(description, str):
        raise SweepError(source, f"must be a string (got {format_value(description)})", key="sweep.description")
    positions = _experimental_positions(table.get("experimental_positions"), source)

    base_path, base_raw, base_source, base_folder = _base(raw, table, source, base_dir)
    try:  # the base alone must be a valid scenario: its errors are the sweep file's problem
        scenario_from_dict(copy.deepcopy(base_raw), base_source, data_dir=data_dir, base_dir=base_folder)
    except ScenarioError as exc:
        raise SweepError(source, f"the base scenario does not load: {exc}", key="sweep.base") from None

    mode, where, assignments = _assignments(raw, source)
    keys: list[str] = []
    for _, entries in assignments:
        for k in entries:
            if k not in keys:
                keys.append(k)
    if len(assignments) > MAX_CASES:
        raise SweepError(source, f"{len(assignments)} cases; morphofold refuses more than {MAX_CASES:,}", key=where)

    width = max(3, len(str(len(assignments) - 1)))
    cases: list[SweepCase] = []
    seen: dict[str, int] = {}
    for index, (case_where, entries) in enumerate(assignments):
        params = {k: entries[k] for k in keys if k in entries}  # a case may leave a key at the base's value
        cid = case_id(index, params, width)
        digest = cid.split("-", 1)[1]
        if digest in seen:
            raise SweepError(source, f"the same parameters as case {seen[digest]}", key=case_where)
        seen[digest] = index
        resolved = copy.deepcopy(base_raw)
        for k, v in params.items():
            _assign(resolved, normalize_key(k), v, source, f"{where}.\"{k}\"" if mode == "grid" else f"{case_where}.\"{k}\"")
        scenario, error = _validate_case(resolved, source, cid, keys, base_folder, data_dir, where)
        cases.append(SweepCase(index=index, id=cid, parameters=params, scenario=scenario, error=error))
    return SweepSpec(
        source=source, name=name, base=base_path, base_raw=base_raw, mode=mode, parameters=tuple(keys),
        cases=tuple(cases), experimental_positions=positions, description=description,
        data_dir=None if data_dir is None else str(data_dir),
    )


def _experimental_positions(value: Any, source: str) -> tuple[float, ...] | None:
    if value is None:
        return None
    ok = isinstance(value, list) and all(
        isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and 0.0 <= v <= 1.0 for v in value
    )
    if not ok:
        raise SweepError(
            source, f"must be an array of relative positions in [0, 1] (got {format_value(value)})",
            key="sweep.experimental_positions",
        )
    return tuple(float(v) for v in value)


def _base(raw: dict[str, Any], table: dict[str, Any], source: str, base_dir: Path) -> tuple[str, dict[str, Any], str, Path]:
    """(base as recorded, its raw dict, its name for messages, the folder its relative paths
    are taken from)."""
    inline = raw.get("base")
    named = table.get("base")
    if inline is not None and named is not None:
        raise SweepError(
            source, "give the base scenario either as sweep.base (a file) or as a [base] table, not both", key="sweep.base"
        )
    if inline is None and named is None:
        raise SweepError(source, "required key is missing (the base scenario file, or a [base] table)", key="sweep.base")
    if inline is not None:
        if not isinstance(inline, dict):
            raise SweepError(source, f"must be a table (got {format_value(inline)})", key="base")
        return "<inline>", inline, f"{source} [base]", base_dir
    if not isinstance(named, str) or not named:
        raise SweepError(source, f"must be the path of a scenario file (got {format_value(named)})", key="sweep.base")
    path = Path(named).expanduser()
    if not path.is_absolute():
        path = base_dir / path
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        why = "file not found" if isinstance(exc, FileNotFoundError) else f"cannot read it ({exc})"
        raise SweepError(source, f"base scenario {named!r}: {why} ({path})", key="sweep.base") from None
    try:
        base_raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SweepError(source, f"base scenario {path}: {toml_error_message(exc)}", key="sweep.base") from None
    return str(path.resolve()), base_raw, str(path), path.parent


def _flatten(table: dict[str, Any], prefix: str = "") -> list[tuple[str, Any]]:
    """Dotted keys of a TOML table whose nested tables are key paths (``a.b = 1`` unquoted)."""
    out: list[tuple[str, Any]] = []
    for k, v in table.items():
        key = f"{prefix}.{k}" if prefix else str(k)
        if isinstance(v, dict):
            out.extend(_flatten(v, key))
        else:
            out.append((key, v))
    return out


def _checked_key(key: str, source: str, where: str) -> str:
    try:
        return _key_text(normalize_key(key))
    except ValueError as exc:
        raise SweepError(source, str(exc), key=f"{where}.\"{key}\"") from None


def _assignments(raw: dict[str, Any], source: str) -> tuple[str, str, list[tuple[str, dict[str, Any]]]]:
    """(mode, its table name, [(where, {dotted key: value})] per case)."""
    grid, cases = raw.get("grid"), raw.get("cases")
    if grid is not None and cases is not None:
        raise SweepError(source, "give either a [grid] or [[cases]], not both", key="cases")
    if grid is None and cases is None:
        raise SweepError(source, "nothing to sweep: add a [grid] table or [[cases]]", key="grid")
    if grid is not None:
        if not isinstance(grid, dict):
            raise SweepError(source, f"must be a table of arrays (got {format_value(grid)})", key="grid")
        axes: list[tuple[str, list[Any]]] = []
        for key, values in _flatten(grid):
            norm = _checked_key(key, source, "grid")
            if not isinstance(values, list) or not values:
                raise SweepError(
                    source, f"must be a non-empty array of values (got {format_value(values)})", key=f"grid.\"{key}\""
                )
            if any(a[0] == norm for a in axes):
                raise SweepError(source, "the same scenario key twice", key=f"grid.\"{key}\"")
            axes.append((norm, values))
        if not axes:
            raise SweepError(source, "nothing to sweep: the table is empty", key="grid")
        n = math.prod(len(v) for _, v in axes)
        if n > MAX_CASES:
            raise SweepError(source, f"the grid has {n:,} cases; morphofold refuses more than {MAX_CASES:,}", key="grid")
        combos = itertools.product(*(v for _, v in axes))
        return "grid", "grid", [(f"grid[{i}]", dict(zip((k for k, _ in axes), c))) for i, c in enumerate(combos)]
    if not isinstance(cases, list) or not cases or not all(isinstance(c, dict) for c in cases):
        raise SweepError(source, f"must be a non-empty array of tables (got {format_value(cases)})", key="cases")
    out: list[tuple[str, dict[str, Any]]] = []
    for i, case in enumerate(cases):
        entries: dict[str, Any] = {}
        for key, value in _flatten(case):
            norm = _checked_key(key, source, f"cases[{i}]")
            if norm in entries:
                raise SweepError(source, "the same scenario key twice", key=f"cases[{i}].\"{key}\"")
            entries[norm] = value
        if not entries:
            raise SweepError(source, "an empty case: set at least one key", key=f"cases[{i}]")
        out.append((f"cases[{i}]", entries))
    return "cases", "cases", out


_TIME_SUFFIX = re.compile(r"^(.*)_(s|h)$")


def assign_dotted(raw: dict[str, Any], key: str, value: Any, source: str) -> None:
    """Set a dotted key (``"growth.0.rates_per_h"``) in a raw scenario dict in place, with the
    sweeps' rules: tables are created on the way, an array index must exist, and a time in
    hours (``_h``) replaces the base's seconds (``_s``) and vice versa. SweepError (one line,
    naming ``source`` and the key) when the key does not fit the scenario. The one implementation
    of dotted keys: sweeps, demos' small settings and the accuracy study's ladders use it."""
    try:
        parts = normalize_key(key)
    except ValueError as exc:
        raise SweepError(source, str(exc), key=key) from None
    _assign(raw, parts, value, source, key)


def _assign(resolved: dict[str, Any], parts: list[str | int], value: Any, source: str, where: str) -> None:
    """Set ``value`` at ``parts`` in the raw scenario dict (tables created on the way; an array
    index must exist in the base)."""
    node: Any = resolved
    for depth, part in enumerate(parts[:-1]):
        nxt = parts[depth + 1]
        if isinstance(part, int):
            if not isinstance(node, list) or not 0 <= part < len(node):
                size = len(node) if isinstance(node, list) else "no"
                raise SweepError(source, f"index {part} is not in the base scenario's array '{_key_text(parts[:depth])}' "
                                 f"({size} entries)", key=where)
            node = node[part]
        else:
            if not isinstance(node, dict):
                raise SweepError(source, f"'{_key_text(parts[:depth])}' is not a table in the base scenario", key=where)
            if part not in node:
                if isinstance(nxt, int):
                    raise SweepError(
                        source, f"the base scenario has no array '{_key_text(parts[:depth + 1])}' to index", key=where
                    )
                node[part] = {}
            node = node[part]
    last = parts[-1]
    if isinstance(last, int):
        if not isinstance(node, list) or not 0 <= last < len(node):
            raise SweepError(source, f"index {last} is not in the base scenario's array '{_key_text(parts[:-1])}'", key=where)
        node[last] = value
        return
    if not isinstance(node, dict):
        raise SweepError(source, f"'{_key_text(parts[:-1])}' is not a table in the base scenario", key=where)
    m = _TIME_SUFFIX.match(last)
    if m:  # a time in hours replaces the base's seconds, and vice versa
        other = f"{m.group(1)}_{'h' if m.group(2) == 's' else 's'}"
        node.pop(other, None)
    node[last] = value


def _dotted(error_key: str | None) -> str | None:
    return None if error_key is None else re.sub(r"\[(\d+)\]", r".\1", error_key)


def _validate_case(
    resolved: dict[str, Any], source: str, cid: str, keys: list[str], base_folder: Path,
    data_dir: str | os.PathLike[str] | None, where: str,
) -> tuple[Scenario | None, str | None]:
    from morphofold.simulation.scenario_check import check_mesh_size

    name = f"{source} case {cid}"
    try:
        scenario = scenario_from_dict(resolved, name, data_dir=data_dir, base_dir=base_folder)
        check_mesh_size(scenario, name)
    except ScenarioError as exc:
        key = _dotted(exc.key)
        if exc.unknown_key and key is not None and any(key == k or key.startswith(k + ".") for k in keys):
            # A misspelt swept key fails every case the same way: the sweep file's mistake.
            swept = next(k for k in keys if key == k or key.startswith(k + "."))
            raise SweepError(source, f"not a scenario key: {exc.problem}", key=f"{where}.\"{swept}\"") from None
        return None, str(exc)
    return scenario, None
