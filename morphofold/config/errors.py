"""The one error type of scenario loading, with a one-line message that names the key.

Shapes (``FILE`` is the scenario path, or the source name given for a dict)::

    FILE: key 'mesh.layers[1].thickness_um': must be > 0 (got -1.0)
    FILE: unknown key 'mesh.lenght_x_um' (did you mean 'length_x_um'?)
    FILE: TOML syntax error at line 3, column 7: expected '=' after a key in a key/value pair
    FILE: key 'mesh.file': data file not found: 'tissuefolding/meshes/x.mesh' (searched ...)

When several problems are found the message reports the first and counts the others,
``... (and 2 more errors)``; all of them are in :attr:`ScenarioError.problems`.
"""

from __future__ import annotations

__all__ = ["ScenarioError"]


def _one_line(text: str) -> str:
    return " ".join(text.split())


class ScenarioError(ValueError):
    """A scenario file or dict that cannot be used.

    Parameters
    ----------
    source
        The file path (or a name for a dict) the scenario came from.
    message
        What is wrong, without the source or key prefix.
    key
        Dotted key path with list indices (``mesh.layers[1].thickness_um``), or None when the
        problem is not tied to one key (syntax errors, unreadable file).
    unknown_key
        True when the problem is a key the schema does not know; the message then reads
        ``unknown key '...'`` instead of ``key '...': ...``.
    others
        Further problems found, as full one-line messages (without the source prefix).
    """

    def __init__(
        self,
        source: str,
        message: str,
        *,
        key: str | None = None,
        unknown_key: bool = False,
        others: tuple[str, ...] = (),
    ):
        self.source = str(source)
        self.key = key
        self.detail = _one_line(message)
        self.unknown_key = unknown_key
        self.others = tuple(_one_line(o) for o in others)
        super().__init__(self._format())

    @property
    def problem(self) -> str:
        """The first problem, without the source prefix."""
        if self.key is None:
            return self.detail
        if self.unknown_key:
            return f"unknown key '{self.key}'" + (f" {self.detail}" if self.detail else "")
        return f"key '{self.key}': {self.detail}"

    @property
    def problems(self) -> tuple[str, ...]:
        """Every problem found, the first one first (without the source prefix)."""
        return (self.problem, *self.others)

    def _format(self) -> str:
        text = f"{self.source}: {self.problem}"
        if self.others:
            n = len(self.others)
            text += f" (and {n} more error{'s' if n > 1 else ''})"
        return _one_line(text)
