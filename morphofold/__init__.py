"""morphofold: finite-element simulation of growing epithelial tissue (Tozluoglu et al., Dev Cell 2019).

    import morphofold
    scenario = morphofold.load_scenario("demos/bilayer_curl.toml")
    result = morphofold.run_to_directory(scenario, "outputs/bilayer_curl")   # what `morphofold run` does
    sim = morphofold.Simulation(scenario)                                     # or step it yourself
    sim.run()

The names below are imported on first use, so ``import morphofold`` (and ``morphofold --help``) stays
fast: JAX and matplotlib load only when a simulation or a picture needs them.
"""

from __future__ import annotations

from importlib import import_module
from importlib.metadata import PackageNotFoundError
from importlib.metadata import version as _version
from typing import TYPE_CHECKING, Any

try:
    __version__ = _version("morphofold")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0+unknown"

_LAZY = {
    "load_scenario": "morphofold.config.loader",
    "scenario_from_dict": "morphofold.config.loader",
    "dump_scenario_toml": "morphofold.config.loader",
    "scenario_hash": "morphofold.config.loader",
    "Scenario": "morphofold.config.schema",
    "ScenarioError": "morphofold.config.errors",
    "Simulation": "morphofold.simulation.simulation",
    "StepReport": "morphofold.simulation.stepper",
    "StepFailedError": "morphofold.simulation.stepper",
    "TissueState": "morphofold.state",
    "run_to_directory": "morphofold.simulation.runner",
    "resume_directory": "morphofold.simulation.runner",
    "run_scenario": "morphofold.simulation.runner",
    "check_scenario": "morphofold.simulation.runner",
    "RunResult": "morphofold.simulation.runner",
    "RunProgress": "morphofold.simulation.runner",
    "plot_tissue": "morphofold.plot.tissue",
    "plot_timeline": "morphofold.plot.tissue",
    "save_tissue_picture": "morphofold.plot.views3d",
    "midline_profile": "morphofold.plot.tissue",
    "fold_depth_um": "morphofold.plot.tissue",
}

__all__ = ["__version__", *_LAZY]


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'morphofold' has no attribute {name!r}")
    value = getattr(import_module(module), name)
    globals()[name] = value  # later look-ups skip __getattr__
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))


if TYPE_CHECKING:  # for type checkers and IDEs; never executed
    from morphofold.config.errors import ScenarioError
    from morphofold.config.loader import dump_scenario_toml, load_scenario, scenario_from_dict, scenario_hash
    from morphofold.config.schema import Scenario
    from morphofold.plot.tissue import fold_depth_um, midline_profile, plot_timeline, plot_tissue
    from morphofold.plot.views3d import save_tissue_picture
    from morphofold.simulation.runner import (
        RunProgress,
        RunResult,
        check_scenario,
        resume_directory,
        run_scenario,
        run_to_directory,
    )
    from morphofold.simulation.simulation import Simulation
    from morphofold.simulation.stepper import StepFailedError, StepReport
    from morphofold.state import TissueState
