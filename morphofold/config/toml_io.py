"""TOML text in and out: read a file into its table (one-line errors with the line and column of a
syntax error) and write nested dicts back as readable TOML."""

from __future__ import annotations

import os
import re
import tomllib
from pathlib import Path
from typing import Any

from morphofold.config.errors import ScenarioError

__all__ = ["read_toml_file", "format_toml", "toml_value", "toml_key", "toml_error_message"]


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
        raise error(source, toml_error_message(exc)) from None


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


def toml_key(key: str) -> str:
    return key if _BARE_KEY.fullmatch(key) else _toml_string(key)


def toml_value(value: Any) -> str:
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
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{toml_key(str(k))} = {toml_value(v)}" for k, v in value.items()) + " }"
    raise TypeError(f"cannot write {type(value).__name__} to TOML: {value!r}")


def _emit_table(path: list[str], table: dict[str, Any], lines: list[str], *, array_item: bool) -> None:
    if path:
        name = ".".join(toml_key(p) for p in path)
        lines.append("")
        lines.append(f"[[{name}]]" if array_item else f"[{name}]")
    for key, value in table.items():
        if value is None or isinstance(value, dict) or _is_table_array(value):
            continue
        lines.append(f"{toml_key(str(key))} = {toml_value(value)}")
    for key, value in table.items():
        if isinstance(value, dict):
            _emit_table([*path, str(key)], value, lines, array_item=False)
        elif _is_table_array(value):
            for item in value:
                _emit_table([*path, str(key)], item, lines, array_item=True)


# ---------------------------------------------------------------------------------------------
# TOML syntax errors

_AT_LINE = re.compile(r"\s*\(at line (\d+), column (\d+)\)\s*$")
_AT_END = re.compile(r"\s*\(at end of document\)\s*$")


def toml_error_message(exc: tomllib.TOMLDecodeError) -> str:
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
