"""The Python API of a simulation: build from a scenario, step, run, read the state.

    import morphofold
    scenario = morphofold.load_scenario("demos/bilayer_curl.toml")
    sim = morphofold.Simulation(scenario)
    sim.run()
    sim.positions_um, sim.cauchy_stress_pa, sim.tags["layer"]
"""

from __future__ import annotations

import os
from collections.abc import Callable

import numpy as np

from morphofold.config.schema import Scenario
from morphofold.convergence import NewtonOptions
from morphofold.mesh.prism_mesh import PrismMesh
from morphofold.physics.element_fields import ElementFields
from morphofold.simulation.adaptive_step import AdaptiveStepper
from morphofold.simulation.setup import build_engine, build_mesh
from morphofold.simulation.stepper import StepReport, advance
from morphofold.state import TissueState

__all__ = ["Simulation"]


class Simulation:
    """A running simulation of one scenario.

    Parameters
    ----------
    scenario: a validated ``Scenario`` (``morphofold.load_scenario``).
    mesh: optional prebuilt mesh (default: built from the scenario).
    state: optional state to start from (e.g. a checkpoint); default the undeformed tissue at
        the scenario's start time.
    source: name of the scenario file, for error messages.
    """

    def __init__(
        self,
        scenario: Scenario,
        *,
        mesh: PrismMesh | None = None,
        state: TissueState | None = None,
        data_dir: str | os.PathLike | None = None,
        source: str | None = None,
    ):
        self.scenario = scenario
        self.source = source or scenario.scenario.name
        self.mesh = mesh if mesh is not None else build_mesh(scenario, data_dir=data_dir)
        self.model = build_engine(scenario, self.mesh, self.source)
        self.state = state if state is not None else TissueState.initial(
            self.mesh.positions_um, self.mesh.num_elements, scenario.time.start_s
        )
        s = scenario.solver
        self.newton_options = NewtonOptions(
            update_tolerance_um=s.update_tolerance_um,
            residual_rtol=s.residual_tolerance,
            max_iterations=s.max_newton_iterations,
            update_criterion=s.update_criterion,
            inversion_backtracks=s.inversion_backtracks,
        )
        self.linear_solver = self.model.make_linear_solver(s.linear_solver)  # None on the FEniCSx engine
        self.reports: list[StepReport] = []
        #: the adaptive step of [time.adaptive] (None: fixed steps of time.step_s)
        self.adaptive = AdaptiveStepper.of(scenario) if scenario.time.adaptive is not None else None

    # --- time ------------------------------------------------------------------------------
    @property
    def time_s(self) -> float:
        return self.state.time_s

    @property
    def end_s(self) -> float:
        return self.scenario.time.end_s

    @property
    def finished(self) -> bool:
        return self.state.time_s >= self.end_s - 1e-9 * self.scenario.time.step_s

    def next_step_length_s(self) -> float:
        """The nominal step, shortened so that the last step ends exactly at end_s (with
        [time.adaptive]: the next step's length before any retry)."""
        if self.adaptive is not None:
            return self.adaptive.step_length_s(self.state.time_s, self.adaptive.proposal_s(self.state))[0]
        return min(self.scenario.time.step_s, self.end_s - self.state.time_s)

    def step(self) -> StepReport:
        """Advance one nominal time step (raises StepFailedError; the state is then unchanged)."""
        if self.finished:
            raise RuntimeError(f"the simulation already reached its end time {self.end_s:g} s")
        if self.adaptive is not None:
            self.state, report = self.adaptive.advance(self.model, self.state, linear_solver=self.linear_solver,
                                                       options=self.newton_options)
            self.reports.append(report)
            return report
        self.state, report = advance(
            self.model, self.state, self.next_step_length_s(),
            linear_solver=self.linear_solver, options=self.newton_options,
            max_halvings=self.scenario.solver.max_step_halvings,
        )
        self.reports.append(report)
        return report

    def run(
        self, *, until_s: float | None = None, callback: Callable[["Simulation", StepReport], bool | None] | None = None
    ) -> list[StepReport]:
        """Step until ``until_s`` (default the scenario's end). ``callback(sim, report)`` is called
        after each step; returning True stops the run early."""
        until = self.end_s if until_s is None else min(until_s, self.end_s)
        done = []
        while not self.finished and self.state.time_s < until - 1e-9 * self.scenario.time.step_s:
            report = self.step()
            done.append(report)
            if callback is not None and callback(self, report):
                break
        return done

    # --- read the state ------------------------------------------------------------------------
    @property
    def positions_um(self) -> np.ndarray:
        """(N, 3) current node positions (µm)."""
        return self.state.positions_um

    @property
    def input_numbering(self):
        """Each node's and element's index in the input mesh (``morphofold.io.series.InputNumbering``):
        the engine's ``input_numbering`` when it has one (an engine that renumbers the mesh),
        else the identity (the bespoke engine keeps the input order)."""
        from morphofold.io.series import InputNumbering

        numbering = getattr(self.model, "input_numbering", None)
        return numbering if numbering is not None else InputNumbering.identity(self.mesh.num_nodes, self.mesh.num_elements)

    @property
    def displacements_um(self) -> np.ndarray:
        return self.state.positions_um - self.mesh.positions_um

    def fields(self) -> ElementFields:
        """Per-element stress and strain of the current state."""
        return self.model.fields(self.state.positions_um, self.state.growth_gradients)

    @property
    def cauchy_stress_pa(self) -> np.ndarray:
        """(E, 3, 3) element-averaged Cauchy stress (Pa)."""
        return self.fields().cauchy_stress_pa

    @property
    def tags(self) -> dict[str, np.ndarray]:
        """Node and element tags as arrays, with the names behind the integer codes."""
        m = self.mesh
        return {
            "node_surface": m.node_surface,
            "node_on_circumference": m.node_on_circumference,
            "node_on_symmetry_line": m.node_on_symmetry_line,
            "layer": m.element_layer,
            "compartment": m.element_compartment,
            "placement": m.element_placement,
            "layer_names": np.array(m.layer_names),
            "compartment_names": np.array(m.compartment_names),
        }
