"""``[scenario]`` and ``[mesh]``: what the scenario is, and the tissue mesh (generated from an
outline, or read from a TissueFolding ``.mesh`` file)."""

from __future__ import annotations

from typing import Annotated, Any, ClassVar, Literal, Union

from pydantic import BeforeValidator, Discriminator, Field, Tag, model_validator

from morphofold.config.schema.base import (
    PLACEMENTS,
    DataPath,
    DataPathMarker,
    Name,
    _as_tuple,
    _Model,
    format_value,
    scenario_error,
)

BUILTIN_OUTLINES = ("ellipse", "circle", "rectangle")
# A TissueFolding .mesh carries no layer names: all its elements form this one layer.
FILE_MESH_LAYER = "columnar"

OutlineValue = Annotated[str, Field(min_length=1), DataPathMarker(builtins=BUILTIN_OUTLINES)]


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
        default=4.0,
        gt=0,
        description=(
            "Target side length of the planar triangles (µm). gmsh meshes the outline "
            "(Frontal-Delaunay triangles, extruded layer by layer into prisms)."
        ),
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
    def _removed_generator(cls, data: Any) -> Any:
        # mesh.generator ("triangle" | "gmsh") was removed with Triangle: gmsh meshes
        # every outline. An old scenario naming it gets this line instead of "unknown key".
        if isinstance(data, dict) and "generator" in data:
            value = data["generator"]
            if value == "triangle":
                raise scenario_error(
                    "generator",
                    "'triangle' is no longer available (Triangle was removed; gmsh meshes every outline): delete the key",
                )
            raise scenario_error(
                "generator", f"the key was removed (gmsh meshes every outline): delete it (got {format_value(value)})"
            )
        return data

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
