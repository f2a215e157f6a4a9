"""Checkpoints for resuming long runs: one ``.npz`` file per checkpoint, written atomically.

Layout inside the run's output folder::

    checkpoints/step_00000120.npz
    checkpoints/step_00000240.npz
    checkpoints/step_00000360.npz     (only the newest ``keep`` are kept, default 3)

A checkpoint file is an uncompressed NumPy ``.npz`` archive (a zip file, every member with a
CRC-32): one ``.npy`` member per state array, stored byte for byte, so float64 state comes back
bit-exact and a resumed run reproduces the uninterrupted one; plus a member
``__morphofold_checkpoint__`` holding UTF-8 JSON: the format name and version, the caller's metadata
(step, time in s, dt in s, ...; JSON floats round-trip exactly) and the name, dtype and shape of
every array. Nothing is pickled: a checkpoint cannot run code when loaded.

A file that is truncated or damaged (zip directory missing, CRC mismatch, header or JSON
unreadable, arrays not as listed) raises :class:`CorruptCheckpointError` naming the file;
:func:`latest_checkpoint` skips such files with a :class:`CorruptCheckpointWarning` and falls
back to the previous checkpoint.
"""

from __future__ import annotations

import json
import os
import re
import warnings
import zipfile
import zlib
from pathlib import Path
from typing import Any

import numpy as np

from morphofold.io.atomic import atomic_path

__all__ = [
    "CHECKPOINTS_DIR",
    "CheckpointError",
    "CorruptCheckpointError",
    "CorruptCheckpointWarning",
    "CheckpointStore",
    "checkpoint_path",
    "list_checkpoints",
    "save_checkpoint",
    "load_checkpoint",
    "latest_checkpoint",
    "prune_checkpoints",
]

CHECKPOINTS_DIR = "checkpoints"
_FORMAT = "morphofold-checkpoint"
_VERSION = 1
_META_KEY = "__morphofold_checkpoint__"
_NAME_RE = re.compile(r"^step_(\d{8,})\.npz$")
_ARRAY_NAME_RE = re.compile(r"^[A-Za-z][A-Za-z0-9_.\-]*$")


class CheckpointError(ValueError):
    """A checkpoint cannot be written or read as asked."""


class CorruptCheckpointError(CheckpointError):
    """A checkpoint file exists but is truncated, damaged or not a morphofold checkpoint."""


class CorruptCheckpointWarning(UserWarning):
    """A corrupt checkpoint was skipped in favour of an older one."""


def checkpoint_path(checkpoint_dir: str | os.PathLike[str], step: int) -> Path:
    """``checkpoint_dir / f"step_{step:08d}.npz"``."""
    if step < 0:
        raise ValueError(f"step must be >= 0, got {step}")
    return Path(checkpoint_dir) / f"step_{int(step):08d}.npz"


def list_checkpoints(checkpoint_dir: str | os.PathLike[str]) -> list[tuple[int, Path]]:
    """``(step, path)`` of every ``step_NNNNNNNN.npz`` in the folder, oldest step first.

    Unchecked: corrupt files are listed too. A missing folder gives an empty list.
    """
    d = Path(checkpoint_dir)
    if not d.is_dir():
        return []
    found = []
    for entry in d.iterdir():
        m = _NAME_RE.match(entry.name)
        if m and entry.is_file():
            found.append((int(m.group(1)), entry))
    return sorted(found)


def save_checkpoint(
    path: str | os.PathLike[str],
    *,
    arrays: dict[str, np.ndarray],
    metadata: dict[str, Any],
) -> Path:
    """Write a checkpoint atomically: the arrays byte for byte, the metadata as JSON.

    Parameters
    ----------
    path:
        Target file (conventionally ``checkpoint_path(dir, step)``); its folder must exist.
    arrays:
        Name -> numeric or boolean array (any shape, any byte order; object arrays refused).
        Names start with a letter and use letters, digits, ``_ . -``.
    metadata:
        JSON-serialisable dictionary (numbers, strings, lists, dictionaries; finite floats).

    Returns
    -------
    Path
        ``Path(path)``.
    """
    payload: dict[str, np.ndarray] = {}
    listing = {}
    for name, value in arrays.items():
        if not _ARRAY_NAME_RE.match(name):
            raise CheckpointError(
                f"checkpoint array name {name!r}: use a letter first, then letters, digits, _ . -"
            )
        arr = np.asarray(value)
        if arr.dtype.hasobject or arr.dtype.kind not in "biufc":
            raise CheckpointError(f"checkpoint array {name!r}: dtype {arr.dtype} is not numeric")
        payload[name] = arr
        listing[name] = {"dtype": arr.dtype.str, "shape": list(arr.shape)}
    try:
        header = json.dumps(
            {"format": _FORMAT, "version": _VERSION, "metadata": metadata, "arrays": listing},
            allow_nan=False,
            sort_keys=True,
        )
    except (TypeError, ValueError) as err:
        raise CheckpointError(f"checkpoint metadata is not JSON-serialisable: {err}") from None
    payload[_META_KEY] = np.frombuffer(header.encode("utf-8"), dtype=np.uint8)
    with atomic_path(path) as tmp:
        # A file object, not a name: np.savez would append ".npz" to a name without it.
        with open(tmp, "wb") as f:
            np.savez(f, **payload)
    return Path(path)


def load_checkpoint(path: str | os.PathLike[str]) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Read a checkpoint written by :func:`save_checkpoint`.

    Every member is read in full, so zip CRC-32 checks cover the whole file.

    Returns
    -------
    arrays:
        Name -> array, bit-identical to what was saved (dtype and shape included).
    metadata:
        The metadata dictionary.

    Raises
    ------
    FileNotFoundError
        No such file.
    CorruptCheckpointError
        The file is truncated, damaged or not a morphofold checkpoint; the message names it.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint {path} does not exist")

    def corrupt(reason: str) -> CorruptCheckpointError:
        return CorruptCheckpointError(
            f"checkpoint {path} is corrupt or truncated ({reason}); delete it to resume from "
            f"the previous checkpoint"
        )

    with open(path, "rb") as f:
        magic = f.read(4)
    # Check the zip signature first: np.load would otherwise try other formats and report
    # e.g. "pickled data", a misleading hint for a damaged file.
    if magic != b"PK\x03\x04":
        raise corrupt("empty file" if not magic else "not a zip (.npz) archive")
    try:
        loaded = np.load(path, allow_pickle=False)
        if not isinstance(loaded, np.lib.npyio.NpzFile):
            raise corrupt("not an .npz archive")
        with loaded as npz:
            members = {name: npz[name] for name in npz.files}
    except CorruptCheckpointError:
        raise
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile, zlib.error) as err:
        raise corrupt(f"{type(err).__name__}: {err}") from None

    raw_header = members.pop(_META_KEY, None)
    if raw_header is None:
        raise corrupt(f"no {_META_KEY} member: not a morphofold checkpoint")
    try:
        header = json.loads(raw_header.tobytes().decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise corrupt(f"metadata unreadable: {err}") from None
    if not isinstance(header, dict) or header.get("format") != _FORMAT:
        raise corrupt("metadata is not a morphofold checkpoint header")
    if header.get("version") != _VERSION:
        raise CheckpointError(
            f"checkpoint {path} has format version {header.get('version')!r}; this morphofold "
            f"reads version {_VERSION}"
        )
    listing = header.get("arrays", {})
    if set(listing) != set(members):
        raise corrupt(f"arrays {sorted(members)} do not match the listed {sorted(listing)}")
    for name, arr in members.items():
        spec = listing[name]
        if arr.dtype.str != spec["dtype"] or list(arr.shape) != spec["shape"]:
            raise corrupt(
                f"array {name!r} is {arr.dtype.str} {list(arr.shape)}, listed as "
                f"{spec['dtype']} {spec['shape']}"
            )
    return members, header["metadata"]


def latest_checkpoint(checkpoint_dir: str | os.PathLike[str]) -> Path | None:
    """The newest readable checkpoint in ``checkpoint_dir`` (e.g. ``out_dir / "checkpoints"``).

    Files are tried newest step first; a corrupt one is skipped with a
    :class:`CorruptCheckpointWarning` (naming it and the reason) and the previous one tried.
    Each candidate is read in full to check it.

    Returns
    -------
    Path | None
        The checkpoint's path, or None if the folder is missing or holds no readable checkpoint.
    """
    found = _newest_readable(checkpoint_dir)
    return None if found is None else found[0]


def _newest_readable(
    checkpoint_dir: str | os.PathLike[str],
) -> tuple[Path, dict[str, np.ndarray], dict[str, Any]] | None:
    for _step, path in reversed(list_checkpoints(checkpoint_dir)):
        try:
            arrays, metadata = load_checkpoint(path)
        except CorruptCheckpointError as err:
            # stacklevel 3: point at the caller of latest_checkpoint / CheckpointStore.
            warnings.warn(f"skipping {err}", CorruptCheckpointWarning, stacklevel=3)
            continue
        return path, arrays, metadata
    return None


def prune_checkpoints(checkpoint_dir: str | os.PathLike[str], *, keep: int = 3) -> list[Path]:
    """Delete all but the ``keep`` newest checkpoints (by step); return the deleted paths.

    Leftover temporaries of interrupted writes (hidden ``.step_*.tmp.npz`` files) are deleted
    too.
    """
    if keep < 1:
        raise ValueError(f"keep must be >= 1, got {keep}")
    found = list_checkpoints(checkpoint_dir)
    removed = [p for _s, p in found[:-keep]]
    d = Path(checkpoint_dir)
    if d.is_dir():
        removed += [e for e in d.iterdir() if e.name.startswith(".step_") and ".tmp" in e.name]
    for p in removed:
        p.unlink(missing_ok=True)
    return removed


class CheckpointStore:
    """The checkpoints of one run: save by step number, keep the newest ``keep``, find the latest.

    Parameters
    ----------
    checkpoint_dir:
        Folder of the ``step_NNNNNNNN.npz`` files (created if missing), conventionally
        ``out_dir / CHECKPOINTS_DIR``.
    keep:
        How many checkpoints to keep (>= 1, default 3). Older ones are deleted after each save.
    """

    def __init__(self, checkpoint_dir: str | os.PathLike[str], *, keep: int = 3) -> None:
        if keep < 1:
            raise ValueError(f"keep must be >= 1, got {keep}")
        self.checkpoint_dir = Path(checkpoint_dir)
        self.keep = keep
        self.checkpoint_dir.mkdir(parents=True, exist_ok=True)

    def save(self, step: int, *, arrays: dict[str, np.ndarray], metadata: dict[str, Any]) -> Path:
        """Write ``step_{step:08d}.npz`` (``metadata["step"]`` is set to ``step``), then prune."""
        path = save_checkpoint(
            checkpoint_path(self.checkpoint_dir, step),
            arrays=arrays,
            metadata={**metadata, "step": int(step)},
        )
        prune_checkpoints(self.checkpoint_dir, keep=self.keep)
        return path

    def latest(self) -> Path | None:
        """See :func:`latest_checkpoint`."""
        return latest_checkpoint(self.checkpoint_dir)

    def load_latest(self) -> tuple[Path, dict[str, np.ndarray], dict[str, Any]] | None:
        """``(path, arrays, metadata)`` of the newest readable checkpoint, or None.

        Corrupt newer files are skipped with a warning, as in :func:`latest_checkpoint`.
        """
        return _newest_readable(self.checkpoint_dir)
