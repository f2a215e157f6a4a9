"""Read TissueFolding ``.modelinput`` files into sections, entries and blocks (FILE:LINE errors).

A ``.modelinput`` is a list of sections (an unindented ``Name:`` line) of indented
``Key(annotation): values`` entries. The annotation in parentheses says the type or unit
(``TimeStep(sec)``, ``MaxValue(fractionPerHour-DV,AP,AB)``). A line may hold several entries
(``YoungsModulusApical: 100.0  YoungsModulusBasal: 25.0 ...``), values may continue on the next
line (``cloneInformation(...):`` then the numbers), and some sections repeat a block of entries
(one block per growth function, started by ``GrowthFunctionType``).
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = [
    "ModelInputError",
    "ModelInputEntry",
    "ModelInputBlock",
    "ModelInputSection",
    "ModelInput",
    "parse_modelinput",
    "UNIFORM_GROWTH_TYPE",
]

#: TissueFolding's GrowthFunctionType code of uniform growth (MaxValue + Angle, no centre), as
#: in paperversion_full_options.modelinput; 2 is a ring (Centre, radii), 3 a grid growth map;
#: all three are mapped (morphofold.growth).
UNIFORM_GROWTH_TYPE = 1
_GROWTH_TYPE_NAMES = {1: "uniform", 2: "ring", 3: "grid map"}

#: Sections whose entries repeat as blocks, and the key that opens each block.
_BLOCK_STARTS = {
    "GrowthOptions": "GrowthFunctionType",
    "ShapeChangeOptions": "ShapeChangeFunctionType",
    "MyosinOptions": "InitialTime",
    "ECM_Perturbation": "ApplyToApicalECM",
    "Stiffness_Perturbation": "ApplyToApically",
    "ApicoBasalVolumeRedistributionOptions": "timeOfVolumeRedistribution",
}

_SECTION_LINE = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*):\s*$")
_KEY_TOKEN = re.compile(r"^[A-Za-z_][^\s]*:$")


class ModelInputError(ValueError):
    """A ``.modelinput`` that cannot be read; the message is ``FILE:LINE: what``."""

    def __init__(self, path: str, line: int | None, message: str):
        self.path, self.line = path, line
        super().__init__(f"{path}:{line}: {message}" if line else f"{path}: {message}")


@dataclass(frozen=True, kw_only=True)
class ModelInputEntry:
    """One ``Key(annotation): values`` entry."""

    path: str
    line: int
    column: int  # position of the entry on its line (0 = first), to tell apart same-line keys
    key: str  # as written, without the colon: "TimeStep(sec)"
    name: str  # before the parenthesis: "TimeStep"
    annotation: str | None  # inside the parentheses: "sec"
    values: tuple[str, ...]

    @property
    def ident(self) -> tuple[int, int]:
        return (self.line, self.column)

    def text(self) -> str:
        """``Key = values`` as shown in warnings."""
        return f"{self.key} = {' '.join(self.values)}" if self.values else f"{self.key} = (no value)"

    def error(self, message: str) -> ModelInputError:
        return ModelInputError(self.path, self.line, f"{self.key}: {message}")

    def _need(self, count: int) -> None:
        if len(self.values) < count:
            raise self.error(f"expected {count} value(s), got {len(self.values)}")

    def float(self, index: int = 0) -> float:
        self._need(index + 1)
        try:
            return float(self.values[index])
        except ValueError:
            raise self.error(f"not a number: {self.values[index]!r}") from None

    def floats(self, count: int) -> tuple[float, ...]:
        return tuple(self.float(i) for i in range(count))

    def int(self, index: int = 0) -> int:
        self._need(index + 1)
        try:
            return int(self.values[index])
        except ValueError:
            raise self.error(f"not an integer: {self.values[index]!r}") from None

    def bool(self, index: int = 0) -> bool:
        value = self.int(index)
        if value not in (0, 1):
            raise self.error(f"expected 0 or 1, got {self.values[index]!r}")
        return bool(value)

    def string(self) -> str:
        self._need(1)
        return " ".join(self.values)


@dataclass(frozen=True, kw_only=True)
class ModelInputBlock:
    """A repeated block of a section (one growth function, one myosin function, ...)."""

    index: int  # 1-based, as the blocks are counted in messages
    line: int
    entries: tuple[ModelInputEntry, ...]

    def get(self, name: str) -> ModelInputEntry | None:
        return next((e for e in self.entries if e.name == name), None)


@dataclass(frozen=True, kw_only=True)
class ModelInputSection:
    """A section: entries before the first block, then the blocks."""

    name: str
    line: int
    entries: tuple[ModelInputEntry, ...]
    blocks: tuple[ModelInputBlock, ...] = ()

    def get(self, name: str) -> ModelInputEntry | None:
        """The first section-level entry called ``name`` (key before the parenthesis)."""
        return next((e for e in self.entries if e.name == name), None)

    def all_entries(self) -> tuple[ModelInputEntry, ...]:
        return self.entries + tuple(e for b in self.blocks for e in b.entries)


@dataclass(frozen=True, kw_only=True)
class ModelInput:
    """A parsed ``.modelinput`` file."""

    path: str
    sections: tuple[ModelInputSection, ...] = field(default=())

    def section(self, name: str) -> ModelInputSection | None:
        return next((s for s in self.sections if s.name == name), None)


# ---------------------------------------------------------------------------------------------
# Parsing


def _split_key(token: str) -> tuple[str, str | None]:
    key = token[:-1]
    i = key.find("(")
    if i < 0:
        return key, None
    j = key.rfind(")")
    return key[:i], key[i + 1 : j if j > i else len(key)]


def parse_modelinput(path: str | os.PathLike[str]) -> ModelInput:
    """Parse a TissueFolding ``.modelinput`` into sections, entries and blocks.

    Raises
    ------
    ModelInputError
        ``FILE:LINE: ...`` for text outside a section, values without a key, a repeated
        section, or a block count that disagrees with its ``Number...`` entry.
    """
    name = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise ModelInputError(name, None, f"cannot read ({exc.strerror or exc})") from None

    sections: list[tuple[str, int]] = []
    # Entries as dicts while parsing: values may continue on the next line.
    pending: dict[str, Any] | None = None  # the last entry, still open for continuation values
    raw_entries: list[dict[str, Any]] = []
    section_of: list[int] = []

    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.rstrip()
        if not line.strip():
            continue
        if not line[0].isspace():
            m = _SECTION_LINE.match(line)
            if not m:
                raise ModelInputError(name, number, f"expected a section header 'Name:', got {line.strip()!r}")
            if any(s[0] == m.group(1) for s in sections):
                first = next(s[1] for s in sections if s[0] == m.group(1))
                raise ModelInputError(name, number, f"section {m.group(1)} repeated (first at line {first})")
            sections.append((m.group(1), number))
            pending = None
            continue
        if not sections:
            raise ModelInputError(name, number, "entry before the first section header")
        tokens = line.split()
        column = 0
        for token in tokens:
            if _KEY_TOKEN.match(token):
                key_name, annotation = _split_key(token)
                pending = {
                    "line": number,
                    "column": column,
                    "key": token[:-1],
                    "name": key_name,
                    "annotation": annotation,
                    "values": [],
                }
                raw_entries.append(pending)
                section_of.append(len(sections) - 1)
                column += 1
            else:
                if pending is None:
                    raise ModelInputError(name, number, f"value {token!r} without a key")
                pending["values"].append(token)

    per_section: list[list[ModelInputEntry]] = [[] for _ in sections]
    for raw_entry, s_index in zip(raw_entries, section_of):
        per_section[s_index].append(
            ModelInputEntry(
                path=name,
                line=raw_entry["line"],
                column=raw_entry["column"],
                key=raw_entry["key"],
                name=raw_entry["name"],
                annotation=raw_entry["annotation"],
                values=tuple(raw_entry["values"]),
            )
        )

    out: list[ModelInputSection] = []
    for (s_name, s_line), entries in zip(sections, per_section):
        start = _BLOCK_STARTS.get(s_name)
        head: list[ModelInputEntry] = []
        blocks: list[list[ModelInputEntry]] = []
        for e in entries:
            if start is not None and e.name == start:
                blocks.append([e])
            elif blocks:
                blocks[-1].append(e)
            else:
                head.append(e)
        section = ModelInputSection(
            name=s_name,
            line=s_line,
            entries=tuple(head),
            blocks=tuple(
                ModelInputBlock(index=i + 1, line=b[0].line, entries=tuple(b)) for i, b in enumerate(blocks)
            ),
        )
        if s_name == "GrowthOptions":
            count = section.get("NumberofGrowthFunctions")
            if count is not None and count.int() != len(section.blocks):
                raise count.error(
                    f"says {count.int()} growth functions but {len(section.blocks)} "
                    "GrowthFunctionType blocks follow"
                )
        out.append(section)
    return ModelInput(path=name, sections=tuple(out))
