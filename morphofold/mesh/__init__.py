"""Meshes of morphofold: outlines, gmsh prism layers, TissueFolding files.

Typical use::

    from morphofold.mesh import build_outline_mesh
    mesh = build_outline_mesh(
        "tissuefolding/outlines/48hrDiscSymmetricOutline",
        length_x_um=84.0, width_y_um=46.0, target_side_um=1.3, half_domain=True,
        compartments=[("notum", 0.3), ("hinge", 0.5), ("pouch", 1.0)],
    )

gmsh (:mod:`morphofold.mesh.gmsh_mesh`) is the only generator for outlines; libgmsh is loaded
on the first :func:`build_outline_mesh`, not on import.
"""

from morphofold.mesh.compartments import (
    DEFAULT_COMPARTMENTS,
    CompartmentRule,
    assign_compartments,
    compartment_rule,
)
from morphofold.mesh.errors import MeshInputError, MeshInputWarning
from morphofold.mesh.layers import WING_DISC_LAYERS, Layer, normalize_layers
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
from morphofold.mesh.outline_mesh import build_outline_mesh, prepare_outline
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
    # layers and the outline builder (gmsh)
    "Layer",
    "WING_DISC_LAYERS",
    "normalize_layers",
    "build_outline_mesh",
    "prepare_outline",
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
