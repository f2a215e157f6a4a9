"""Read, check, write and hash scenarios.

``load_scenario`` parses one TOML file and validates it against :mod:`morphofold.config.schema`;
every problem becomes a :class:`~morphofold.config.errors.ScenarioError` with a one-line message
naming the key (``mesh.layers[1].thickness_um``). Data-relative paths (mesh and outline files)
are checked at load time against the data directory, so a scenario that loads can be run.

TOML text in and out is :mod:`morphofold.config.toml_io`; the translation of pydantic's errors into
those messages is :mod:`morphofold.config.validation_errors`.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ValidationError

from morphofold.config.errors import ScenarioError
from morphofold.config.schema import DataPathMarker, Scenario, format_value
from morphofold.config.toml_io import format_toml, read_toml_file
from morphofold.config.validation_errors import scenario_error_from_validation
from morphofold.datadir import ENV_VAR, candidate_data_dirs, missing_data_message, resolve_data_path

__all__ = [
    "load_scenario",
    "scenario_from_dict",
    "dump_scenario_toml",
    "scenario_hash",
    "data_path_keys",
]

# Bump when the meaning of a resolved scenario changes, so old hashes stop matching (and add a
# row to the version history in docs/scenario-hash.md).
_HASH_VERSION = "morphofold-scenario/16"


# ---------------------------------------------------------------------------------------------
# Public functions


def load_scenario(path: str | os.PathLike[str], *, data_dir: str | os.PathLike[str] | None = None) -> Scenario:
    """Read and validate a scenario TOML file.

    Parameters
    ----------
    path
        The ``.toml`` file.
    data_dir
        Data directory overriding the file's ``scenario.data_dir`` (e.g. the CLI's ``--data-dir``);
        the returned scenario records the folder used in ``scenario.data_dir``.

    Returns
    -------
    Scenario
        The validated scenario, defaults filled in, times in seconds.

    Raises
    ------
    ScenarioError
        One-line message: unreadable file, TOML syntax error (with line and column), unknown
        key, wrong type, value out of range, or a data file that does not exist.
    """
    raw = read_toml_file(path, what="scenario file")
    return scenario_from_dict(raw, str(path), data_dir=data_dir, base_dir=Path(path).parent)


def scenario_from_dict(
    d: Any,
    source: str = "<scenario>",
    *,
    data_dir: str | os.PathLike[str] | None = None,
    base_dir: str | os.PathLike[str] | None = None,
    check_files: bool = True,
) -> Scenario:
    """Validate a scenario given as a nested dict (the parsed TOML).

    Parameters
    ----------
    d
        The sections, as ``tomllib`` returns them.
    source
        Name used as the prefix of error messages (the file path for a file).
    data_dir
        Data directory overriding ``scenario.data_dir``.
    base_dir
        Folder a relative ``scenario.data_dir`` is taken from (the scenario file's folder);
        default: the working directory.
    check_files
        Check that the data files the scenario names exist (set False to validate a scenario
        meant for another machine).

    Raises
    ------
    ScenarioError
        The first problem (and the count of others), one line.
    """
    if not isinstance(d, dict):
        raise ScenarioError(source, f"a scenario must be a table of sections (got {format_value(d)})")
    try:
        scenario = Scenario.model_validate(d)
    except ValidationError as exc:
        raise scenario_error_from_validation(exc, source, d) from None

    effective = _effective_data_dir(scenario, source, data_dir, base_dir)
    if effective != scenario.scenario.data_dir:
        scenario = scenario.model_copy(
            update={"scenario": scenario.scenario.model_copy(update={"data_dir": effective})}
        )
    if check_files:
        _check_data_files(scenario, source)
    return scenario


def dump_scenario_toml(scenario: Scenario) -> str:
    """The resolved scenario as TOML: every key with its value, defaults included, times in
    seconds. ``load_scenario`` of this text gives back an equal scenario."""
    data = scenario.model_dump(mode="json", exclude_none=True)
    header = (
        f"# morphofold scenario {format_value(scenario.scenario.name)}, resolved: every key with "
        "its value (defaults filled in, times in seconds)."
    )
    return format_toml(data, comment=header)


def scenario_hash(scenario: Scenario) -> str:
    """SHA-256 (hex) of the canonical resolved form of a scenario.

    Stable across runs, machines and key order; equal for scenarios that simulate the same
    thing however they were written (hours or seconds, defaults given or not). The data
    directory is left out: it says where the inputs are, not what is simulated; so are the
    engine, its PETSc options and linear solver (``[solver] engine``, ``petsc_options``,
    ``fenicsx_linear_solver``, ``factorization_reuse``, ``first_iterate``: how the same sub-step
    is solved, not what it is, to the Newton tolerance): both engines solve the
    same equations with the same quadrature and convergence test (tests/fenicsx), so a checkpoint
    of one resumes on the other; and ``[fit]``, which says what ``morphofold fit`` fits, not what
    a run simulates. The version prefix and its history: docs/scenario-hash.md.
    """
    data = scenario.model_dump(
        mode="json",
        exclude={
            "scenario": {"data_dir"},
            "solver": {"engine", "petsc_options", "fenicsx_linear_solver", "factorization_reuse", "first_iterate"},
            "fit": True,
        },
    )
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), ensure_ascii=False, allow_nan=False)
    return hashlib.sha256(f"{_HASH_VERSION}\n{text}".encode()).hexdigest()


def data_path_keys(scenario: Scenario) -> list[tuple[str, str]]:
    """``(dotted key, value)`` of every data-relative file path in a scenario (builtin outline
    names excluded), in schema order."""
    return list(_iter_data_paths(scenario, ""))


# ---------------------------------------------------------------------------------------------
# Data directory and files


def _effective_data_dir(
    scenario: Scenario,
    source: str,
    explicit: str | os.PathLike[str] | None,
    base_dir: str | os.PathLike[str] | None,
) -> str | None:
    try:
        return _effective_data_dir_unchecked(scenario, source, explicit, base_dir)
    except (OSError, ValueError) as exc:
        if isinstance(exc, ScenarioError):
            raise
        # A path the OS cannot even look up (NUL byte, too long): not a data directory.
        key = None if explicit is not None else "scenario.data_dir"
        raise ScenarioError(source, f"unusable data directory path ({exc})", key=key) from None


def _effective_data_dir_unchecked(
    scenario: Scenario,
    source: str,
    explicit: str | os.PathLike[str] | None,
    base_dir: str | os.PathLike[str] | None,
) -> str | None:
    # Precedence: an explicit folder (--data-dir) > MORPHOFOLD_DATA_DIR > the scenario
    # key > ../shared/data. The environment variable overrides the key so that one scenario
    # file runs on every machine that has the data somewhere else.
    if explicit is None and os.environ.get(ENV_VAR):
        folder = Path(os.environ[ENV_VAR]).expanduser()
        if not folder.is_dir():
            # The container sets MORPHOFOLD_DATA_DIR=/data whether or not data is mounted there:
            # a missing folder only matters to a scene that reads data files.
            needs = next(iter(_iter_data_paths(scenario, "")), None)
            if needs is None:
                return None
            what = f"scenario {format_value(scenario.scenario.name)}: key '{needs[0]}' ({format_value(needs[1])})"
            raise ScenarioError(source, missing_data_message(what, f"{ENV_VAR}={os.environ[ENV_VAR]}"))
        explicit = os.environ[ENV_VAR]
    if explicit is not None:
        folder = Path(explicit).expanduser()
        if not folder.is_absolute():
            folder = Path.cwd() / folder
        if not folder.is_dir():
            raise ScenarioError(source, f"data directory not found: '{explicit}'")
        return str(folder.resolve())
    written = scenario.scenario.data_dir
    if written is None:
        return None
    folder = Path(written).expanduser()
    if not folder.is_absolute():
        folder = Path(base_dir if base_dir is not None else Path.cwd()) / folder
    if not folder.is_dir():
        raise ScenarioError(source, f"data directory not found: '{written}' ({folder})", key="scenario.data_dir")
    return str(folder.resolve())


def _iter_data_paths(model: BaseModel, prefix: str) -> Iterator[tuple[str, str]]:
    for name, info in type(model).model_fields.items():
        value = getattr(model, name)
        key = f"{prefix}{name}"
        marker = next((m for m in info.metadata if isinstance(m, DataPathMarker)), None)
        if marker is not None and isinstance(value, str):
            if value not in marker.builtins:
                yield key, value
        elif isinstance(value, BaseModel):
            yield from _iter_data_paths(value, key + ".")
        elif isinstance(value, tuple):
            for i, item in enumerate(value):
                if isinstance(item, BaseModel):
                    yield from _iter_data_paths(item, f"{key}[{i}].")


def _check_data_files(scenario: Scenario, source: str) -> None:
    explicit = scenario.scenario.data_dir
    for key, value in _iter_data_paths(scenario, ""):
        try:
            found = resolve_data_path(value, explicit)
        except (OSError, ValueError):  # missing, or a path the OS cannot look up
            searched = ", ".join(dict.fromkeys(str(c.resolve()) for c in candidate_data_dirs(explicit)))
            raise ScenarioError(
                source,
                f"data file not found: '{value}' (searched {searched}; set scenario.data_dir, "
                "--data-dir or MORPHOFOLD_DATA_DIR)",
                key=key,
            ) from None
        if not found.is_file():
            raise ScenarioError(source, f"not a file: '{value}' ({found})", key=key)
