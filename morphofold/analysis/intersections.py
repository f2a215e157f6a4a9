"""Does the tissue pass through itself? The welded self-intersection test of a state's boundary
surface (IPC Toolkit's ``has_intersections``).

The surface is the collision surface of ``contact/surface.py``: every boundary face of the prism
mesh, the nodes bound by adhesion or collapse welded onto one point (their master), so a binding
is not counted as an intersection, and on a half mesh the mirror half, so a fold through the
symmetry plane counts too. Every run with any contact effect checks its output frames
(``FrameIntersections``); the summary records the frames that intersect and the log warns once.
"""

from __future__ import annotations

import numpy as np

from morphofold.contact.surface import CollisionSurface

__all__ = ["state_bindings", "surface_intersects", "FrameIntersections", "ADVICE"]

# the keys the contact model keeps its bindings under (morphofold.contact.model), read here
# without importing the contact model
_BINDING_KEYS = ("contact.adhesion_pairs", "contact.collapse_pairs")

ADVICE = ("the tissue passes through itself: packing (eq. 24-26) is a saturating force that cannot hold a "
          "fold pushed shut; use [contact.barrier] (intersection-free IPC contact, docs/contact.md)")


def state_bindings(extras) -> np.ndarray:
    """(k, 2) int64 (master, slave) pairs of adhesion and collapse held in a state's extras."""
    parts = [np.asarray(extras.get(k, np.zeros((0, 2))), np.int64).reshape(-1, 2) for k in _BINDING_KEYS]
    return np.concatenate(parts)


def surface_intersects(surface: CollisionSurface, positions_um: np.ndarray) -> bool:
    """True if two faces of the (welded) boundary surface cross at these positions."""
    import ipctk

    return bool(ipctk.has_intersections(surface.mesh, surface.vertices(positions_um)))


class FrameIntersections:
    """The self-intersection check of a run's output frames: one surface per binding set."""

    def __init__(self, reference_um: np.ndarray, elements: np.ndarray, on_symmetry_line: np.ndarray | None,
                 times_s: list[float] | None = None):
        self._reference, self._elements, self._symmetry = reference_um, elements, on_symmetry_line
        self._surfaces: dict[bytes, CollisionSurface] = {}
        self.times_s: list[float] = list(times_s or [])  # times of the frames that intersect

    @classmethod
    def of_mesh(cls, mesh, times_s: list[float] | None = None) -> "FrameIntersections":
        return cls(mesh.positions_um, mesh.elements, mesh.node_on_symmetry_line, times_s)

    def intersects(self, positions_um: np.ndarray, extras) -> bool:
        b = np.ascontiguousarray(state_bindings(extras))
        key = b.tobytes()
        if key not in self._surfaces:
            self._surfaces = {key: CollisionSurface(self._reference, self._elements, self._symmetry, b)}
        return surface_intersects(self._surfaces[key], positions_um)

    def check(self, time_s: float, positions_um: np.ndarray, extras) -> str | None:
        """Check one frame; record it if it intersects. Returns the warning for the first
        intersecting frame of the run (None otherwise: the log warns once)."""
        if not self.intersects(positions_um, extras):
            return None
        first = not self.times_s
        if time_s not in self.times_s:
            self.times_s.append(float(time_s))
        if not first:
            return None
        return f"t = {time_s / 3600.0:.6g} h: the output frame's boundary surface intersects itself; {ADVICE}"
