"""The scenario schema: one TOML file describes one simulation.

Every section is a frozen, keyword-only pydantic model that forbids unknown keys and checks types
strictly (TOML already carries types, so ``"1.0"`` is not a number here). Every key that has a
unit carries it in its name (``_um``, ``_pa``, ``_s``, ``_h``, ``_per_h``, ``_pa_s_per_um``).

Time quantities may be given in seconds or hours, the unit in the key name (``step_s`` or
``step_h``, exactly one); the models store and expose seconds only, so a resolved scenario has a
single form. Data files (meshes, outlines) are named by a path relative to the data directory
(``morphofold.datadir``); the loader checks that they exist.

The defaults describe the TissueFolding wing-disc example ``morphogenesis_36h.modelinput``:
Young's modulus 100 Pa apical and 25 Pa basal/middle, Poisson ratio 0.29, external drag
16000 Pa·s/µm apical and 10 Pa·s/µm basal, time step 900 s.

Errors raised by validators here are ``PydanticCustomError`` of type ``"scenario"`` whose context
holds ``key`` (a dotted sub-path relative to the model, or None) and ``message``; the loader turns
them into one-line :class:`morphofold.config.errors.ScenarioError` messages.

The sections live in one module each: :mod:`.base` (what every section shares), :mod:`.mesh`
([scenario], [mesh]), :mod:`.materials` ([[materials]], [ecm], [actin], [stiffness],
[[force_relaxation]]), :mod:`.growth` ([[growth]]), :mod:`.boundary` ([drag], [boundary]),
:mod:`.contact` ([contact]), :mod:`.fit` ([fit]), :mod:`.run` ([time], [solver], [output], [analysis]),
:mod:`.tissuefolding_compat` ([tissuefolding_compat], TissueFolding's own rules) and
:mod:`.scenario` (the whole file). Import the names from here.
"""

from morphofold.config.schema.base import (
    PLACEMENTS,
    SECONDS_PER_HOUR,
    DataPath,
    DataPathMarker,
    Name,
    Placement,
    format_value,
    scenario_error,
)
from morphofold.config.schema.boundary import (
    FIXED_NODE_REGIONS,
    Axis,
    Boundary,
    Drag,
    DragOverride,
    FixedNodeRegion,
    FixedNodes,
)
from morphofold.config.schema.contact import ContactSection
from morphofold.config.schema.fit import ControlGrid, FitOptimizer, FitParameter, FitSettings
from morphofold.config.schema.growth import (
    GROWTH_TYPES,
    CloneGrowth,
    GridGrowth,
    GrowthSource,
    RingGrowth,
    UniformGrowth,
)
from morphofold.config.schema.materials import (
    APICAL_ACTIN_LAYER,
    BASAL_ECM_LAYER,
    LATERAL_ECM_LAYER,
    STIFFNESS_PATTERNS,
    ActinSettings,
    ECMSettings,
    ForceRelaxation,
    MaterialRule,
    StiffnessPattern,
    StiffnessSettings,
)
from morphofold.config.schema.mesh import (
    BUILTIN_OUTLINES,
    FILE_MESH_LAYER,
    Compartment,
    FileMesh,
    Layer,
    MeshSpec,
    OutlineMesh,
    OutlineValue,
    ScenarioInfo,
)
from morphofold.config.schema.run import (
    LINEAR_SOLVERS,
    OUTPUT_FIELDS,
    AdaptiveStep,
    AnalysisSettings,
    LinearSolverName,
    OutputField,
    OutputSettings,
    SolverSettings,
    TimeSettings,
)
from morphofold.config.schema.scenario import Scenario

__all__ = [
    "SECONDS_PER_HOUR",
    "BUILTIN_OUTLINES",
    "FILE_MESH_LAYER",
    "PLACEMENTS",
    "OUTPUT_FIELDS",
    "LINEAR_SOLVERS",
    "FIXED_NODE_REGIONS",
    "DataPath",
    "ScenarioInfo",
    "Layer",
    "Compartment",
    "OutlineMesh",
    "FileMesh",
    "MeshSpec",
    "MaterialRule",
    "DragOverride",
    "Drag",
    "UniformGrowth",
    "GridGrowth",
    "RingGrowth",
    "CloneGrowth",
    "GrowthSource",
    "TimeSettings",
    "AdaptiveStep",
    "FixedNodes",
    "Boundary",
    "SolverSettings",
    "OutputSettings",
    "AnalysisSettings",
    "ECMSettings",
    "ActinSettings",
    "StiffnessSettings",
    "ForceRelaxation",
    "STIFFNESS_PATTERNS",
    "FitSettings",
    "FitParameter",
    "ControlGrid",
    "FitOptimizer",
    "Scenario",
]

