"""What every scenario section shares: the strict frozen base model, hours-to-seconds
conversion, one-line validation errors, data-path and name annotations, element selectors."""

from __future__ import annotations

import math
from typing import Annotated, Any, ClassVar, Literal, get_args

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, model_validator
from pydantic_core import PydanticCustomError

SECONDS_PER_HOUR = 3600.0

Placement = Literal["apical", "basal", "middle"]
PLACEMENTS: tuple[str, ...] = get_args(Placement)


def scenario_error(key: str | None, message: str) -> PydanticCustomError:
    """A validation error at ``key`` (dotted path relative to the model being validated)."""
    return PydanticCustomError("scenario", "{message}", {"key": key, "message": message})


def format_value(value: Any, limit: int = 60) -> str:
    """A value as the user wrote it in TOML, for 'got ...' in messages (one line, shortened)."""
    if isinstance(value, bool):
        text = "true" if value else "false"
    elif isinstance(value, str):
        text = "'" + value.replace("\n", "\\n") + "'"
    elif isinstance(value, float):
        text = repr(value)
    elif isinstance(value, int):
        text = str(value) if abs(value) < 10**30 else f"{str(value)[:12]}...({len(str(value))} digits)"
    elif isinstance(value, (list, tuple)):
        text = "[" + ", ".join(format_value(v, limit) for v in value[:8]) + (", ...]" if len(value) > 8 else "]")
    elif isinstance(value, dict):
        items = list(value.items())[:8]
        text = "{" + ", ".join(f"{k} = {format_value(v, limit)}" for k, v in items)
        text += ", ...}" if len(value) > 8 else "}"
    else:
        text = repr(value)
    text = text.replace("\n", " ")
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _as_tuple(value: Any) -> Any:
    # TOML arrays arrive as lists; the models hold tuples so that they are immutable and hashable.
    return tuple(value) if isinstance(value, list) else value


class DataPathMarker:
    """Annotation marker: the string is a data-relative path that the loader resolves.

    ``builtins`` are values that name something built in instead of a file.
    """

    def __init__(self, builtins: tuple[str, ...] = ()):
        self.builtins = builtins

    def __repr__(self) -> str:  # shows in generated docs and errors, keep it short
        return "DataPath"


DataPath = Annotated[str, Field(min_length=1), DataPathMarker()]
Name = Annotated[
    str,
    Field(
        pattern=r"^[A-Za-z][A-Za-z0-9_\-]*$",
        description="letters, digits, '_' or '-', starting with a letter",
    ),
]


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


class _Model(BaseModel):
    """Base of every scenario section: frozen, unknown keys rejected, strict types, finite floats.

    ``time_keys`` lists the quantities (``"step"`` ...) a section accepts as ``<q>_s`` or
    ``<q>_h``: hours are converted to seconds before validation so the model holds ``<q>_s``.
    """

    model_config = ConfigDict(
        frozen=True,
        extra="forbid",
        strict=True,
        allow_inf_nan=False,
    )

    time_keys: ClassVar[tuple[str, ...]] = ()

    @model_validator(mode="before")
    @classmethod
    def _hours_to_seconds(cls, data: Any) -> Any:
        if not cls.time_keys or not isinstance(data, dict):
            return data
        out = dict(data)
        for quantity in cls.time_keys:
            key_h, key_s = f"{quantity}_h", f"{quantity}_s"
            if key_h not in out:
                continue
            if key_s in out:
                raise scenario_error(key_h, f"give {key_s} or {key_h}, not both")
            value = out.pop(key_h)
            if not _is_number(value):
                raise scenario_error(key_h, f"must be a number (got {format_value(value)})")
            try:
                seconds = float(value) * SECONDS_PER_HOUR
            except OverflowError:
                seconds = math.inf
            if not math.isfinite(seconds):
                raise scenario_error(key_h, f"must be a finite number (got {format_value(value)})")
            out[key_s] = seconds
        return out


def _check_window(
    data: Any, start: str, end: str, *, start_default: float | None, inclusive: bool = False
) -> None:
    """Raise if ``end`` is not after ``start`` (keys as the user wrote them, checked before the
    hour conversion so the message names the user's key)."""
    if not isinstance(data, dict):
        return

    def describe(key: str, raw: Any, seconds: float) -> str:
        if key.endswith("_h"):
            return f"{key} = {format_value(raw)} h = {seconds:g} s"
        return f"{key} = {format_value(raw)} s"

    def pick(quantity: str, default: float | None) -> tuple[str, float | None, Any]:
        for key, scale in ((f"{quantity}_s", 1.0), (f"{quantity}_h", SECONDS_PER_HOUR)):
            if key in data:
                v = data[key]
                if not _is_number(v):
                    return key, None, v
                try:
                    return key, float(v) * scale, v
                except OverflowError:
                    return key, None, v
        return f"{quantity}_s", default, default

    start_key, start_s, start_raw = pick(start, start_default)
    end_key, end_s, end_raw = pick(end, None)
    if start_s is None or end_s is None or not (math.isfinite(start_s) and math.isfinite(end_s)):
        return
    if end_s < start_s or (end_s == start_s and not inclusive):
        raise scenario_error(
            end_key,
            f"must be later than the start ({describe(start_key, start_raw, start_s)}; "
            f"got {describe(end_key, end_raw, end_s)})",
        )


def _times_h_to_s(data: Any, quantity: str) -> Any:
    """``<quantity>_h`` (a list of hours) -> ``<quantity>_s`` (a list of seconds), raw input."""
    if not isinstance(data, dict) or f"{quantity}_h" not in data:
        return data
    key_h, key_s = f"{quantity}_h", f"{quantity}_s"
    if key_s in data:
        raise scenario_error(key_h, f"give {key_s} or {key_h}, not both")
    out = dict(data)
    value = out.pop(key_h)
    if not isinstance(value, (list, tuple)) or not all(_is_number(v) for v in value):
        raise scenario_error(key_h, f"must be a list of numbers (got {format_value(value)})")
    out[key_s] = [float(v) * SECONDS_PER_HOUR for v in value]
    return out


# Element selectors of [[materials]] and [[growth]]: names, and placements (empty: all).
_Selector = Annotated[tuple[Name, ...], BeforeValidator(_as_tuple)]
_PlacementSelector = Annotated[tuple[Placement, ...], BeforeValidator(_as_tuple)]
