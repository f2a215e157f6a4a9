"""The binding admissibility check with the barrier (contact/surface.py BindingSurfaceCheck): a
binding whose move would make the welded surface intersect itself is refused, and the local test
on the faces the move touches gives the verdict of the whole-surface test for every candidate."""

from __future__ import annotations

from dataclasses import replace

import ipctk
import numpy as np
from slab import slab_mesh

from morphofold.contact.binding import NodeElements, bind_pairs
from morphofold.contact.surface import BindingSurfaceCheck, CollisionSurface
from morphofold.mesh.prism_mesh import NodeSurface
from morphofold.physics.prism import reference_quadrature
from tests.contact_meshes import facing_slabs

_NONE = np.zeros((0, 2), np.int64)


def _whole_surface_intersects(mesh, pairs, x) -> bool:
    s = CollisionSurface(mesh.positions_um, mesh.elements, mesh.node_on_symmetry_line, pairs)
    return bool(ipctk.has_intersections(s.mesh, s.vertices(x)))


def _moved(x, i, j):
    y = x.copy()
    y[i] = y[j] = 0.5 * (x[i] + x[j])
    return y


def _slabs():
    """Two 6 x 6 x 2 µm slabs, apical faces 0.3 µm apart and facing node to node; the lower
    slab's nodes first."""
    mesh = facing_slabs(3, 3, 1, lx=6.0, ly=6.0, lz=2.0, gap_um=0.3)
    n = mesh.num_nodes // 2
    x = mesh.positions_um
    apical = mesh.node_surface == NodeSurface.APICAL
    lower_apical, upper_apical = np.flatnonzero(apical[:n]), n + np.flatnonzero(apical[n:])
    lower_basal = np.flatnonzero(mesh.node_surface[:n] == NodeSurface.BASAL)
    # the facing partner of each lower apical node (same x, y)
    partner = {i: upper_apical[np.argmin(np.linalg.norm(x[upper_apical, :2] - x[i, :2], axis=1))]
               for i in lower_apical}
    return mesh, lower_apical, lower_basal, upper_apical, partner


def test_a_binding_that_would_drive_the_surface_through_itself_is_refused():
    """An upper apical node bound to the lower slab's basal node below it: the mid-point lies
    inside the lower slab, so the upper node's faces pierce the lower apical face. Refused; the
    facing apical pair beside it binds."""
    mesh, lower_apical, lower_basal, upper_apical, partner = _slabs()
    x = mesh.positions_um
    centre = lower_apical[np.argmin(np.linalg.norm(x[lower_apical, :2] - 3.0, axis=1))]
    below = lower_basal[np.argmin(np.linalg.norm(x[lower_basal, :2] - x[centre, :2], axis=1))]
    through = (int(partner[centre]), int(below))
    beside = next(int(i) for i in lower_apical if np.linalg.norm(x[i, :2] - x[centre, :2]) > 3.0)
    clean = (beside, int(partner[beside]))
    assert _whole_surface_intersects(mesh, np.array([through]), _moved(x, *through))
    assert not _whole_surface_intersects(mesh, np.array([clean]), _moved(x, *clean))

    _, dN_dX = reference_quadrature(x[mesh.elements])
    check = BindingSurfaceCheck(mesh.positions_um, mesh.elements, None, _NONE, x)
    assert check.starts_clean
    moved, accepted = bind_pairs(x, np.array([through, clean]), np.ones(mesh.num_nodes, bool),
                                 NodeElements(mesh.elements, mesh.num_nodes), mesh.elements, dN_dX,
                                 admissible=check.admits)
    np.testing.assert_array_equal(accepted, [clean])
    np.testing.assert_array_equal(moved[list(through)], x[list(through)])  # the refused move undone
    assert not _whole_surface_intersects(mesh, accepted, moved)


def _verdicts(mesh, candidates, x, held=_NONE):
    """(local, whole) verdicts of each candidate alone, from the surface with ``held`` at x."""
    check = BindingSurfaceCheck(mesh.positions_um, mesh.elements, mesh.node_on_symmetry_line, held, x)
    local, whole = [], []
    for i, j in candidates:
        y = _moved(x, i, j)
        local.append(check.admits(y, [(i, j)]))
        whole.append(not _whole_surface_intersects(mesh, np.concatenate([held, [[i, j]]]), y))
    return np.array(local), np.array(whole)


def test_local_check_equals_the_whole_surface_test_on_slabs():
    mesh, lower_apical, lower_basal, upper_apical, partner = _slabs()
    rng = np.random.default_rng(5)
    surface_nodes = np.concatenate([lower_apical, lower_basal, upper_apical])
    candidates = [tuple(int(v) for v in rng.choice(surface_nodes, 2, replace=False)) for _ in range(40)]
    candidates += [(int(i), int(partner[i])) for i in lower_apical[:6]]
    held = np.array([[lower_apical[-1], partner[lower_apical[-1]]]])  # one binding held: welded
    x = mesh.positions_um.copy()
    x[held[0]] = 0.5 * (x[held[0, 0]] + x[held[0, 1]])
    local, whole = _verdicts(mesh, [c for c in candidates if not np.isin(c, held).any()], x, held)
    np.testing.assert_array_equal(local, whole)
    assert local.any() and not local.all()  # both verdicts occur


def test_local_check_equals_the_whole_surface_test_on_a_half_mesh():
    """A folded half slab (nodes on y = 0 on the symmetry line, the mirror half in the surface)."""
    mesh = slab_mesh(6, 4, 1, lx=6.0, ly=4.0, lz=1.0)
    x = mesh.positions_um.copy()
    x[:, 2] += 0.8 * np.sin(x[:, 0])  # a wavy sheet, so that faces of other rows come close
    half = replace(mesh, node_on_symmetry_line=np.isclose(mesh.positions_um[:, 1], 0.0))
    rng = np.random.default_rng(2)
    surface_nodes = np.arange(mesh.num_nodes)  # one row of prisms: every node is apical or basal
    near_line = surface_nodes[x[surface_nodes, 1] <= 1.0]
    candidates = [tuple(int(v) for v in rng.choice(near_line, 2, replace=False)) for _ in range(30)]
    candidates += [tuple(int(v) for v in rng.choice(surface_nodes, 2, replace=False)) for _ in range(30)]
    local, whole = _verdicts(half, candidates, x)
    np.testing.assert_array_equal(local, whole)
    assert local.any() and not local.all()
