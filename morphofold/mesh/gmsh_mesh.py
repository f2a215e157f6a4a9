"""Prism meshes built by gmsh: a planar triangulation of the outline, extruded layer by layer.

The outline (µm, counter-clockwise) is resampled to the target side
(:func:`morphofold.mesh.outline.resample_outline`); its points become gmsh points of
mesh size ``target_side_um`` and its edges gmsh lines with one mesh edge each, so the boundary
nodes are the resampled points. gmsh meshes the plane surface (2-D algorithm
:data:`DEFAULT_ALGORITHM`) and every layer, basal to apical, is a structured extrusion
(``geo.extrude(..., numElements=[rows], recombine=True)``) of the previous top surface, which
makes 6-node prisms (gmsh element type 6).

Physical groups carry the tags and the tags are read back from them, not from coordinates:

========================  ===  ==============================================================
group                     dim  becomes
========================  ===  ==============================================================
one per layer (its name)  3    ``element_layer``
``basal``                 2    ``node_surface`` BASAL (the base plane surface)
``apical``                2    ``node_surface`` APICAL (top surface of the last layer)
``symmetry_line``         2    ``node_on_symmetry_line`` (lateral faces over y = 0 edges)
``circumference``         2    ``node_on_circumference`` (lateral faces over the other edges)
========================  ===  ==============================================================

Node columns come from the prisms themselves (node k + 3 lies above node k in every gmsh
extruded prism), so they are topological. Nodes are then renumbered level by level (node
``p + level * P`` above basal node ``p``, P planar nodes) and elements ordered row by row
(element ``t + row * T`` is planar triangle ``t`` in row ``row``), the layout
``morphofold.physics.prism`` and the analysis expect. Compartments use the element-centre rule
of :mod:`morphofold.mesh.compartments`.

Orientation, measured on gmsh 4.8: an extruded prism's nodes are the basal triangle 0-2
(counter-clockwise seen from +z when the outline is) and the apical triangle 3-5, node k + 3
above node k: DOLFINx's and morphofold's order, with det J > 0 at all six Gauss points.
:func:`build_gmsh_prism_mesh` checks both on every mesh (``PrismMesh.check``).

gmsh runs single-threaded with its terminal output off and is always finalized; the same input
gives the same mesh, node for node.
"""

from __future__ import annotations

import signal
import sys
import threading
from collections.abc import Sequence

import numpy as np

from morphofold.mesh.compartments import CompartmentRule, assign_compartments, compartment_rule
from morphofold.mesh.errors import MeshInputError
from morphofold.mesh.layers import normalize_layers
from morphofold.mesh.outline import Outline, find_self_intersections, resample_outline
from morphofold.mesh.prism_mesh import NodeSurface, PrismMesh, element_placement_from_nodes

__all__ = [
    "ALGORITHMS",
    "DEFAULT_ALGORITHM",
    "GMSH_PRISM",
    "MAX_TRIANGLES",
    "MIN_EXTENT_UM",
    "build_gmsh_prism_mesh",
    "check_target_side",
]


def _load_gmsh():
    """``import gmsh``, made safe off the main thread and for Ctrl-C.

    gmsh 4.8's module sets SIGINT to SIG_DFL when imported (while libgmsh loads) and puts the
    old handler back only in ``finalize()``. Python allows ``signal.signal`` in the main thread
    only, so a sweep's dask worker, which meshes in a worker thread, failed with "signal only
    works in main thread" on the import and on every finalize; and until the first finalize a
    Ctrl-C killed the process instead of raising KeyboardInterrupt. Here the import sees a
    ``signal.signal`` that does nothing off the main thread, the handler is put back at once,
    and gmsh's ``oldsig`` is cleared so that ``finalize()`` leaves the handlers alone.
    """
    first_import = "gmsh" not in sys.modules
    real_signal = signal.signal

    def main_thread_only(signalnum, handler):
        if threading.current_thread() is threading.main_thread():
            return real_signal(signalnum, handler)
        return signal.getsignal(signalnum)  # what gmsh keeps as "old"; a worker thread gets no signals

    signal.signal = main_thread_only
    try:
        import gmsh as module
    finally:
        signal.signal = real_signal
    if first_import and module.oldsig is not None and threading.current_thread() is threading.main_thread():
        real_signal(signal.SIGINT, module.oldsig)
    module.oldsig = None
    return module


gmsh = _load_gmsh()
_GMSH_LOCK = threading.Lock()


#: gmsh element type of the 6-node prism.
GMSH_PRISM = 6
#: gmsh 2-D algorithms (Mesh.Algorithm) offered: 1 MeshAdapt, 5 Delaunay, 6 Frontal-Delaunay.
#: (8, Frontal-Delaunay for quads, crashed gmsh 4.8 with a segmentation fault here.)
ALGORITHMS = {1: "MeshAdapt", 5: "Delaunay", 6: "Frontal-Delaunay"}
#: Frontal-Delaunay: on the 48 h half disc at 2, 1 and 0.5 µm it gave the largest minimum angle
#: (33.7, 36.2, 33.0 degrees against 33.7, 32.7, 32.7 for Delaunay and 31.4, 22.4, 26.2 for
#: MeshAdapt) and the smallest mean radius ratio (about 1.01).
DEFAULT_ALGORITHM = 6

_BASAL, _APICAL, _SYMMETRY, _CIRCUMFERENCE = "basal", "apical", "symmetry_line", "circumference"

#: Below this outline extent (µm) nothing is a tissue; refusing it keeps subnormal coordinates
#: (an outline of 1e-300 µm) away from the mesh generator, which may crash the process on them.
MIN_EXTENT_UM = 1e-6
#: More triangles than this would exhaust a laptop's memory long before the solve.
MAX_TRIANGLES = 20_000_000


def check_target_side(outline: Outline, target_side_um: float) -> None:
    """MeshInputError unless ``target_side_um`` is positive, shorter than the outline and gives
    a mesh of at most :data:`MAX_TRIANGLES` triangles (estimated as the outline's area over that
    of the equilateral triangle of side ``target_side_um``)."""
    lo, hi = outline.bounding_box()
    extent = float(np.max(hi - lo))
    if not (np.isfinite(target_side_um) and target_side_um > 0):
        raise MeshInputError(f"{outline.source}: target_side_um must be a positive number, got {target_side_um!r}")
    if not extent >= MIN_EXTENT_UM:
        raise MeshInputError(f"{outline.source}: outline extent {extent:g} µm is below {MIN_EXTENT_UM:g} µm")
    if target_side_um > extent:
        raise MeshInputError(
            f"{outline.source}: target_side_um = {target_side_um:g} µm is longer than the outline ({extent:g} µm)"
        )
    estimate = abs(outline.area()) / (np.sqrt(3.0) / 4.0 * target_side_um * target_side_um)
    if not estimate <= MAX_TRIANGLES:
        raise MeshInputError(
            f"{outline.source}: target_side_um = {target_side_um:g} µm gives about {estimate:.3g} "
            f"triangles (more than {MAX_TRIANGLES:,}): raise target_side_um"
        )


def _checked_outline(outline: Outline) -> Outline:
    """The outline counter-clockwise; MeshInputError for one gmsh cannot mesh."""
    if find_self_intersections(outline.points, max_pairs=1).size:
        raise MeshInputError(f"{outline.source}: mesh.outline is self-intersecting; gmsh cannot mesh it")
    area = outline.area()
    if not (np.isfinite(area) and area != 0.0):
        raise MeshInputError(f"{outline.source}: mesh.outline encloses zero area; gmsh cannot mesh it")
    if area > 0:
        return outline
    # Clockwise: reverse. Edge j of the reversed polygon is edge n - 2 - j of the original.
    n = outline.num_points
    return Outline(
        points=outline.points[::-1].copy(),
        source=outline.source,
        corners=(n - 1 - outline.corners) % n,
        symmetry_edges=np.roll(outline.symmetry_edges[::-1], -1),
    )


def build_gmsh_prism_mesh(
    outline: Outline,
    *,
    target_side_um: float,
    layers: Sequence,
    compartments: CompartmentRule | Sequence[tuple[str, float]] | None = None,
    algorithm: int = DEFAULT_ALGORITHM,
    source: str | None = None,
) -> PrismMesh:
    """Mesh ``outline`` (µm, scaled, possibly cut to a half domain) with gmsh into prism layers.

    Parameters
    ----------
    outline:
        Closed simple outline in µm; its ``symmetry_edges`` become the symmetry line.
    target_side_um:
        Target triangle side, µm (boundary spacing and gmsh's mesh size).
    layers:
        ``(name, thickness_um, rows)`` or :class:`morphofold.mesh.layers.Layer`, basal to apical.
    compartments:
        ``(name, x_rel_upper_bound)`` rule; default one compartment "tissue".
    algorithm:
        gmsh 2-D algorithm number (``Mesh.Algorithm``), one of :data:`ALGORITHMS`.

    Raises
    ------
    MeshInputError
        A contour gmsh cannot mesh (self-intersecting, zero area, too coarse a target side), a
        layer of zero thickness or no rows, a bad compartment rule.
    """
    if algorithm not in ALGORITHMS:
        raise MeshInputError(
            f"mesh.gmsh_algorithm: expected one of {sorted(ALGORITHMS)} ({', '.join(ALGORITHMS.values())}), "
            f"got {algorithm!r}"
        )
    layer_list = normalize_layers(layers)
    rule = compartment_rule(compartments)
    check_target_side(outline, target_side_um)  # sizes first: a 1e-300 µm outline is "too small"
    shape = _checked_outline(outline)
    boundary = resample_outline(shape, target_side_um)
    description = source or f"{outline.source}, h = {target_side_um:g} µm, gmsh"

    with _GMSH_LOCK:  # one gmsh model per process: threads of one process mesh in turn
        gmsh.initialize(readConfigFiles=False)
        try:
            gmsh.option.setNumber("General.Terminal", 0)
            gmsh.option.setNumber("General.NumThreads", 1)  # one thread: the same mesh every run
            gmsh.option.setNumber("Mesh.Algorithm", int(algorithm))
            gmsh.model.add("morphofold")
            try:
                raw = _mesh_with_gmsh(boundary, layer_list, float(target_side_um))
            except Exception as exc:  # gmsh reports failures as plain Exceptions with its log text
                raise MeshInputError(f"{description}: gmsh could not mesh mesh.outline: {exc}") from None
        finally:
            gmsh.finalize()

    return _to_prism_mesh(raw, layer_list, rule, description)


def _mesh_with_gmsh(boundary: Outline, layer_list, h: float) -> dict:
    """Build and mesh the gmsh model; return the raw gmsh arrays (tags as int64)."""
    geo = gmsh.model.geo
    n = boundary.num_points
    points = [geo.addPoint(float(x), float(y), 0.0, h) for x, y in boundary.points]
    lines = [geo.addLine(points[i], points[(i + 1) % n]) for i in range(n)]
    base = geo.addPlaneSurface([geo.addCurveLoop(lines)])
    on_symmetry = boundary.symmetry_edges  # (n,) edge i is line i

    volumes: list[int] = []
    lateral_symmetry: list[int] = []
    lateral_circumference: list[int] = []
    top = base
    for layer in layer_list:
        out = geo.extrude([(2, top)], 0.0, 0.0, layer.thickness_um, numElements=[layer.rows], recombine=True)
        # geo.extrude returns [top surface, volume, one lateral surface per boundary line in
        # the order of the curve loop]
        if len(out) != 2 + n or out[1][0] != 3:
            raise RuntimeError(f"unexpected gmsh extrusion result ({len(out)} entities for {n} lines)")
        top, volume = out[0][1], out[1][1]
        volumes.append(volume)
        lateral = np.array([tag for _, tag in out[2:]])
        lateral_symmetry += lateral[on_symmetry].tolist()
        lateral_circumference += lateral[~on_symmetry].tolist()
    geo.synchronize()
    for line in lines:
        gmsh.model.mesh.setTransfiniteCurve(line, 2)  # one mesh edge per resampled edge

    model = gmsh.model
    layer_groups = []
    for volume, layer in zip(volumes, layer_list):
        group = model.addPhysicalGroup(3, [volume])
        model.setPhysicalName(3, group, layer.name)
        layer_groups.append(group)
    surface_groups = {}
    for name, tags in (
        (_BASAL, [base]),
        (_APICAL, [top]),
        (_SYMMETRY, lateral_symmetry),
        (_CIRCUMFERENCE, lateral_circumference),
    ):
        if tags:
            group = model.addPhysicalGroup(2, tags)
            model.setPhysicalName(2, group, name)
            surface_groups[name] = group

    model.mesh.generate(3)

    node_tags, xyz, _ = model.mesh.getNodes()
    raw = {
        "node_tags": np.asarray(node_tags, dtype=np.int64),
        "xyz": np.asarray(xyz, dtype=np.float64).reshape(-1, 3),
        "layer_prisms": [],
        "surface_nodes": {},
    }
    for group in layer_groups:
        blocks = []
        for volume in model.getEntitiesForPhysicalGroup(3, group):
            types, _, _ = model.mesh.getElements(3, volume)
            if list(types) != [GMSH_PRISM]:
                raise RuntimeError(f"gmsh made element types {list(types)} in a layer, expected prisms only")
            _, nodes = model.mesh.getElementsByType(GMSH_PRISM, volume)
            blocks.append(np.asarray(nodes, dtype=np.int64).reshape(-1, 6))
        raw["layer_prisms"].append(np.concatenate(blocks))
    for name, group in surface_groups.items():
        tags, _ = model.mesh.getNodesForPhysicalGroup(2, group)
        raw["surface_nodes"][name] = np.asarray(tags, dtype=np.int64)
    return raw


def _to_prism_mesh(raw: dict, layer_list, rule: CompartmentRule, source: str) -> PrismMesh:
    """Renumber gmsh's nodes level by level, order prisms row by row and attach the tags."""
    tags = raw["node_tags"]
    index_of_tag = np.full(int(tags.max()) + 1, -1, dtype=np.int64)
    index_of_tag[tags] = np.arange(tags.size)
    xyz = raw["xyz"]  # (N, 3) in gmsh node order
    prisms = [index_of_tag[p] for p in raw["layer_prisms"]]  # per layer (E_l, 6), gmsh order
    all_prisms = np.concatenate(prisms)
    element_layer = np.concatenate([np.full(p.shape[0], k, dtype=np.int64) for k, p in enumerate(prisms)])

    # Columns from the prisms: node k + 3 is above node k.
    n = tags.size
    above = np.full(n, -1, dtype=np.int64)
    above[all_prisms[:, :3].ravel()] = all_prisms[:, 3:].ravel()
    basal = np.zeros(n, dtype=bool)
    basal[index_of_tag[raw["surface_nodes"][_BASAL]]] = True
    n_levels = sum(layer.rows for layer in layer_list) + 1
    column = [np.flatnonzero(basal)]  # basal nodes in gmsh tag order
    for _ in range(n_levels - 1):
        column.append(above[column[-1]])
    columns_gmsh = np.stack(column, axis=1)  # (P, levels) gmsh indices
    n_planar = columns_gmsh.shape[0]
    if np.any(columns_gmsh < 0) or np.unique(columns_gmsh).size != n or n_levels * n_planar != n:
        raise RuntimeError(f"{source}: gmsh's extrusion is not a structured stack of {n_levels} levels")

    # New index: level * P + column.
    new_index = np.empty(n, dtype=np.int64)
    new_index[columns_gmsh] = np.arange(n_planar)[:, None] + (np.arange(n_levels) * n_planar)[None, :]
    positions = np.empty((n, 3), dtype=np.float64)
    positions[new_index] = xyz
    elements = new_index[all_prisms]  # (E, 6)
    if np.any(elements[:, 3:] - elements[:, :3] != n_planar):
        raise RuntimeError(f"{source}: a gmsh prism's nodes 3-5 are not above its nodes 0-2")

    # Row by row, each row in the order of its planar triangles.
    row = elements[:, 0] // n_planar
    planar_triangle = elements[:, :3] % n_planar  # (E, 3) column indices
    _, triangle_id = np.unique(np.sort(planar_triangle, axis=1), axis=0, return_inverse=True)
    order = np.lexsort((triangle_id.ravel(), row))
    elements, element_layer = elements[order], element_layer[order]

    def flags(name: str) -> np.ndarray:
        out = np.zeros(n, dtype=bool)
        if name in raw["surface_nodes"]:
            out[new_index[index_of_tag[raw["surface_nodes"][name]]]] = True
        return out

    node_surface = np.full(n, NodeSurface.MID, dtype=np.int8)
    node_surface[flags(_BASAL)] = NodeSurface.BASAL
    node_surface[flags(_APICAL)] = NodeSurface.APICAL

    xy = positions[:, :2]
    centres = xy[elements[:, :3]].mean(axis=1)  # (E, 2): a prism's centre lies over its triangle's
    element_compartment = assign_compartments(centres, rule, (float(xy[:, 0].min()), float(xy[:, 0].max())))

    mesh = PrismMesh(
        positions_um=positions,
        elements=elements,
        node_surface=node_surface,
        node_on_circumference=flags(_CIRCUMFERENCE),
        node_on_symmetry_line=flags(_SYMMETRY),
        element_layer=element_layer,
        layer_names=tuple(layer.name for layer in layer_list),
        element_compartment=element_compartment,
        compartment_names=rule.names,
        element_placement=element_placement_from_nodes(elements, node_surface),
        node_columns=np.arange(n_planar, dtype=np.int64)[:, None] + (np.arange(n_levels) * n_planar)[None, :],
        source=source,
    )
    return mesh.check()  # the orientation check: det J > 0 at every Gauss point of every prism
