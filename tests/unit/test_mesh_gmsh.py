"""gmsh prism meshes (the only mesh generator for outlines): geometry converges, counts, tags, node
order and orientation, determinism, bad input, and quality against the numbers Triangle (the
generator gmsh replaced, issue 12) achieved on the same outlines."""

from __future__ import annotations

import numpy as np
import pytest

from morphofold.mesh import (
    ElementPlacement,
    MeshInputError,
    NodeSurface,
    Outline,
    build_outline_mesh,
    ellipse_outline,
    footprint_quality,
    gmsh_mesh,
    half_outline,
    prepare_outline,
    rectangle_outline,
    reference_jacobian_determinants,
    resample_outline,
)
from morphofold.mesh.gmsh_mesh import build_gmsh_prism_mesh
from morphofold.physics.prism import GAUSS_WEIGHTS

DISC = "tissuefolding/outlines/48hrDiscSymmetricOutline"  # relative to the data directory
LAYERS = [("basal_ecm", 0.5, 1), ("columnar", 12.5, 2), ("apical_actin", 0.5, 1)]


def _basal_area_um2(mesh) -> float:
    """Area of the basal surface from its triangles (nodes 0-2 of the basal-row prisms)."""
    tri = mesh.positions_um[mesh.elements[mesh.element_has_exposed_basal_face, :3], :2]  # (T, 3, 2)
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    return float(0.5 * np.sum(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]))


def _volumes_um3(mesh) -> np.ndarray:
    """(E,) prism volumes from the 6-point rule (exact for straight prisms)."""
    return reference_jacobian_determinants(mesh.positions_um, mesh.elements) @ GAUSS_WEIGHTS


def _gmsh(outline, h, layers=LAYERS, **kw):
    return build_gmsh_prism_mesh(outline, target_side_um=h, layers=layers, **kw)


# --- geometry ------------------------------------------------------------------------------
def test_ellipse_area_converges_at_second_order():
    a, b = 10.0, 5.0
    exact = np.pi * a * b
    hs = np.array([2.0, 1.0, 0.5, 0.25])
    errors = [abs(_basal_area_um2(_gmsh(ellipse_outline(a, b), h, [("t", 1.0, 1)])) - exact) / exact for h in hs]
    order = np.polyfit(np.log(hs), np.log(errors), 1)[0]
    assert 1.9 < order < 2.1  # polygonal boundary of side h: error ~ h^2
    assert errors[-1] < 2.5e-4  # measured 2.1e-4


def test_volume_is_area_times_thickness_layer_by_layer():
    mesh = _gmsh(ellipse_outline(6.0, 4.0), 0.8)
    volumes = _volumes_um3(mesh)
    area = _basal_area_um2(mesh)
    assert volumes.sum() == pytest.approx(area * 13.5, rel=1e-12)
    for k, (_, thickness, _) in enumerate(LAYERS):
        assert volumes[mesh.element_layer == k].sum() == pytest.approx(area * thickness, rel=1e-12)


def test_rectangle_area_exact_and_boundary_tags():
    mesh = _gmsh(rectangle_outline(7.0, 3.0), 0.37, [("t", 2.0, 1)])
    assert _basal_area_um2(mesh) == pytest.approx(21.0, rel=1e-13)
    assert _volumes_um3(mesh).sum() == pytest.approx(42.0, rel=1e-13)
    x, y = mesh.positions_um[:, :2].T
    on_edge = np.isclose(np.abs(x), 3.5, atol=1e-12) | np.isclose(np.abs(y), 1.5, atol=1e-12)
    np.testing.assert_array_equal(mesh.node_on_circumference, on_edge)
    assert not mesh.node_on_symmetry_line.any()


# --- counts, order, orientation ------------------------------------------------------------
def test_counts_node_order_and_orientation():
    mesh = _gmsh(ellipse_outline(6.0, 4.0), 0.8)
    basal = mesh.element_has_exposed_basal_face
    t = int(basal.sum())
    p = int((mesh.node_surface == NodeSurface.BASAL).sum())
    # prisms per layer = triangles x rows; nodes = planar nodes x levels
    np.testing.assert_array_equal(np.bincount(mesh.element_layer), [t, 2 * t, t])
    assert mesh.num_nodes == 5 * p
    # gmsh's extruded prism: basal triangle 0-2, apical 3-5 with node k + 3 above node k ...
    np.testing.assert_array_equal(mesh.elements[:, 3:] - mesh.elements[:, :3], p)
    X = mesh.positions_um
    np.testing.assert_array_equal(X[mesh.elements[:, 3:], :2], X[mesh.elements[:, :3], :2])
    assert np.all(X[mesh.elements[:, 3:], 2] > X[mesh.elements[:, :3], 2])
    # ... the basal triangle counter-clockwise seen from apical, det J > 0 at all Gauss points
    xy = X[mesh.elements[:, :3], :2]
    e1, e2 = xy[:, 1] - xy[:, 0], xy[:, 2] - xy[:, 0]
    assert np.all(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0] > 0)
    det = reference_jacobian_determinants(X, mesh.elements)
    assert det.shape == (mesh.num_elements, 6) and det.min() > 0
    # levels at the layer boundaries and mid-rows, basal at z = 0
    np.testing.assert_allclose(np.unique(X[:, 2]), [0.0, 0.5, 6.75, 13.0, 13.5], rtol=0, atol=1e-12)
    assert np.all(X[mesh.node_surface == NodeSurface.BASAL, 2] == 0.0)
    np.testing.assert_allclose(X[mesh.node_surface == NodeSurface.APICAL, 2], 13.5, atol=1e-12)
    # rows ordered basal to apical, each row the same planar triangles
    rows = mesh.elements[:, 0] // p
    assert np.all(np.diff(rows) >= 0)
    np.testing.assert_array_equal(mesh.elements[rows == 1, :3], mesh.elements[rows == 0, :3] + p)


def test_surface_placement_and_column_tags():
    mesh = _gmsh(ellipse_outline(6.0, 4.0), 0.8)
    t = int(mesh.element_has_exposed_basal_face.sum())
    surf = mesh.node_surface
    p = int((surf == NodeSurface.BASAL).sum())
    assert (surf == NodeSurface.APICAL).sum() == p and (surf == NodeSurface.MID).sum() == 3 * p
    assert mesh.element_has_exposed_apical_face.sum() == t
    pl = mesh.element_placement
    assert (pl == ElementPlacement.BASAL).sum() == t == (pl == ElementPlacement.APICAL).sum()
    assert np.all(pl[mesh.element_layer == 0] == ElementPlacement.BASAL)
    assert np.all(pl[mesh.element_layer == 2] == ElementPlacement.APICAL)
    cols = mesh.node_columns
    assert cols.shape == (p, 5)
    X = mesh.positions_um
    np.testing.assert_array_equal(X[cols, :2], np.repeat(X[cols[:, :1], :2], 5, axis=1))
    assert np.all(np.diff(X[cols, 2], axis=1) > 0)
    # circumference: whole columns, exactly the nodes on the ellipse
    circ = mesh.node_on_circumference
    assert np.all(circ[cols] == circ[cols[:, :1]])
    r = np.hypot(X[:, 0] / 6.0, X[:, 1] / 4.0)
    assert np.all(r[circ] > 1 - 1e-6) and np.all(r[~circ] < 1 - 1e-3)


def test_half_domain_tags_on_the_resampled_boundary():
    a, b, h = 10.0, 6.0, 0.5
    kw = dict(length_x_um=2 * a, width_y_um=2 * b, target_side_um=h, half_domain=True, layers=[("t", 2.0, 1)])
    g = build_outline_mesh("ellipse", **kw)
    y = g.positions_um[:, 1]
    sym, circ = g.node_on_symmetry_line, g.node_on_circumference
    np.testing.assert_array_equal(sym, y == 0.0)  # symmetry nodes at y = 0, and only those
    assert sym.sum() == 2 * 41  # 2 a / h = 40 pieces, 2 levels
    boundary = resample_outline(half_outline(ellipse_outline(a, b)), h)
    # the boundary nodes are the resampled outline's points, on both levels, and only those
    np.testing.assert_array_equal(
        np.unique(g.positions_um[circ | sym, :2], axis=0), np.unique(boundary.points, axis=0)
    )
    # number of circumference columns ~ (half perimeter) / h, + 1 for the two cut ends
    curved = boundary.perimeter() - 2 * a
    assert abs(circ.sum() / 2 - (curved / h + 1)) <= 3
    # the ends of the cut are on both; the rest of the circumference is on the ellipse
    both = sym & circ
    np.testing.assert_array_equal(np.sort(np.abs(g.positions_um[both, 0])), [a] * 4)
    r = np.hypot(g.positions_um[:, 0] / a, y / b)
    assert np.all(r[circ] > 1 - 1e-6) and np.all(r[~circ] < 1 - 1e-3)
    # the triangles tile the resampled polygon: its area to round-off, times the thickness
    assert _volumes_um3(g).sum() == pytest.approx(2.0 * boundary.area(), rel=1e-12)


def test_compartments_follow_the_element_centre_rule():
    rule = [("notum", 0.3), ("hinge", 0.5), ("pouch", 1.0)]
    mesh = _gmsh(rectangle_outline(10.0, 4.0), 0.25, [("t", 1.0, 2)], compartments=rule)
    assert mesh.compartment_names == ("notum", "hinge", "pouch")
    vol = _volumes_um3(mesh)
    fractions = [vol[mesh.compartment_mask(n)].sum() / vol.sum() for n in mesh.compartment_names]
    np.testing.assert_allclose(fractions, [0.3, 0.2, 0.5], atol=0.25 / 10.0)
    x_rel = (mesh.element_centres_um()[:, 0] + 5.0) / 10.0
    hinge = mesh.compartment_mask("hinge")
    assert np.all(x_rel[mesh.compartment_mask("notum")] < 0.3)
    assert np.all((x_rel[hinge] >= 0.3) & (x_rel[hinge] < 0.5))
    assert np.all(x_rel[mesh.compartment_mask("pouch")] >= 0.5)


def test_clockwise_outline_gives_the_same_mesh():
    ccw = half_outline(ellipse_outline(5.0, 3.0))
    n = ccw.num_points
    cw = Outline(
        points=ccw.points[::-1].copy(),
        source=ccw.source,
        corners=(n - 1 - ccw.corners) % n,
        symmetry_edges=np.roll(ccw.symmetry_edges[::-1], -1),
    )
    assert cw.area() < 0
    m1, m2 = _gmsh(ccw, 0.7, [("t", 1.0, 1)]), _gmsh(cw, 0.7, [("t", 1.0, 1)])
    assert m1.node_on_symmetry_line.sum() == m2.node_on_symmetry_line.sum() == 2 * 15
    assert _volumes_um3(m2).sum() == pytest.approx(_volumes_um3(m1).sum(), rel=1e-12)


# --- determinism, gmsh hygiene ------------------------------------------------------------
def test_same_input_same_mesh(capfd, monkeypatch):
    calls = {"initialize": 0, "finalize": 0}
    for name in calls:
        original = getattr(gmsh_mesh.gmsh, name)

        def counted(*args, _original=original, _name=name, **kwargs):
            calls[_name] += 1
            return _original(*args, **kwargs)

        monkeypatch.setattr(gmsh_mesh.gmsh, name, counted)
    outline = half_outline(ellipse_outline(8.0, 5.0))
    m1, m2 = _gmsh(outline, 0.6), _gmsh(outline, 0.6)
    for field in ("positions_um", "elements", "node_surface", "node_on_circumference",
                  "node_on_symmetry_line", "element_layer", "element_compartment", "node_columns"):
        np.testing.assert_array_equal(getattr(m1, field), getattr(m2, field))
    with pytest.raises(MeshInputError):
        _gmsh(outline, 0.6, [("t", 0.0, 1)])  # fails before gmsh starts
    assert calls == {"initialize": 2, "finalize": 2}
    out, err = capfd.readouterr()
    assert out == "" and err == ""  # General.Terminal = 0: gmsh prints nothing


def test_gmsh_failure_is_an_input_error_and_gmsh_is_finalized(monkeypatch):
    finalized = []
    original = gmsh_mesh.gmsh.finalize
    monkeypatch.setattr(gmsh_mesh.gmsh, "finalize", lambda: (finalized.append(True), original()))

    def failing_generate(dim):
        raise Exception("simulated meshing failure")

    monkeypatch.setattr(gmsh_mesh.gmsh.model.mesh, "generate", failing_generate)
    with pytest.raises(MeshInputError, match=r"gmsh could not mesh mesh\.outline: simulated meshing failure"):
        _gmsh(ellipse_outline(3.0, 2.0), 0.5)
    assert finalized == [True]


# --- bad input -----------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("outline", "layers", "h", "message"),
    [
        (Outline(points=[[0, 0], [2, 2], [2, 0], [0, 2]], source="bowtie"), [("t", 1.0, 1)], 0.5,
         r"^bowtie: mesh\.outline is self-intersecting"),
        (Outline(points=[[0, 0], [1, 0], [2, 0]], source="line"), [("t", 1.0, 1)], 0.5,
         r"^line: mesh\.outline is self-intersecting"),
        (rectangle_outline(2.0, 1.0), [("a", 1.0, 1), ("b", 0.0, 1)], 0.25,
         r"^layers\[1\] \('b'\): thickness_um must be a positive number"),
        (rectangle_outline(2.0, 1.0), [("a", 1.0, 0)], 0.25, r"rows must be an integer >= 1"),
        (rectangle_outline(2.0, 1.0), [("a", 1.0, 1)], 5.0, r"target_side_um = 5 µm is longer than the outline"),
        (rectangle_outline(2.0, 1.0), [("a", 1.0, 1)], 0.0, r"target_side_um must be a positive number"),
    ],
)
def test_bad_input_one_line_error_naming_the_key(outline, layers, h, message):
    with pytest.raises(MeshInputError, match=message) as info:
        _gmsh(outline, h, layers)
    assert "\n" not in str(info.value)


def test_too_few_points_and_bad_algorithm():
    with pytest.raises(MeshInputError, match=r"outline points must be \(N >= 3, 2\)"):
        Outline(points=[[0, 0], [1, 0]], source="two points")
    with pytest.raises(MeshInputError, match=r"^mesh\.gmsh_algorithm: expected one of \[1, 5, 6\]"):
        _gmsh(rectangle_outline(), 0.5, algorithm=8)


# --- the 48 h half wing disc ---------------------------------------------------------------
def _disc(h: float, data_dir=None):
    return build_outline_mesh(
        DISC, length_x_um=84.0, width_y_um=46.0, target_side_um=h, half_domain=True,
        layers=LAYERS, compartments=[("notum", 0.3), ("hinge", 0.5), ("pouch", 1.0)], data_dir=data_dir,
    )


def _band_area_um2(points: np.ndarray, x_lo: float, x_hi: float) -> float:
    """Area of the polygon ``points`` (N, 2) between x = x_lo and x = x_hi (clipped twice)."""
    def clip(poly, keep, cut_x):
        out = []
        for p, q in zip(poly, np.roll(poly, -1, axis=0)):
            if keep(p):
                out.append(p)
            if keep(p) != keep(q):  # the edge crosses x = cut_x
                t = (cut_x - p[0]) / (q[0] - p[0])
                out.append(p + t * (q - p))
        return np.array(out)

    band = clip(clip(points, lambda p: p[0] >= x_lo, x_lo), lambda p: p[0] <= x_hi, x_hi)
    x, y = band[:, 0], band[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


@pytest.mark.data
def test_half_wing_disc_through_the_data_dir(data_dir):
    mesh = _disc(2.0, data_dir=data_dir)
    lo, hi = mesh.positions_um.min(axis=0), mesh.positions_um.max(axis=0)
    assert tuple(lo[:2]) == (-42.0, 0.0) and tuple(hi[:2]) == (42.0, 23.0)
    assert hi[2] == pytest.approx(13.5, abs=1e-12)
    np.testing.assert_array_equal(mesh.node_on_symmetry_line, mesh.positions_um[:, 1] == 0.0)
    # the cut is 84 µm long: 42 pieces at 2 µm, 43 nodes per level, 5 levels
    assert mesh.node_on_symmetry_line.sum() == 5 * 43
    assert set(np.unique(mesh.element_compartment)) == {0, 1, 2}
    # the triangles tile the resampled outline: its area to round-off, times the thickness
    outline = prepare_outline(DISC, length_x_um=84.0, width_y_um=46.0, half_domain=True, data_dir=data_dir)
    boundary = resample_outline(outline, 2.0)
    volumes = _volumes_um3(mesh)
    assert volumes.sum() == pytest.approx(boundary.area() * 13.5, rel=1e-12)
    # compartments by element centre: each band's volume is the outline's area in that band of
    # x, to about one triangle row (2 µm of the 84 µm length)
    bounds = [-42.0, -42.0 + 0.3 * 84.0, -42.0 + 0.5 * 84.0, 42.0]
    for k, name in enumerate(("notum", "hinge", "pouch")):
        exact = _band_area_um2(boundary.points, bounds[k], bounds[k + 1]) / boundary.area()
        assert volumes[mesh.compartment_mask(name)].sum() / volumes.sum() == pytest.approx(exact, abs=2.0 / 84.0)


# --- quality: at least that of Triangle, the generator gmsh replaced -----------------------
# Triangle's footprints (``triangle`` 20230923, switches "pq30a<sqrt(3)/4 h^2>", boundary resampled
# at h as here) measured with morphofold.mesh.footprint_quality at commit 9ffabf2, the last one
# with Triangle, by build_outline_mesh(..., generator="triangle"): (min angle deg, mean min angle
# deg, max R/2r, mean R/2r, triangles). Triangle guarantees the 30 degree minimum angle it was
# asked for; gmsh promises no bound, so these numbers are the bar gmsh must keep clearing.
TRIANGLE_ON_THE_HALF_DISC = {2.0: (30.09, 45.72, 2.144, 1.143, 1246), 1.0: (30.03, 46.46, 2.144, 1.132, 4888)}
TRIANGLE_ON_A_30_BY_16_ELLIPSE = {1.0: (30.11, 46.74, 2.094, 1.129, 1355), 0.5: (30.02, 46.95, 1.995, 1.124, 5478)}


def _triangles_bar(quality, recorded, h) -> list[str]:
    """The ways ``quality`` falls short of Triangle's recorded numbers (empty: it clears them all)."""
    min_angle, mean_min_angle, max_ratio, mean_ratio, triangles = recorded
    checks = {
        f"min angle {quality.min_angle_deg:.2f} < {max(min_angle, 30.0)}": quality.min_angle_deg >= max(min_angle, 30.0),
        f"mean min angle {quality.mean_min_angle_deg:.2f} < {mean_min_angle}": quality.mean_min_angle_deg >= mean_min_angle,
        f"max R/2r {quality.max_radius_ratio:.3f} > {max_ratio}": quality.max_radius_ratio <= max_ratio,
        f"mean R/2r {quality.mean_radius_ratio:.3f} > {mean_ratio}": quality.mean_radius_ratio <= mean_ratio,
        # fewer triangles: gmsh's sides come nearer h (Triangle's area bound made them smaller)
        f"{quality.num_triangles} triangles, not fewer than {triangles}": quality.num_triangles < triangles,
        f"mean side {quality.mean_side_um:.3f} outside (0.85, 1.05) x {h}": 0.85 * h < quality.mean_side_um < 1.05 * h,
    }
    return [what for what, ok in checks.items() if not ok]


@pytest.mark.data
@pytest.mark.parametrize("h", [2.0, 1.0])
def test_gmsh_quality_at_least_that_of_triangle_on_the_half_disc(data_dir, h):
    # measured (gmsh 4.8, Frontal-Delaunay): h = 2: min angle 33.7 deg, max R/2r 1.71, 910
    # triangles; h = 1: 36.2 deg, 1.30, 3618 (27 % fewer than Triangle's)
    quality = footprint_quality(_disc(h, data_dir=data_dir))
    assert quality.min_angle_deg > 33.0 and quality.max_radius_ratio < 1.8
    assert _triangles_bar(quality, TRIANGLE_ON_THE_HALF_DISC[h], h) == []


@pytest.mark.parametrize("h", [1.0, 0.5])
def test_gmsh_quality_at_least_that_of_triangle_on_an_ellipse(h):
    # measured: h = 1: min angle 44.8 deg, max R/2r 1.13, 860 triangles; h = 0.5: 40.1, 1.19, 3558
    kw = dict(length_x_um=30.0, width_y_um=16.0, target_side_um=h, layers=[("t", 1.0, 1)])
    quality = footprint_quality(build_outline_mesh("ellipse", **kw))
    assert quality.min_angle_deg > 40.0 and quality.max_radius_ratio < 1.25
    assert _triangles_bar(quality, TRIANGLE_ON_A_30_BY_16_ELLIPSE[h], h) == []


def test_the_triangle_bar_rejects_a_mesh_worse_than_triangle():
    """The bar can fail: Triangle's own numbers nudged below its record fall short on every count."""
    import types

    recorded = TRIANGLE_ON_THE_HALF_DISC[1.0]
    worse = types.SimpleNamespace(min_angle_deg=29.0, mean_min_angle_deg=40.0, max_radius_ratio=2.5,
                                  mean_radius_ratio=1.2, num_triangles=5000, mean_side_um=0.7)
    assert len(_triangles_bar(worse, recorded, 1.0)) == 6


# --- the pipeline runs on gmsh meshes ------------------------------------------------------
def test_the_tiny_scenario_grows_on_its_gmsh_mesh_as_it_did_on_triangles(tmp_path):
    """The tiny scenario (20 µm disc, uniform planar growth 0.05/h for 2 h) run end to end on the
    default engine: it completes and its footprint grows less than free growth exp(0.2) (the rim
    is held upright) and as on the Triangle mesh it had before issue 12 (area ratio 1.1801,
    bespoke engine, commit 9ffabf2; the gmsh mesh gave 1.1784 there)."""
    import dataclasses
    import sys
    import tomllib
    from pathlib import Path

    from morphofold.config import scenario_from_dict
    from morphofold.simulation.runner import run_to_directory
    from morphofold.simulation.setup import build_mesh

    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from tiny_scenario import tiny_scenario_toml

    data = tomllib.loads(tiny_scenario_toml(end_s=7200.0, interval_s=7200.0, checkpoint_every=100))
    scenario = scenario_from_dict(data, "tiny.toml")
    mesh = build_mesh(scenario)
    result = run_to_directory(scenario, tmp_path / "tiny")
    assert result.status == "completed" and result.step_index == 8
    final = dataclasses.replace(mesh, positions_um=np.asarray(result.positions_um))
    ratio = _basal_area_um2(final) / _basal_area_um2(mesh)
    assert 1.15 < ratio < np.exp(0.2)
    assert ratio == pytest.approx(1.1801, rel=5e-3)


# --- gmsh off the main thread, and Ctrl-C after loading it ---------------------------------
def test_a_worker_thread_can_mesh_and_ctrl_c_still_interrupts(tmp_path):
    """gmsh 4.8's module sets SIGINT's handler on import and in finalize(), which Python allows
    in the main thread only: a dask worker meshes in a worker thread (it failed there with
    "signal only works in main thread"). Run in a fresh process, so that the first import of
    gmsh happens in the thread; then the main thread meshes and is still interruptible."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    code = """
import signal, threading
from morphofold.mesh import build_outline_mesh
kw = dict(length_x_um=6.0, width_y_um=4.0, target_side_um=1.0, layers=[("t", 1.0, 1)])
out = {}
def mesh():
    try:
        out["prisms"] = build_outline_mesh("ellipse", **kw).num_elements
    except Exception as exc:
        out["error"] = repr(exc)
threads = [threading.Thread(target=mesh) for _ in range(2)]
for t in threads: t.start()
for t in threads: t.join()
print(out)
assert "error" not in out, out
assert build_outline_mesh("ellipse", **kw).num_elements == out["prisms"]
assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
try:
    signal.raise_signal(signal.SIGINT)
except KeyboardInterrupt:
    print("interrupted")
"""
    root = Path(__file__).resolve().parents[2]
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=120,
                          env={**os.environ, "PYTHONPATH": str(root)})
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip().splitlines()[-1] == "interrupted"
