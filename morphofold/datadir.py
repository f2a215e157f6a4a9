"""Where the TissueFolding input data lives.

Data files are never copied into morphofold; scenarios name them by a path relative to a data
directory, resolved in this order: the CLI's ``--data-dir`` (an explicit argument), the
``MORPHOFOLD_DATA_DIR`` environment variable, the scenario key ``data_dir`` (the config loader
applies these three), then ``../shared/data`` seen from the working directory and from the
repository root.

A data directory that is named (``MORPHOFOLD_DATA_DIR``, as the container sets it to ``/data``)
but does not exist only matters to scenes that read data files: the others run without it, and
those that read data fail with :func:`missing_data_message`, which says what to mount.
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["ENV_VAR", "candidate_data_dirs", "find_data_dir", "missing_data_message", "named_missing_data_dir",
           "resolve_data_path"]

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


def named_missing_data_dir(explicit: str | os.PathLike | None = None) -> str | None:
    """How the data directory was named (``--data-dir DIR`` or ``MORPHOFOLD_DATA_DIR=DIR``) when
    the named folder does not exist; None when none is named or it exists."""
    if explicit:
        named, folder = f"--data-dir {explicit}", Path(explicit).expanduser()
    elif os.environ.get(ENV_VAR):
        named, folder = f"{ENV_VAR}={os.environ[ENV_VAR]}", Path(os.environ[ENV_VAR]).expanduser()
    else:
        return None
    return None if folder.is_dir() else named


def missing_data_message(what: str, named: str) -> str:
    """One line for a scene that reads data from a data directory that is not there: ``what``
    (e.g. ``"key 'mesh.file' ('tissuefolding/meshes/x.mesh')"``) needs the TissueFolding data,
    ``named`` (``MORPHOFOLD_DATA_DIR=/data``) does not exist, and what to mount or set."""
    folder = named.split("=", 1)[1] if "=" in named else named.split(" ", 1)[-1]
    return (
        f"{what} needs the TissueFolding data, but {named} does not exist: mount it with "
        f"-v /path/to/shared/data:{folder}:ro (container), or point --data-dir or {ENV_VAR} at the "
        "folder holding tissuefolding/"
    )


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
    named = named_missing_data_dir(explicit)
    if named is not None:
        raise FileNotFoundError(missing_data_message(f"{p}", named))
    base = find_data_dir(explicit)
    if base is not None and (base / p).exists():
        return (base / p).resolve()
    searched = ", ".join(str(c) for c in candidate_data_dirs(explicit))
    raise FileNotFoundError(
        f"{p}: not found in the data directory (searched {searched}; set data_dir, "
        f"--data-dir or {ENV_VAR})"
    )
