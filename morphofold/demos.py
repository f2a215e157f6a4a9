"""The demo scripts ``demos/NAME.py``: finding them, their shared command line, and running a scene.

Each demo is a scene (``demos/NAME.toml``, or a sweep, or an imported TissueFolding file) plus a
short script whose docstring says what it shows, how long it takes and which pictures it
writes. Every script has ``main(argv) -> DemoResult`` with the same options::

    python demos/uniform_disc.py [--out DIR] [--small] [--data-dir DIR]
    morphofold demo uniform_disc [--out DIR] [--small] [--data-dir DIR]     # the same

``--small`` is the setting the test suite runs (a coarser mesh or a shorter end time, given by
the script as scenario overrides); without it the demo runs its full setting (``bench/run_demos.py``).

The demos folder is ``demos/`` next to the package (the repository checkout, or
``/opt/morphofold/demos`` in the container), or the folder named by ``MORPHOFOLD_DEMOS_DIR``.
"""

from __future__ import annotations

import argparse
import ast
import copy
import importlib.util
import os
import time
import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType
from typing import Any

__all__ = [
    "DEMOS_DIR_ENV",
    "DemoInfo",
    "DemoNotFoundError",
    "DemoOptions",
    "DemoResult",
    "RunEnds",
    "apical_area_um2",
    "area_numbers",
    "bowl_numbers",
    "demo_options",
    "demos_dir",
    "draw_figure_pictures",
    "fold_numbers",
    "list_demos",
    "load_demo",
    "midline_fold",
    "midline_fold_count",
    "print_result",
    "run_demo_scene",
    "run_ends",
    "scenario_with_overrides",
    "scene_demo_main",
    "scene_dict",
    "with_overrides",
]

#: Environment variable naming the demos folder (default: ``demos/`` next to the package).
DEMOS_DIR_ENV = "MORPHOFOLD_DEMOS_DIR"


class DemoNotFoundError(ValueError):
    """A demo name with no ``demos/NAME.py``, or no demos folder."""


# ---------------------------------------------------------------------------------------------
# Finding the demos


def demos_dir() -> Path:
    """The demos folder: ``$MORPHOFOLD_DEMOS_DIR``, else ``demos/`` beside the package folder."""
    env = os.environ.get(DEMOS_DIR_ENV)
    folder = Path(env).expanduser() if env else Path(__file__).resolve().parent.parent / "demos"
    if not folder.is_dir():
        how = f"{DEMOS_DIR_ENV}={env}" if env else "beside the morphofold package"
        raise DemoNotFoundError(f"{folder}: no demos folder ({how}); set {DEMOS_DIR_ENV} to the repository's demos/")
    return folder


@dataclass(frozen=True)
class DemoInfo:
    """One demo script: its name (the file stem), path, and the first line of its docstring."""

    name: str
    path: Path
    summary: str


def _summary(path: Path) -> str:
    # the docstring is read without importing the script (listing stays fast: no JAX)
    doc = ast.get_docstring(ast.parse(path.read_text(encoding="utf-8"), filename=str(path))) or ""
    return doc.strip().splitlines()[0] if doc.strip() else ""


def list_demos(folder: Path | None = None) -> list[DemoInfo]:
    """Every ``demos/*.py`` except helpers starting with ``_``, sorted by name."""
    folder = folder or demos_dir()
    return [DemoInfo(p.stem, p, _summary(p)) for p in sorted(folder.glob("*.py")) if not p.name.startswith("_")]


def load_demo(name: str, folder: Path | None = None) -> ModuleType:
    """Import ``demos/NAME.py`` as a module (DemoNotFoundError naming the known demos)."""
    folder = folder or demos_dir()
    path = folder / f"{name}.py"
    if name.startswith("_") or "/" in name or not path.is_file():
        known = ", ".join(d.name for d in list_demos(folder))
        raise DemoNotFoundError(f"no demo {name!r} in {folder} (demos: {known}; morphofold demo --list)")
    spec = importlib.util.spec_from_file_location(f"morphofold_demo_{name}", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


# ---------------------------------------------------------------------------------------------
# The shared command line


@dataclass(frozen=True)
class DemoOptions:
    """What a demo script was asked to do."""

    name: str
    out: Path
    small: bool
    data_dir: Path | None


def demo_options(name: str, doc: str | None, argv: Sequence[str] | None) -> DemoOptions:
    """Parse ``[--out DIR] [--small] [--data-dir DIR]`` (argparse: bad options exit 2)."""
    first = (doc or "").strip().splitlines()[0] if (doc or "").strip() else name
    parser = argparse.ArgumentParser(prog=f"morphofold demo {name}", description=first)
    parser.add_argument("--out", type=Path, default=Path("outputs") / name,
                        help=f"output folder, replaced if it holds an earlier run (default outputs/{name})")
    parser.add_argument("--small", action="store_true",
                        help="the small setting of the test suite (coarser mesh / shorter time)")
    parser.add_argument("--data-dir", type=Path, default=None,
                        help="data directory holding tissuefolding/ (default: MORPHOFOLD_DATA_DIR, ../shared/data)")
    args = parser.parse_args(list(argv) if argv is not None else None)
    return DemoOptions(name=name, out=args.out, small=args.small, data_dir=args.data_dir)


# ---------------------------------------------------------------------------------------------
# Scenes with overrides


def scene_dict(name: str, folder: Path | None = None) -> tuple[dict[str, Any], Path]:
    """The raw TOML of ``demos/NAME.toml`` (or a path under demos/, e.g. ``sweeps/x``) and its path."""
    path = (folder or demos_dir()) / f"{name}.toml"
    with open(path, "rb") as f:
        return tomllib.load(f), path


def with_overrides(raw: dict[str, Any], overrides: Mapping[str, Any], source: str) -> dict[str, Any]:
    """A copy of ``raw`` with dotted keys set (``"time.end_h"``, ``"materials.1.youngs_modulus_pa"``),
    with the sweeps' rules: an ``_h`` key replaces the base's ``_s`` key and vice versa."""
    from morphofold.sweep.spec import assign_dotted  # the one implementation of dotted keys

    out = copy.deepcopy(raw)
    for key, value in overrides.items():
        assign_dotted(out, key, value, source)
    return out


def scenario_with_overrides(raw: dict[str, Any], overrides: Mapping[str, Any], *, source: str, base_dir: Path,
                            data_dir: Path | None):
    """Validate ``raw`` with ``overrides`` applied (ScenarioError, one line, if it does not)."""
    from morphofold.config.loader import scenario_from_dict

    return scenario_from_dict(with_overrides(raw, overrides, source), source, data_dir=data_dir, base_dir=base_dir)


# ---------------------------------------------------------------------------------------------
# Running and the pictures


@dataclass
class DemoResult:
    """What a demo did: where its outputs are, its pictures, and the physics numbers it reports.

    ``numbers`` holds the demo's few checkable quantities (name -> value; units in the names),
    the ones its docstring and the test suite talk about.
    """

    name: str
    out_dir: Path
    pictures: list[Path]
    wall_s: float
    numbers: dict[str, float] = field(default_factory=dict)
    run: Any = None  # the RunResult of a single run (None for a sweep)


def draw_figure_pictures(out_dir: Path, times_h: Sequence[float] | None) -> list[Path]:
    """``morphofold plot``'s pictures of a run at ``times_h`` (nearest frames; None: first,
    middle and last): tissue_at_<t>h, indentation_at_<t>h, strain_at_<t>h, kymograph, summary."""
    from morphofold.plot.run import plot_run

    return plot_run(out_dir, times_h=times_h)


def run_demo_scene(opts: DemoOptions, *, small: Mapping[str, Any] | None = None,
                   figure_times_h: Sequence[float] | None = None, raw: dict[str, Any] | None = None,
                   source: str | None = None) -> DemoResult:
    """Run a scene into ``opts.out`` (replacing an earlier run there) and draw its pictures.

    The scene is ``demos/<opts.name>.toml``, or ``raw``, an already parsed scenario (then
    ``source`` names it). ``small``: overrides of the small setting.
    ``figure_times_h``: the figure's times (h) for the full setting; the small setting draws
    its first, middle and last frames.
    """
    from morphofold.simulation.runner import run_to_directory

    started = time.perf_counter()
    if raw is None:
        raw, path = scene_dict(opts.name)
        source, base_dir = str(path), path.parent
    else:
        source, base_dir = source or opts.name, Path.cwd()
    scenario = scenario_with_overrides(raw, small if opts.small and small else {}, source=source,
                                       base_dir=base_dir, data_dir=opts.data_dir)
    run = run_to_directory(scenario, opts.out, overwrite=True, data_dir=opts.data_dir, source=source)
    pictures = list(run.pictures) + draw_figure_pictures(run.out_dir, None if opts.small else figure_times_h)
    return DemoResult(name=opts.name, out_dir=run.out_dir, pictures=pictures,
                      wall_s=time.perf_counter() - started, run=run)


def scene_demo_main(script: str, doc: str | None, argv: Sequence[str] | None, *, small: Mapping[str, Any],
                    figure_times_h: Sequence[float] | None = None,
                    measure: Callable[[RunEnds], dict[str, float]] | None = None) -> DemoResult:
    """The whole ``main`` of a demo that runs its own scene: options, run, pictures, numbers.

    ``script``: the script's ``__file__`` (its stem is the demo's and the scene's name);
    ``measure(ends)``: the demo's physics numbers from the first and last frames.
    """
    opts = demo_options(Path(script).stem, doc, argv)
    result = run_demo_scene(opts, small=small, figure_times_h=figure_times_h)
    if measure is not None:
        result.numbers.update(measure(run_ends(result.out_dir)))
    print_result(result)
    return result


def print_result(result: DemoResult) -> None:
    """Where the outputs and pictures are, and the demo's numbers."""
    print(f"demo {result.name}: done in {result.wall_s:.1f} s; outputs in {result.out_dir}/")
    for key, value in result.numbers.items():
        print(f"  {key} = {value:.6g}")
    per_frame = [p for p in result.pictures if p.name[len("tissue_"):][:1].isdigit()]
    print("pictures:")
    for p in result.pictures:
        if p not in per_frame:
            print(f"  {p}")
    if per_frame:
        print(f"  and {len(per_frame)} per frame: {per_frame[0].parent}/tissue_NNNNNN.png")


# ---------------------------------------------------------------------------------------------
# Quantities the demos report


def apical_area_um2(mesh, positions_um) -> float:
    """Area (µm²) of the exposed apical surface of ``mesh`` at ``positions_um`` (N, 3)."""
    import numpy as np

    tri = mesh.elements[mesh.element_has_exposed_apical_face][:, 3:]  # (A, 3) apical triangle nodes
    x = np.asarray(positions_um)
    return 0.5 * float(np.linalg.norm(np.cross(x[tri[:, 1]] - x[tri[:, 0]], x[tri[:, 2]] - x[tri[:, 0]]), axis=1).sum())


@dataclass(frozen=True)
class RunEnds:
    """The first and last frames of a run folder: the reference mesh, positions (µm, (N, 3)) and
    element data at both ends, the time between them (h), the resolved scenario (a dict), and
    the folder."""

    mesh: Any
    first_um: Any
    last_um: Any
    first_cells: dict[str, Any]
    last_cells: dict[str, Any]
    hours: float  # simulated time between the two frames
    scenario: dict[str, Any]
    out_dir: Path


def run_ends(out_dir: Path) -> RunEnds:
    """Read the first and last frames of ``out_dir`` (an output folder)."""
    from morphofold.analysis.run import open_run

    run = open_run(out_dir)
    first, first_cells = run.read(0)
    last, last_cells = run.read(len(run.frames) - 1)
    hours = float(run.times_h[-1] - run.times_h[0])
    return RunEnds(run.mesh, first, last, first_cells, last_cells, hours, run.scenario, Path(out_dir))


def midline_fold(mesh, positions_um) -> tuple[float, float]:
    """(depth (µm), reference x (µm) of the deepest apical point) of the apical midline profile."""
    import numpy as np

    from morphofold.plot.tissue import fold_depth_um, midline_profile

    profile = midline_profile(mesh, positions_um)
    on_line = mesh.node_on_symmetry_line & (mesh.node_surface == 1)  # apical nodes on y = 0
    nodes = np.flatnonzero(on_line)[np.argsort(mesh.positions_um[on_line, 0], kind="stable")]
    return fold_depth_um(profile), float(mesh.positions_um[nodes[np.argmin(profile.apical_z_um)], 0])


def midline_fold_count(out_dir: Path, time_h: float | None = None) -> int:
    """Number of folds found at the midline (spec section 3.1) at ``time_h`` (default: the last frame)."""
    from morphofold.analysis.run import analyze_run, open_run

    if time_h is None:
        time_h = float(open_run(out_dir).times_h[-1])
    return len(analyze_run(out_dir, times_h=[time_h]).times[-1].folds)


def fold_numbers(ends: RunEnds) -> dict[str, float]:
    """The wing-disc fold demos' numbers: midline fold depth (µm) and its reference x (µm)."""
    depth_um, where_um = midline_fold(ends.mesh, ends.last_um)
    return {"fold_depth_um": depth_um, "fold_x_um": where_um}


def area_numbers(ends: RunEnds) -> dict[str, float]:
    """Apical area at the end over the start, and exp((r_x + r_y) t) of the scene's first
    (uniform) growth source: what the area would be if it followed F_g exactly."""
    import math

    rx, ry, _ = ends.scenario["growth"][0]["rates_per_h"]
    return {"apical_area_ratio": apical_area_um2(ends.mesh, ends.last_um) / apical_area_um2(ends.mesh, ends.first_um),
            "growth_area_ratio": math.exp((rx + ry) * ends.hours)}


def bowl_numbers(ends: RunEnds) -> dict[str, float]:
    """A growing disc's shape at the end: the depth (µm) of the apical midline's deepest dip
    (a bowl or a fold) and the number of folds detected at the midline."""
    return {"bowl_depth_um": midline_fold(ends.mesh, ends.last_um)[0],
            "midline_folds": float(midline_fold_count(ends.out_dir))}
