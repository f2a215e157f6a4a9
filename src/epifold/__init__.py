"""epifold: finite-element simulation of growing epithelial tissue (Tozluoglu et al., Dev Cell 2019).

    import epifold
    scenario = epifold.load_scenario("examples/bilayer_curl.toml")
    result = epifold.run_to_directory(scenario, "outputs/bilayer_curl")   # what `epifold run` does
    sim = epifold.Simulation(scenario)                                     # or step it yourself
    sim.run()

The names below are imported on first use, so ``import epifold`` (and ``epifold --help``) stays
fast: JAX and matplotlib load only when a simulation or a picture needs them.
"""

from __future__ import annotations

from importlib import import_module
from importlib.metadata import PackageNotFoundError, version as _version
from typing import TYPE_CHECKING, Any

try:
    __version__ = _version("epifold")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0+unknown"

_LAZY = {
    "load_scenario": "epifold.config.loader",
    "scenario_from_dict": "epifold.config.loader",
    "dump_scenario_toml": "epifold.config.loader",
    "scenario_hash": "epifold.config.loader",
    "Scenario": "epifold.config.schema",
    "ScenarioError": "epifold.config.errors",
    "Simulation": "epifold.simulation.simulation",
    "StepReport": "epifold.simulation.stepper",
    "StepFailedError": "epifold.simulation.stepper",
    "TissueState": "epifold.simulation.state",
    "run_to_directory": "epifold.simulation.runner",
    "resume_directory": "epifold.simulation.runner",
    "run_scenario": "epifold.simulation.runner",
    "check_scenario": "epifold.simulation.runner",
    "RunResult": "epifold.simulation.runner",
    "RunProgress": "epifold.simulation.runner",
    "plot_tissue": "epifold.plot.tissue",
    "plot_timeline": "epifold.plot.tissue",
    "save_tissue_picture": "epifold.plot.tissue",
    "midline_profile": "epifold.plot.tissue",
    "fold_depth_um": "epifold.plot.tissue",
}

__all__ = ["__version__", *_LAZY]


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'epifold' has no attribute {name!r}")
    value = getattr(import_module(module), name)
    globals()[name] = value  # later look-ups skip __getattr__
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))


if TYPE_CHECKING:  # for type checkers and IDEs; never executed
    from epifold.config.errors import ScenarioError
    from epifold.config.loader import dump_scenario_toml, load_scenario, scenario_from_dict, scenario_hash
    from epifold.config.schema import Scenario
    from epifold.plot.tissue import fold_depth_um, midline_profile, plot_timeline, plot_tissue, save_tissue_picture
    from epifold.simulation.runner import (
        RunProgress,
        RunResult,
        check_scenario,
        resume_directory,
        run_scenario,
        run_to_directory,
    )
    from epifold.simulation.simulation import Simulation
    from epifold.simulation.state import TissueState
    from epifold.simulation.stepper import StepFailedError, StepReport
