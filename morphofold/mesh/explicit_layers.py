"""Explicit basement membrane (ECM) and apical actomyosin layers by element placement.

TissueFolding's ThereIsExplicitECM / ThereIsExplicitActin turn rows of an existing mesh into
these layers instead of adding elements; morphofold does the same, on generated meshes and on
``.mesh`` files alike (specification section 2.8, "Set up tissue compartments (ECM, apical
actomyosin layer)"). The layer names are a contract between branches:

- ``"basal_ecm"``: the basal-most element row, i.e. the elements of a layer already named
  ``basal_ecm`` (a thin layer listed in a generated mesh's layers) and the elements whose
  placement is *basal* (a basal node and no apical node, the data README's node rule);
- ``"lateral_ecm"``: the elements with at least one node on the circumference, outside the
  basal row, over the whole height (the membrane wraps the tissue's edge; it takes precedence
  over the apical actin row there). On a half mesh the symmetry cut is not circumference
  (``PrismMesh.node_on_circumference`` already excludes it, keeping only the cut's two ends);
- ``"apical_actin"``: the elements of a layer already named ``apical_actin`` and those whose
  placement is *apical*, outside the two ECM layers;
- every other element keeps its layer (``"columnar"`` for a ``.mesh`` file).

Precedence is basal_ecm > lateral_ecm > apical_actin > the element's own layer. Geometry is
never changed: the ECM is as thick as the mesh's basal row (0.5 µm in the wing-disc layer
list, 2.5 µm in the shipped ``Exp48hr-noPeri`` meshes, whose five rows are equal).

``placement_above_ecm`` (TissueFolding's rule, ``[tissuefolding_compat] placement_above_ecm``)
re-places the cell elements within the cell layer that sits on the basal ECM, for the material
rules that select by placement: the middle nodes of the ECM's apical faces count as basal nodes
of the cell layer, so the cell row on the ECM is basal (middle if it also reaches the apical
surface: one cell row spans the cell layer) and the apical row stays apical. The layers
themselves are chosen from the mesh's own placement first.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from morphofold.mesh.prism_mesh import (
    ElementPlacement,
    NodeSurface,
    PrismMesh,
    element_placement_from_nodes,
)

__all__ = [
    "APICAL_ACTIN",
    "BASAL_ECM",
    "ECM_LAYERS",
    "LATERAL_ECM",
    "assign_explicit_layers",
    "placement_in_cell_layer",
]

BASAL_ECM = "basal_ecm"
LATERAL_ECM = "lateral_ecm"
APICAL_ACTIN = "apical_actin"
ECM_LAYERS = (BASAL_ECM, LATERAL_ECM)


def _layer_elements(mesh: PrismMesh, name: str) -> np.ndarray:
    if name not in mesh.layer_names:
        return np.zeros(mesh.num_elements, dtype=bool)
    return mesh.element_layer == mesh.layer_names.index(name)


def placement_in_cell_layer(mesh: PrismMesh, ecm: np.ndarray) -> np.ndarray:
    """(E,) element placements with the middle nodes of the ``ecm`` elements' apical faces taken
    as basal (the cell layer's basal surface); the ``ecm`` elements keep their own placement."""
    surface = mesh.node_surface.copy()
    top = np.unique(mesh.elements[ecm, 3:])
    surface[top[surface[top] == NodeSurface.MID]] = NodeSurface.BASAL
    placement = element_placement_from_nodes(mesh.elements, surface)
    return np.where(ecm, mesh.element_placement, placement).astype(mesh.element_placement.dtype)


def assign_explicit_layers(
    mesh: PrismMesh, *, basal_ecm: bool, lateral_ecm: bool = False, apical_actin: bool = False,
    placement_above_ecm: bool = False,
) -> PrismMesh:
    """A copy of ``mesh`` with the explicit layers relabelled (rules in the module docstring).

    The new names are added to ``layer_names`` (basal_ecm first, lateral_ecm after it,
    apical_actin last) unless present; a layer left without elements keeps its name. With
    ``placement_above_ecm`` (and the basal ECM) the copy's ``element_placement`` is
    :func:`placement_in_cell_layer`'s.

    Raises
    ------
    ValueError
        A layer that is switched on would get no element (e.g. explicit ECM on a mesh of a
        single element row, which has no basal-placement element).
    """
    if lateral_ecm and not basal_ecm:
        raise ValueError("lateral ECM needs the basal ECM (basal_ecm=True)")
    is_basal = np.zeros(mesh.num_elements, dtype=bool)
    is_lateral = np.zeros_like(is_basal)
    is_actin = np.zeros_like(is_basal)
    if basal_ecm:
        is_basal = _layer_elements(mesh, BASAL_ECM) | (mesh.element_placement == ElementPlacement.BASAL)
        if not is_basal.any():
            raise ValueError(
                f"{mesh.source}: explicit ECM needs a basal element row (a mesh of at least two "
                "element rows, or a layer named 'basal_ecm'); this mesh has none"
            )
    if lateral_ecm:
        touches = np.any(mesh.node_on_circumference[mesh.elements], axis=1)  # (E,)
        is_lateral = touches & ~is_basal
    if apical_actin:
        is_actin = _layer_elements(mesh, APICAL_ACTIN) | (mesh.element_placement == ElementPlacement.APICAL)
        is_actin &= ~(is_basal | is_lateral)
        if not is_actin.any():
            raise ValueError(
                f"{mesh.source}: explicit apical actin needs an apical element row (a mesh of at "
                "least two element rows, or a layer named 'apical_actin'); this mesh has none"
            )

    names = list(mesh.layer_names)
    if basal_ecm and BASAL_ECM not in names:
        names.insert(0, BASAL_ECM)
    if lateral_ecm and LATERAL_ECM not in names:
        names.insert(names.index(BASAL_ECM) + 1, LATERAL_ECM)
    if apical_actin and APICAL_ACTIN not in names:
        names.append(APICAL_ACTIN)
    remap = np.array([names.index(n) for n in mesh.layer_names], dtype=np.int64)
    layer = remap[mesh.element_layer]
    for flag, name in ((is_actin, APICAL_ACTIN), (is_lateral, LATERAL_ECM), (is_basal, BASAL_ECM)):
        if flag.any():
            layer[flag] = names.index(name)
    placement = placement_in_cell_layer(mesh, is_basal) if placement_above_ecm and basal_ecm else mesh.element_placement
    return dataclasses.replace(mesh, element_layer=layer, layer_names=tuple(names), element_placement=placement)
