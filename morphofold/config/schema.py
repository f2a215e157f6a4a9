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
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Any, ClassVar, Literal, Union

from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Discriminator,
    Field,
    Tag,
    model_validator,
)
from pydantic_core import PydanticCustomError

from morphofold.datadir import resolve_data_path
from morphofold.config.tissuefolding_compat import TissueFoldingCompat  # issue 14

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
    "Scenario",
]

SECONDS_PER_HOUR = 3600.0
BUILTIN_OUTLINES = ("ellipse", "circle", "rectangle")
# A TissueFolding .mesh carries no layer names: all its elements form this one layer.
FILE_MESH_LAYER = "columnar"
PLACEMENTS = ("apical", "basal", "middle")
OUTPUT_FIELDS = (
    "displacement",
    "growth_det",
    "elastic_strain",
    "cauchy_stress",
    "von_mises",
    "layer",
    "compartment",
)
LINEAR_SOLVERS = ("auto", "superlu", "qdldl", "cholespy", "pardiso")
FIXED_NODE_REGIONS = (
    "apical",
    "basal",
    "circumference",
    "apical_circumference",
    "basal_circumference",
    "symmetry_line",
)

Placement = Literal["apical", "basal", "middle"]
OutputField = Literal[
    "displacement",
    "growth_det",
    "elastic_strain",
    "cauchy_stress",
    "von_mises",
    "layer",
    "compartment",
]
Axis = Literal["x", "y", "z"]


def scenario_error(key: str | None, message: str) -> PydanticCustomError:
    """A validation error at ``key`` (dotted path relative to the model being validated)."""
    return PydanticCustomError("scenario", "{message}", {"key": key, "message": message})


def format_value(value: Any, limit: int = 60) -> str:
    """A value as the user wrote it in TOML, for 'got ...' in messages (one line, shortened)."""
    if isinstance(value, bool):
        text = "true" if value else "false"
    elif isinstance(value, str):
        text = "'" + value.replace("\n", "\\n") + "'"
    elif isinstance(value, float):
        text = repr(value)
    elif isinstance(value, int):
        text = str(value) if abs(value) < 10**30 else f"{str(value)[:12]}...({len(str(value))} digits)"
    elif isinstance(value, (list, tuple)):
        text = "[" + ", ".join(format_value(v, limit) for v in value[:8]) + (", ...]" if len(value) > 8 else "]")
    elif isinstance(value, dict):
        items = list(value.items())[:8]
        text = "{" + ", ".join(f"{k} = {format_value(v, limit)}" for k, v in items)
        text += ", ...}" if len(value) > 8 else "}"
    else:
        text = repr(value)
    text = text.replace("\n", " ")
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _as_tuple(value: Any) -> Any:
    # TOML arrays arrive as lists; the models hold tuples so that they are immutable and hashable.
    return tuple(value) if isinstance(value, list) else value


class DataPathMarker:
    """Annotation marker: the string is a data-relative path that the loader resolves.

    ``builtins`` are values that name something built in instead of a file.
    """

    def __init__(self, builtins: tuple[str, ...] = ()):
        self.builtins = builtins

    def __repr__(self) -> str:  # shows in generated docs and errors, keep it short
        return "DataPath"


DataPath = Annotated[str, Field(min_length=1), DataPathMarker()]
OutlineValue = Annotated[str, Field(min_length=1), DataPathMarker(builtins=BUILTIN_OUTLINES)]
Name = Annotated[
    str,
    Field(
        pattern=r"^[A-Za-z][A-Za-z0-9_\-]*$",
        description="letters, digits, '_' or '-', starting with a letter",
    ),
]


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


class _Model(BaseModel):
    """Base of every scenario section: frozen, unknown keys rejected, strict types, finite floats.

    ``time_keys`` lists the quantities (``"step"`` ...) a section accepts as ``<q>_s`` or
    ``<q>_h``: hours are converted to seconds before validation so the model holds ``<q>_s``.
    """

    model_config = ConfigDict(
        frozen=True,
        extra="forbid",
        strict=True,
        allow_inf_nan=False,
    )

    time_keys: ClassVar[tuple[str, ...]] = ()

    @model_validator(mode="before")
    @classmethod
    def _hours_to_seconds(cls, data: Any) -> Any:
        if not cls.time_keys or not isinstance(data, dict):
            return data
        out = dict(data)
        for quantity in cls.time_keys:
            key_h, key_s = f"{quantity}_h", f"{quantity}_s"
            if key_h not in out:
                continue
            if key_s in out:
                raise scenario_error(key_h, f"give {key_s} or {key_h}, not both")
            value = out.pop(key_h)
            if not _is_number(value):
                raise scenario_error(key_h, f"must be a number (got {format_value(value)})")
            try:
                seconds = float(value) * SECONDS_PER_HOUR
            except OverflowError:
                seconds = math.inf
            if not math.isfinite(seconds):
                raise scenario_error(key_h, f"must be a finite number (got {format_value(value)})")
            out[key_s] = seconds
        return out


def _check_window(
    data: Any, start: str, end: str, *, start_default: float | None, inclusive: bool = False
) -> None:
    """Raise if ``end`` is not after ``start`` (keys as the user wrote them, checked before the
    hour conversion so the message names the user's key)."""
    if not isinstance(data, dict):
        return

    def describe(key: str, raw: Any, seconds: float) -> str:
        if key.endswith("_h"):
            return f"{key} = {format_value(raw)} h = {seconds:g} s"
        return f"{key} = {format_value(raw)} s"

    def pick(quantity: str, default: float | None) -> tuple[str, float | None, Any]:
        for key, scale in ((f"{quantity}_s", 1.0), (f"{quantity}_h", SECONDS_PER_HOUR)):
            if key in data:
                v = data[key]
                if not _is_number(v):
                    return key, None, v
                try:
                    return key, float(v) * scale, v
                except OverflowError:
                    return key, None, v
        return f"{quantity}_s", default, default

    start_key, start_s, start_raw = pick(start, start_default)
    end_key, end_s, end_raw = pick(end, None)
    if start_s is None or end_s is None or not (math.isfinite(start_s) and math.isfinite(end_s)):
        return
    if end_s < start_s or (end_s == start_s and not inclusive):
        raise scenario_error(
            end_key,
            f"must be later than the start ({describe(start_key, start_raw, start_s)}; "
            f"got {describe(end_key, end_raw, end_s)})",
        )


# ---------------------------------------------------------------------------------------------
# [scenario]


class ScenarioInfo(_Model):
    """``[scenario]``: what the scenario is and where its data files are."""

    name: str = Field(min_length=1, description="Short name of the scenario (used in output metadata).")
    description: str = Field(default="", description="Free text: what the scenario shows.")
    data_dir: str | None = Field(
        default=None,
        min_length=1,
        description=(
            "Data directory that data-relative paths resolve against (relative to the scenario "
            "file's folder); --data-dir and MORPHOFOLD_DATA_DIR override it. Omitted: ../shared/data. The loader records "
            "the absolute folder it used here."
        ),
    )


# ---------------------------------------------------------------------------------------------
# [mesh]


class Layer(_Model):
    """``[[mesh.layers]]``: one layer of a generated mesh, listed basal → apical."""

    name: Name = Field(description="Layer name, used by material and growth selectors.")
    thickness_um: float = Field(gt=0, description="Thickness of the layer (µm).")
    rows: int = Field(default=1, ge=1, le=1000, description="Number of prism rows through the layer.")


class Compartment(_Model):
    """``[[mesh.compartments]]``: a band of the tissue along x (DV), by relative position."""

    name: Name = Field(description="Compartment name, used by material, drag and growth selectors.")
    x_rel_max: float = Field(
        gt=0,
        le=1,
        description=(
            "Upper bound of the band: relative x of the element centre in the xy bounding box of "
            "the initial mesh (0 = min x, 1 = max x); the band starts at the previous bound."
        ),
        json_schema_extra={"rule": "increasing over the list; the last one is 1"},
    )


_DEFAULT_COMPARTMENTS = (Compartment(name="tissue", x_rel_max=1.0),)
_DEFAULT_LAYERS = (Layer(name="columnar", thickness_um=12.5, rows=2),)
_Compartments = Annotated[tuple[Compartment, ...], BeforeValidator(_as_tuple)]


class _MeshBase(_Model):
    kind_tag: ClassVar[str] = ""
    # ``compartments`` is declared by each mesh kind, after its own keys, so dumps read in order.

    @model_validator(mode="after")
    def _check_compartments(self) -> _MeshBase:
        seen: set[str] = set()
        previous = 0.0
        for i, c in enumerate(self.compartments):
            if c.name in seen:
                raise scenario_error(f"compartments[{i}].name", f"duplicate compartment name '{c.name}'")
            seen.add(c.name)
            if c.x_rel_max <= previous:
                raise scenario_error(
                    f"compartments[{i}].x_rel_max",
                    f"must be > the previous compartment's x_rel_max {previous:g} (got {c.x_rel_max!r})",
                )
            previous = c.x_rel_max
        if self.compartments[-1].x_rel_max != 1.0:
            i = len(self.compartments) - 1
            raise scenario_error(
                f"compartments[{i}].x_rel_max",
                f"the last compartment must end at 1 (got {self.compartments[-1].x_rel_max!r})",
            )
        return self

    @property
    def layer_names(self) -> tuple[str, ...]:
        raise NotImplementedError

    @property
    def compartment_names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.compartments)

    @property
    def is_half(self) -> bool:
        """Whether only the half y >= 0 is simulated (a symmetry line at y = 0)."""
        raise NotImplementedError


class OutlineMesh(_MeshBase):
    """``[mesh]`` with ``outline``: a layered prism mesh generated from a planar outline."""

    kind_tag: ClassVar[str] = "outline"

    outline: OutlineValue = Field(
        description=(
            "'ellipse', 'circle', 'rectangle', or a data-relative TissueFolding outline file "
            "(e.g. tissuefolding/outlines/48hrDiscOutline), scaled to length_x_um × width_y_um."
        )
    )
    length_x_um: float = Field(default=84.0, gt=0, description="Extent along x, the DV axis (µm).")
    width_y_um: float = Field(
        default=46.0,
        gt=0,
        description="Full extent along y, the AP axis (µm); for 'circle' it defaults to length_x_um.",
        json_schema_extra={"rule": "equal to length_x_um for 'circle'"},
    )
    target_side_um: float = Field(
        default=4.0, gt=0, description="Target side length of the planar triangles (µm)."
    )
    half_domain: bool = Field(
        default=True, description="Keep only the half y >= 0 (AP symmetry, as in the paper)."
    )
    layers: Annotated[tuple[Layer, ...], BeforeValidator(_as_tuple)] = Field(
        default=_DEFAULT_LAYERS,
        min_length=1,
        description="Layers basal → apical; default one 12.5 µm 'columnar' layer of 2 rows.",
    )
    compartments: _Compartments = Field(
        default=_DEFAULT_COMPARTMENTS,
        min_length=1,
        description="Compartments along x (DV), in increasing x; default one compartment 'tissue'.",
    )

    @model_validator(mode="before")
    @classmethod
    def _default_width(cls, data: Any) -> Any:
        # A circle's width is its length unless given; decided on the raw input because the
        # model is frozen after validation.
        if isinstance(data, dict) and "width_y_um" not in data and data.get("outline") == "circle":
            data = {**data, "width_y_um": data.get("length_x_um", 84.0)}
        return data

    @model_validator(mode="after")
    def _check_outline(self) -> OutlineMesh:
        if self.outline == "circle" and self.width_y_um != self.length_x_um:
            raise scenario_error(
                "width_y_um",
                f"must equal length_x_um = {self.length_x_um!r} for outline 'circle' (got {self.width_y_um!r})",
            )
        seen: set[str] = set()
        for i, layer in enumerate(self.layers):
            if layer.name in seen:
                raise scenario_error(f"layers[{i}].name", f"duplicate layer name '{layer.name}'")
            seen.add(layer.name)
        return self

    @property
    def layer_names(self) -> tuple[str, ...]:
        return tuple(layer.name for layer in self.layers)

    @property
    def is_half(self) -> bool:
        return self.half_domain

    @property
    def thickness_um(self) -> float:
        """Total tissue thickness (µm)."""
        return sum(layer.thickness_um for layer in self.layers)

    def layer_placements(self) -> dict[str, tuple[str, ...]]:
        """Placements ('apical' / 'basal' / 'middle') of the element rows of each layer.

        By TissueFolding's node rule: the lowest row is basal and the highest apical when there
        are at least two rows; a single row spans the thickness and counts as middle.
        """
        total = sum(layer.rows for layer in self.layers)
        out: dict[str, tuple[str, ...]] = {}
        row = 0
        for layer in self.layers:
            found: list[str] = []
            for r in range(row, row + layer.rows):
                if total == 1:
                    p = "middle"
                elif r == 0:
                    p = "basal"
                elif r == total - 1:
                    p = "apical"
                else:
                    p = "middle"
                if p not in found:
                    found.append(p)
            out[layer.name] = tuple(found)
            row += layer.rows
        return out


class FileMesh(_MeshBase):
    """``[mesh]`` with ``file``: a TissueFolding ``.mesh`` file (MeshInputMode 4)."""

    kind_tag: ClassVar[str] = "file"

    file: DataPath = Field(
        description=(
            "Data-relative path of the .mesh file (e.g. tissuefolding/meshes/Exp48hr-noPeri_04.mesh); "
            f"its elements form one layer named '{FILE_MESH_LAYER}'."
        )
    )
    symmetric_y: bool = Field(
        default=True, description="The mesh is the half y >= 0 of a tissue symmetric about y = 0."
    )
    on_reference_mismatch: Literal["raise", "warn"] = Field(
        default="raise",
        description=(
            "An element line whose 18 reference coordinates disagree with its nodes' coordinates "
            "(e.g. TissueFolding's TwoPrisms.mesh, line 12): 'raise' an error naming the line, or "
            "'warn' and use the node coordinates."
        ),
    )
    compartments: _Compartments = Field(
        default=_DEFAULT_COMPARTMENTS,
        min_length=1,
        description="Compartments along x (DV), in increasing x; default one compartment 'tissue'.",
    )

    @property
    def layer_names(self) -> tuple[str, ...]:
        return (FILE_MESH_LAYER,)

    @property
    def is_half(self) -> bool:
        return self.symmetric_y

    def layer_placements(self) -> dict[str, tuple[str, ...]]:
        """Placements that may occur (unknown before reading the file: all three)."""
        return {FILE_MESH_LAYER: PLACEMENTS}


def _mesh_kind(value: Any) -> str | None:
    if isinstance(value, dict):
        has_outline, has_file = "outline" in value, "file" in value
        if has_outline != has_file:
            return "outline" if has_outline else "file"
        return None
    if isinstance(value, _MeshBase):
        return value.kind_tag
    return None


MeshSpec = Annotated[
    Union[Annotated[OutlineMesh, Tag("outline")], Annotated[FileMesh, Tag("file")]],
    Discriminator(
        _mesh_kind,
        custom_error_type="mesh_kind",
        custom_error_message="give exactly one of 'outline' (generated mesh) or 'file' (.mesh file)",
    ),
]


# ---------------------------------------------------------------------------------------------
# [[materials]]

_Selector = Annotated[tuple[Name, ...], BeforeValidator(_as_tuple)]
_PlacementSelector = Annotated[tuple[Placement, ...], BeforeValidator(_as_tuple)]


class MaterialRule(_Model):
    """``[[materials]]``: a material for the elements matching all its selectors.

    Rules apply in order; a later matching rule overrides an earlier one. An empty selector
    matches everything.
    """

    layers: _Selector = Field(default=(), description="Layer names the rule applies to (empty: all).")
    compartments: _Selector = Field(default=(), description="Compartment names (empty: all).")
    placements: _PlacementSelector = Field(
        default=(), description="Element placements 'apical', 'basal', 'middle' (empty: all)."
    )
    youngs_modulus_pa: float = Field(gt=0, description="Young's modulus E (Pa).")
    poisson_ratio: float = Field(gt=-1, lt=0.5, description="Poisson ratio ν (dimensionless).")

    def matches(self, *, layer: str, compartment: str, placement: str) -> bool:
        """Whether an element with these attributes is selected by this rule."""
        return (
            (not self.layers or layer in self.layers)
            and (not self.compartments or compartment in self.compartments)
            and (not self.placements or placement in self.placements)
        )


_DEFAULT_MATERIALS = (
    MaterialRule(youngs_modulus_pa=25.0, poisson_ratio=0.29),
    MaterialRule(placements=("apical",), youngs_modulus_pa=100.0, poisson_ratio=0.29),
)


# ---------------------------------------------------------------------------------------------
# [drag]


class DragOverride(_Model):
    """``[[drag.compartments]]``: external drag coefficients for one compartment."""

    name: Name = Field(description="Compartment name.")
    apical_pa_s_per_um: float | None = Field(
        default=None, ge=0, description="Apical drag coefficient in this compartment (Pa·s/µm)."
    )
    basal_pa_s_per_um: float | None = Field(
        default=None, ge=0, description="Basal drag coefficient in this compartment (Pa·s/µm)."
    )

    @model_validator(mode="after")
    def _check_some(self) -> DragOverride:
        if self.apical_pa_s_per_um is None and self.basal_pa_s_per_um is None:
            raise scenario_error(None, "give apical_pa_s_per_um or basal_pa_s_per_um (or both)")
        return self


class Drag(_Model):
    """``[drag]``: external viscous drag η_ext on the exposed apical and basal surfaces."""

    apical_pa_s_per_um: float = Field(
        default=16000.0, ge=0, description="Drag coefficient on the apical surface (Pa·s/µm)."
    )
    basal_pa_s_per_um: float = Field(
        default=10.0, ge=0, description="Drag coefficient on the basal surface (Pa·s/µm)."
    )
    compartments: Annotated[tuple[DragOverride, ...], BeforeValidator(_as_tuple)] = Field(
        default=(), description="Per-compartment overrides."
    )

    @model_validator(mode="after")
    def _check_unique(self) -> Drag:
        seen: set[str] = set()
        for i, o in enumerate(self.compartments):
            if o.name in seen:
                raise scenario_error(f"compartments[{i}].name", f"duplicate drag override for '{o.name}'")
            seen.add(o.name)
        return self

    def coefficients(self, compartment: str) -> tuple[float, float]:
        """(apical, basal) drag coefficients (Pa·s/µm) in a compartment."""
        apical, basal = self.apical_pa_s_per_um, self.basal_pa_s_per_um
        for o in self.compartments:
            if o.name == compartment:
                apical = o.apical_pa_s_per_um if o.apical_pa_s_per_um is not None else apical
                basal = o.basal_pa_s_per_um if o.basal_pa_s_per_um is not None else basal
        return apical, basal


# ---------------------------------------------------------------------------------------------
# [[growth]]


class _WindowedGrowth(_Model):
    """Keys every growth source shares: its time window and the layer/compartment selectors."""

    time_keys: ClassVar[tuple[str, ...]] = ("start", "end")

    # Declared here so that it comes first in every subclass (each narrows it to its Literal).
    type: str = Field(description="Growth source kind.")
    start_s: float = Field(default=0.0, description="Start of the growth window (s); or start_h (h).")
    end_s: float | None = Field(
        default=None, description="End of the growth window (s); or end_h (h). Omitted: no end."
    )
    layers: _Selector = Field(
        default=(),
        description="Layer names it applies to, e.g. columnar, basal_ecm, lateral_ecm, apical_actin (empty: all).",
    )
    compartments: _Selector = Field(default=(), description="Compartment names (empty: all).")

    @model_validator(mode="before")
    @classmethod
    def _check_window_raw(cls, data: Any) -> Any:
        _check_window(data, "start", "end", start_default=0.0)
        return data

    @property
    def end_or_inf_s(self) -> float:
        """End of the window (s), +inf when open-ended."""
        return math.inf if self.end_s is None else self.end_s


class UniformGrowth(_WindowedGrowth):
    """``[[growth]]`` with ``type = "uniform"``: the same rates for every selected element.

    Rates are in the local axes of the growth orientation (angle_deg about z), applied as
    F_g ← R diag(exp(r Δt)) Rᵀ F_g every step (specification eq. 15) while the step lies in
    [start_s, end_s).
    """

    kind_tag: ClassVar[str] = "uniform"

    type: Literal["uniform"] = Field(description="Growth source kind.")
    rates_per_h: Annotated[tuple[float, float, float], BeforeValidator(_as_tuple)] = Field(
        description="Growth rates [r_x, r_y, r_z] along the local x, y, z (fraction per hour, 1/h)."
    )
    angle_deg: float = Field(
        default=0.0, description="Growth orientation: angle of the local x axis about z (degrees)."
    )


def _times_h_to_s(data: Any, quantity: str) -> Any:
    """``<quantity>_h`` (a list of hours) -> ``<quantity>_s`` (a list of seconds), raw input."""
    if not isinstance(data, dict) or f"{quantity}_h" not in data:
        return data
    key_h, key_s = f"{quantity}_h", f"{quantity}_s"
    if key_s in data:
        raise scenario_error(key_h, f"give {key_s} or {key_h}, not both")
    out = dict(data)
    value = out.pop(key_h)
    if not isinstance(value, (list, tuple)) or not all(_is_number(v) for v in value):
        raise scenario_error(key_h, f"must be a list of numbers (got {format_value(value)})")
    out[key_s] = [float(v) * SECONDS_PER_HOUR for v in value]
    return out


class GridGrowth(_WindowedGrowth):
    """``[[growth]]`` with ``type = "grid"``: one growth phase from a TissueFolding growth map.

    Each step every selected element reads [r_x, r_y, r_z] (1/h) and θg at the relative position
    of its centre in the tissue's xy bounding box (spec section 2.4), bilinearly ('linear') or
    from the nearest grid corner ('step'); the angle is averaged only over corners of planar
    aspect ratio >= 1.1. Several phases are several [[growth]] entries with their windows.
    """

    kind_tag: ClassVar[str] = "grid"

    type: Literal["grid"] = Field(description="Growth source kind.")
    file: DataPath = Field(
        description="Data-relative path of the growth map (e.g. tissuefolding/growth_maps/Growth48-64hr)."
    )
    interpolation: Literal["linear", "step"] = Field(
        default="linear", description="'linear' (bilinear in the 4 surrounding grid points) or 'step' (nearest corner)."
    )
    positions: Literal["current", "pinned"] = Field(
        default="current",
        description=(
            "'current': relative positions in the current bounding box, every step; 'pinned': taken "
            "at the first step and at pin_times, kept in between (they follow the material)."
        ),
    )
    pin_times_s: Annotated[tuple[float, ...], BeforeValidator(_as_tuple)] = Field(
        default=(),
        description="Times (s) at which pinned positions are taken again; or pin_times_h (h). Same for every pinned map.",
    )
    z_range: Annotated[tuple[float, float], BeforeValidator(_as_tuple)] = Field(
        default=(0.0, 1.0),
        description="Only elements whose centre's relative z in the tissue height (0 basal, 1 apical) is in [z0, z1] grow.",
    )
    scale: float = Field(default=1.0, ge=0.0, description="All rates of the map times this factor.")
    isotropic: bool = Field(
        default=False, description="Replace r_x and r_y by their mean (no orientation; same area growth)."
    )
    volume_map: Annotated[str | None, DataPathMarker()] = Field(
        default=None,
        description=(
            "Data-relative path of a cell volume map (line 1 'gridX gridY', then one value per grid "
            "point in the growth-map order): rates times volume / mean volume of the map (Fig. S5F)."
        ),
    )

    @model_validator(mode="before")
    @classmethod
    def _pin_hours(cls, data: Any) -> Any:
        return _times_h_to_s(data, "pin_times")

    @model_validator(mode="after")
    def _check(self) -> "GridGrowth":
        z0, z1 = self.z_range
        if not (0.0 <= z0 <= z1 <= 1.0):
            raise scenario_error("z_range", f"must be [z0, z1] with 0 <= z0 <= z1 <= 1 (got [{z0:g}, {z1:g}])")
        if self.pin_times_s and self.positions != "pinned":
            raise scenario_error("pin_times_s", "only with positions = 'pinned'")
        if self.volume_map is not None and not self.volume_map:
            raise scenario_error("volume_map", "must not be empty")
        return self


class RingGrowth(_WindowedGrowth):
    """``[[growth]]`` with ``type = "ring"``: rates fading with the distance d from a centre.

    r(d) = rates at d <= inner radius, falling linearly to 0 at the outer radius, 0 beyond; d is
    measured in xy from the element's current centre (morphofold's definition: the specification
    gives no profile).
    """

    kind_tag: ClassVar[str] = "ring"

    type: Literal["ring"] = Field(description="Growth source kind.")
    centre_um: Annotated[tuple[float, float], BeforeValidator(_as_tuple)] = Field(description="Centre [x, y] (µm).")
    inner_radius_um: float = Field(ge=0.0, description="Full rate within this distance (µm).")
    outer_radius_um: float = Field(gt=0.0, description="No growth beyond this distance (µm); > inner radius.")
    rates_per_h: Annotated[tuple[float, float, float], BeforeValidator(_as_tuple)] = Field(
        description="Rates [r_x, r_y, r_z] at full strength (1/h)."
    )
    angle_deg: float = Field(default=0.0, description="Growth orientation about z (degrees).")

    @model_validator(mode="after")
    def _check(self) -> "RingGrowth":
        if self.outer_radius_um <= self.inner_radius_um:
            raise scenario_error(
                "outer_radius_um",
                f"must be > inner_radius_um ({self.outer_radius_um:g} <= {self.inner_radius_um:g})",
            )
        return self


class CloneGrowth(_WindowedGrowth):
    """``[[growth]]`` with ``type = "clone"``: a mutant clone growing ``multiplier`` times faster.

    The clone is the set of selected elements whose reference centre lies within radius_um of
    the centre (chosen once at the start, like TissueFolding's "induce mutant clones"). During
    its window every other growth source's rates in those elements are multiplied.
    """

    kind_tag: ClassVar[str] = "clone"

    type: Literal["clone"] = Field(description="Growth source kind.")
    centre_um: Annotated[tuple[float, float] | None, BeforeValidator(_as_tuple)] = Field(
        default=None, description="Clone centre [x, y] on the reference mesh (µm); or centre_rel."
    )
    centre_rel: Annotated[tuple[float, float] | None, BeforeValidator(_as_tuple)] = Field(
        default=None, description="Clone centre relative to the reference xy bounding box ([0, 1] each)."
    )
    radius_um: float = Field(gt=0.0, description="Clone radius (µm); Fig. S6C: about 2 (4 µm across).")
    multiplier: float = Field(ge=0.0, description="Growth-rate factor in the clone (3.0 = 300 %).")

    @model_validator(mode="after")
    def _check(self) -> "CloneGrowth":
        if (self.centre_um is None) == (self.centre_rel is None):
            raise scenario_error("centre_um", "give exactly one of centre_um and centre_rel")
        return self


def _growth_kind(value: Any) -> str | None:
    if isinstance(value, dict):
        kind = value.get("type")
        return kind if isinstance(kind, str) else None
    return getattr(value, "kind_tag", None)


# A discriminated union on ``type`` so grid maps and clones join as further members.
GrowthSource = Annotated[
    Union[
        Annotated[UniformGrowth, Tag("uniform")],
        Annotated[GridGrowth, Tag("grid")],
        Annotated[RingGrowth, Tag("ring")],
        Annotated[CloneGrowth, Tag("clone")],
    ],
    Discriminator(_growth_kind, custom_error_type="growth_type", custom_error_message="unknown growth type"),
]
GROWTH_TYPES: tuple[str, ...] = ("uniform", "grid", "ring", "clone")


# ---------------------------------------------------------------------------------------------
# [time]


class TimeSettings(_Model):
    """``[time]``: simulated time span and step (each in seconds ``_s`` or hours ``_h``)."""

    time_keys: ClassVar[tuple[str, ...]] = ("start", "end", "step")

    start_s: float = Field(default=0.0, description="Simulation start time (s); or start_h (h).")
    end_s: float = Field(
        default=36000.0,
        description="Simulation end time (s); or end_h (h).",
        json_schema_extra={"rule": "> start"},
    )
    step_s: float = Field(
        default=900.0,
        gt=0,
        description="Time step Δt (s); or step_h (h).",
        json_schema_extra={"rule": "<= end - start"},
    )

    @model_validator(mode="before")
    @classmethod
    def _check_span_raw(cls, data: Any) -> Any:
        _check_window(data, "start", "end", start_default=0.0)
        return data

    @model_validator(mode="after")
    def _check_step(self) -> TimeSettings:
        if self.step_s > self.end_s - self.start_s:
            raise scenario_error(
                "step_s",
                f"must be <= end - start = {self.end_s - self.start_s:g} s (got {self.step_s!r})",
            )
        return self

    @property
    def start_h(self) -> float:
        return self.start_s / SECONDS_PER_HOUR

    @property
    def end_h(self) -> float:
        return self.end_s / SECONDS_PER_HOUR

    @property
    def step_h(self) -> float:
        return self.step_s / SECONDS_PER_HOUR

    @property
    def num_steps(self) -> int:
        """Number of steps to reach end_s (the last one may be shorter)."""
        return math.ceil((self.end_s - self.start_s) / self.step_s - 1e-9)


# ---------------------------------------------------------------------------------------------
# [boundary]


class FixedNodes(_Model):
    """``[[boundary.fixed_nodes]]``: fix some coordinates of a set of nodes (advanced)."""

    region: Literal[
        "apical", "basal", "circumference", "apical_circumference", "basal_circumference", "symmetry_line"
    ] = Field(description="Which nodes: a surface, the circumference (or its apical/basal ring), the symmetry line.")
    axes: Annotated[tuple[Axis, ...], BeforeValidator(_as_tuple)] = Field(
        min_length=1, description="Coordinates to fix: any of 'x', 'y', 'z'."
    )

    @model_validator(mode="after")
    def _check_axes(self) -> FixedNodes:
        if len(set(self.axes)) != len(self.axes):
            raise scenario_error("axes", f"repeated axis (got {format_value(list(self.axes))})")
        return self


class Boundary(_Model):
    """``[boundary]``: boundary conditions."""

    symmetry_y_fixed: bool = Field(
        default=True,
        description=(
            "Fix y of the nodes on the symmetry line y = 0 (AP symmetry). Omitted: true for a "
            "half mesh, false otherwise."
        ),
        json_schema_extra={"rule": "true only for a half mesh"},
    )
    circumference_no_bending: bool = Field(
        default=True,
        description="Bind x, y of every node of a circumference column to its basal node (no bending).",
    )
    fixed_nodes: Annotated[tuple[FixedNodes, ...], BeforeValidator(_as_tuple)] = Field(
        default=(), description="Further fixed coordinates."
    )


class ContactSection(_Model):
    """``[contact]``: self-contact of the tissue surfaces (specification section 2.6)."""

    packing: bool = Field(
        default=True,
        description="Packing hard-wall potential between apical (and between basal) nodes that share no element (eq. 24-26).",
    )
    packing_threshold_fraction: float = Field(
        default=0.4, gt=0, le=2,
        description="Δpack as a fraction of the local average element side length (10 × 5 grid over the xy bounding box).",
    )
    saturation: float = Field(default=5.0, gt=0, description="Sigmoid saturation s_sat of eq. (25) (dimensionless).")
    midpoint_fraction: float = Field(
        default=0.6, gt=0, lt=1, description="Sigmoid mid-point d0 as a fraction of Δpack (spec: about 60 %)."
    )
    force_per_volume_pa_per_um: float = Field(
        default=1.0, gt=0,
        description="Packing force amplitude per µm³ of the pair's mean nodal volume (pN/µm³ = Pa/µm): the spec's ⟨mass⟩ ∝ volume.",
    )
    adhesion: bool = Field(
        default=True,
        description="Surface nodes that come within the adhesion threshold bind at their mid-point (eq. 27-30).",
    )
    adhesion_threshold_fraction: float = Field(
        default=0.4, gt=0, le=2,
        description="Adhesion distance as a fraction of the local average element side length (as Δpack).",
    )
    collapse: bool = Field(
        default=True,
        description="Collapse the two nodes of an element edge that shrank below collapse_fraction of its reference length.",
    )
    collapse_fraction: float = Field(
        default=0.1, gt=0, lt=1, description="Edge collapse threshold as a fraction of the reference edge length."
    )


# ---------------------------------------------------------------------------------------------
# [solver], [output], [analysis]


class SolverSettings(_Model):
    """``[solver]``: Newton-Raphson and linear solver."""

    linear_solver: Literal["auto", "superlu", "qdldl", "cholespy", "pardiso"] = Field(
        default="auto", description="Sparse direct solver; 'auto' picks the fastest one installed."
    )
    update_tolerance_um: float = Field(
        default=1e-8, gt=0, description="Converged when the Newton update norm ‖δx‖ < this (µm)."
    )
    residual_tolerance: float = Field(
        default=1e-8,
        gt=0,
        description="Also converged when ‖g‖ / ‖g₀‖ < this (relative residual, dimensionless).",
    )
    max_newton_iterations: int = Field(default=25, ge=1, le=1000, description="Newton iterations per step before the step fails.")
    update_criterion: Literal["estimated_error", "last_update"] = Field(
        default="estimated_error",
        description=(
            "How the Newton update is compared with update_tolerance_um: 'last_update' is the "
            "spec's norm(δx) < tol; 'estimated_error' also stops when the error left after the "
            "last update, θ/(1-θ)·‖δx‖ with θ the contraction of the last two updates, is below it "
            "(same accuracy, one iteration fewer once convergence is quadratic)."
        ),
    )
    max_step_halvings: int = Field(
        default=4, ge=0, le=30, description="Times a failed step is retried with half the step."
    )
    inversion_backtracks: int = Field(
        default=6, ge=0, le=30,
        description=(
            "Times a Newton update that would invert an element (det Fe ≤ 0) is halved before the "
            "sub-step counts as failed and the time step is halved (0: never damp)."
        ),
    )


class OutputSettings(_Model):
    """``[output]``: what is written and how often."""

    time_keys: ClassVar[tuple[str, ...]] = ("interval",)

    interval_s: float = Field(default=1800.0, gt=0, description="Time between outputs (s); or interval_h (h).")
    fields: Annotated[tuple[OutputField, ...], BeforeValidator(_as_tuple)] = Field(
        default=OUTPUT_FIELDS, description="Fields written at each output (any of the listed names)."
    )
    checkpoint_interval_steps: int = Field(
        default=20, ge=0, description="Write a restart checkpoint every this many steps (0: never)."
    )
    pictures: bool = Field(default=True, description="Render pictures of the tissue at each output.")

    @model_validator(mode="after")
    def _check_fields(self) -> OutputSettings:
        seen: set[str] = set()
        for i, f in enumerate(self.fields):
            if f in seen:
                raise scenario_error(f"fields[{i}]", f"repeated field '{f}'")
            seen.add(f)
        return self


class AnalysisSettings(_Model):
    """``[analysis]``: fold detection on the results (specification section 3.1)."""

    fold_distance_um: float = Field(
        default=3.0,
        gt=0,
        description="Distance within which facing apical normals mark a fold (µm); the paper uses 6 for uniform growth.",
    )


# ---------------------------------------------------------------------------------------------
# [ecm], [actin], [stiffness], [[force_relaxation]]: tissue structure and mechanics (issue 4)

# Layer names of the explicit layers (contract between branches; see morphofold.mesh.explicit_layers).
BASAL_ECM_LAYER, LATERAL_ECM_LAYER, APICAL_ACTIN_LAYER = "basal_ecm", "lateral_ecm", "apical_actin"
STIFFNESS_PATTERNS = ("uniform", "apical", "midline", "apical_basal")


class ECMSettings(_Model):
    """``[ecm]``: an explicit basement membrane (TissueFolding's ThereIsExplicitECM).

    The section switches it on. The basal-most element row becomes layer 'basal_ecm' and, with
    ``lateral``, the other elements with a node on the circumference become 'lateral_ecm'
    (geometry unchanged: the rows of the mesh are used as they are). Both get this material,
    after every ``[[materials]]`` rule, and remodel with the half-life when one is given
    (specification eq. 20-23).
    """

    time_keys: ClassVar[tuple[str, ...]] = ("remodelling_half_life",)

    enabled: bool = Field(
        default=True,
        description="Explicit ECM on (true when the section is given; a scenario without [ecm] has false).",
    )
    youngs_modulus_pa: float = Field(default=1600.0, gt=0, description="Young's modulus of the ECM (Pa).")
    poisson_ratio: float = Field(default=0.29, gt=-1, lt=0.5, description="Poisson ratio of the ECM.")
    lateral: bool = Field(
        default=True, description="Also wrap the circumference in ECM (layer 'lateral_ecm', TissueFolding's AddLateralECM)."
    )
    remodelling_half_life_s: float | None = Field(
        default=None,
        gt=0,
        description="Remodelling half-life t½ (s); or remodelling_half_life_h (h). Omitted: no remodelling.",
    )


class ActinSettings(_Model):
    """``[actin]``: an explicit apical actomyosin layer (TissueFolding's ThereIsExplicitActin).

    The section switches it on: the apical-most element row (outside the ECM) becomes layer
    'apical_actin'. Without ``youngs_modulus_pa`` it keeps what the material rules give its
    apical elements (TissueFolding's YoungsModulusApical).
    """

    enabled: bool = Field(
        default=True,
        description="Explicit actin layer on (true when the section is given; a scenario without [actin] has false).",
    )
    youngs_modulus_pa: float | None = Field(
        default=None, gt=0, description="Young's modulus of the actin layer (Pa); omitted: from the material rules."
    )
    poisson_ratio: float = Field(
        default=0.29, gt=-1, lt=0.5, description="Poisson ratio of the actin layer (used with youngs_modulus_pa)."
    )


class StiffnessSettings(_Model):
    """``[stiffness]``: stiffness heterogeneity through the thickness (Fig. S2, S4) and noise.

    ``pattern`` makes material rules by element placement (apical / middle / basal row, the
    data README's node rule), placed before the ``[[materials]]`` rules: 'uniform' gives every
    element ``youngs_modulus_pa``; 'apical' (apical surface stiffer than the cell body, Fig. S4A)
    gives the apical elements ``ratio`` × it; 'midline' (Fig. S2B, S4B) the middle elements;
    'apical_basal' (Fig. S2A, S4C) the apical and the basal elements. The explicit ECM and actin
    materials still come last.

    ``noise_percent`` p multiplies the Young's modulus of every element outside the ECM layers by
    1 + p/100 · u, with u uniform on [-1, 1] drawn per element by NumPy's default generator
    seeded with ``noise_seed`` (so the relative spread has standard deviation p/100/√3; the same
    seed gives the same moduli).
    """

    pattern: Literal["uniform", "apical", "midline", "apical_basal"] | None = Field(
        default=None, description="Heterogeneity pattern; omitted: the [[materials]] rules alone."
    )
    youngs_modulus_pa: float | None = Field(
        default=None, gt=0, description="Young's modulus of the rest of the tissue (Pa); needed with pattern.",
        json_schema_extra={"rule": "given with pattern"},
    )
    ratio: float = Field(default=1.0, gt=0, description="Modulus of the stiffer part over the rest (dimensionless).")
    poisson_ratio: float = Field(default=0.29, gt=-1, lt=0.5, description="Poisson ratio of the pattern's rules.")
    noise_percent: float = Field(
        default=0.0, ge=0, lt=100, description="Noise amplitude on Young's moduli (% of the value, uniform ±)."
    )
    noise_seed: int = Field(default=0, ge=0, description="Seed of the noise (same seed, same moduli).")

    @model_validator(mode="after")
    def _check_pattern(self) -> StiffnessSettings:
        if self.pattern is not None and self.youngs_modulus_pa is None:
            raise scenario_error("youngs_modulus_pa", f"needed with pattern = '{self.pattern}'")
        if self.pattern is None and self.youngs_modulus_pa is not None:
            raise scenario_error("pattern", "give a pattern with youngs_modulus_pa")
        return self

    def material_rules(self) -> tuple[MaterialRule, ...]:
        """The pattern's material rules (empty without a pattern)."""
        if self.pattern is None:
            return ()
        assert self.youngs_modulus_pa is not None
        stiff = {"uniform": (), "apical": ("apical",), "midline": ("middle",), "apical_basal": ("apical", "basal")}
        rules = [MaterialRule(youngs_modulus_pa=self.youngs_modulus_pa, poisson_ratio=self.poisson_ratio)]
        if stiff[self.pattern]:
            rules.append(
                MaterialRule(
                    placements=stiff[self.pattern],
                    youngs_modulus_pa=self.ratio * self.youngs_modulus_pa,
                    poisson_ratio=self.poisson_ratio,
                )
            )
        return tuple(rules)


class ForceRelaxation(_Model):
    """``[[force_relaxation]]``: at this time all accumulated elastic strain is absorbed into the
    reference (Fg ← Fe·Fg), leaving the tissue stress-free in its current shape (Fig. S6B)."""

    time_keys: ClassVar[tuple[str, ...]] = ("time",)

    time_s: float = Field(
        description="Time of the relaxation (s); or time_h (h). Applied at the first step starting at or after it."
    )


# ---------------------------------------------------------------------------------------------
# The scenario


class Scenario(_Model):
    """A whole scenario: the sections of one TOML file, defaults filled in."""

    scenario: ScenarioInfo = Field(description="Name, description, data directory.")
    mesh: MeshSpec = Field(description="The tissue mesh: generated from an outline, or read from a file.")
    materials: Annotated[tuple[MaterialRule, ...], BeforeValidator(_as_tuple)] = Field(
        default=_DEFAULT_MATERIALS,
        description=(
            "Material rules, applied in order; later ones override earlier ones. With a "
            "[stiffness] pattern they follow its rules and default to none."
        ),
        json_schema_extra={"rule": "every layer × compartment × placement gets a material"},
    )
    drag: Drag = Field(default=Drag(), description="External viscous drag.")
    growth: Annotated[tuple[GrowthSource, ...], BeforeValidator(_as_tuple)] = Field(
        default=(), description="Growth sources (type = 'uniform', 'grid', 'ring' or 'clone')."
    )
    time: TimeSettings = Field(default=TimeSettings(), description="Time span and step.")
    boundary: Boundary = Field(default=Boundary(), description="Boundary conditions.")
    solver: SolverSettings = Field(default=SolverSettings(), description="Solver settings.")
    output: OutputSettings = Field(default=OutputSettings(), description="Outputs.")
    analysis: AnalysisSettings = Field(default=AnalysisSettings(), description="Fold detection.")
    ecm: ECMSettings = Field(default=ECMSettings(enabled=False), description="Explicit basement membrane (omitted: none).")
    actin: ActinSettings = Field(default=ActinSettings(enabled=False), description="Explicit apical actin layer (omitted: none).")
    stiffness: StiffnessSettings = Field(
        default=StiffnessSettings(), description="Stiffness heterogeneity pattern and noise."
    )
    force_relaxation: Annotated[tuple[ForceRelaxation, ...], BeforeValidator(_as_tuple)] = Field(
        default=(), description="Force-relaxation events."
    )
    contact: ContactSection = Field(
        default=ContactSection(), description="Self-contact: packing, adhesion, node collapse."
    )
    # --- tissuefolding_compat (issue 14): the one field of morphofold/config/tissuefolding_compat.py
    tissuefolding_compat: TissueFoldingCompat = Field(
        default=TissueFoldingCompat(),
        description="TissueFolding's own rules beyond the specification (all off; set by the modelinput importer).",
    )
    # --- end tissuefolding_compat

    @model_validator(mode="before")
    @classmethod
    def _default_symmetry(cls, data: Any) -> Any:
        # symmetry_y_fixed follows the mesh unless given; decided on the raw input (frozen models).
        if not isinstance(data, dict):
            return data
        boundary = data.get("boundary", {})
        mesh = data.get("mesh")
        if not isinstance(boundary, dict) or "symmetry_y_fixed" in boundary:
            return data
        if isinstance(mesh, _MeshBase):
            half: Any = mesh.is_half
        elif isinstance(mesh, dict):
            half = mesh.get("half_domain" if "outline" in mesh else "symmetric_y", True)
        else:
            return data
        if isinstance(half, bool):
            data = {**data, "boundary": {**boundary, "symmetry_y_fixed": half}}
        return data

    @property
    def layer_names(self) -> tuple[str, ...]:
        """Layer names of the built mesh: the mesh's, plus the explicit ECM / actin layers."""
        names = list(self.mesh.layer_names)
        if self.ecm.enabled and BASAL_ECM_LAYER not in names:
            names.insert(0, BASAL_ECM_LAYER)
        if self.ecm.enabled and self.ecm.lateral and LATERAL_ECM_LAYER not in names:
            names.insert(names.index(BASAL_ECM_LAYER) + 1, LATERAL_ECM_LAYER)
        if self.actin.enabled and APICAL_ACTIN_LAYER not in names:
            names.append(APICAL_ACTIN_LAYER)
        return tuple(names)

    def material_rules(self) -> tuple[MaterialRule, ...]:
        """All material rules in the order they apply: the [stiffness] pattern, the
        [[materials]] (their defaults only without a pattern), then the explicit ECM and actin."""
        rules = [*self.stiffness.material_rules(), *self.materials]
        if self.ecm.enabled:
            ecm_layers = (BASAL_ECM_LAYER, LATERAL_ECM_LAYER) if self.ecm.lateral else (BASAL_ECM_LAYER,)
            rules.append(
                MaterialRule(layers=ecm_layers, youngs_modulus_pa=self.ecm.youngs_modulus_pa, poisson_ratio=self.ecm.poisson_ratio)
            )
        if self.actin.enabled and self.actin.youngs_modulus_pa is not None:
            rules.append(
                MaterialRule(
                    layers=(APICAL_ACTIN_LAYER,),
                    youngs_modulus_pa=self.actin.youngs_modulus_pa,
                    poisson_ratio=self.actin.poisson_ratio,
                )
            )
        return tuple(rules)

    @model_validator(mode="before")
    @classmethod
    def _pattern_replaces_default_materials(cls, data: Any) -> Any:
        # With a [stiffness] pattern the default material rules would override it: they default
        # to none instead (decided on the raw input, so a dumped scenario reloads the same).
        if not isinstance(data, dict) or "materials" in data:
            return data
        stiffness = data.get("stiffness")
        pattern = stiffness.get("pattern") if isinstance(stiffness, dict) else getattr(stiffness, "pattern", None)
        return {**data, "materials": ()} if pattern is not None else data

    @model_validator(mode="after")
    def _check_references(self) -> Scenario:
        if not self.materials and self.stiffness.pattern is None:
            raise scenario_error("materials", "give at least one material rule (or a [stiffness] pattern)")
        layers = self.layer_names
        compartments = self.mesh.compartment_names

        def check(names: tuple[str, ...], known: tuple[str, ...], key: str, what: str) -> None:
            for j, n in enumerate(names):
                if n not in known:
                    raise scenario_error(
                        f"{key}[{j}]",
                        f"unknown {what} '{n}' (defined: {', '.join(known)})",
                    )

        for i, rule in enumerate(self.materials):
            check(rule.layers, layers, f"materials[{i}].layers", "layer")
            check(rule.compartments, compartments, f"materials[{i}].compartments", "compartment")
        for i, g in enumerate(self.growth):
            check(g.layers, layers, f"growth[{i}].layers", "layer")
            check(g.compartments, compartments, f"growth[{i}].compartments", "compartment")
        pinned = [(i, g.pin_times_s) for i, g in enumerate(self.growth) if getattr(g, "positions", None) == "pinned"]
        for i, times in pinned[1:]:
            if times != pinned[0][1]:
                raise scenario_error(
                    f"growth[{i}].pin_times_s",
                    f"every pinned grid map shares one set of pins: differs from growth[{pinned[0][0]}].pin_times_s",
                )
        for i, o in enumerate(self.drag.compartments):
            if o.name not in compartments:
                raise scenario_error(
                    f"drag.compartments[{i}].name",
                    f"unknown compartment '{o.name}' (defined: {', '.join(compartments)})",
                )

        placements = {
            BASAL_ECM_LAYER: ("basal",), LATERAL_ECM_LAYER: PLACEMENTS, APICAL_ACTIN_LAYER: ("apical",),
            **self.mesh.layer_placements(),
        }
        rules = self.material_rules()
        for layer in layers:
            for compartment in compartments:
                for placement in placements[layer]:
                    if not any(
                        r.matches(layer=layer, compartment=compartment, placement=placement)
                        for r in rules
                    ):
                        raise scenario_error(
                            "materials",
                            f"no rule gives a material to the {placement} elements of layer "
                            f"'{layer}' in compartment '{compartment}' (start with a rule "
                            "without selectors)",
                        )

        if not self.mesh.is_half:
            flag = "mesh.half_domain" if isinstance(self.mesh, OutlineMesh) else "mesh.symmetric_y"
            if self.boundary.symmetry_y_fixed:
                raise scenario_error(
                    "boundary.symmetry_y_fixed", f"needs a half mesh ({flag} = true); this mesh is whole"
                )
            for i, f in enumerate(self.boundary.fixed_nodes):
                if f.region == "symmetry_line":
                    raise scenario_error(
                        f"boundary.fixed_nodes[{i}].region",
                        f"'symmetry_line' needs a half mesh ({flag} = true)",
                    )
        return self

    def data_path(self, value: str) -> Path:
        """Absolute path of a data-relative value of this scenario (e.g. ``self.mesh.file``)."""
        return resolve_data_path(value, self.scenario.data_dir)
