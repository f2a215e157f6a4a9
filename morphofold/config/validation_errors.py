"""pydantic validation errors -> one-line :class:`~morphofold.config.errors.ScenarioError`
messages that name the user's key (``mesh.layers[1].thickness_um``), the value written, and a
suggestion for a misspelt key."""

from __future__ import annotations

import difflib
import re
import types
import typing
from typing import Any

from pydantic import BaseModel, ValidationError

from morphofold.config.errors import ScenarioError
from morphofold.config.schema import Scenario, format_value
from morphofold.config.toml_io import toml_key

__all__ = ["scenario_error_from_validation"]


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
                text += ("." if text else "") + toml_key(part)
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


def scenario_error_from_validation(exc: ValidationError, source: str, raw: Any) -> ScenarioError:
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
