"""Read, check, write and hash scenarios.

``load_scenario`` parses one TOML file and validates it against :mod:`morphofold.config.schema`;
every problem becomes a :class:`~morphofold.config.errors.ScenarioError` with a one-line message
naming the key (``mesh.layers[1].thickness_um``). Data-relative paths (mesh and outline files)
are checked at load time against the data directory, so a scenario that loads can be run.
"""

from __future__ import annotations

import difflib
import hashlib
import json
import os
import re
import tomllib
import types
import typing
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ValidationError

from morphofold.config.errors import ScenarioError
from morphofold.config.schema import DataPathMarker, Scenario, format_value
from morphofold.datadir import ENV_VAR, candidate_data_dirs, resolve_data_path

__all__ = [
    "load_scenario",
    "scenario_from_dict",
    "dump_scenario_toml",
    "scenario_hash",
    "data_path_keys",
]

# Bump when the meaning of a resolved scenario changes, so old hashes stop matching.
_HASH_VERSION = "morphofold-scenario/7"  # 2: solver.update_criterion, 3: mesh.on_reference_mismatch, 4: ecm, actin, stiffness, force_relaxation, 5: contact, 6: solver.inversion_backtracks, 7: tissuefolding_compat


# ---------------------------------------------------------------------------------------------
# Public functions


def load_scenario(path: str | os.PathLike[str], *, data_dir: str | os.PathLike[str] | None = None) -> Scenario:
    """Read and validate a scenario TOML file.

    Parameters
    ----------
    path
        The ``.toml`` file.
    data_dir
        Data directory overriding the file's ``scenario.data_dir`` (e.g. the CLI's ``--data-dir``);
        the returned scenario records the folder used in ``scenario.data_dir``.

    Returns
    -------
    Scenario
        The validated scenario, defaults filled in, times in seconds.

    Raises
    ------
    ScenarioError
        One-line message: unreadable file, TOML syntax error (with line and column), unknown
        key, wrong type, value out of range, or a data file that does not exist.
    """
    raw = read_toml_file(path, what="scenario file")
    return scenario_from_dict(raw, str(path), data_dir=data_dir, base_dir=Path(path).parent)


def read_toml_file(path: str | os.PathLike[str], *, what: str, error: type[ScenarioError] = ScenarioError) -> dict[str, Any]:
    """The table of a TOML file, or ``error`` (a ScenarioError class) with a one-line message:
    not found, not UTF-8, unreadable, or a TOML syntax error with its line and column."""
    source = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise error(source, f"{what} not found") from None
    except UnicodeDecodeError as exc:
        raise error(source, f"not a UTF-8 text file ({exc.reason} at byte {exc.start})") from None
    except OSError as exc:
        raise error(source, f"cannot read the file ({exc.strerror or exc})") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(source, _toml_error_message(exc)) from None


def scenario_from_dict(
    d: Any,
    source: str = "<scenario>",
    *,
    data_dir: str | os.PathLike[str] | None = None,
    base_dir: str | os.PathLike[str] | None = None,
    check_files: bool = True,
) -> Scenario:
    """Validate a scenario given as a nested dict (the parsed TOML).

    Parameters
    ----------
    d
        The sections, as ``tomllib`` returns them.
    source
        Name used as the prefix of error messages (the file path for a file).
    data_dir
        Data directory overriding ``scenario.data_dir``.
    base_dir
        Folder a relative ``scenario.data_dir`` is taken from (the scenario file's folder);
        default: the working directory.
    check_files
        Check that the data files the scenario names exist (set False to validate a scenario
        meant for another machine).

    Raises
    ------
    ScenarioError
        The first problem (and the count of others), one line.
    """
    if not isinstance(d, dict):
        raise ScenarioError(source, f"a scenario must be a table of sections (got {format_value(d)})")
    try:
        scenario = Scenario.model_validate(d)
    except ValidationError as exc:
        raise _scenario_error_from_validation(exc, source, d) from None

    effective = _effective_data_dir(scenario, source, data_dir, base_dir)
    if effective != scenario.scenario.data_dir:
        scenario = scenario.model_copy(
            update={"scenario": scenario.scenario.model_copy(update={"data_dir": effective})}
        )
    if check_files:
        _check_data_files(scenario, source)
    return scenario


def dump_scenario_toml(scenario: Scenario) -> str:
    """The resolved scenario as TOML: every key with its value, defaults included, times in
    seconds. ``load_scenario`` of this text gives back an equal scenario."""
    data = scenario.model_dump(mode="json", exclude_none=True)
    header = (
        f"# morphofold scenario {format_value(scenario.scenario.name)}, resolved: every key with "
        "its value (defaults filled in, times in seconds)."
    )
    return format_toml(data, comment=header)


def format_toml(data: dict[str, Any], *, comment: str | None = None) -> str:
    """TOML text of nested dicts, lists and scalars, sections in the order given.

    Tables become ``[a.b]`` sections and lists of tables ``[[a.b]]`` sections (tomli-w writes
    the nested ones inline, which reads badly for ``[[mesh.layers]]``); other arrays stay on one
    line. ``comment`` lines go first, each prefixed with ``# ``.
    """
    lines: list[str] = []
    if comment:
        for line in comment.splitlines():
            # TOML comments may not hold control characters: show them escaped.
            line = "".join(
                f"\\u{ord(c):04X}" if (ord(c) < 0x20 and c != "\t") or ord(c) == 0x7F else c for c in line
            )
            lines.append(line if line.startswith("#") else "# " + line)
    _emit_table([], data, lines, array_item=False)
    return "\n".join(lines).lstrip("\n") + "\n"


def scenario_hash(scenario: Scenario) -> str:
    """SHA-256 (hex) of the canonical resolved form of a scenario.

    Stable across runs, machines and key order; equal for scenarios that simulate the same
    thing however they were written (hours or seconds, defaults given or not). The data
    directory is left out: it says where the inputs are, not what is simulated.
    """
    data = scenario.model_dump(mode="json", exclude={"scenario": {"data_dir"}})
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), ensure_ascii=False, allow_nan=False)
    return hashlib.sha256(f"{_HASH_VERSION}\n{text}".encode()).hexdigest()


def data_path_keys(scenario: Scenario) -> list[tuple[str, str]]:
    """``(dotted key, value)`` of every data-relative file path in a scenario (builtin outline
    names excluded), in schema order."""
    return list(_iter_data_paths(scenario, ""))


# ---------------------------------------------------------------------------------------------
# TOML writing

_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


def _is_table_array(value: Any) -> bool:
    return isinstance(value, list) and bool(value) and all(isinstance(v, dict) for v in value)


_TOML_ESCAPES = {'"': '\\"', "\\": "\\\\", "\b": "\\b", "\t": "\\t", "\n": "\\n", "\f": "\\f", "\r": "\\r"}


def _toml_string(text: str) -> str:
    # TOML basic strings forbid raw control characters and DEL: escape them, keep the rest.
    out = []
    for ch in text:
        if ch in _TOML_ESCAPES:
            out.append(_TOML_ESCAPES[ch])
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04X}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _toml_key(key: str) -> str:
    return key if _BARE_KEY.fullmatch(key) else _toml_string(key)


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if value != value or value in (float("inf"), float("-inf")):
            raise ValueError(f"cannot write a non-finite number to a scenario: {value!r}")
        return repr(value)
    if isinstance(value, str):
        return _toml_string(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{_toml_key(str(k))} = {_toml_value(v)}" for k, v in value.items()) + " }"
    raise TypeError(f"cannot write {type(value).__name__} to TOML: {value!r}")


def _emit_table(path: list[str], table: dict[str, Any], lines: list[str], *, array_item: bool) -> None:
    if path:
        name = ".".join(_toml_key(p) for p in path)
        lines.append("")
        lines.append(f"[[{name}]]" if array_item else f"[{name}]")
    for key, value in table.items():
        if value is None or isinstance(value, dict) or _is_table_array(value):
            continue
        lines.append(f"{_toml_key(str(key))} = {_toml_value(value)}")
    for key, value in table.items():
        if isinstance(value, dict):
            _emit_table([*path, str(key)], value, lines, array_item=False)
        elif _is_table_array(value):
            for item in value:
                _emit_table([*path, str(key)], item, lines, array_item=True)


# ---------------------------------------------------------------------------------------------
# Data directory and files


def _effective_data_dir(
    scenario: Scenario,
    source: str,
    explicit: str | os.PathLike[str] | None,
    base_dir: str | os.PathLike[str] | None,
) -> str | None:
    try:
        return _effective_data_dir_unchecked(scenario, source, explicit, base_dir)
    except (OSError, ValueError) as exc:
        if isinstance(exc, ScenarioError):
            raise
        # A path the OS cannot even look up (NUL byte, too long): not a data directory.
        key = None if explicit is not None else "scenario.data_dir"
        raise ScenarioError(source, f"unusable data directory path ({exc})", key=key) from None


def _effective_data_dir_unchecked(
    scenario: Scenario,
    source: str,
    explicit: str | os.PathLike[str] | None,
    base_dir: str | os.PathLike[str] | None,
) -> str | None:
    # Precedence (issue 3): an explicit folder (--data-dir) > MORPHOFOLD_DATA_DIR > the scenario
    # key > ../shared/data. The environment variable overrides the key so that one scenario
    # file runs on every machine that has the data somewhere else.
    if explicit is None and os.environ.get(ENV_VAR):
        explicit = os.environ[ENV_VAR]
    if explicit is not None:
        folder = Path(explicit).expanduser()
        if not folder.is_absolute():
            folder = Path.cwd() / folder
        if not folder.is_dir():
            raise ScenarioError(source, f"data directory not found: '{explicit}'")
        return str(folder.resolve())
    written = scenario.scenario.data_dir
    if written is None:
        return None
    folder = Path(written).expanduser()
    if not folder.is_absolute():
        folder = Path(base_dir if base_dir is not None else Path.cwd()) / folder
    if not folder.is_dir():
        raise ScenarioError(source, f"data directory not found: '{written}' ({folder})", key="scenario.data_dir")
    return str(folder.resolve())


def _iter_data_paths(model: BaseModel, prefix: str) -> Iterator[tuple[str, str]]:
    for name, info in type(model).model_fields.items():
        value = getattr(model, name)
        key = f"{prefix}{name}"
        marker = next((m for m in info.metadata if isinstance(m, DataPathMarker)), None)
        if marker is not None and isinstance(value, str):
            if value not in marker.builtins:
                yield key, value
        elif isinstance(value, BaseModel):
            yield from _iter_data_paths(value, key + ".")
        elif isinstance(value, tuple):
            for i, item in enumerate(value):
                if isinstance(item, BaseModel):
                    yield from _iter_data_paths(item, f"{key}[{i}].")


def _check_data_files(scenario: Scenario, source: str) -> None:
    explicit = scenario.scenario.data_dir
    for key, value in _iter_data_paths(scenario, ""):
        try:
            found = resolve_data_path(value, explicit)
        except (OSError, ValueError):  # missing, or a path the OS cannot look up
            searched = ", ".join(dict.fromkeys(str(c.resolve()) for c in candidate_data_dirs(explicit)))
            raise ScenarioError(
                source,
                f"data file not found: '{value}' (searched {searched}; set scenario.data_dir, "
                "--data-dir or MORPHOFOLD_DATA_DIR)",
                key=key,
            ) from None
        if not found.is_file():
            raise ScenarioError(source, f"not a file: '{value}' ({found})", key=key)


# ---------------------------------------------------------------------------------------------
# TOML syntax errors

_AT_LINE = re.compile(r"\s*\(at line (\d+), column (\d+)\)\s*$")
_AT_END = re.compile(r"\s*\(at end of document\)\s*$")


def _toml_error_message(exc: tomllib.TOMLDecodeError) -> str:
    text = str(exc)
    m = _AT_LINE.search(text)
    if m:
        what = text[: m.start()]
        where = f"line {m.group(1)}, column {m.group(2)}"
    elif _AT_END.search(text):
        what = _AT_END.sub("", text)
        where = "end of file"
    else:
        what, where = text, "unknown position"
    what = what[:1].lower() + what[1:] if what else "invalid TOML"
    return f"TOML syntax error at {where}: {what}"


# ---------------------------------------------------------------------------------------------
# pydantic errors → one-line messages


def _unwrap(annotation: Any) -> Any:
    while typing.get_origin(annotation) is typing.Annotated:
        annotation = typing.get_args(annotation)[0]
    return annotation


def _union_members(annotation: Any) -> list[Any] | None:
    origin = typing.get_origin(annotation)
    if origin is typing.Union or origin is types.UnionType:
        return [_unwrap(a) for a in typing.get_args(annotation) if a is not type(None)]
    return None


def _is_model(annotation: Any) -> bool:
    return isinstance(annotation, type) and issubclass(annotation, BaseModel)


class _Located:
    """A pydantic error location translated to the user's key path."""

    def __init__(self, loc: tuple[Any, ...]):
        self.parts: list[str | int] = []
        # The model that holds the last named key (for unknown-key suggestions).
        self.parent_model: type[BaseModel] | None = None
        # The annotation of the value at the location, when known.
        self.annotation: Any = Scenario
        self.container_annotation: Any = None
        current: Any = Scenario
        for item in loc:
            current = _unwrap(current)
            members = _union_members(current)
            if members is not None:
                tagged = {getattr(m, "kind_tag", None): m for m in members if _is_model(m)}
                if isinstance(item, str) and item in tagged:
                    current = tagged[item]
                    continue
                if len(members) == 1:
                    current = members[0]
            if (
                _is_model(current)
                and isinstance(item, str)
                and item == getattr(current, "kind_tag", None)
                and item not in current.model_fields
            ):
                continue  # a one-member tagged union collapses to its member; skip the tag
            self.container_annotation = current
            if isinstance(item, int):
                self.parts.append(item)
                args = typing.get_args(current) if typing.get_origin(current) in (tuple, list) else ()
                if len(args) == 2 and args[1] is Ellipsis:
                    current = args[0]
                elif typing.get_origin(current) is list and len(args) == 1:
                    current = args[0]
                elif args and item < len(args):
                    current = args[item]
                else:
                    current = None
            else:
                self.parts.append(str(item))
                if _is_model(current):
                    self.parent_model = current
                    field = current.model_fields.get(str(item))
                    current = field.annotation if field is not None else None
                else:
                    self.parent_model = None
                    current = None
        self.annotation = _unwrap(current) if current is not None else None

    def key(self, extra: str | None = None) -> str:
        text = ""
        for part in self.parts:
            if isinstance(part, int):
                text += f"[{part}]"
            else:
                # As TOML writes it: bare when possible, else quoted with escapes (one line).
                text += ("." if text else "") + _toml_key(part)
        if extra:
            text += extra if extra.startswith("[") or not text else "." + extra
        return text

    def parent_key(self) -> str:
        saved = self.parts
        self.parts = saved[:-1]
        try:
            return self.key()
        finally:
            self.parts = saved


def _format_bound(bound: Any) -> str:
    # Field(gt=0) on a float reports 0.0; users wrote and read "0".
    if isinstance(bound, float) and bound.is_integer():
        return str(int(bound))
    return str(bound)


def _known_keys(model: type[BaseModel]) -> list[str]:
    keys = list(model.model_fields)
    for quantity in getattr(model, "time_keys", ()):
        keys.append(f"{quantity}_h")
    return keys


def _fixed_tuple_length(annotation: Any) -> int | None:
    annotation = _unwrap(annotation)
    if typing.get_origin(annotation) is tuple:
        args = typing.get_args(annotation)
        if args and Ellipsis not in args:
            return len(args)
    return None


def _raw_at(raw: Any, parts: list[str | int]) -> Any:
    node = raw
    for part in parts:
        if isinstance(node, dict) and part in node:
            node = node[part]
        elif isinstance(node, list) and isinstance(part, int) and 0 <= part < len(node):
            node = node[part]
        else:
            return None
    return node


def _describe(err: dict[str, Any], raw: Any) -> tuple[str, str, bool]:
    """(key, message, is_unknown_key) for one pydantic error."""
    # Hours are converted to seconds before validation, so a bad ``step_h`` fails as
    # ``step_s``: name the key and the value the user wrote.
    key, message, unknown = _describe_one(err, raw)
    where = _Located(tuple(err.get("loc", ())))
    parts, model = where.parts, where.parent_model
    ctx_key = (err.get("ctx") or {}).get("key") if err.get("type") == "scenario" else None
    if isinstance(ctx_key, str) and re.fullmatch(r"[a-z_]+", ctx_key):
        # a model-level check that names one of the model's own keys
        parts, model = [*where.parts, ctx_key], where.annotation if _is_model(where.annotation) else None
    last = parts[-1] if parts else None
    if unknown or not isinstance(last, str) or not last.endswith("_s") or model is None:
        return key, message, unknown
    quantity = last[:-2]
    if quantity not in getattr(model, "time_keys", ()):
        return key, message, unknown
    container = _raw_at(raw, parts[:-1])
    if not isinstance(container, dict) or f"{quantity}_h" not in container or last in container:
        return key, message, unknown
    hours = format_value(container[f"{quantity}_h"])
    message = re.sub(r"\(got ([^()]*)\)$", lambda m: f"(got {hours} h = {m.group(1)} s)", message)
    return key[: -len(last)] + f"{quantity}_h", message, unknown


def _describe_one(err: dict[str, Any], raw: Any) -> tuple[str, str, bool]:
    kind = err.get("type", "")
    loc = tuple(err.get("loc", ()))
    ctx = err.get("ctx") or {}
    value = err.get("input")
    where = _Located(loc)
    got = f" (got {format_value(value)})"

    if kind == "scenario":
        return where.key(ctx.get("key")), str(ctx.get("message", err.get("msg", ""))), False

    if kind == "extra_forbidden":
        name = str(loc[-1]) if loc else ""
        hint = ""
        if where.parent_model is not None:
            known = _known_keys(where.parent_model)
            close = difflib.get_close_matches(name, known, n=1, cutoff=0.6)
            if not close:
                # a truncated or over-long key ('rates' for 'rates_per_h')
                close = [k for k in known if len(name) >= 3 and (k.startswith(name) or name.startswith(k))][:1]
            if close:
                hint = f"(did you mean '{close[0]}'?)"
            else:
                other = _other_mesh_kind_hint(where.parent_model, name)
                if other:
                    hint = other
        return where.key(), hint, True

    if kind == "missing":
        length = _fixed_tuple_length(where.container_annotation) if loc and isinstance(loc[-1], int) else None
        if length is not None:
            n = len(value) if isinstance(value, (list, tuple)) else "fewer"
            return where.parent_key(), f"must have exactly {length} values (got {n})", False
        if _is_model(where.annotation):
            return where.key(), "required section is missing", False
        return where.key(), "required key is missing", False

    if kind == "mesh_kind":
        if isinstance(value, dict):
            both = "outline" in value and "file" in value
            text = "give exactly one of 'outline' (generated mesh) or 'file' (TissueFolding .mesh)"
            return where.key(), text + (", not both" if both else ""), False
        return where.key(), f"must be a table{got}", False

    if kind == "growth_type":
        from morphofold.config.schema import GROWTH_TYPES

        choices = ", ".join(f"'{t}'" for t in GROWTH_TYPES)
        if isinstance(value, dict):
            if "type" not in value:
                return where.key("type"), f"required key is missing (one of {choices})", False
            return where.key("type"), f"must be one of {choices} (got {format_value(value['type'])})", False
        return where.key(), f"must be a table{got}", False

    simple = {
        "float_type": "must be a number",
        "int_type": "must be an integer",
        "bool_type": "must be true or false",
        "string_type": "must be a string",
        "tuple_type": "must be an array",
        "list_type": "must be an array",
        "model_type": "must be a table",
        "model_attributes_type": "must be a table",
        "dict_type": "must be a table",
        "finite_number": "must be a finite number",
        "string_too_short": "must not be empty",
    }
    if kind in simple:
        return where.key(), simple[kind] + got, False
    if kind == "literal_error":
        return where.key(), f"must be one of {ctx.get('expected', '?')}{got}", False
    bounds = {
        "greater_than": (">", "gt"),
        "greater_than_equal": (">=", "ge"),
        "less_than": ("<", "lt"),
        "less_than_equal": ("<=", "le"),
    }
    if kind in bounds:
        op, name = bounds[kind]
        return where.key(), f"must be {op} {_format_bound(ctx.get(name))}{got}", False
    if kind in ("too_short", "too_long"):
        length = _fixed_tuple_length(where.annotation)
        n = ctx.get("actual_length", len(value) if isinstance(value, (list, tuple)) else "?")
        if length is not None:
            return where.key(), f"must have exactly {length} values (got {n})", False
        if kind == "too_short":
            need = ctx.get("min_length")
            return where.key(), f"must have at least {need} item{'s' if need != 1 else ''} (got {n})", False
        most = ctx.get("max_length")
        return where.key(), f"must have at most {most} item{'s' if most != 1 else ''} (got {n})", False
    if kind == "string_pattern_mismatch":
        return where.key(), f"must be a name of letters, digits, '_' or '-', starting with a letter{got}", False
    # Anything else: pydantic's own words, still on one line and naming the key.
    msg = str(err.get("msg", "invalid value"))
    msg = msg[:1].lower() + msg[1:]
    return where.key(), msg + got, False


def _other_mesh_kind_hint(model: type[BaseModel], name: str) -> str:
    from morphofold.config.schema import FileMesh, OutlineMesh

    if model is FileMesh and name in OutlineMesh.model_fields:
        return "(only for a generated mesh, with 'outline')"
    if model is OutlineMesh and name in FileMesh.model_fields:
        return "(only for a mesh read from a 'file')"
    return ""


def _scenario_error_from_validation(exc: ValidationError, source: str, raw: Any) -> ScenarioError:
    errors = exc.errors(include_url=False)
    # An array whose items failed also reports "too short" (the failed items are dropped):
    # a consequence, not a second problem.
    item_locs = [tuple(e["loc"]) for e in errors]
    errors = [
        e
        for e in errors
        if not (
            e["type"] == "too_short"
            and any(len(o) > len(e["loc"]) and o[: len(e["loc"])] == tuple(e["loc"]) for o in item_locs)
        )
    ]
    described = [_describe(e, raw) for e in errors]
    # A misspelt key is reported as unknown; the required key it was meant to be is then also
    # "missing", which is the same mistake: keep the unknown-key report, first.
    suggested = set()
    for key, msg, unknown in described:
        m = re.match(r"\(did you mean '([^']+)'\?\)", msg) if unknown else None
        if m:
            suggested.add(key.rpartition(".")[0] + "." + m.group(1) if "." in key else m.group(1))
    described = [d for d in described if not (d[1] == "required key is missing" and d[0] in suggested)]
    described.sort(key=lambda d: not d[2])
    if not described:  # pragma: no cover - pydantic always reports at least one error
        return ScenarioError(source, "invalid scenario")
    first_key, first_msg, first_unknown = described[0]
    others = []
    for key, msg, unknown in described[1:]:
        if unknown:
            others.append(f"unknown key '{key}'" + (f" {msg}" if msg else ""))
        elif key:
            others.append(f"key '{key}': {msg}")
        else:
            others.append(msg)
    if not first_key and not first_unknown:
        return ScenarioError(source, first_msg, others=tuple(others))
    return ScenarioError(source, first_msg, key=first_key, unknown_key=first_unknown, others=tuple(others))
