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
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["import_reference_case", "run_reference_case", "MODELINPUT_NAME"]

MODELINPUT_NAME = "modelinput"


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
) -> tuple[np.ndarray, np.ndarray]:
    """(S + 1,) times (s) and (S + 1, N, 3) positions (µm): the mesh, then after each step.

    ``steps`` limits the run to its first steps; ``edit`` changes the imported scenario dict in
    place before it is validated (to switch effects off one by one when hunting a difference).
    """
    from morphofold.config.loader import scenario_from_dict
    from morphofold.simulation.simulation import Simulation

    scenario_dict, _ = import_reference_case(case_dir, data_dir=data_dir)
    scenario_dict = copy.deepcopy(scenario_dict)
    if edit is not None:
        edit(scenario_dict)
    scenario = scenario_from_dict(scenario_dict, str(Path(case_dir) / MODELINPUT_NAME), data_dir=data_dir)
    sim = Simulation(scenario, data_dir=data_dir)
    times, positions = [sim.time_s], [sim.positions_um.copy()]
    while not sim.finished and (steps is None or len(times) <= steps):
        sim.step()
        times.append(sim.time_s)
        positions.append(sim.positions_um.copy())
    return np.array(times), np.stack(positions)
