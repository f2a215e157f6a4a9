"""Where the TissueFolding input data lives.

Data files are never copied into morphofold; scenarios name them by a path relative to a data
directory, resolved in this order: the CLI's ``--data-dir`` (an explicit argument), the
``MORPHOFOLD_DATA_DIR`` environment variable, the scenario key ``data_dir`` (the config loader
applies these three), then ``../shared/data`` seen from the working directory and from the
repository root.
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["ENV_VAR", "candidate_data_dirs", "find_data_dir", "resolve_data_path"]

ENV_VAR = "MORPHOFOLD_DATA_DIR"
_REPO_ROOT = Path(__file__).resolve().parents[2]


def candidate_data_dirs(explicit: str | os.PathLike | None = None) -> list[Path]:
    """The directories searched, in order."""
    out: list[Path] = []
    if explicit:
        out.append(Path(explicit).expanduser())
    env = os.environ.get(ENV_VAR)
    if env:
        out.append(Path(env).expanduser())
    out.append(Path.cwd() / ".." / "shared" / "data")
    out.append(_REPO_ROOT / ".." / "shared" / "data")
    return out


def find_data_dir(explicit: str | os.PathLike | None = None) -> Path | None:
    """The first existing data directory, or None. An explicit directory that does not exist
    is returned as is, so the caller's error names it."""
    if explicit:
        return Path(explicit).expanduser().resolve()
    for candidate in candidate_data_dirs(None):
        if candidate.is_dir():
            return candidate.resolve()
    return None


def resolve_data_path(relative: str | os.PathLike, explicit: str | os.PathLike | None = None) -> Path:
    """Resolve a data-relative path; absolute paths and paths that exist as given pass through.

    Raises FileNotFoundError naming the path and the directories searched.
    """
    p = Path(relative).expanduser()
    if p.is_absolute() or p.exists():
        if p.exists():
            return p.resolve()
        raise FileNotFoundError(f"{p}: file not found")
    base = find_data_dir(explicit)
    if base is not None and (base / p).exists():
        return (base / p).resolve()
    searched = ", ".join(str(c) for c in candidate_data_dirs(explicit))
    raise FileNotFoundError(
        f"{p}: not found in the data directory (searched {searched}; set data_dir, "
        f"--data-dir or {ENV_VAR})"
    )
