"""Reader for TissueFolding ``.mesh`` files ("MeshInputMode 4"; format in the data README).

Tag conventions of the returned :class:`~morphofold.mesh.prism_mesh.PrismMesh`:

- ``node_surface`` is the file's tissuePlacement (0 basal, 1 apical, 2 middle), and
  ``node_tissue_type`` its tissueType.
- ``element_placement`` follows TissueFolding's node rule, and ``layer_names`` are
  ``("basal", "middle", "apical")`` with ``element_layer`` given by that placement, because
  TissueFolding applies its YoungsModulusBasal / Mid / Apical by placement.
- ``node_on_circumference`` is the file's atCircumference. In the shipped half meshes that flag
  marks the whole boundary of the planar footprint, the y = 0 cut included (checked for all of
  them). With ``symmetric_y=True`` the nodes inside the cut are taken off the circumference,
  keeping only the two ends of the cut, as for generated meshes: a node on the symmetry line has
  its y fixed; it is not a free lateral edge, so no-bending column constraints do not apply there.
- ``node_on_symmetry_line``: with ``symmetric_y``, the nodes at the minimum y, which must be
  0 within ``column_tol_um`` (TissueFolding's symmetricInY meshes are the half y >= 0; the
  shipped ones have y = 0 exactly there). Their y is set to exactly 0.
- ``node_columns``: all groups of nodes sharing (x, y) within ``column_tol_um``, ordered by z
  (basal first), padded with -1.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Literal

import numpy as np

from morphofold.datadir import resolve_data_path
from morphofold.mesh.columns import group_node_columns, planar_boundary_edges
from morphofold.mesh.compartments import CompartmentRule, assign_compartments, compartment_rule
from morphofold.mesh.errors import MeshInputError, MeshInputWarning
from morphofold.mesh.prism_mesh import (
    ElementPlacement,
    InvertedElementError,
    PrismMesh,
    element_placement_from_nodes,
)

__all__ = ["TF_LAYER_NAMES", "read_tissuefolding_mesh"]

TF_LAYER_NAMES = ("basal", "middle", "apical")
# ElementPlacement code -> index in TF_LAYER_NAMES
_LAYER_OF_PLACEMENT = np.zeros(3, dtype=np.int64)
_LAYER_OF_PLACEMENT[ElementPlacement.BASAL] = 0
_LAYER_OF_PLACEMENT[ElementPlacement.MIDDLE] = 1
_LAYER_OF_PLACEMENT[ElementPlacement.APICAL] = 2

_NODE_FIELDS = "x y z tissuePlacement tissueType atCircumference"


class _Lines:
    """Non-blank lines of a file with their 1-based line numbers, read one at a time."""

    def __init__(self, name: str, text: str):
        self.name = name
        raw = text.splitlines()
        self.items = [(k, line.split()) for k, line in enumerate(raw, start=1) if line.strip()]
        self.last_line = len(raw)
        self.pos = 0

    def at_end(self) -> bool:
        return self.pos >= len(self.items)

    def next(self, what: str) -> tuple[int, list[str]]:
        if self.at_end():
            raise MeshInputError(
                f"{self.name}:{self.last_line}: unexpected end of file, expected {what}"
            )
        item = self.items[self.pos]
        self.pos += 1
        return item

    def error(self, line: int, message: str) -> MeshInputError:
        return MeshInputError(f"{self.name}:{line}: {message}")


def _int(lines: _Lines, line: int, token: str, what: str) -> int:
    try:
        return int(token)
    except ValueError:
        raise lines.error(line, f"{what} must be an integer, got {token!r}") from None


def _floats(lines: _Lines, line: int, tokens: list[str], what: str) -> list[float]:
    try:
        values = [float(t) for t in tokens]
    except ValueError:
        bad = next(t for t in tokens if not _is_float(t))
        raise lines.error(line, f"{what}: {bad!r} is not a number") from None
    if not all(np.isfinite(values)):
        raise lines.error(line, f"{what}: values must be finite")
    return values


def _is_float(token: str) -> bool:
    try:
        float(token)
    except ValueError:
        return False
    return True


def _count(lines: _Lines, what: str) -> tuple[int, int]:
    line, tok = lines.next(f"the number of {what}")
    if len(tok) != 1:
        raise lines.error(line, f"expected one integer, the number of {what}; got {len(tok)} values")
    value = _int(lines, line, tok[0], f"the number of {what}")
    if value < 1:
        raise lines.error(line, f"the number of {what} must be >= 1, got {value}")
    return line, value


def read_tissuefolding_mesh(
    path: str | os.PathLike,
    *,
    symmetric_y: bool = False,
    compartments: CompartmentRule | Sequence[tuple[str, float]] | None = None,
    on_reference_mismatch: Literal["raise", "warn"] = "raise",
    require_final_flag: bool = False,
    column_tol_um: float = 1e-3,
    reference_tol_um: float = 1e-3,
    data_dir: str | os.PathLike | None = None,
) -> PrismMesh:
    """Read a TissueFolding ``.mesh`` file into a checked :class:`PrismMesh` (µm).

    Parameters
    ----------
    path:
        The file; a relative path is resolved in the data directory
        (e.g. "tissuefolding/meshes/Exp48hr-noPeri_04.mesh").
    symmetric_y:
        The mesh is TissueFolding's half y >= 0 (symmetricInY): tag the nodes at y = 0 as the
        symmetry line (see the module docstring for the circumference convention).
    compartments:
        ``(name, x_rel_upper_bound)`` rule on element centres (default one "tissue").
    on_reference_mismatch:
        The 18 reference coordinates on an element line must equal its nodes' coordinates
        within ``reference_tol_um``. "raise" (default): MeshInputError listing the mismatches.
        "warn": a MeshInputWarning, and the node coordinates are used.
    require_final_flag:
        Raise if the file ends without the final 0/1 flag. Off by default because two shipped
        files (SinglePrism, Wind48hrSymY_02) end right after their elements.
    column_tol_um:
        xy distance within which nodes form one column, and the y tolerance of the symmetry line.
    reference_tol_um:
        Tolerance of the reference-coordinate check.
    data_dir:
        Explicit data directory for relative paths.

    Raises
    ------
    MeshInputError
        ``file:line: ...`` for malformed content.
    InvertedElementError
        ``file:line: ...`` (line of the first bad element) for elements with det J <= 0.
    """
    if on_reference_mismatch not in ("raise", "warn"):
        raise MeshInputError(
            f"on_reference_mismatch must be 'raise' or 'warn', got {on_reference_mismatch!r}"
        )
    file = resolve_data_path(Path(path), data_dir)
    name = str(file)
    lines = _Lines(name, file.read_text())

    # --- nodes ---
    count_line, n_nodes = _count(lines, "nodes")
    node_values = np.empty((n_nodes, 3))
    node_codes = np.empty((n_nodes, 3), dtype=np.int64)
    for i in range(n_nodes):
        line, tok = lines.next(f"node {i} of {n_nodes} (line {count_line} declares {n_nodes})")
        if len(tok) != 6:
            raise lines.error(
                line,
                f"node {i}: expected 6 values '{_NODE_FIELDS}', got {len(tok)} "
                f"(line {count_line} declares {n_nodes} nodes)",
            )
        node_values[i] = _floats(lines, line, tok[:3], f"node {i} coordinates")
        for k, (field, allowed) in enumerate(
            (("tissuePlacement", (0, 1, 2)), ("tissueType", (0, 1, 2)), ("atCircumference", (0, 1)))
        ):
            v = _int(lines, line, tok[3 + k], f"node {i} {field}")
            if v not in allowed:
                raise lines.error(line, f"node {i}: {field} must be one of {allowed}, got {v}")
            node_codes[i, k] = v

    # --- elements ---
    elem_count_line, n_elem = _count(lines, "elements")
    conn = np.empty((n_elem, 6), dtype=np.int64)
    ref = np.empty((n_elem, 18))
    elem_line = np.empty(n_elem, dtype=np.int64)
    for e in range(n_elem):
        line, tok = lines.next(f"element {e} of {n_elem} (line {elem_count_line} declares {n_elem})")
        elem_line[e] = line
        shape = _int(lines, line, tok[0], f"element {e} shape type")
        if shape != 1:
            raise lines.error(line, f"element {e}: shape type {shape} is not supported (only 1 = 6-node prism)")
        if len(tok) != 25:
            raise lines.error(
                line,
                f"element {e}: expected 25 values (shape type 1, 6 node indices, 18 reference "
                f"coordinates), got {len(tok)} (line {elem_count_line} declares {n_elem} elements)",
            )
        for k in range(6):
            v = _int(lines, line, tok[1 + k], f"element {e} node index {k}")
            if not 0 <= v < n_nodes:
                raise lines.error(line, f"element {e}: node index {v} out of range 0..{n_nodes - 1}")
            conn[e, k] = v
        ref[e] = _floats(lines, line, tok[7:], f"element {e} reference coordinates")

    # --- final flag and optional peripodial weights ---
    if lines.at_end():
        if require_final_flag:
            raise lines.error(lines.last_line, "missing final flag (0 or 1: whether peripodial weights follow)")
    else:
        line, tok = lines.next("the final flag")
        if len(tok) != 1 or tok[0] not in ("0", "1"):
            raise lines.error(
                line, f"expected the final flag 0 or 1 (whether peripodial weights follow), got {' '.join(tok)!r}"
            )
        if tok[0] == "1":
            weights: list[float] = []
            while len(weights) < n_elem:
                wl, wt = lines.next(f"peripodial weight {len(weights)} of {n_elem}")
                weights.extend(_floats(lines, wl, wt, "peripodial weight"))
            if len(weights) != n_elem:
                raise lines.error(wl, f"expected {n_elem} peripodial weights, got {len(weights)}")
        if not lines.at_end():
            extra_line, _ = lines.next("")
            raise lines.error(extra_line, "unexpected content after the end of the mesh")

    positions = node_values
    _check_reference(
        name, positions, conn, ref.reshape(n_elem, 6, 3), elem_line, reference_tol_um, on_reference_mismatch
    )

    node_surface = node_codes[:, 0].astype(np.int8)
    circumference = node_codes[:, 2] == 1
    columns, column_of_node = group_node_columns(positions, column_tol_um)
    on_symmetry = np.zeros(n_nodes, dtype=bool)
    if symmetric_y:
        y_min = float(positions[:, 1].min())
        if abs(y_min) > column_tol_um:
            raise MeshInputError(
                f"{name}: symmetric_y: the smallest y is {y_min:g} µm, expected 0 (TissueFolding's "
                "symmetric meshes are the half y >= 0)"
            )
        on_symmetry = positions[:, 1] - y_min <= column_tol_um
        positions = positions.copy()
        positions[on_symmetry, 1] = 0.0
        # The ends of the cut: symmetry-line columns joined by a boundary edge to a column off it.
        boundary = planar_boundary_edges(column_of_node[conn[:, :3]])  # (B, 2) column pairs
        col_sym = np.zeros(columns.shape[0], dtype=bool)
        col_sym[column_of_node[on_symmetry]] = True
        mixed = col_sym[boundary[:, 0]] != col_sym[boundary[:, 1]]
        col_end = np.zeros_like(col_sym)
        col_end[boundary[mixed].ravel()] = True
        col_end &= col_sym
        circumference = circumference & ~(on_symmetry & ~col_end[column_of_node])

    placement = element_placement_from_nodes(conn, node_surface)
    rule = compartment_rule(compartments)
    centres = positions[conn].mean(axis=1)  # (E, 3)
    x_range = (float(positions[:, 0].min()), float(positions[:, 0].max()))
    comp = assign_compartments(centres, rule, x_range)
    mesh = PrismMesh(
        positions_um=positions,
        elements=conn,
        node_surface=node_surface,
        node_on_circumference=circumference,
        node_on_symmetry_line=on_symmetry,
        element_layer=_LAYER_OF_PLACEMENT[placement],
        layer_names=TF_LAYER_NAMES,
        element_compartment=comp,
        compartment_names=rule.names,
        element_placement=placement,
        node_columns=columns,
        node_tissue_type=node_codes[:, 1].astype(np.int8),
        source=name,
    )
    try:
        return mesh.check()
    except InvertedElementError as err:
        raise InvertedElementError(err.element_ids, f"{name}:{elem_line[err.element_ids[0]]}") from None


def _check_reference(
    name: str,
    positions: np.ndarray,
    conn: np.ndarray,
    ref: np.ndarray,
    elem_line: np.ndarray,
    tol: float,
    mode: str,
) -> None:
    """Compare the element lines' reference coordinates (E, 6, 3) with the node coordinates."""
    diff = np.max(np.abs(ref - positions[conn]), axis=2)  # (E, 6)
    bad_e, bad_k = np.nonzero(diff > tol)
    if bad_e.size == 0:
        return
    shown = []
    for e, k in list(zip(bad_e, bad_k))[:5]:
        node = conn[e, k]
        shown.append(
            f"line {elem_line[e]}: element {e} slot {k} (node {node}) has reference "
            f"({', '.join(f'{v:g}' for v in ref[e, k])}) but node {node} is at "
            f"({', '.join(f'{v:g}' for v in positions[node])})"
        )
    more = "" if bad_e.size <= 5 else f"; +{bad_e.size - 5} more"
    message = (
        f"{name}:{elem_line[bad_e[0]]}: {bad_e.size} element node(s) whose reference coordinates do not "
        f"match the node coordinates (tolerance {tol:g} µm): {'; '.join(shown)}{more}"
    )
    if mode == "raise":
        raise MeshInputError(message + " (read with on_reference_mismatch='warn' to use the node coordinates)")
    warnings.warn(MeshInputWarning(message + "; using the node coordinates"), stacklevel=3)
