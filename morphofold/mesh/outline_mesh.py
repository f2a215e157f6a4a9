"""The one-call builder of a prism mesh from an outline: shape -> scaled -> (half) -> gmsh.

gmsh meshes every contour (its meshes are checked by tests/unit/test_mesh_gmsh.py). TissueFolding
``.mesh`` files are read by :mod:`morphofold.mesh.tissuefolding` instead.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

from morphofold.datadir import resolve_data_path
from morphofold.mesh.compartments import CompartmentRule
from morphofold.mesh.errors import MeshInputError
from morphofold.mesh.layers import WING_DISC_LAYERS, Layer
from morphofold.mesh.outline import (
    Outline,
    circle_outline,
    ellipse_outline,
    half_outline,
    read_outline,
    rectangle_outline,
    scale_outline,
)
from morphofold.mesh.prism_mesh import PrismMesh

__all__ = ["prepare_outline", "build_outline_mesh"]

_GENERATED = {"ellipse": ellipse_outline, "circle": circle_outline, "rectangle": rectangle_outline}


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
    data_dir: str | os.PathLike | None = None,
) -> PrismMesh:
    """Outline -> scaled -> (half) -> gmsh prism layers: the checked prism mesh.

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
        ``(name, thickness_um, rows)`` basal to apical (:mod:`morphofold.mesh.layers`).
    half_domain:
        Keep the half y >= 0 (after scaling); its y = 0 edge is the symmetry line.
    compartments:
        Rule of ``(name, x_rel_upper_bound)`` pairs; default one compartment "tissue".
    data_dir:
        Explicit data directory for a relative outline path.
    """
    shape = prepare_outline(
        outline, length_x_um=length_x_um, width_y_um=width_y_um, half_domain=half_domain, data_dir=data_dir
    )
    # libgmsh loads here, not on ``import morphofold.mesh`` (reading a TissueFolding file or a
    # checkpoint needs no mesh generator)
    from morphofold.mesh.gmsh_mesh import build_gmsh_prism_mesh

    return build_gmsh_prism_mesh(shape, target_side_um=target_side_um, layers=layers, compartments=compartments)
