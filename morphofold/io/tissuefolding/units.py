"""Units of modelinput values: times in sec or hour, growth rates per hour or per second."""

from __future__ import annotations

from morphofold.io.tissuefolding.parser import ModelInputEntry

__all__ = ["seconds", "rates_per_h"]


def seconds(entry: ModelInputEntry) -> float:
    unit = (entry.annotation or "").lower()
    if unit.startswith("sec") or unit in ("s", "number-times(sec)"):
        return entry.float()
    if unit.startswith("hour") or unit.startswith("hr"):
        return entry.float() * 3600.0
    raise entry.error(f"unknown time unit {entry.annotation!r} (expected sec or hour)")


def rates_per_h(entry: ModelInputEntry) -> list[float]:
    unit = (entry.annotation or "").lower()
    values = list(entry.floats(3))
    if "perhour" in unit or "per_hour" in unit or "perhr" in unit:
        return values
    if "persec" in unit or "per_sec" in unit:
        return [v * 3600.0 for v in values]
    raise entry.error(f"unknown rate unit {entry.annotation!r} (expected fractionPerHour)")
