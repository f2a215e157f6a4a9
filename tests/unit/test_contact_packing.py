"""Packing potential (spec 2.6.1, eq. 24-26): force law, threshold grid, pair search, Jacobian."""

from __future__ import annotations

import numpy as np

from morphofold.bespoke.engine import BespokeEngine
from morphofold.config.schema.contact import ContactSection
from morphofold.constraints import DofConstraints
from morphofold.contact.packing import (
    element_sharing_keys,
    find_close_pairs,
    local_side_length_grid,
    packing_forces_and_blocks,
    packing_thresholds,
)
from tests.contact_meshes import facing_slabs
from tests.slab import slab_mesh


def test_force_law_follows_eq_24_25():
    # two nodes on the x axis, Δ = 1 µm, <m> = 2 pN, s_sat = 5, d0 = 0.6 Δ
    for d, expected in [(0.6, 1.0), (0.0, 2.0 / (1 + np.exp(-6.0))), (1.0, 2.0 / (1 + np.exp(4.0)))]:
        x = np.array([[d, 0, 0], [0.0, 0, 0]])
        if d == 0.0:
            x[0, 0] = 1e-12
        f, _ = packing_forces_and_blocks(x, np.array([[0, 1]]), np.array([2.0]), np.array([1.0]), 5.0, 0.6)
        np.testing.assert_allclose(f[0], [expected, 0, 0], rtol=1e-9)  # repulsive, along e_i


def test_force_blocks_match_central_differences():
    rng = np.random.default_rng(3)
    x = rng.uniform(0, 1, (6, 3))
    pairs = np.array([[0, 1], [2, 3], [4, 5], [0, 5]])
    amp, thr = rng.uniform(1, 3, 4), rng.uniform(0.8, 1.5, 4)
    f, B = packing_forces_and_blocks(x, pairs, amp, thr, 5.0, 0.6)
    h = 1e-6
    for p, (i, j) in enumerate(pairs):
        for k in range(3):
            xp, xm = x.copy(), x.copy()
            xp[i, k] += h
            xm[i, k] -= h
            fd = (packing_forces_and_blocks(xp, pairs, amp, thr, 5.0, 0.6)[0][p]
                  - packing_forces_and_blocks(xm, pairs, amp, thr, 5.0, 0.6)[0][p]) / (2 * h)
            np.testing.assert_allclose(B[p][:, k], fd, rtol=1e-6, atol=1e-9 * np.abs(B[p]).max())


def test_threshold_grid_scales_with_the_side_length():
    mesh = slab_mesh(10, 5, 1, lx=20.0, ly=10.0, lz=2.0)
    values, lo, span = local_side_length_grid(mesh.positions_um, mesh.elements)
    # in-plane sides of the structured slab: 2, 2 and 2 sqrt 2 µm (two triangles per 2 µm square)
    np.testing.assert_allclose(values, (4 + 2 * np.sqrt(2)) / 3 * np.ones(50), rtol=1e-12)
    grown = mesh.positions_um * np.array([2.0, 2.0, 1.0])  # the tissue doubles in-plane
    np.testing.assert_allclose(packing_thresholds(grown, mesh.elements, 0.4),
                               0.4 * 2 * (4 + 2 * np.sqrt(2)) / 3, rtol=1e-12)
    np.testing.assert_allclose(span, [20, 10])
    np.testing.assert_allclose(lo, [0, 0])


def _brute_force_pairs(x, groups, thr, elements):
    share = set()
    for el in elements:
        for a in el:
            for b in el:
                share.add((min(a, b), max(a, b)))
    out = set()
    for g in groups:
        for a in g:
            for b in g:
                if a < b and (a, b) not in share and np.linalg.norm(x[a] - x[b]) < 0.5 * (thr[a] + thr[b]):
                    out.add((a, b))
    return out


def test_pair_search_equals_brute_force_and_skips_shared_elements():
    mesh = slab_mesh(6, 4, 1, lx=6.0, ly=4.0, lz=1.0, jitter=0.3, seed=1)
    x = mesh.positions_um.copy()
    # fold the apical surface of the right half back over the left half (1.3 µm above it)
    top = mesh.node_surface == 1
    right = top & (x[:, 0] > 3.0)
    x[right, 0] = 6.0 - x[right, 0]
    x[right, 2] += 0.3
    thr = np.full(mesh.num_nodes, 1.0)
    groups = [np.flatnonzero(mesh.node_surface == 1), np.flatnonzero(mesh.node_surface == 0)]
    pairs, d = find_close_pairs(x, groups, thr, element_sharing_keys(mesh.elements, mesh.num_nodes))
    assert {tuple(p) for p in pairs.tolist()} == _brute_force_pairs(x, groups, thr, mesh.elements)
    assert pairs.shape[0] > 5 and np.all(np.diff(d) >= 0)


def test_assembled_packing_tangent_is_the_derivative_of_the_residual():
    # the whole step residual with packing (elastic + drag + pairs), reduced with the model's
    # constraints: its tangent against central differences
    mesh = facing_slabs(3, 2, 1, lx=3.0, ly=2.0, lz=1.0, gap_um=0.3, shift_xy=(0.25, 0.15))
    settings = ContactSection(packing={"force_per_volume_pa_per_um": 200.0})
    model = BespokeEngine(mesh, youngs_modulus_pa=100.0, poisson_ratio=0.3, apical_viscosity_pa_s_per_um=10.0,
                        constraints=DofConstraints(mesh.num_dofs).fix([0, 1, 2], mesh.positions_um[0]),
                        contact=settings)
    fg = np.tile(np.eye(3), (mesh.num_elements, 1, 1))
    problem = model.substep_system(mesh.positions_um, fg, 60.0)
    assert problem.packing is not None and problem.packing.num_pairs >= 6
    red = problem.reduced
    x0 = red.enforce(mesh.positions_um.reshape(-1) + 0.02 * np.random.default_rng(0).standard_normal(mesh.num_dofs))
    ev = problem.evaluate(x0, with_matrix=True)
    K = ev.matrix.toarray()
    h = 1e-6
    fd = np.zeros_like(K)
    for k in range(red.num_reduced):
        dx = np.zeros(red.num_reduced)
        dx[k] = h
        rp = problem.evaluate(x0 + red.expand_increment(dx), with_matrix=False).residual
        rm = problem.evaluate(x0 - red.expand_increment(dx), with_matrix=False).residual
        fd[:, k] = (rp - rm) / (2 * h)
    scale = np.abs(K).max()
    np.testing.assert_allclose(K, fd, rtol=1e-6, atol=1e-7 * scale)
    # the pair blocks are there: they couple the two slabs, which share no element
    n_a = mesh.num_nodes // 2
    cross = red.dof_map[3 * n_a:][red.dof_map[3 * n_a:] >= 0]
    own = red.dof_map[: 3 * n_a][red.dof_map[: 3 * n_a] >= 0]
    assert np.abs(K[np.ix_(own, cross)]).max() > 1e-3 * scale
    assert model.assembler.matrix(np.zeros((mesh.num_elements, 18, 18))).nnz < ev.matrix.nnz


def test_pair_scatter_equals_a_dense_reduction_inside_and_outside_the_element_pattern():
    from morphofold.bespoke.assembly import BlockScatter, ReducedAssembler, pair_dofs
    from morphofold.constraints import standard_constraints

    mesh = facing_slabs(2, 2, 1, lx=2.0, ly=2.0, lz=1.0, gap_um=0.5)
    red = standard_constraints(mesh, symmetry_y_fixed=False).fix([5], mesh.positions_um[1, 2]).reduce()
    asm = ReducedAssembler(mesh.elements, red)
    rng = np.random.default_rng(7)
    K_e = rng.standard_normal((mesh.num_elements, 18, 18))
    diag = rng.uniform(1, 2, mesh.num_dofs)
    n_a = mesh.num_nodes // 2
    N = np.zeros((mesh.num_dofs, red.num_reduced))  # eq. (29) with fixed DOFs dropped
    keep = red.dof_map >= 0
    N[np.flatnonzero(keep), red.dof_map[keep]] = 1.0
    for pairs in (np.array([[0, 1], [1, 4]]), np.array([[0, n_a + 0], [4, n_a + 4], [1, 2]])):
        blocks = rng.standard_normal((len(pairs), 6, 6))
        scatter = BlockScatter(asm, [pair_dofs(pairs)])
        K_full = np.zeros((mesh.num_dofs, mesh.num_dofs))
        for p, (i, j) in enumerate(pairs):
            d = np.r_[3 * i: 3 * i + 3, 3 * j: 3 * j + 3]
            K_full[np.ix_(d, d)] += blocks[p]
        expected = asm.matrix(K_e, diag).toarray() + N.T @ K_full @ N
        got = scatter.matrix(K_e, diag, [blocks])
        np.testing.assert_allclose(got.toarray(), expected, rtol=1e-13, atol=1e-12)
        assert got.has_sorted_indices
    assert BlockScatter(asm, [pair_dofs(np.array([[0, 1]]))]).nnz == asm.nnz  # nodes of one element: same pattern
    # across the slabs: the two off-diagonal 3 x 3 blocks are new, the diagonal ones exist
    assert BlockScatter(asm, [pair_dofs(np.array([[0, n_a]]))]).nnz == asm.nnz + 18


def test_coarsened_assembler_equals_a_fresh_one_with_the_bindings():
    from morphofold.bespoke.assembly import ReducedAssembler
    from morphofold.constraints import standard_constraints

    mesh = facing_slabs(3, 2, 2, lx=3.0, ly=2.0, lz=1.0, gap_um=0.5)
    base = standard_constraints(mesh, symmetry_y_fixed=False).fix([2], mesh.positions_um[0, 2])
    n_a = mesh.num_nodes // 2
    # adhesion-like (across the slabs), collapse-like (one element edge), and onto node 0 (fixed z)
    pairs = np.array([[5, n_a + 5], [1, 13], [0, n_a + 7]])
    bound = base
    for k in range(3):
        bound = bound.bind(3 * pairs[:, 1] + k, 3 * pairs[:, 0] + k)
    red = bound.reduce()
    fresh = ReducedAssembler(mesh.elements, red)
    coarse = ReducedAssembler(mesh.elements, base.reduce()).coarsened(red)
    rng = np.random.default_rng(11)
    K_e = rng.standard_normal((mesh.num_elements, 18, 18))
    g_e = rng.standard_normal((mesh.num_elements, 18))
    diag = rng.uniform(1, 2, mesh.num_dofs)
    assert coarse.nnz == fresh.nnz
    np.testing.assert_allclose(coarse.matrix(K_e, diag).toarray(), fresh.matrix(K_e, diag).toarray(), rtol=1e-13, atol=1e-12)
    np.testing.assert_allclose(coarse.vector(g_e, diag), fresh.vector(g_e, diag), rtol=1e-13, atol=1e-12)
