"""The shared state of a modelinput conversion: what was consumed, what is unmapped, warnings.

Each option family is mapped by a mixin (:mod:`.map_setup`, :mod:`.map_growth`,
:mod:`.map_layers`) on top of :class:`ConverterBase`; :mod:`.converter` puts them together.
Every entry is either consumed (mapped, or neutral: morphofold does exactly that) or listed in
the one "not mapped" warning by :meth:`ConverterBase.collect_unmapped`; nothing is dropped.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from morphofold.datadir import find_data_dir
from morphofold.io.tissuefolding.parser import ModelInput, ModelInputEntry

__all__ = ["ConverterBase"]


class ConverterBase:
    def __init__(self, parsed: ModelInput, *, mesh_file: str | None, data_dir: str | os.PathLike[str] | None):
        self.parsed = parsed
        self.mesh_file = mesh_file
        self.data_dir = data_dir
        self.consumed: set[tuple[int, int]] = set()
        # Unmapped things: (group title, entries, reason) in file order.
        self.unmapped: list[tuple[str, list[ModelInputEntry]]] = []
        self.warnings: list[str] = []
        self.defaults_used: list[str] = []
        # mapped, but TissueFolding's result is not reproduced exactly: one line each, shown once
        self.approximated: list[str] = []
        self.scenario: dict[str, Any] = {}
        self.basename = Path(parsed.path).name

    # -- helpers ------------------------------------------------------------------------------

    def show(self, entry: ModelInputEntry) -> str:
        """``Key = values``, with its line when the key alone does not identify it (a key that
        repeats in its section, or one sharing a line, like the Noise after each modulus)."""
        groups = [g for s in self.parsed.sections for g in (s.entries, *(b.entries for b in s.blocks))]
        group = next(g for g in groups if any(e.ident == entry.ident for e in g))
        same_name = sum(1 for e in group if e.name == entry.name)
        before = [e.name for e in group if e.line == entry.line and e.column < entry.column]
        if before:
            return f"{entry.text()} (line {entry.line}, after {', '.join(before)})"
        if same_name > 1:
            return f"{entry.text()} (line {entry.line})"
        return entry.text()

    def take(self, entry: ModelInputEntry | None) -> ModelInputEntry | None:
        if entry is not None:
            self.consumed.add(entry.ident)
        return entry

    def take_if(self, entry: ModelInputEntry | None, neutral: Iterable[float]) -> None:
        """Consume an entry whose every value is neutral (morphofold does exactly that)."""
        if entry is None:
            return
        try:
            values = [float(v) for v in entry.values]
        except ValueError:
            return
        if values and all(v in tuple(neutral) for v in values):
            self.take(entry)

    def section(self, name: str) -> Any:
        return self.parsed.section(name)

    # -- mapping ------------------------------------------------------------------------------

    def data_file(self, entry: ModelInputEntry, folder: str) -> str | None:
        """Where the file an entry names is: the path as written relative to the modelinput's
        folder when it exists there (TissueFolding reads it so), else ``folder/<basename>`` in
        the data directory; a file inside the data directory is named relative to it. None when
        neither exists (the caller warns)."""
        written = entry.string().replace("\\", "/")
        root = find_data_dir(self.data_dir)
        beside = (Path(self.parsed.path).parent / written).resolve()
        if beside.is_file():
            if root is not None and beside.is_relative_to(root.resolve()):
                return beside.relative_to(root.resolve()).as_posix()
            return str(beside)
        candidate = f"{folder}/{Path(written).name}"
        if root is not None and (root / candidate).is_file():
            return candidate
        return None

    def data_file_or_written(self, entry: ModelInputEntry, folder: str) -> str:
        """:meth:`data_file`, or the path as written with a warning."""
        found = self.data_file(entry, folder)
        if found is not None:
            return found
        written = entry.string()
        self.warnings.append(
            f"{self.basename}:{entry.line}: {entry.name} '{written}' is neither beside the modelinput "
            f"nor {folder}/{Path(written.replace(chr(92), '/')).name} in the data directory: kept as is"
        )
        return written

    def collect_unmapped(self) -> None:
        listed = {e.ident for _, entries in self.unmapped for e in entries}
        groups: list[tuple[int, str, list[ModelInputEntry]]] = [
            (entries[0].line if entries else 0, title, entries) for title, entries in self.unmapped
        ]
        for section in self.parsed.sections:
            head = [e for e in section.entries if e.ident not in self.consumed and e.ident not in listed]
            if head:
                groups.append((head[0].line, f"{section.name} (line {section.line})", head))
            for block in section.blocks:
                rest = [e for e in block.entries if e.ident not in self.consumed and e.ident not in listed]
                if rest:
                    groups.append((block.line, f"{section.name} block {block.index} (line {block.line})", rest))
        groups.sort(key=lambda g: g[0])
        self.unmapped = [(title, entries) for _, title, entries in groups]
