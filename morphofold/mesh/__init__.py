"""Meshes of morphofold: outlines, triangulation, extrusion into prism layers, TissueFolding files.

Typical use::

    from morphofold.mesh import build_outline_mesh
    mesh = build_outline_mesh(
        "tissuefolding/outlines/48hrDiscSymmetricOutline",
        length_x_um=84.0, width_y_um=46.0, target_side_um=1.3, half_domain=True,
        compartments=[("notum", 0.3), ("hinge", 0.5), ("pouch", 1.0)],
        generator="gmsh",  # or "triangle" (Triangle + extrude)
    )

gmsh is imported only when the "gmsh" generator is asked for (:mod:`morphofold.mesh.gmsh_mesh`).
"""

from morphofold.mesh.compartments import (
    DEFAULT_COMPARTMENTS,
    CompartmentRule,
    assign_compartments,
    compartment_rule,
)
from morphofold.mesh.errors import MeshInputError, MeshInputWarning
from morphofold.mesh.extrude import (
    MESH_GENERATORS,
    WING_DISC_LAYERS,
    Layer,
    build_outline_mesh,
    extrude,
    normalize_layers,
    prepare_outline,
)
from morphofold.mesh.outline import (
    CLOSURE_GAP_FACTOR,
    OVERSHOOT_FRACTION,
    Outline,
    circle_outline,
    ellipse_outline,
    find_self_intersections,
    half_outline,
    read_outline,
    rectangle_outline,
    resample_outline,
    scale_outline,
)
from morphofold.mesh.prism_mesh import (
    ElementPlacement,
    InvertedElementError,
    NodeSurface,
    PrismMesh,
    element_placement_from_nodes,
    reference_jacobian_determinants,
)
from morphofold.mesh.quality import TriangleQuality, footprint_quality
from morphofold.mesh.tissuefolding import TF_LAYER_NAMES, read_tissuefolding_mesh
from morphofold.mesh.triangulate import PlanarMesh, triangulate_outline

__all__ = [
    # data model
    "PrismMesh",
    "NodeSurface",
    "ElementPlacement",
    "InvertedElementError",
    "element_placement_from_nodes",
    "reference_jacobian_determinants",
    # errors
    "MeshInputError",
    "MeshInputWarning",
    # outlines
    "Outline",
    "read_outline",
    "ellipse_outline",
    "circle_outline",
    "rectangle_outline",
    "scale_outline",
    "half_outline",
    "resample_outline",
    "find_self_intersections",
    "CLOSURE_GAP_FACTOR",
    "OVERSHOOT_FRACTION",
    # triangulation and extrusion
    "PlanarMesh",
    "triangulate_outline",
    "Layer",
    "WING_DISC_LAYERS",
    "normalize_layers",
    "extrude",
    "build_outline_mesh",
    "prepare_outline",
    "MESH_GENERATORS",
    # quality
    "TriangleQuality",
    "footprint_quality",
    # compartments
    "CompartmentRule",
    "DEFAULT_COMPARTMENTS",
    "compartment_rule",
    "assign_compartments",
    # TissueFolding files
    "read_tissuefolding_mesh",
    "TF_LAYER_NAMES",
]
