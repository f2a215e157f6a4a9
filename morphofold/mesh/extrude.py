"""Extrusion of a planar triangle mesh into layers of 6-node prisms, and the one-call builder.

Layers are listed basal to apical; z = 0 is the basal surface and z grows apically. A layer of
``rows`` rows is split into rows of equal height. Nodes are numbered level by level (all nodes
of the basal surface first, then the next level up, ...), so node ``p + level * P`` sits above
planar node ``p``; element ``t + row * T`` is planar triangle ``t`` in row ``row`` with nodes
0-2 its (counter-clockwise) triangle at the bottom of the row and 3-5 the same triangle one level
up, as ``morphofold.physics.prism`` expects.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from morphofold.datadir import resolve_data_path
from morphofold.mesh.compartments import CompartmentRule, assign_compartments, compartment_rule
from morphofold.mesh.errors import MeshInputError
from morphofold.mesh.outline import (
    Outline,
    circle_outline,
    ellipse_outline,
    half_outline,
    read_outline,
    rectangle_outline,
    scale_outline,
)
from morphofold.mesh.prism_mesh import NodeSurface, PrismMesh, element_placement_from_nodes
from morphofold.mesh.triangulate import PlanarMesh, triangulate_outline

__all__ = [
    "Layer",
    "WING_DISC_LAYERS",
    "MESH_GENERATORS",
    "normalize_layers",
    "extrude",
    "prepare_outline",
    "build_outline_mesh",
]


@dataclass(frozen=True)
class Layer:
    """One tissue layer of the extrusion.

    Attributes
    ----------
    name:
        Layer name (e.g. "basal_ecm", "columnar", "apical_actin").
    thickness_um:
        Thickness along z, µm.
    rows:
        Number of element rows through the layer.
    """

    name: str
    thickness_um: float
    rows: int = 1


#: The wing-disc example's layers: basal ECM, columnar epithelium in two rows, apical actin.
WING_DISC_LAYERS = (
    Layer("basal_ecm", 0.5, 1),
    Layer("columnar", 12.5, 2),
    Layer("apical_actin", 0.5, 1),
)


def normalize_layers(layers: Sequence[Layer | tuple]) -> tuple[Layer, ...]:
    """Validate layers given as :class:`Layer` or ``(name, thickness_um, rows)`` tuples."""
    if isinstance(layers, (str, bytes)) or not isinstance(layers, Sequence) or len(layers) == 0:
        raise MeshInputError(
            f"layers: expected a non-empty list of (name, thickness_um, rows), got {layers!r}"
        )
    out: list[Layer] = []
    for i, entry in enumerate(layers):
        if isinstance(entry, Layer):
            layer = entry
        elif isinstance(entry, Sequence) and not isinstance(entry, (str, bytes)) and 2 <= len(entry) <= 3:
            layer = Layer(*entry)
        else:
            raise MeshInputError(f"layers[{i}]: expected (name, thickness_um, rows), got {entry!r}")
        if not isinstance(layer.name, str) or not layer.name.strip():
            raise MeshInputError(
                f"layers[{i}]: name must be a non-empty string, got {layer.name!r}"
            )
        t = layer.thickness_um
        if isinstance(t, bool) or not isinstance(t, (int, float, np.floating, np.integer)) or not (
            np.isfinite(t) and t > 0
        ):
            raise MeshInputError(
                f"layers[{i}] ({layer.name!r}): thickness_um must be a positive number, got {t!r}"
            )
        r = layer.rows
        if isinstance(r, bool) or not isinstance(r, (int, np.integer)) or r < 1:
            raise MeshInputError(
                f"layers[{i}] ({layer.name!r}): rows must be an integer >= 1, got {r!r}"
            )
        out.append(Layer(layer.name, float(t), int(r)))
    names = [layer.name for layer in out]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise MeshInputError(f"layers: names must be unique, repeated: {', '.join(dup)}")
    return tuple(out)


def extrude(
    planar: PlanarMesh,
    layers: Sequence[Layer | tuple] = WING_DISC_LAYERS,
    *,
    compartments: CompartmentRule | Sequence[tuple[str, float]] | None = None,
    source: str | None = None,
) -> PrismMesh:
    """Extrude a planar mesh into prism layers (basal to apical) and return the checked mesh.

    Tags: ``node_surface`` basal at z = 0, apical on the top level, mid in between; the planar
    circumference and symmetry-line flags on every level; ``element_layer`` by row;
    ``element_placement`` by TissueFolding's node rule; ``node_columns`` (P, levels) for all
    planar nodes; ``element_compartment`` from ``compartments`` (see
    :mod:`morphofold.mesh.compartments`) on the element centres in the mesh's x range.
    """
    layer_list = normalize_layers(layers)
    rule = compartment_rule(compartments)
    xy = planar.points_um  # (P, 2)
    tris = planar.triangles  # (T, 3)
    n_p, n_t = xy.shape[0], tris.shape[0]
    rows = np.array([layer.rows for layer in layer_list])  # (L,)
    n_rows = int(rows.sum())
    n_levels = n_rows + 1

    # z of every level: each layer's rows have equal height; boundaries are cumulative sums.
    z_parts = [np.zeros(1)]
    z_base = 0.0
    for layer in layer_list:
        z_parts.append(z_base + layer.thickness_um * np.arange(1, layer.rows + 1) / layer.rows)
        z_base += layer.thickness_um
    z = np.concatenate(z_parts)  # (levels,)

    positions = np.empty((n_levels * n_p, 3), dtype=np.float64)
    positions[:, :2] = np.tile(xy, (n_levels, 1))
    positions[:, 2] = np.repeat(z, n_p)

    offsets = (np.arange(n_rows, dtype=np.int64) * n_p)[:, None, None]  # (R, 1, 1)
    bottom = tris[None, :, :] + offsets  # (R, T, 3)
    elements = np.concatenate([bottom, bottom + n_p], axis=2).reshape(n_rows * n_t, 6)

    level_surface = np.full(n_levels, NodeSurface.MID, dtype=np.int8)
    level_surface[0] = NodeSurface.BASAL
    level_surface[-1] = NodeSurface.APICAL
    node_surface = np.repeat(level_surface, n_p)

    element_layer = np.repeat(np.repeat(np.arange(len(layer_list), dtype=np.int64), rows), n_t)
    levels = np.arange(n_levels, dtype=np.int64)
    node_columns = np.arange(n_p, dtype=np.int64)[:, None] + (levels * n_p)[None, :]  # (P, levels)

    centres = xy[tris].mean(axis=1)  # (T, 2): the same for every row
    comp_tri = assign_compartments(centres, rule, (float(xy[:, 0].min()), float(xy[:, 0].max())))
    element_compartment = np.tile(comp_tri, n_rows)

    mesh = PrismMesh(
        positions_um=positions,
        elements=elements,
        node_surface=node_surface,
        node_on_circumference=np.tile(planar.node_on_circumference, n_levels),
        node_on_symmetry_line=np.tile(planar.node_on_symmetry_line, n_levels),
        element_layer=element_layer,
        layer_names=tuple(layer.name for layer in layer_list),
        element_compartment=element_compartment,
        compartment_names=rule.names,
        element_placement=element_placement_from_nodes(elements, node_surface),
        node_columns=node_columns,
        source=source or planar.source,
    )
    return mesh.check()


_GENERATED = {"ellipse": ellipse_outline, "circle": circle_outline, "rectangle": rectangle_outline}

#: Mesh generators of :func:`build_outline_mesh`: Shewchuk's Triangle plus the extrusion above,
#: or gmsh (:mod:`morphofold.mesh.gmsh_mesh`), which triangulates and extrudes itself.
MESH_GENERATORS = ("triangle", "gmsh")


def prepare_outline(
    outline: Outline | str | os.PathLike,
    *,
    length_x_um: float,
    width_y_um: float,
    half_domain: bool = False,
    data_dir: str | os.PathLike | None = None,
) -> Outline:
    """Outline (object, generated shape name or data-relative file) -> scaled -> (half), in µm."""
    if isinstance(outline, Outline):
        shape = outline
    elif isinstance(outline, str) and outline in _GENERATED:
        shape = _GENERATED[outline]()
    elif isinstance(outline, (str, os.PathLike)):
        shape = read_outline(resolve_data_path(Path(outline), data_dir))
    else:
        raise MeshInputError(
            f"outline: expected an Outline, a shape name or a file path, got {outline!r}"
        )
    scaled = scale_outline(shape, length_x_um=length_x_um, width_y_um=width_y_um)
    return half_outline(scaled) if half_domain else scaled


def build_outline_mesh(
    outline: Outline | str | os.PathLike,
    *,
    length_x_um: float,
    width_y_um: float,
    target_side_um: float,
    layers: Sequence[Layer | tuple] = WING_DISC_LAYERS,
    half_domain: bool = False,
    compartments: CompartmentRule | Sequence[tuple[str, float]] | None = None,
    min_angle_deg: float = 30.0,
    data_dir: str | os.PathLike | None = None,
    generator: str = "triangle",
) -> PrismMesh:
    """Outline -> scaled -> (half) -> triangulated -> extruded, checked prism mesh.

    Parameters
    ----------
    outline:
        An :class:`Outline`, the name of a generated shape ("ellipse", "circle", "rectangle"),
        or the path of a TissueFolding outline file (relative paths are resolved in the data
        directory, e.g. "tissuefolding/outlines/48hrDiscSymmetricOutline").
    length_x_um, width_y_um:
        DV length (x extent) and AP width (y extent) of the full outline, µm. The outline is
        scaled to exactly this bounding box, centred at the origin.
    target_side_um:
        Target triangle side, µm.
    layers:
        ``(name, thickness_um, rows)`` basal to apical.
    half_domain:
        Keep the half y >= 0 (after scaling); its y = 0 edge is the symmetry line.
    compartments:
        Rule of ``(name, x_rel_upper_bound)`` pairs; default one compartment "tissue".
    min_angle_deg:
        Minimum triangle angle for Triangle (the "triangle" generator only).
    data_dir:
        Explicit data directory for a relative outline path.
    generator:
        "triangle" (Triangle + :func:`extrude`) or "gmsh" (:mod:`morphofold.mesh.gmsh_mesh`);
        both give the same layout and tags.
    """
    if generator not in MESH_GENERATORS:
        raise MeshInputError(
            f"mesh.generator: expected one of {', '.join(MESH_GENERATORS)}, got {generator!r}"
        )
    shape = prepare_outline(
        outline, length_x_um=length_x_um, width_y_um=width_y_um, half_domain=half_domain, data_dir=data_dir
    )
    if generator == "gmsh":
        from morphofold.mesh.gmsh_mesh import build_gmsh_prism_mesh  # loads libgmsh only when asked

        return build_gmsh_prism_mesh(shape, target_side_um=target_side_um, layers=layers, compartments=compartments)
    planar = triangulate_outline(shape, target_side_um=target_side_um, min_angle_deg=min_angle_deg)
    return extrude(planar, layers, compartments=compartments, source=planar.source)
