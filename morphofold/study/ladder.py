"""Ladders of an accuracy study: which scene, which quantity, and the knobs to vary.

A *ladder* (TOML, bench/accuracy/*.toml) names a scene, a quantity of interest
(``morphofold.study.quantities``), overrides applied to every run (``[set]``), and knobs::

    scene = "../../demos/uniform_disc.toml"     # relative to the ladder file
    quantity = "disc_area"
    [set]
    "time.end_h" = 2.0
    [[knob]]
    name = "mesh side"                 # the label of the plot's markers
    key = "mesh.target_side_um"        # a dotted scene key; list items by index (mesh.layers.1.rows)
    values = [8.0, 5.6, 4.0]           # coarse to fine; the base scene's value is the last one
    size = "value"                     # the size h of the convergence order: "value", "inverse"
                                       # (rows: h ~ 1/rows) or "none" (a choice: engine, solver, ranks)
    expected_order = 2                 # used for a Richardson limit from two runs only
    set = { "solver.engine" = "fenicsx" }   # optional extra overrides for this knob's runs

Special key: ``mpi_ranks`` (mpirun -n k, FEniCSx engine). The quadrature is a scene key
(``solver.quadrature_degree``, ``solver.volumetric_integration``; FEniCSx engine only).
"""

from __future__ import annotations

import copy
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = ["Knob", "Ladder", "LadderError", "load_ladder", "default_ladder", "apply_overrides"]


@dataclass(frozen=True)
class Knob:
    name: str
    key: str
    values: tuple[Any, ...]
    size: str = "value"  # "value" | "inverse" | "none"
    expected_order: float = 1.0
    set: dict = field(default_factory=dict)

    @property
    def refines(self) -> bool:
        return self.size != "none"

    def h(self, value) -> float:
        """The size parameter of a value (the x of the convergence order)."""
        return float(value) if self.size == "value" else 1.0 / float(value)


@dataclass(frozen=True)
class Ladder:
    scene: Path
    quantity: str
    knobs: tuple[Knob, ...]
    set: dict = field(default_factory=dict)
    source: str = "<ladder>"


class LadderError(ValueError):
    """A ladder file that cannot be used (one line, naming the file and the key)."""


def _check_knob(raw: Any, where: str) -> Knob:
    if not isinstance(raw, dict):
        raise LadderError(f"{where}: a knob is a table")
    unknown = set(raw) - {"name", "key", "values", "size", "expected_order", "set"}
    if unknown:
        raise LadderError(f"{where}: unknown key {sorted(unknown)[0]!r}")
    for k in ("name", "key", "values"):
        if k not in raw:
            raise LadderError(f"{where}: missing key {k!r}")
    values = raw["values"]
    if not isinstance(values, list) or not values:
        raise LadderError(f"{where}.values: a non-empty list")
    size = raw.get("size", "value")
    if size not in ("value", "inverse", "none"):
        raise LadderError(f"{where}.size: one of 'value', 'inverse', 'none' (got {size!r})")
    if size != "none" and not all(isinstance(v, (int, float)) and v > 0 for v in values):
        raise LadderError(f"{where}.values: positive numbers for a refinement knob (size {size!r})")
    return Knob(name=str(raw["name"]), key=str(raw["key"]), values=tuple(values), size=size,
                expected_order=float(raw.get("expected_order", 1.0)), set=dict(raw.get("set", {})))


def load_ladder(path: str | os.PathLike[str], scene: str | os.PathLike[str] | None = None) -> Ladder:
    """Read a ladder file; ``scene`` (the CLI's SCENE) overrides its ``scene`` key."""
    from morphofold.config.toml_io import read_toml_file

    path = Path(path)
    raw = read_toml_file(path, what="ladder file", error=_ladder_error_type())
    from morphofold.study.quantities import QUANTITIES

    unknown = set(raw) - {"scene", "quantity", "set", "knob"}
    if unknown:
        raise LadderError(f"{path}: unknown key {sorted(unknown)[0]!r}")
    if scene is None and "scene" not in raw:
        raise LadderError(f"{path}: missing key 'scene' (or pass SCENE)")
    scene_path = Path(scene) if scene is not None else (path.parent / raw["scene"])
    quantity = raw.get("quantity", "displacement_rms")
    if quantity not in QUANTITIES:
        raise LadderError(f"{path}: quantity: one of {', '.join(QUANTITIES)} (got {quantity!r})")
    knobs = tuple(_check_knob(k, f"{path}: knob[{i}]") for i, k in enumerate(raw.get("knob", [])))
    if not knobs:
        raise LadderError(f"{path}: no [[knob]]")
    return Ladder(scene=scene_path, quantity=quantity, knobs=knobs, set=dict(raw.get("set", {})), source=str(path))


def _ladder_error_type():
    from morphofold.config.errors import ScenarioError

    return ScenarioError


def default_ladder(scene: str | os.PathLike[str]) -> Ladder:
    """The ladder of a scene given without --ladder: the displacement RMS over the time step
    (the scene's, /2, /4), the Newton tolerance (1e-4 .. 1e-8 µm) and the engine, contact off."""
    from morphofold.config.toml_io import read_toml_file

    raw = read_toml_file(scene, what="scenario file")
    t = raw.get("time", {})
    step = float(t["step_s"]) if "step_s" in t else 3600.0 * float(t.get("step_h", 0.25))
    knobs = [
        Knob("time step", "time.step_s", (step, step / 2, step / 4), "value", 1.0),
        Knob("Newton tolerance", "solver.update_tolerance_um", (1e-4, 1e-6, 1e-8), "value", 1.0),
        Knob("engine", "solver.engine", ("bespoke", "fenicsx"), "none"),
    ]
    return Ladder(scene=Path(scene), quantity="displacement_rms", knobs=tuple(knobs),
                  set={"contact.packing": False, "contact.adhesion": False, "contact.collapse": False},
                  source="<default ladder>")


def apply_overrides(scene: dict, overrides: dict, source: str = "ladder") -> dict:
    """A copy of the scene dict with dotted keys set (``mesh.layers.1.rows``; a ``*_s`` key
    replaces its ``*_h`` sibling and the other way round: the sweeps' rules,
    ``morphofold.sweep.spec.assign_dotted``). The special key mpi_ranks is left out."""
    from morphofold.sweep.spec import assign_dotted

    out = copy.deepcopy(scene)
    for dotted, value in overrides.items():
        if dotted != "mpi_ranks":
            assign_dotted(out, dotted, value, source)
    return out
