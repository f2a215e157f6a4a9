"""Tissue layers of a prism mesh, basal to apical: their names, thicknesses and element rows.

A layer of ``rows`` rows is split into rows of equal height; z = 0 is the basal surface and z
grows apically. :func:`normalize_layers` checks a layer list before any mesh is built, so a bad
layer is a one-line :class:`~morphofold.mesh.errors.MeshInputError` naming it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from morphofold.mesh.errors import MeshInputError

__all__ = ["Layer", "WING_DISC_LAYERS", "normalize_layers"]


@dataclass(frozen=True)
class Layer:
    """One tissue layer of a prism mesh.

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
