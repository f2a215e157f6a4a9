"""The self-intersection check of output frames (analysis/intersections.py): a crossing
configuration is flagged, a clean one and one whose touching nodes are bound (welded) are not;
a run with contact records the check in summary.json."""

from __future__ import annotations

import json

import numpy as np

from morphofold.analysis.intersections import ADVICE, FrameIntersections
from morphofold.contact.model import ADHESION_KEY
from tests.contact_meshes import facing_slabs


def _slabs():
    # A on z in [0, 2], B on [3.2, 5.2]: apical faces 1.2 µm apart, B shifted 0.3 µm in x
    return facing_slabs(3, 3, 1, lx=6.0, ly=6.0, lz=2.0, gap_um=1.2, shift_xy=(0.3, 0.0))


def test_clean_slabs_pass_and_slabs_pushed_into_each_other_are_flagged():
    mesh = _slabs()
    check = FrameIntersections.of_mesh(mesh)
    n = mesh.num_nodes // 2
    x = mesh.positions_um.copy()
    assert not check.intersects(x, {})
    x[n:, 2] -= 1.0  # 0.2 µm apart: still clean
    assert not check.intersects(x, {})
    x[n:, 2] -= 0.5  # B's apical face 0.3 µm inside A
    assert check.intersects(x, {})
    warning = check.check(7200.0, x, {})
    assert warning.startswith("t = 2 h:") and ADVICE in warning
    assert check.check(9000.0, x, {}) is None  # the log warns once
    assert check.check(10800.0, mesh.positions_um, {}) is None  # a clean frame is not recorded
    assert check.times_s == [7200.0, 9000.0]


def test_bound_nodes_are_welded_not_counted_as_an_intersection():
    """B's apical face lowered onto A's (shift 0: node onto node), one apical node of each bound
    at their common point: with the binding welded the surface is clean, without it not; with
    B's apical face 0.01 µm inside A are flagged whether bound or not."""
    mesh = facing_slabs(3, 3, 1, lx=6.0, ly=6.0, lz=2.0, gap_um=1.2)
    n = mesh.num_nodes // 2
    x = mesh.positions_um.copy()
    x[n:, 2] -= 1.1  # 0.1 µm apart
    a = int(np.flatnonzero(np.isclose(x[:n, 2], 2.0) & np.isclose(x[:n, 0], 2.0) & np.isclose(x[:n, 1], 2.0))[0])
    b = n + int(np.flatnonzero(np.isclose(x[n:, 0], 2.0) & np.isclose(x[n:, 1], 2.0) & np.isclose(x[n:, 2], 2.1))[0])
    x[a, 2] = x[b, 2] = 2.05  # both at their mid-point, as a binding moves them
    bound = {ADHESION_KEY: np.array([[a, b]])}
    check = FrameIntersections.of_mesh(mesh)
    assert not check.intersects(x, bound)
    assert check.intersects(x, {})  # not welded: the two coincident nodes' faces touch
    x[n:, 2] -= 0.11
    x[a, 2] = x[b, 2]
    assert check.intersects(x, bound)


def test_half_mesh_frames_count_the_mirror_half():
    """A node of a half mesh pushed through the symmetry plane (y < 0) crosses the mirror half."""
    from slab import slab_mesh

    mesh = slab_mesh(4, 3, 1, lx=2.0, ly=1.5)
    mesh = type(mesh)(**{**mesh.__dict__, "node_on_symmetry_line": np.isclose(mesh.positions_um[:, 1], 0.0)})
    check = FrameIntersections.of_mesh(mesh)
    x = mesh.positions_um.copy()
    assert not check.intersects(x, {})
    row1 = np.isclose(x[:, 1], 0.5) & np.isclose(x[:, 0], 1.0)
    x[row1, 1] = -0.2
    assert check.intersects(x, {})


def test_a_run_with_contact_records_its_frames_check(tmp_path):
    """Facing slabs that grow into each other and adhere (tests/unit/test_contact_resume.py's
    scene): every frame is checked and none intersects (the bound nodes welded)."""
    from test_contact_resume import _scenario

    from morphofold.simulation.runner import run_to_directory

    sc, _ = _scenario(tmp_path)
    run_to_directory(sc, tmp_path / "run")
    doc = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert doc["steps"][-1]["counts"]["adhesions"] == 16
    assert doc["self_intersecting_frames"] == []
