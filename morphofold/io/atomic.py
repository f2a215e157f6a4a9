"""Crash-safe file writing and output-folder preparation.

Every file morphofold writes during a run (frames, the PVD index, checkpoints, summary.json) goes
through :func:`atomic_path`: the data is written to a hidden temporary file in the *same* folder,
flushed to disk with ``fsync`` and only then renamed onto the final name with ``os.replace``.
A rename within one file system is atomic, so a reader (ParaView, a resumed run) sees either the
old complete file or the new complete file, never a half-written one, even if the process is
killed or the machine loses power mid-write.
"""

from __future__ import annotations

import os
import secrets
import shutil
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from pathlib import Path

__all__ = [
    "OutputDirError",
    "atomic_path",
    "atomic_write_bytes",
    "atomic_write_text",
    "prepare_output_dir",
    "OUTPUT_DIR_MARKERS",
]

#: Entries whose presence marks a folder as a morphofold output folder, which
#: ``prepare_output_dir(..., overwrite=True)`` may clear. (summary.json and checkpoints/ are
#: written by morphofold.io, scenario.toml by the run command.)
OUTPUT_DIR_MARKERS: tuple[str, ...] = ("summary.json", "scenario.toml", "checkpoints")


class OutputDirError(ValueError):
    """The output folder cannot be used as asked (exists and is not empty, or is not ours)."""


def _fsync_dir(directory: Path) -> None:
    # The rename itself lives in the folder's entry table; fsync the folder so the new name
    # survives a power loss. Folders cannot be opened for fsync on Windows: skip there.
    if os.name != "posix":
        return
    fd = os.open(directory, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_file(path: Path) -> None:
    # O_RDWR rather than O_RDONLY: Windows refuses fsync on read-only handles.
    fd = os.open(path, os.O_RDWR)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; move it onto ``path`` when the block succeeds.

    The temporary file (created empty, named ``.<name>.<random>.tmp<suffix>`` so it keeps the
    extension and is hidden) is fsync'ed and ``os.replace``'d onto ``path`` when the ``with``
    block exits normally. If the block raises, the temporary file is removed and ``path`` keeps
    its old content (or stays absent).

    Parameters
    ----------
    path:
        Final file path. Its folder must exist.

    Yields
    ------
    Path
        The temporary path to write to (any writer may truncate or overwrite it).

    Examples
    --------
    >>> with atomic_path(out / "mesh.vtu") as tmp:      # doctest: +SKIP
    ...     meshio.write(tmp, mesh, file_format="vtu")
    """
    path = Path(path)
    directory = path.parent
    if not directory.is_dir():
        raise FileNotFoundError(f"cannot write {path}: folder {directory} does not exist")
    # O_EXCL guarantees a name of our own; mode 0o666 lets the umask decide the final
    # permissions as for any ordinary file (tempfile.mkstemp would force 0o600).
    while True:
        tmp = directory / f".{path.name}.{secrets.token_hex(6)}.tmp{path.suffix}"
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        except FileExistsError:
            continue
        os.close(fd)
        break
    try:
        yield tmp
        _fsync_file(tmp)
        os.replace(tmp, path)
    except BaseException:
        with suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    _fsync_dir(directory)


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_path`). Returns ``Path(path)``."""
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            f.write(data)
    return Path(path)


def atomic_write_text(path: str | os.PathLike[str], text: str, *, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` atomically, newlines untranslated. Returns ``Path(path)``."""
    return atomic_write_bytes(path, text.encode(encoding))


def _looks_like_output_dir(path: Path) -> bool:
    return (
        (path / "summary.json").is_file()
        or (path / "scenario.toml").is_file()
        or (path / "checkpoints").is_dir()
    )


def _clear_folder(path: Path) -> None:
    """Remove everything inside ``path`` (not ``path`` itself); never follows symbolic links."""
    for entry in path.iterdir():
        if entry.is_symlink() or not entry.is_dir():
            entry.unlink()
        else:
            shutil.rmtree(entry)


def prepare_output_dir(path: str | os.PathLike[str], *, overwrite: bool) -> Path:
    """Make ``path`` an empty output folder and return it (absolute).

    A missing folder is created (with its parents); an existing empty folder is used as is.
    An existing non-empty folder is refused unless ``overwrite``; with ``overwrite`` it is
    cleared, but only if it looks like a morphofold output folder (it holds ``summary.json``,
    ``scenario.toml`` or a ``checkpoints/`` folder), so that a mistyped ``--out`` can never wipe
    an unrelated folder. The folder itself is kept (only its contents are removed); symbolic
    links inside it are removed, never followed.

    Parameters
    ----------
    path:
        The output folder.
    overwrite:
        Allow clearing an existing morphofold output folder (the CLI's ``--overwrite``).

    Returns
    -------
    Path
        The absolute folder path.

    Raises
    ------
    OutputDirError
        ``path`` is a file; or it is not empty and ``overwrite`` is false; or ``overwrite`` is
        true but the folder does not look like a morphofold output folder, is a version-control
        checkout, or is (or contains) the current working folder or the home folder.
    """
    path = Path(path).expanduser().absolute()
    if path.exists() and not path.is_dir():
        raise OutputDirError(f"output path {path} exists and is not a folder; choose another --out")
    if not path.exists():
        path.mkdir(parents=True)
        return path
    if not any(path.iterdir()):
        return path
    if not overwrite:
        raise OutputDirError(
            f"output folder {path} already exists and is not empty; "
            f"pass --overwrite to replace it, or choose another --out"
        )
    if not _looks_like_output_dir(path):
        raise OutputDirError(
            f"refusing to overwrite {path}: it is not empty and does not look like a morphofold "
            f"output folder (no {', '.join(OUTPUT_DIR_MARKERS)}); remove it yourself or choose "
            f"another --out"
        )
    real = path.resolve()
    guarded = {Path.cwd().resolve(), Path.home().resolve()}
    # A scenario.toml also sits in users' own project folders: never clear a folder that is,
    # or contains, the working folder or the home folder, nor a git checkout.
    if any(g == real or real in g.parents for g in guarded) or (path / ".git").exists():
        raise OutputDirError(
            f"refusing to overwrite {path}: it is the working folder, the home folder, one of "
            f"their parents, or a git checkout; choose a dedicated --out folder"
        )
    _clear_folder(path)
    return path
