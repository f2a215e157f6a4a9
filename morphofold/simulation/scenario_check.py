"""Checks of a scenario before a run: the size of the mesh it would generate (refused above
:data:`MAX_PRISMS`, before meshing) and ``morphofold validate``'s build without running."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np

from morphofold.config.errors import ScenarioError
from morphofold.config.schema import OutlineMesh, Scenario
from morphofold.simulation.effects import scenario_effects
from morphofold.simulation.schedule import frame_count

__all__ = ["MAX_PRISMS", "MIN_LENGTH_UM", "ScenarioCheck", "check_mesh_size", "check_scenario"]

#: Generated meshes estimated larger than this are refused before meshing (a mistyped
#: target_side_um or length would otherwise exhaust the memory of the machine).
MAX_PRISMS = 5_000_000
#: Smallest outline extent or triangle side meshed (µm).
MIN_LENGTH_UM = 1e-6


@dataclass(frozen=True)
class ScenarioCheck:
    """What ``morphofold validate`` reports about a scenario that loads and builds."""

    name: str
    mesh_source: str
    num_nodes: int
    num_elements: int
    num_dofs: int
    num_free_dofs: int
    num_steps: int
    start_s: float
    end_s: float
    step_s: float
    num_frames: int
    half_domain: bool
    layers: dict[str, int]  # name -> elements
    compartments: dict[str, int]  # name -> elements
    effects: tuple = ()  # morphofold.simulation.effects.RunEffect, in the order a step meets them


def check_mesh_size(scenario: Scenario, source: str = "scenario") -> None:
    """Refuse a generated mesh estimated above :data:`MAX_PRISMS` prisms, before meshing.

    The estimate is an upper bound from the bounding box: 2 × box area / area of the
    equilateral triangle of side target_side_um, times the rows (gmsh makes about 0.8 × box
    area / that area triangles on an ellipse: sides near target_side_um).
    """
    spec = scenario.mesh
    if not isinstance(spec, OutlineMesh):
        return
    # Subnormal sizes (outlines of ~1e-300 µm) can crash a mesh generator outright (a
    # segmentation fault, not an error); nothing below a picometre is a tissue dimension anyway.
    for key, value in (("length_x_um", spec.length_x_um), ("width_y_um", spec.width_y_um),
                       ("target_side_um", spec.target_side_um)):
        if value < MIN_LENGTH_UM:
            raise ScenarioError(source, f"must be >= {MIN_LENGTH_UM:g} µm to mesh (got {value!r})", key=f"mesh.{key}")
    if spec.target_side_um > max(spec.length_x_um, spec.width_y_um):
        raise ScenarioError(
            source,
            f"a triangle side of {spec.target_side_um:g} µm is longer than the tissue "
            f"({spec.length_x_um:g} × {spec.width_y_um:g} µm): lower target_side_um",
            key="mesh.target_side_um",
        )
    area = spec.length_x_um * spec.width_y_um * (0.5 if spec.half_domain else 1.0)
    rows = sum(layer.rows for layer in spec.layers)
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        side = np.float64(spec.target_side_um)
        estimate = float(2.0 * np.float64(area) / (math.sqrt(3.0) / 4.0 * side * side) * rows)
    if not estimate <= MAX_PRISMS:
        shown = "more than 10^300" if not math.isfinite(estimate) else f"about {estimate:.3g}"
        raise ScenarioError(
            source,
            f"the mesh would have {shown} prisms (length_x_um × width_y_um = "
            f"{spec.length_x_um:g} × {spec.width_y_um:g} µm, target_side_um = {spec.target_side_um:g} µm, "
            f"{rows} rows); morphofold refuses more than {MAX_PRISMS:,}: raise target_side_um",
            key="mesh.target_side_um",
        )


def check_scenario(
    scenario: Scenario, *, data_dir: str | os.PathLike[str] | None = None, source: str | None = None
) -> ScenarioCheck:
    """Build the mesh and the model of a scenario without running it (``morphofold validate``).

    Raises the same errors a run would: ScenarioError (e.g. an element no material rule
    covers), MeshInputError / InvertedElementError / FileNotFoundError for bad data files.
    """
    from morphofold.simulation.setup import build_engine, build_mesh

    source = source or scenario.scenario.name
    check_mesh_size(scenario, source)
    mesh = build_mesh(scenario, data_dir=data_dir)
    model = build_engine(scenario, mesh, source)
    t = scenario.time
    return ScenarioCheck(
        name=scenario.scenario.name,
        mesh_source=mesh.source,
        num_nodes=mesh.num_nodes,
        num_elements=mesh.num_elements,
        num_dofs=mesh.num_dofs,
        num_free_dofs=int(model.reduced.num_reduced),
        num_steps=t.num_steps,
        start_s=t.start_s,
        end_s=t.end_s,
        step_s=t.step_s,
        num_frames=frame_count(scenario),
        half_domain=scenario.mesh.is_half,
        layers={n: int(np.sum(mesh.element_layer == k)) for k, n in enumerate(mesh.layer_names)},
        compartments={n: int(np.sum(mesh.element_compartment == k)) for k, n in enumerate(mesh.compartment_names)},
        effects=scenario_effects(scenario, mesh, model),
    )
