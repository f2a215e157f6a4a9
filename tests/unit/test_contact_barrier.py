"""The IPC barrier part (morphofold/contact/barrier.py, surface.py): its gradient and Hessian
against central differences, the collision-free step (CCD) of two sheets driven into each other
in one Newton update, the collision surface (boundary faces, bindings, mirror half)."""

from __future__ import annotations

import ipctk
import numpy as np
import pytest
from slab import slab_mesh

from morphofold.contact.barrier import BarrierSettings, BarrierTerm
from morphofold.contact.surface import CollisionSurface, binding_representatives, boundary_triangles
from morphofold.physics.terms import SubstepContext

GAP_UM = 0.05  # the sheets' facing surfaces, inside d̂ = 0.1 µm
DHAT_UM = 0.1


def two_sheets(gap_um: float, *, jitter: float = 0.0):
    """Two 1 µm slabs of 4 x 3 x 1 prism columns stacked in z, the upper one's basal face
    ``gap_um`` above the lower one's apical face and shifted in xy so that vertex-face and
    edge-edge pairs both occur. Returns (positions (N, 3), elements, N of the lower sheet)."""
    lower = slab_mesh(4, 3, 1, lx=2.0, ly=1.5, lz=1.0, jitter=jitter, seed=1)
    upper = slab_mesh(4, 3, 1, lx=2.0, ly=1.5, lz=1.0, jitter=jitter, seed=2)
    n = lower.num_nodes
    x_up = upper.positions_um + np.array([0.13, 0.07, 1.0 + gap_um])
    positions = np.concatenate([lower.positions_um, x_up])
    elements = np.concatenate([lower.elements, upper.elements + n])
    return positions, elements, n


def prepared(positions, elements, stiffness=1.0e3, bindings=np.zeros((0, 2), np.int64), symmetry=None):
    term = BarrierTerm(positions, elements, symmetry, BarrierSettings(activation_distance_um=DHAT_UM, stiffness=stiffness),
                       nodal_stiffness_pn_per_um=1.0)
    context = SubstepContext(positions, np.zeros((len(elements), 3, 3)), 1.0, {}, bindings, None)
    return term, term.prepare(context)


def test_boundary_of_a_slab_is_its_two_faces_and_rim():
    mesh = slab_mesh(4, 3, 2)  # 24 triangles per row, 2 rows: the middle triangles are inside
    tri = boundary_triangles(mesh.elements)
    rim_quads = 2 * (4 + 3) * 2  # rim edges x rows
    assert tri.shape == (2 * 24 + 2 * rim_quads, 3)
    # a closed surface: every edge in exactly two triangles
    e = np.sort(np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]]), axis=1)
    _, counts = np.unique(e, axis=0, return_counts=True)
    assert np.all(counts == 2)


def test_bound_nodes_are_welded_onto_their_master():
    rep = binding_representatives(np.array([[3, 7], [7, 9]]), 10)  # 9 -> 7 -> 3
    assert rep[9] == 3 and rep[7] == 3 and rep[3] == 3 and rep[0] == 0
    x, el, n = two_sheets(GAP_UM)
    apical = np.flatnonzero(np.isclose(x[:n, 2], 1.0))
    basal_up = n + np.flatnonzero(np.isclose(x[n:, 2], 1.0 + GAP_UM))
    binding = np.array([[apical[7], basal_up[7]]])
    free, bound = CollisionSurface(x, el, None), CollisionSurface(x, el, None, binding)
    assert bound.num_vertices == free.num_vertices - 1
    assert basal_up[7] not in bound.vertex_node


def test_half_mesh_surface_holds_its_mirror_image():
    mesh = slab_mesh(4, 3, 1, lx=2.0, ly=1.5)
    sym = np.isclose(mesh.positions_um[:, 1], 0.0)
    s = CollisionSurface(mesh.positions_um, mesh.elements, sym)
    on_line = int(sym.sum())
    assert s.num_vertices == 2 * mesh.num_nodes - on_line
    V = s.vertices(mesh.positions_um)
    assert V[:, 1].min() == pytest.approx(-1.5) and V[:, 1].max() == pytest.approx(1.5)
    assert not ipctk.has_intersections(s.mesh, V)
    # the whole slab [0, 2] x [-1.5, 1.5] x [0, 1]: closed, every edge in two triangles
    e = np.sort(np.concatenate([s.faces[:, [0, 1]], s.faces[:, [1, 2]], s.faces[:, [2, 0]]]), axis=1)
    _, counts = np.unique(e, axis=0, return_counts=True)
    assert np.all(counts == 2)


def _central_gradient(f, x, h):
    g = np.zeros_like(x)
    for i in range(x.size):
        e = np.zeros_like(x)
        e[i] = h
        g[i] = (f(x + e) - f(x - e)) / (2 * h)
    return g


def test_barrier_gradient_and_hessian_against_central_differences():
    x0, el, n = two_sheets(GAP_UM, jitter=0.2)
    _, part = prepared(x0, el)
    part.psd_projection = ipctk.PSDProjectionMethod.NONE  # the exact Hessian
    x = x0.reshape(-1)
    assert part.counts["barrier_pairs"] > 20  # at x_{n-1} = x0
    g = part.residual(x)
    assert part.active_pairs == part.counts["barrier_pairs"]  # vertex-face and edge-edge pairs across the gap
    active = np.flatnonzero(g)
    assert active.size > 30
    fd = _central_gradient(part.energy, x, 1e-6)
    scale = np.abs(g).max()
    assert np.abs(fd - g).max() < 1e-6 * scale
    # the tangent (assembled from its pair blocks) against differences of the residual
    t = part.tangent(x)
    K = np.zeros((x.size, x.size))
    np.add.at(K, (t.block_dofs[:, :, None], t.block_dofs[:, None, :]), t.blocks)
    K_fd = np.zeros_like(K)
    for i in active:
        e = np.zeros_like(x)
        e[i] = 1e-7
        K_fd[:, i] = (part.residual(x + e) - part.residual(x - e)) / 2e-7
    assert np.abs(K[:, active] - K_fd[:, active]).max() < 1e-5 * np.abs(K).max()
    assert np.allclose(K, K.T)


def test_projected_hessian_is_positive_semidefinite():
    x0, el, _ = two_sheets(GAP_UM, jitter=0.2)
    _, part = prepared(x0, el)
    t = part.tangent(x0.reshape(-1))
    K = np.zeros((x0.size, x0.size))
    np.add.at(K, (t.block_dofs[:, :, None], t.block_dofs[:, None, :]), t.blocks)
    w = np.linalg.eigvalsh(K)
    assert w.min() > -1e-9 * w.max()


def _assembled(t, n):
    K = np.zeros((n, n))
    np.add.at(K, (t.block_dofs[:, :, None], t.block_dofs[:, None, :]), t.blocks)
    return K


def test_exact_hessian_once_newton_has_settled():
    """The first tangent of a sub-step is projected; once the surface moves less than 1 % of the
    smallest distance between tangents (and the update was not cut) it is the exact Hessian, the
    derivative of the residual; a larger move, a CCD cut, or an exact update that did not
    contract give the projected one again."""
    x0, el, _ = two_sheets(GAP_UM, jitter=0.2)
    x = x0.reshape(-1)
    _, exact = prepared(x0, el)
    exact.psd_projection = ipctk.PSDProjectionMethod.NONE
    K_exact = _assembled(exact.tangent(x), x.size)
    _, part = prepared(x0, el)
    K_proj = _assembled(part.tangent(x), x.size)
    assert np.linalg.eigvalsh(K_exact).min() < -1e-3 * np.abs(K_exact).max()  # the exact one is indefinite
    d = part.min_distance_um(x)
    small = 1e-3 * d * np.random.default_rng(4).uniform(-1, 1, x.size)  # < 1 % of d per vertex
    x1 = x + small
    K1 = _assembled(part.tangent(x1), x.size)
    _, ref = prepared(x0, el)
    ref.psd_projection = ipctk.PSDProjectionMethod.NONE
    np.testing.assert_allclose(K1, _assembled(ref.tangent(x1), x.size), rtol=0, atol=1e-12 * np.abs(K1).max())
    assert part.exact_tangents == 1
    # the exact update did not contract (the same move again): projected
    K2 = _assembled(part.tangent(x1 + small), x.size)
    assert np.linalg.eigvalsh(K2).min() > -1e-9 * np.abs(K2).max() and part.exact_tangents == 1
    # a large move: projected; a CCD cut: projected
    x3 = x1 + small + 0.05 * d
    assert np.linalg.eigvalsh(_assembled(part.tangent(x3), x.size)).min() > -1e-9 * np.abs(K_proj).max()
    part.max_step_fraction(x3, np.tile([0.0, 0.0, -2.0], x.size // 3) * (np.arange(x.size) >= x.size // 2))
    assert part.ccd_cuts == 1
    part.tangent(x3 + 1e-4 * small)
    assert part.exact_tangents == 1


def test_mirror_pairs_map_back_with_the_reflection():
    """A node close to y = 0 meets its own mirror image: the barrier pushes it to y > 0, and the
    gradient and Hessian of the mapped energy still match central differences."""
    mesh = slab_mesh(4, 3, 1, lx=2.0, ly=1.5)
    sym = np.isclose(mesh.positions_um[:, 1], 0.0)
    x0 = mesh.positions_um.copy()
    row1 = np.isclose(x0[:, 1], 0.5)
    rng = np.random.default_rng(3)
    # the next row of nodes about 0.03 µm from the plane (0.06 µm from its mirror image); all
    # nodes off the plane moved a little, so that no edge is parallel to its mirror image and no
    # closest point sits on a boundary between distance types (the active set changes there)
    x0[row1, 1] = 0.03 + 0.005 * rng.uniform(-1, 1, int(row1.sum()))
    off = ~sym
    x0[off] += 0.02 * rng.uniform(-1, 1, (int(off.sum()), 3)) * np.array([1, 0, 1])
    _, part = prepared(x0, mesh.elements, symmetry=sym)
    part.psd_projection = ipctk.PSDProjectionMethod.NONE
    x = x0.reshape(-1)
    g = part.residual(x).reshape(-1, 3)
    assert np.all(g[row1, 1] < 0)  # dB/dy < 0: the force -dB/dy pushes away from the plane
    fd = _central_gradient(part.energy, x, 1e-7)
    assert np.abs(fd - g.reshape(-1)).max() < 1e-6 * np.abs(g).max()
    t = part.tangent(x)
    K = np.zeros((x.size, x.size))
    np.add.at(K, (t.block_dofs[:, :, None], t.block_dofs[:, None, :]), t.blocks)
    i = 3 * np.flatnonzero(row1)[1] + 1
    e = np.zeros_like(x)
    e[i] = 1e-8
    col = (part.residual(x + e) - part.residual(x - e)) / 2e-8
    assert np.abs(K[:, i] - col).max() < 1e-5 * np.abs(K[:, i]).max()


def test_collision_free_step_cuts_an_update_that_drives_the_sheets_through_each_other():
    """One Newton update moves the upper sheet 2 µm down, through the lower one: the CCD step
    fraction stops it before contact (TightInclusion's conservative 0.8 of the time of impact),
    the cut iterate is intersection-free, the full one is not."""
    x0, el, n = two_sheets(0.5)
    _, part = prepared(x0, el)
    du = np.zeros_like(x0)
    du[n:, 2] = -2.0  # the 0.5 µm gap closes at alpha = 0.25
    x, u = x0.reshape(-1), du.reshape(-1)
    alpha = part.max_step_fraction(x, u)
    assert 0.8 * 0.25 * (1 - 1e-3) < alpha < 0.25
    assert part.ccd_cuts == 1
    mesh = part.surface.mesh
    assert ipctk.has_intersections(mesh, part.surface.vertices(x + u))
    cut = x + alpha * u
    assert not ipctk.has_intersections(mesh, part.surface.vertices(cut))
    assert part.min_distance_um(cut) == pytest.approx(0.5 - 2.0 * alpha, rel=1e-6)
    assert part.max_step_fraction(x, 0.2 * u) == 1.0  # an update that stops short is not cut


def test_auto_stiffness_follows_ipc_rule():
    x0, el, _ = two_sheets(0.5)
    term = BarrierTerm(x0, el, None, BarrierSettings(activation_distance_um=DHAT_UM), nodal_stiffness_pn_per_um=50.0)
    assert term.stiffness == pytest.approx(50.0 / DHAT_UM**2, rel=1e-9)
    assert term.max_stiffness == pytest.approx(100 * term.stiffness)
    k = term.stiffness
    eps2 = (1e-9 * term.bbox_diagonal_um) ** 2
    term.raise_stiffness(0.5 * eps2, 0.4 * eps2)  # below IPC's ε and still closing: doubles
    assert term.stiffness == pytest.approx(2 * k)
    term.raise_stiffness(0.4 * eps2, 0.5 * eps2)  # opening again: stays
    assert term.stiffness == pytest.approx(2 * k)


def test_barrier_table_in_the_scenario():
    from pydantic import ValidationError

    from morphofold.config.schema.contact import ContactSection

    on = ContactSection.model_validate({"barrier": True})
    assert on.barrier_on and on.any and on.barrier.stiffness == "auto" and on.barrier.activation_distance_um is None
    assert not ContactSection.model_validate({}).any
    set_ = ContactSection.model_validate({"barrier": {"stiffness": 1000, "activation_distance_um": 0.2}})
    assert set_.barrier.stiffness == 1000.0 and set_.barrier.activation_distance_um == 0.2
    for bad in ({"stiffness": -1.0}, {"stiffness": "soft"}, {"activation_distance_um": 0.0}, {"dhat": 0.1}):
        with pytest.raises(ValidationError):
            ContactSection.model_validate({"barrier": bad})


def test_with_the_barrier_a_binding_must_leave_the_welded_surface_clean():
    """Adhesion beside the barrier: the facing apical nodes of two slabs 0.3 µm apart bind (the
    welded surface stays intersection-free), and a candidate whose move the surface test refuses
    is not bound."""
    from morphofold.analysis.intersections import FrameIntersections
    from morphofold.config.schema.contact import ContactSection
    from morphofold.contact.binding import bind_pairs
    from morphofold.contact.model import ADHESION_KEY, ContactModel
    from morphofold.physics.prism import reference_quadrature
    from morphofold.state import TissueState
    from tests.contact_meshes import facing_slabs

    mesh = facing_slabs(3, 3, 1, lx=6.0, ly=6.0, lz=2.0, gap_um=0.3)
    vol_q, dN_dX = reference_quadrature(mesh.positions_um[mesh.elements])
    from morphofold.constraints import DofConstraints

    reduced = DofConstraints(mesh.num_dofs).reduce()
    model = ContactModel(mesh, ContactSection(adhesion=True, barrier=True), reduced, dN_dX, vol_q.sum(axis=1))
    state = model.before_step(None, TissueState.initial(mesh.positions_um, mesh.num_elements), 1.0)
    pairs = state.extras[ADHESION_KEY]
    assert pairs.shape == (16, 2)  # the 4 x 4 facing apical nodes
    assert not FrameIntersections.of_mesh(mesh).intersects(state.positions_um, state.extras)
    candidates = pairs[:3]
    x, none = bind_pairs(mesh.positions_um, candidates, np.ones(mesh.num_nodes, bool), model._node_elements,
                         model._elements, dN_dX, None, admissible=lambda x, accepted: False)
    assert none.shape == (0, 2) and x is mesh.positions_um


def _per_pair_tangent(part, x, psd):
    """Sᵀ H S assembled pair by pair from ipctk's 12 x 12 pair Hessians (dense, (3N, 3N))."""
    V, collisions = part._active(x)
    mesh, surface, potential = part.surface.mesh, part.surface, part._potential()
    K = np.zeros((x.size, x.size))
    for k in range(len(collisions)):
        c = collisions[k]
        ids = np.asarray(c.vertex_ids(mesh.edges, mesh.faces), np.int64)
        ids = ids[ids >= 0]
        H = potential.hessian(c, c.dof(V, mesh.edges, mesh.faces), psd)
        sign = surface.vertex_sign[ids].reshape(-1)
        d = surface.vertex_dofs[ids].reshape(-1)
        np.add.at(K, (d[:, None], d[None, :]), H * sign[:, None] * sign[None, :])
    return K


@pytest.mark.parametrize("psd", [ipctk.PSDProjectionMethod.CLAMP, ipctk.PSDProjectionMethod.NONE])
@pytest.mark.parametrize("scene", ["two_sheets", "mirror"])
def test_tangent_from_the_global_hessian_equals_the_pair_by_pair_sum(scene, psd):
    """The tangent's 2 x 2 blocks from ipctk's global Hessian (``hessian_blocks``) assemble to
    the sum of the pairs' 12 x 12 blocks, on two sheets and on a half mesh whose nodes meet their
    mirror images (a DOF repeated within a pair)."""
    if scene == "two_sheets":
        positions, elements, _ = two_sheets(GAP_UM, jitter=0.1)
        _, part = prepared(positions, elements)
        x = positions.reshape(-1)
    else:
        mesh = slab_mesh(4, 3, 1, lx=2.0, ly=1.5)
        sym = np.isclose(mesh.positions_um[:, 1], 0.0)
        x0 = mesh.positions_um.copy()
        row1 = np.isclose(x0[:, 1], 0.5)
        x0[row1, 1] = 0.03 + 0.005 * np.random.default_rng(3).uniform(-1, 1, int(row1.sum()))
        _, part = prepared(x0, mesh.elements, symmetry=sym)
        x = x0.reshape(-1)
    part.psd_projection = psd
    t = part.tangent(x)
    assert part.active_pairs > 10 and t.block_dofs.shape[1] == 2
    K = np.zeros((x.size, x.size))
    np.add.at(K, (t.block_dofs[:, :, None], t.block_dofs[:, None, :]), t.blocks)
    reference = _per_pair_tangent(part, x, psd)
    assert np.abs(reference).max() > 0
    np.testing.assert_allclose(K, reference, rtol=0, atol=1e-12 * np.abs(reference).max())


@pytest.mark.parametrize("gap_um", [GAP_UM, 0.5])
def test_step_fraction_without_ccd_for_small_updates_equals_the_ccd(gap_um):
    """Updates small against the gap to the floor skip the CCD (``SURE_CLEARANCE_FRACTION``):
    for random updates from 1e-6 to 1 µm, pairs active (0.05 µm gap) or not (0.5 µm), the step
    fraction is IPC's collision-free step size of the same update, skipped or not."""
    from morphofold.contact import barrier

    x0, el, n = two_sheets(gap_um, jitter=0.1)
    _, part = prepared(x0, el)
    x = x0.reshape(-1)
    rng = np.random.default_rng(7)
    nearest = min(part.min_distance_um(x), DHAT_UM)
    floor = barrier.FRACTION_TO_BOUNDARY * nearest
    skipped = cut = 0
    for scale in np.logspace(-6, 0, 25):
        u = scale * rng.uniform(-1, 1, x.size)
        u.reshape(-1, 3)[n:, 2] -= scale  # the upper sheet towards the lower one
        V0, V1 = part.surface.vertices(x), part.surface.vertices(x + u)
        ccd = ipctk.compute_collision_free_stepsize(part.surface.mesh, V0, V1, floor, None, barrier._NARROW_PHASE_CCD)
        alpha = part.max_step_fraction(x, u)
        assert alpha == ccd
        skipped += 2 * np.linalg.norm(V1 - V0, axis=1).max() <= barrier.SURE_CLEARANCE_FRACTION * (nearest - floor)
        cut += alpha < 1.0
    assert skipped >= 5 and cut >= 3  # both branches taken, and the CCD cut some updates


def test_active_set_from_kept_candidates_equals_ipcs_own_build():
    """The active set at iterates within the candidates' margin of where they were built is IPC's
    own (the same pairs, smallest distance, energy and gradient), and past the margin the
    candidates are rebuilt."""
    from morphofold.contact import barrier

    x0, el, _ = two_sheets(GAP_UM, jitter=0.1)
    _, part = prepared(x0, el)
    x = x0.reshape(-1)
    part.energy(x)
    kept = part._broad_phase[1]
    rng = np.random.default_rng(11)
    margin = barrier.CANDIDATE_MARGIN_FRACTION * DHAT_UM
    reused = []
    for step in (0.2, 0.5, 0.9, 3.0):
        xi = x + step * margin / np.sqrt(3) * rng.uniform(-1, 1, x.size)  # no vertex moves more than step x margin
        e = part.energy(xi)
        V = part.surface.vertices(xi)
        moved = np.linalg.norm(V - part.surface.vertices(x), axis=1).max()
        reused.append(part._broad_phase[1] is kept)
        assert reused[-1] == (moved <= margin)
        own = ipctk.NormalCollisions()
        own.build(part.surface.mesh, V, DHAT_UM)
        assert len(own) == part.active_pairs > 10
        assert part.min_distance_um(xi) ** 2 == pytest.approx(own.compute_minimum_distance(part.surface.mesh, V),
                                                              rel=1e-14)
        potential = part._potential()
        assert e == pytest.approx(potential(own, part.surface.mesh, V), rel=1e-12)
        g_own = part.surface.to_full(potential.gradient(own, part.surface.mesh, V))
        np.testing.assert_allclose(part.residual(xi), g_own, rtol=0, atol=1e-12 * np.abs(g_own).max())
    assert reused == [True, True, True, False]
