"""Rerun a TissueFolding reference case with morphofold, step by step, in memory.

A reference case folder (``reference/README.md`` of the data) holds the exact ``modelinput``
TissueFolding ran, with paths relative to the folder, and its ``positions.csv``. The modelinput
is imported as a user would (:func:`morphofold.io.tissuefolding.convert_modelinput`, which sets
the TissueFolding-compatible options), run on the engine its ``[solver]`` names (FEniCSx unless
``edit`` names another: the bespoke verification names "bespoke"), and the node positions
after every step are returned for :func:`morphofold.analysis.tissuefolding_compare.compare_positions`.
"""

from __future__ import annotations

import copy
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "import_reference_case",
    "run_reference_case",
    "MODELINPUT_NAME",
    "FG_CSV_NAME",
    "ReferenceGrowthRates",
    "reference_growth_rates",
    "impose_growth_rates",
]

MODELINPUT_NAME = "modelinput"
FG_CSV_NAME = "Fg.csv"


def import_reference_case(
    case_dir: str | os.PathLike[str], *, data_dir: str | os.PathLike[str] | None = None
) -> tuple[dict[str, Any], list[str]]:
    """The case's scenario dict and the import warnings."""
    from morphofold.io.tissuefolding import convert_modelinput

    return convert_modelinput(Path(case_dir) / MODELINPUT_NAME, data_dir=data_dir)


def run_reference_case(
    case_dir: str | os.PathLike[str],
    *,
    steps: int | None = None,
    data_dir: str | os.PathLike[str] | None = None,
    edit: Callable[[dict[str, Any]], None] | None = None,
    prepare: Callable[[Any], None] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """(S + 1,) times (s) and (S + 1, N, 3) positions (µm): the mesh, then after each step.

    ``steps`` limits the run to its first steps; ``edit`` changes the imported scenario dict in
    place before it is validated (to switch effects off one by one when hunting a difference,
    or to choose the engine); ``prepare(sim)`` is called on the Simulation before the first step
    (e.g. :func:`impose_growth_rates`).
    """
    from morphofold.config.loader import scenario_from_dict
    from morphofold.simulation.simulation import Simulation

    scenario_dict, _ = import_reference_case(case_dir, data_dir=data_dir)
    scenario_dict = copy.deepcopy(scenario_dict)
    if edit is not None:
        edit(scenario_dict)
    scenario = scenario_from_dict(scenario_dict, str(Path(case_dir) / MODELINPUT_NAME), data_dir=data_dir)
    sim = Simulation(scenario, data_dir=data_dir)
    if prepare is not None:
        prepare(sim)
    times, positions = [sim.time_s], [sim.positions_um.copy()]
    while not sim.finished and (steps is None or len(times) <= steps):
        sim.step()
        times.append(sim.time_s)
        positions.append(sim.positions_um.copy())
    return np.array(times), np.stack(positions)


@dataclass(frozen=True)
class ReferenceGrowthRates:
    """TissueFolding's growth rates of each element, read back from the growth tensors it wrote.

    rates_per_s: (E, 3) along the local x (the larger planar rate), y and z of the orientation;
    orientation_rad: (E,) the angle of the local x about z.
    """

    rates_per_s: np.ndarray
    orientation_rad: np.ndarray


def reference_growth_rates(case_dir: str | os.PathLike[str]) -> ReferenceGrowthRates:
    """The rates TissueFolding grew each element with in the first growth step of a reference case.

    The case's ``Fg.csv`` holds Fg after every step (frames 1, 2, ...); its first frame with any
    growth must follow frames of Fg = I on the undeformed mesh (no rotation to correct, no
    remodelling yet), so there Fg = R(θg) diag(exp(r Δt)) R(θg)ᵀ (eq. 15) with rotations about z
    only, and r and θg follow from the eigen-decomposition of its x-y block and from Fg_zz (Δt:
    that frame's time minus the previous frame's). Used to run a case with TissueFolding's own
    per-element growth, which separates the mechanics from the grid-map interpolation (case D
    with case C's Fg, case F with its own: docs/verification.md).
    """
    table = np.loadtxt(Path(case_dir) / FG_CSV_NAME, delimiter=",", skiprows=1)  # frame,time_s,element_id,Fg00..Fg22
    frames = np.unique(table[:, 0]).astype(int)
    previous_s, first = 0.0, None
    for frame in frames:
        rows = table[table[:, 0] == frame]
        rows = rows[np.argsort(rows[:, 2])]
        if np.abs(rows[:, 3:] - np.eye(3).ravel()).max() > 1e-12:
            first = rows
            break
        previous_s = float(rows[0, 1])
    if first is None:
        raise ValueError(f"{case_dir}: no frame of {FG_CSV_NAME} has any growth")
    dt_s = float(first[0, 1]) - previous_s
    fg = first[:, 3:].reshape(-1, 3, 3)  # (E, 3, 3)
    if np.abs(fg[:, :2, 2]).max() > 1e-12 or np.abs(fg[:, 2, :2]).max() > 1e-12:
        raise ValueError(f"{case_dir}: the first step's Fg is not a rotation about z of a diagonal growth")
    stretches, axes = np.linalg.eigh(fg[:, :2, :2])  # (E, 2) ascending, (E, 2, 2) columns
    rates = np.stack([np.log(stretches[:, 1]), np.log(stretches[:, 0]), np.log(fg[:, 2, 2])], axis=1) / dt_s
    angle = np.arctan2(axes[:, 1, 1], axes[:, 0, 1])  # (E,) direction of the larger stretch
    return ReferenceGrowthRates(rates, angle)


def impose_growth_rates(sim: Any, rates: ReferenceGrowthRates) -> None:
    """Make every growth source of ``sim`` grow the elements it grows with these rates and
    orientations (its windows, layers and everything else unchanged; the engine still applies
    eq. 15 with its rotation corrections)."""
    growth = sim.model.growth  # TissueGrowth, shared by both engines
    if rates.rates_per_s.shape != (sim.mesh.num_elements, 3):
        raise ValueError(f"rates for {rates.rates_per_s.shape[0]} elements, the mesh has {sim.mesh.num_elements}")
    sources = tuple(_ImposedRates(source, rates) for source in growth.growth_sources)
    growth.growth_sources = sources
    sim.model.growth_sources = sources


@dataclass(frozen=True)
class _ImposedRates:
    """A growth source whose rates and orientation are replaced where it grows."""

    source: Any
    imposed: ReferenceGrowthRates

    @property
    def name(self) -> str:
        return f"{self.source.name} (imposed rates)"

    def growth(self, context):
        from morphofold.growth.base import PlanarGrowth

        planar = self.source.growth(context)
        if planar is None:
            return None
        on = planar.duration_s > 0  # (E,)
        rates = np.where(on[:, None], self.imposed.rates_per_s, planar.rates_per_s)
        angle = np.where(on, self.imposed.orientation_rad, planar.orientation_rad)
        return PlanarGrowth(rates, angle, planar.duration_s)
