"""Growth sources through the whole step (spec section 2.4, eq. 15): grid maps, phases, clones,
pinning, rings, volume scaling and z-ranges, on free slabs where the answer is analytic."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.spatial import ConvexHull
from slab import SuperLUSolver, slab_mesh
from test_growth_analytic import TIGHT, procrustes_residual, support_321

from morphofold.bespoke.engine import BespokeEngine
from morphofold.growth import (
    GridGrowth,
    GrowthContext,
    GrowthMap,
    GrowthPinning,
    RingGrowth,
    ScaledGrowth,
    UniformGrowth,
    clone_mask,
)
from morphofold.growth.grid import relative_z_mask
from morphofold.growth.pinning import PINNED_AT_KEY, PINNED_REL_POSITIONS_KEY
from morphofold.growth.ring import ring_profile
from morphofold.mesh.prism_mesh import PrismMesh
from morphofold.physics.growth_kinematics import rotation_z
from morphofold.simulation.stepper import advance
from morphofold.state import TissueState

E_PA, NU = 100.0, 0.3
H = 3600.0


def run(model, state, steps, dt):
    for _ in range(steps):
        state, _ = advance(model, state, dt, linear_solver=SuperLUSolver(), options=TIGHT)
    return state


def free_model(mesh, sources, updaters=()):
    X = mesh.positions_um
    lo, hi = X.min(axis=0), X.max(axis=0)

    def node_at(x, y):
        return int(np.argmin(np.linalg.norm(X - np.array([x, y, lo[2]]), axis=1)))

    support = (node_at(lo[0], lo[1]), node_at(hi[0], lo[1]), node_at(lo[0], hi[1]))  # isostatic 3-2-1
    return BespokeEngine(mesh, youngs_modulus_pa=E_PA, poisson_ratio=NU, constraints=support_321(mesh, support),
                       growth_sources=sources, state_updaters=updaters)


def all_elements(mesh):
    return np.ones(mesh.num_elements, bool)


def test_constant_map_equals_uniform_growth():
    mesh = slab_mesh(3, 3, 2, lx=6.0, ly=4.0, lz=2.0, jitter=0.2)
    rates, angle = (0.08, 0.03, 0.02), 20.0
    s0 = TissueState.initial(mesh.positions_um, mesh.num_elements)
    uni = run(free_model(mesh, [UniformGrowth(rates, angle, 0.0, 1e9, all_elements(mesh))]), s0, 3, H)
    gm = GrowthMap.constant(rates, angle, shape=(7, 5))
    grid = run(free_model(mesh, [GridGrowth(gm, 0.0, 1e9, all_elements(mesh))]), s0, 3, H)
    assert np.abs(grid.growth_gradients - uni.growth_gradients).max() < 1e-12
    assert np.abs(grid.positions_um - uni.positions_um).max() < 1e-10
    step = run(free_model(mesh, [GridGrowth(gm, 0.0, 1e9, all_elements(mesh), interpolation="step")]), s0, 3, H)
    assert np.abs(step.growth_gradients - uni.growth_gradients).max() < 1e-12


def test_map_orientation_rotates_the_growth_axes_of_a_free_slab():
    mesh = slab_mesh(3, 3, 2, lx=6.0, ly=4.0, lz=2.0, jitter=0.2)
    rates = np.array([0.25, 0.05, 0.0])
    gm = GrowthMap.constant(rates, 30.0, shape=(4, 4))
    model = free_model(mesh, [GridGrowth(gm, 0.0, 1e9, all_elements(mesh))])
    # one step, one sub-step: the elements start unrotated, so Fg is the analytic tensor exactly
    state, report = advance(model, TissueState.initial(mesh.positions_um, mesh.num_elements), H,
                            linear_solver=SuperLUSolver(), options=TIGHT)
    assert report.substeps == 1
    Rg = rotation_z(np.radians(30.0))
    expected = Rg @ np.diag(np.exp(rates)) @ Rg.T
    assert np.abs(state.growth_gradients - expected).max() < 1e-12
    # final shape = Fg X (up to the rigid motion the isostatic support allows), stress free
    assert procrustes_residual(state.positions_um, mesh.positions_um @ expected.T) < 1e-8 * 6.0
    assert np.abs(model.fields(state.positions_um, state.growth_gradients).cauchy_stress_pa).max() < 1e-8 * E_PA
    # the longest material line of a circle is stretched at 30 degrees: eigenvector of Fg Fg^T
    w, v = np.linalg.eigh((expected @ expected.T)[:2, :2])
    assert np.degrees(np.arctan2(v[1, -1], v[0, -1])) % 180 == pytest.approx(30.0, abs=1e-9)


def test_phases_follow_their_windows_and_the_early_phase_only_pattern():
    """Fig. S6A: one map for the first 2 h, then uniform growth; Fg is the ordered product."""
    mesh = slab_mesh(2, 2, 1, lx=4.0, ly=4.0, lz=1.0)
    early = GrowthMap.constant((0.2, 0.05, 0.0), 0.0)  # along the support axes: no rigid rotation
    sources = [GridGrowth(early, 0.0, 2 * H, all_elements(mesh)),
               UniformGrowth((0.05, 0.05, 0.0), 0.0, 2 * H, 1e9, all_elements(mesh))]
    model = free_model(mesh, sources)
    s2 = run(model, TissueState.initial(mesh.positions_um, mesh.num_elements), 2, 0.75 * H)
    assert np.abs(s2.growth_gradients - np.diag(np.exp([0.2 * 1.5, 0.05 * 1.5, 0.0]))).max() < 1e-12
    # the next step straddles the switch (1.5 h .. 2.25 h): 0.5 h early map, 0.25 h uniform
    state = run(model, s2, 2, 0.75 * H)
    g_early = np.diag(np.exp([0.2 * 2, 0.05 * 2, 0.0]))
    g_late = np.diag(np.exp([0.05 * 1, 0.05 * 1, 0.0]))
    assert np.abs(state.growth_gradients - g_late @ g_early).max() < 1e-12


def two_blocks():
    """Two disconnected 4 x 4 x 1 µm slabs at x in [0, 4] and [10, 14]."""
    a = slab_mesh(2, 2, 1, lx=4.0, ly=4.0, lz=1.0)
    shift = np.array([10.0, 0.0, 0.0])
    n = a.num_nodes
    return PrismMesh(
        positions_um=np.vstack([a.positions_um, a.positions_um + shift]),
        elements=np.vstack([a.elements, a.elements + n]),
        node_surface=np.concatenate([a.node_surface] * 2),
        node_on_circumference=np.concatenate([a.node_on_circumference] * 2),
        node_on_symmetry_line=np.concatenate([a.node_on_symmetry_line] * 2),
        element_layer=np.concatenate([a.element_layer] * 2),
        layer_names=a.layer_names,
        element_compartment=np.concatenate([a.element_compartment] * 2),
        compartment_names=a.compartment_names,
        element_placement=np.concatenate([a.element_placement] * 2),
        node_columns=np.vstack([a.node_columns, a.node_columns + n]),
        source="two blocks",
    ).check(), n


def test_clone_grows_its_volume_by_the_multiplier_relative_to_its_surroundings():
    mesh, n = two_blocks()
    # 3-2-1 support of each block (nodes 0, 2, 6 of a 2 x 2 slab: (0,0), (4,0), (0,4) at z = 0)
    cons = support_321(mesh, (0, 2, 6))
    X = mesh.positions_um
    for k in (3 * (n + 0) + i for i in range(3)):
        cons = cons.fix([k], X.reshape(-1)[[k]])
    cons = cons.fix([3 * (n + 2) + 1, 3 * (n + 2) + 2], X[n + 2, 1:]).fix([3 * (n + 6) + 2], X[n + 6, 2])
    rates, m, hours = (0.05, 0.05, 0.02), 3.0, 4.0
    clone = clone_mask(X, mesh.elements, (12.0, 2.0), 3.5)
    assert clone.sum() == mesh.num_elements // 2 and np.all(clone[mesh.num_elements // 2:])
    base = UniformGrowth(rates, 0.0, 0.0, 1e9, all_elements(mesh))
    model = BespokeEngine(mesh, youngs_modulus_pa=E_PA, poisson_ratio=NU, constraints=cons,
                        growth_sources=[ScaledGrowth(base, clone, m, 0.0, 1e9)])
    state = run(model, TissueState.initial(X, mesh.num_elements), 4, hours * H / 4)
    x = state.positions_um
    v_out = ConvexHull(x[:n]).volume / ConvexHull(X[:n]).volume
    v_clone = ConvexHull(x[n:]).volume / ConvexHull(X[n:]).volume
    total = sum(rates) * hours
    assert v_out == pytest.approx(np.exp(total), rel=1e-9)
    assert v_clone / v_out == pytest.approx(np.exp((m - 1.0) * total), rel=1e-9)


def test_clone_window_limits_the_extra_growth():
    mesh = slab_mesh(2, 2, 1, lx=4.0, ly=4.0, lz=1.0)
    base = UniformGrowth((0.1, 0.0, 0.0), 0.0, 0.0, 1e9, all_elements(mesh))
    clone = ScaledGrowth(base, all_elements(mesh), 4.0, 0.5 * H, 1.0 * H)  # extra only in half of the step
    ctx = GrowthContext(0.0, 2 * H, mesh.num_elements, np.zeros((mesh.num_elements, 2)))
    planar = clone.growth(ctx)
    exponent = planar.rates_per_s[:, 0] * planar.duration_s
    assert np.allclose(exponent, 0.1 * 2 + (4.0 - 1.0) * 0.1 * 0.5, rtol=1e-14)


def linear_map():
    u = np.linspace(0, 1, 5)[:, None] * np.ones((1, 4))
    v = np.ones((5, 1)) * np.linspace(0, 1, 4)[None, :]
    return GrowthMap(np.stack([0.02 + 0.1 * u, 0.01 + 0.03 * v, 0 * u], -1), 40 * u - 10 * v)


def test_pinned_positions_follow_material_points():
    mesh = slab_mesh(4, 3, 1, lx=8.0, ly=5.0, lz=1.0, jitter=0.2)
    gm = linear_map()
    mask = all_elements(mesh)
    pinned_src = GridGrowth(gm, 0.0, 1e9, mask, pinned=True)
    current_src = GridGrowth(gm, 0.0, 1e9, mask)
    pinning = GrowthPinning(times_s=(5 * H,))
    model = free_model(mesh, [pinned_src], [pinning])
    s0 = pinning.before_step(model, TissueState.initial(mesh.positions_um, mesh.num_elements), H)
    rel0 = model.element_centres_relative(mesh.positions_um)
    assert np.array_equal(s0.extras[PINNED_REL_POSITIONS_KEY], rel0) and s0.extras[PINNED_AT_KEY][0] == 0.0

    # move the tissue rigidly (rotation by 30 degrees about z, and a shift): the bounding box changes
    R = rotation_z(np.radians(30.0))
    moved_x = mesh.positions_um @ R.T + np.array([3.0, -2.0, 1.0])
    moved = TissueState(2 * H, 2, moved_x, s0.growth_gradients, s0.extras)
    moved = pinning.before_step(model, moved, H)  # no pin time due: pins kept
    assert moved.extras is s0.extras

    def rates(src, state):
        ctx = GrowthContext(state.time_s, state.time_s + H, mesh.num_elements,
                            model.element_centres_relative(state.positions_um),
                            pinned_centres_rel=state.extras.get(PINNED_REL_POSITIONS_KEY))
        g = src.growth(ctx)
        return g.rates_per_s, g.orientation_rad

    r0, a0 = rates(pinned_src, s0)
    r1, a1 = rates(pinned_src, moved)
    assert np.array_equal(r0, r1) and np.array_equal(a0, a1)  # same material point, same rates
    rc, _ = rates(current_src, moved)
    assert np.abs(rc - r0).max() > 1e-6  # unpinned, the moved tissue reads the map elsewhere

    # at the pin time the pins are retaken on the current configuration
    later = pinning.before_step(model, TissueState(5 * H, 5, moved_x, s0.growth_gradients, moved.extras), H)
    assert later.extras[PINNED_AT_KEY][0] == 5 * H
    assert np.array_equal(later.extras[PINNED_REL_POSITIONS_KEY], model.element_centres_relative(moved_x))
    # without pins, a pinned source refuses to guess
    with pytest.raises(ValueError, match="GrowthPinning"):
        pinned_src.growth(GrowthContext(0.0, H, mesh.num_elements, rel0))


def test_pinned_map_through_the_stepper_matches_its_pins():
    """The stepper hands the pins to the sources: a pinned run grows by the pinned rates."""
    mesh = slab_mesh(3, 3, 1, lx=6.0, ly=4.0, lz=1.0, jitter=0.2)
    gm = linear_map()
    pinning = GrowthPinning()
    model = free_model(mesh, [GridGrowth(gm, 0.0, 1e9, all_elements(mesh), pinned=True)], [pinning])
    s1 = run(model, TissueState.initial(mesh.positions_um, mesh.num_elements), 1, H)
    assert np.array_equal(s1.extras[PINNED_REL_POSITIONS_KEY], model.element_centres_relative(mesh.positions_um))
    s2 = run(model, s1, 1, H)
    assert np.array_equal(s2.extras[PINNED_REL_POSITIONS_KEY], s1.extras[PINNED_REL_POSITIONS_KEY])
    # with the pins of t = 0, the grown element 0 equals a fresh run of a uniform source with its rates
    r, a = GridGrowth(gm, 0, 1e9, all_elements(mesh)).rates_and_angles(s1.extras[PINNED_REL_POSITIONS_KEY])
    assert np.linalg.det(s2.growth_gradients) == pytest.approx(np.exp(2 * r.sum(axis=1)), rel=1e-12)


def test_ring_profile_and_source():
    d = np.array([0.0, 2.0, 3.0, 4.0, 5.0, 9.0])
    assert np.allclose(ring_profile(d, 2.0, 6.0), [1.0, 1.0, 0.75, 0.5, 0.25, 0.0], atol=1e-15)
    E = 4
    centres = np.array([[0.0, 0.0, 0.0], [3.0, 4.0, 1.0], [10.0, 0.0, 0.0], [6.0, 0.0, 0.0]])
    ring = RingGrowth((0.0, 0.0), 2.0, 8.0, (0.06, 0.03, 0.0), 15.0, 0.0, H, np.ones(E, bool))
    g = ring.growth(GrowthContext(0.0, 2 * H, E, np.zeros((E, 2)), element_centres_um=centres))
    assert np.allclose(g.rates_per_s[:, 0] * H, [0.06, 0.06 * 0.5, 0.0, 0.06 * (2 / 6)], atol=1e-15)
    assert np.all(g.duration_s == H) and np.allclose(g.orientation_rad, np.radians(15.0))


def test_volume_field_scales_rates_and_z_range_selects_elements():
    mesh = slab_mesh(2, 2, 4, lx=4.0, ly=4.0, lz=4.0)
    zmask = relative_z_mask(mesh.positions_um, mesh.elements, (0.5, 1.0))
    zc = mesh.positions_um[mesh.elements, 2].mean(axis=1)
    assert np.array_equal(zmask, zc >= 2.0) and zmask.sum() == mesh.num_elements // 2
    vol = np.array([[1.0, 1.0], [3.0, 3.0]])  # larger cells on the right
    norm = vol / vol.mean()
    src = GridGrowth(GrowthMap.constant((0.1, 0.05, 0.0), 0.0), 0.0, 1e9, zmask, volume_field=norm, scale=0.5)
    rel = np.array([[0.0, 0.3], [1.0, 0.3], [0.5, 0.9]])
    r, _ = src.rates_and_angles(rel)
    assert np.allclose(r[:, 0], 0.5 * 0.1 * np.array([0.5, 1.5, 1.0]), atol=1e-15)
    iso = dataclasses.replace(src, isotropic=True, volume_field=None, scale=1.0)
    r2, a2 = iso.rates_and_angles(rel)
    assert np.allclose(r2[:, :2], 0.075) and np.all(a2 == 0.0)


def test_shipped_z_only_map_grows_a_free_slab_in_z_only(tf_data):
    from morphofold.growth import read_growth_map

    gm = read_growth_map(tf_data / "growth_maps" / "Growth48-64hr-zOnly")
    mesh = slab_mesh(3, 3, 2, lx=6.0, ly=4.0, lz=2.0)
    src = GridGrowth(gm, 0.0, 1e9, all_elements(mesh))
    model = free_model(mesh, [src])
    state, _ = advance(model, TissueState.initial(mesh.positions_um, mesh.num_elements), H,
                       linear_solver=SuperLUSolver(), options=TIGHT)
    rz = src.rates_and_angles(model.element_centres_relative(mesh.positions_um))[0][:, 2]  # (E,) 1/h
    assert rz.min() > 0
    expected = np.zeros((mesh.num_elements, 3, 3))
    expected[:, 0, 0] = expected[:, 1, 1] = 1.0
    expected[:, 2, 2] = np.exp(rz * 1.0)
    assert np.abs(state.growth_gradients - expected).max() < 1e-12
