"""``--objective SPEC`` and ``[fit] objectives``: an objective from one line of text.

Syntax: ``KIND:ARGUMENT[;OPTION=VALUE ...]``, several joined by `` + `` (spaces around the
plus) for their sum. Every kind takes ``weight=W`` (default 1).

- ``positions:RUN_DIR`` - node positions against a run's after rigid alignment (µm²);
  ``time_h=T`` the frame nearest T (default the last), ``nodes=all|apical`` (default all).
- ``profile:FILE.csv`` or ``profile:RUN_DIR`` - the apical midline profile against a target:
  a CSV with columns ``x_um,z_um`` (header line, then one point per line), or the apical midline
  of a run's frame (``time_h=T``); µm².
- ``folds:R1,R2,...`` - fold positions along the midline against the observed relative DV
  positions (each in [0, 1]); ``temperature_um=T`` the soft-argmin temperature (default 0.5).
- ``smoothness:KEY1,KEY2,...;shape=KxM`` - smoothness of a K x M control grid of parameters
  (row-major keys), a parameter term.

Relative paths are taken from ``base_dir`` (default: the working directory). A bad spec is a
:class:`~morphofold.config.errors.ScenarioError` naming it, one line (exit 2 in the CLI).
"""

from __future__ import annotations

import csv
import math
import os
from pathlib import Path

import numpy as np

from morphofold.config.errors import ScenarioError
from morphofold.fitting.midline import midline_map
from morphofold.fitting.objectives import AlignedPositions, FoldPositions, GridSmoothness, MidlineProfile, sum_of
from morphofold.mesh.prism_mesh import NodeSurface, PrismMesh

__all__ = ["KINDS", "objective_from_spec", "read_profile_csv"]

KINDS = ("positions", "profile", "folds", "smoothness")
_OPTIONS = {
    "positions": {"weight", "time_h", "nodes"},
    "profile": {"weight", "time_h"},
    "folds": {"weight", "temperature_um"},
    "smoothness": {"weight", "shape"},
}


def _number(text: str, what: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"{what} must be a number, got '{text}'") from None
    if not math.isfinite(value):
        raise ValueError(f"{what} must be finite, got '{text}'")
    return value


def _split(part: str) -> tuple[str, str, dict[str, str]]:
    head, *opts = [p.strip() for p in part.split(";")]
    kind, sep, argument = head.partition(":")
    kind = kind.strip()
    if not sep or kind not in KINDS:
        raise ValueError(f"expected KIND:ARGUMENT with KIND one of {', '.join(KINDS)}")
    if not argument.strip():
        raise ValueError(f"'{kind}:' needs an argument")
    options: dict[str, str] = {}
    for opt in opts:
        name, eq, value = opt.partition("=")
        name = name.strip()
        if not eq or name not in _OPTIONS[kind]:
            raise ValueError(f"unknown option '{opt}' of '{kind}' (options: {', '.join(sorted(_OPTIONS[kind]))})")
        options[name] = value.strip()
    return kind, argument.strip(), options


def _split_outside_brackets(text: str) -> list[str]:
    """``a[0],b[1,2]`` -> ['a[0]', 'b[1,2]']: commas inside [...] belong to a key's index."""
    parts, depth, start = [], 0, 0
    for i, c in enumerate(text):
        depth += (c == "[") - (c == "]")
        if c == "," and depth == 0:
            parts.append(text[start:i])
            start = i + 1
    parts.append(text[start:])
    return parts


def read_profile_csv(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(x_um, z_um) of a profile CSV (header ``x_um,z_um``), sorted by x."""
    with open(path, newline="", encoding="utf-8") as f:
        rows = list(csv.reader(f))
    if not rows or [c.strip() for c in rows[0][:2]] != ["x_um", "z_um"]:
        raise ValueError(f"{path}: the first line must be the header 'x_um,z_um'")
    try:
        xz = np.array([[float(r[0]), float(r[1])] for r in rows[1:] if r], dtype=np.float64).reshape(-1, 2)
    except (ValueError, IndexError):
        raise ValueError(f"{path}: every line after the header must be two numbers x_um,z_um") from None
    xz = xz[np.argsort(xz[:, 0], kind="stable")]
    return xz[:, 0], xz[:, 1]


def _run_frame(run_dir: Path, time_h: str | None) -> tuple[np.ndarray, PrismMesh]:
    """(positions (N, 3) in input node order, the run's mesh) of a frame of an output folder."""
    from morphofold.analysis.run import open_run
    from morphofold.io.series import INPUT_NODE_ID
    from morphofold.io.vtk import read_vtu

    run = open_run(run_dir)
    k = len(run.frames) - 1 if time_h is None else run.frame_for(_number(time_h, "time_h"))
    positions, _, point, _ = read_vtu(run.path / run.frames[k].file)
    if INPUT_NODE_ID in point:
        ordered = np.empty_like(positions)
        ordered[np.asarray(point[INPUT_NODE_ID], dtype=np.int64)] = positions
        positions = ordered
    return positions, run.mesh


def _build(kind: str, argument: str, options: dict[str, str], mesh: PrismMesh, base: Path):
    weight = _number(options.get("weight", "1"), "weight")
    if weight < 0:
        raise ValueError(f"weight must be >= 0, got {weight:g}")
    if kind == "folds":
        observed = tuple(_number(r, "a fold position") for r in argument.split(","))
        temperature = _number(options.get("temperature_um", "0.5"), "temperature_um")
        return FoldPositions(midline_map(mesh), observed, weight=weight, temperature_um=temperature)
    if kind == "smoothness":
        shape = options.get("shape", "")
        try:
            k, m = (int(v) for v in shape.lower().split("x"))
        except ValueError:
            raise ValueError(f"shape must be KxM (e.g. 2x3), got '{shape}'") from None
        keys = tuple(key.strip() for key in _split_outside_brackets(argument))
        return GridSmoothness(((keys, (k, m)),), weight, mesh.num_nodes)
    path = Path(argument).expanduser()
    path = path if path.is_absolute() else base / path
    if kind == "profile" and path.is_file():
        x, z = read_profile_csv(path)
        return MidlineProfile(midline_map(mesh), x, z, weight)
    if not path.is_dir():
        raise ValueError(f"'{argument}' is not an output folder" + (" or a CSV file" if kind == "profile" else ""))
    target, run_mesh = _run_frame(path, options.get("time_h"))
    if kind == "profile":
        line = midline_map(run_mesh).points(target)
        order = np.argsort(line[:, 0], kind="stable")
        return MidlineProfile(midline_map(mesh), line[order, 0], line[order, 2], weight)
    if target.shape != mesh.positions_um.shape:
        raise ValueError(f"the run has {target.shape[0]} nodes, the scene's mesh {mesh.num_nodes}")
    nodes_opt = options.get("nodes", "all")
    if nodes_opt not in ("all", "apical"):
        raise ValueError(f"nodes must be 'all' or 'apical', got '{nodes_opt}'")
    nodes = None if nodes_opt == "all" else np.flatnonzero(mesh.node_surface == NodeSurface.APICAL)
    return AlignedPositions(target, weight, nodes)


def objective_from_mesh(spec: str, mesh: PrismMesh, *, base_dir: str | os.PathLike | None = None):
    """The objective of ``spec`` for a scene whose mesh is ``mesh`` (module docstring)."""
    base = Path.cwd() if base_dir is None else Path(base_dir)
    parts = []
    for part in spec.split(" + "):
        try:
            parts.append(_build(*_split(part), mesh, base))
        except (ValueError, OSError) as exc:
            message = " ".join(str(exc).split())
            raise ScenarioError(f"objective '{spec}'", message) from None
    return sum_of(parts)


def objective_from_spec(spec: str, scene, *, data_dir: str | os.PathLike | None = None,
                        base_dir: str | os.PathLike | None = None):
    """The objective of ``spec`` (module docstring) on the final positions of ``scene`` (a
    validated Scenario; its mesh is built to find the midline and the node count)."""
    from morphofold.simulation.setup import build_mesh

    return objective_from_mesh(spec, build_mesh(scene, data_dir=data_dir), base_dir=base_dir)
