"""Test matrices for the sparse direct solvers: real 3-D finite-element tangents of prism sheets.

The matrices stand in for morphofold's reduced Newton tangent ``K = K_el + D``: the stiffness of a
thin epithelial sheet meshed with 6-node prisms (skfem's ``ElementWedge1``, 3 DOF per node,
node-interleaved ``[x0, y0, z0, x1, ...]`` like morphofold), plus a positive diagonal drag
``D = eta * A_i / dt`` on the apical and basal surface nodes. The elastic part is linear
elasticity, i.e. the compressible neo-Hookean Hessian at the undeformed state, which has the
same sparsity and the same character (six rigid-body modes held only by the drag).

``indefinite=True`` subtracts ``sigma * M`` (consistent mass) with ``sigma`` placed midway
between two generalised eigenvalues, so exactly ``num_negative`` eigenvalues are negative and
none is near zero: the situation of a sheet past a buckling point.

Used by ``bench/bench_linear_solvers.py`` and ``tests/unit/test_linear_solvers.py``; it needs
scikit-fem (a test dependency), never morphofold itself.

Usage as a script writes one matrix to ``.npz`` (``scipy.sparse.save_npz``)::

    python bench/fe_matrices.py --size 100k --out K100k.npz [--indefinite]
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

__all__ = [
    "SIZES",
    "SheetMatrix",
    "sheet_matrix",
    "sheet_matrix_for_dofs",
    "grid_for_dofs",
    "on_pattern",
    "transpose_map",
]

# Named benchmark sizes: nodes per layer side, with 4 node layers (3 prism layers through the
# thickness, like TissueFolding's columnar sheets). DOF = 3 * 4 * n**2.
SIZES: dict[str, int] = {
    "3k": 16,  # 3 072 DOF: unit tests
    "10k": 29,  # 10 092 DOF: unit tests
    "25k": 46,  # 25 392 DOF
    "100k": 91,  # 99 372 DOF
    "400k": 183,  # 401 868 DOF
}
NODE_LAYERS = 4


@dataclass(frozen=True)
class SheetMatrix:
    """An assembled test tangent and what it was built from.

    Attributes
    ----------
    matrix : scipy.sparse.csr_array
        ``(ndof, ndof)`` symmetric float64, sorted indices.
    stiffness : scipy.sparse.csr_array
        The elastic part alone (singular: six rigid-body modes).
    drag : numpy.ndarray
        ``(ndof,)`` the diagonal drag added to the stiffness.
    mass : scipy.sparse.csr_array or None
        Consistent mass, only built for the indefinite variant.
    sigma : float
        Multiple of the mass subtracted (0 for the SPD variant).
    num_negative : int
        Number of negative eigenvalues by construction.
    """

    matrix: sp.csr_array
    stiffness: sp.csr_array
    drag: np.ndarray
    mass: sp.csr_array | None
    sigma: float
    num_negative: int

    @property
    def ndof(self) -> int:
        return self.matrix.shape[0]


def _extruded_wedge_mesh(n: int, layers: int, rng: np.random.Generator | None):
    """Triangulated n x n grid (unit spacing) extruded into ``layers`` node layers."""
    from skfem import MeshTri, MeshWedge1

    tri = MeshTri.init_tensor(np.arange(n, dtype=float), np.arange(n, dtype=float))
    # skfem's tensor triangles come in both orientations: make every one counter-clockwise so
    # det J > 0 (never abs(det J)).
    a = tri.p[:, tri.t[1]] - tri.p[:, tri.t[0]]  # (2, num_triangles)
    b = tri.p[:, tri.t[2]] - tri.p[:, tri.t[0]]
    clockwise = a[0] * b[1] - a[1] * b[0] < 0  # (num_triangles,)
    tri_t = tri.t.copy()  # (3, num_triangles)
    tri_t[1, clockwise], tri_t[2, clockwise] = tri.t[2, clockwise], tri.t[1, clockwise]
    nn = tri.p.shape[1]
    p = np.vstack(
        [np.tile(tri.p, layers), np.repeat(np.arange(layers, dtype=float), nn)]
    )  # (3, layers * nn)
    t = np.vstack(
        [
            np.hstack([tri_t + k * nn for k in range(layers - 1)]),
            np.hstack([tri_t + (k + 1) * nn for k in range(layers - 1)]),
        ]
    )  # (6, (layers - 1) * num_triangles): basal triangle, then apical above it
    if rng is not None:
        # Unstructured meshes (morphofold's come from `triangle`) are not banded: renumber nodes at
        # random so no backend profits from the tensor-grid numbering.
        perm = rng.permutation(p.shape[1])  # new -> old
        inv = np.empty_like(perm)
        inv[perm] = np.arange(perm.size)
        p = p[:, perm]
        t = inv[t]
    mesh = MeshWedge1(np.ascontiguousarray(p), np.ascontiguousarray(t))
    detj = mesh.mapping().detDF(np.array([[1 / 3], [1 / 3], [0.5]]))  # (num_elements, 1)
    assert np.all(detj > 0), "inverted prism in the test mesh"
    return mesh


def _surface_drag(mesh, layers: int, eta_over_dt: float) -> np.ndarray:
    """Nodal drag ``eta * A_i / dt`` on apical and basal nodes, per DOF: ``(3 * num_nodes,)``."""
    p, t = mesh.p, mesh.t
    zmax = float(layers - 1)
    area = np.zeros(p.shape[1])
    for tri in (t[:3], t[3:]):  # basal and apical triangles of every prism
        z = p[2, tri]  # (3, E)
        on_surface = np.all(z == 0.0, axis=0) | np.all(z == zmax, axis=0)
        a = p[:2, tri[1]] - p[:2, tri[0]]  # (2, E)
        b = p[:2, tri[2]] - p[:2, tri[0]]
        tri_area = 0.5 * np.abs(a[0] * b[1] - a[1] * b[0])  # (E,)
        for corner in range(3):
            np.add.at(area, tri[corner, on_surface], tri_area[on_surface] / 3.0)
    return np.repeat(eta_over_dt * area, 3)  # node-interleaved DOFs


def _assemble(ndof: int, triplets) -> sp.csr_array:
    """CSR from (values, rows, cols) triplets on the element pattern, exactly symmetric.

    Zeros are kept (the pattern is the element connectivity, whatever the values), and the two
    triangles are averaged entry by entry because summing duplicates in a different order for
    (i, j) and (j, i) leaves them a few ulp apart.
    """
    data = np.concatenate([t[0] for t in triplets])
    rows = np.concatenate([t[1] for t in triplets])
    cols = np.concatenate([t[2] for t in triplets])
    a = sp.coo_array((data, (rows, cols)), shape=(ndof, ndof)).tocsr()
    a.sum_duplicates()
    a.sort_indices()
    a.data = 0.5 * (a.data + a.data[transpose_map(a)])
    return a


def transpose_map(a: sp.csr_array) -> np.ndarray:
    """For a structurally symmetric CSR with sorted indices: ``a.data[m]`` is ``a.T.data``."""
    nnz = a.nnz
    # Positions shifted by one so that no stored value is 0 (conversions may drop zeros).
    pos = sp.csr_array((np.arange(1, nnz + 1, dtype=np.int64), a.indices, a.indptr), shape=a.shape)
    t = pos.T.tocsr()
    t.sort_indices()
    if t.nnz != nnz or not np.array_equal(t.indices, a.indices):
        raise ValueError("matrix pattern is not symmetric")
    return t.data - 1


def on_pattern(pattern: sp.csr_array, values: sp.csr_array) -> sp.csr_array:
    """``values`` stored on exactly the pattern of ``pattern`` (entries outside it are lost)."""
    pattern = sp.csr_array(pattern)
    rows = np.repeat(np.arange(pattern.shape[0]), np.diff(pattern.indptr))
    data = np.asarray(sp.csr_array(values)[rows, pattern.indices]).ravel()
    return sp.csr_array((data, pattern.indices.copy(), pattern.indptr.copy()), shape=pattern.shape)


def sheet_matrix(
    n: int,
    *,
    layers: int = NODE_LAYERS,
    youngs: float = 1.0,
    poisson: float = 0.3,
    drag: float = 1e-3,
    indefinite: bool = False,
    num_negative: int = 4,
    seed: int | None = 0,
    shift_invert=None,
) -> SheetMatrix:
    """Assemble the tangent of an ``n x n x layers`` node prism sheet.

    Parameters
    ----------
    n : int
        Nodes per side of each layer (unit spacing, so elements are roughly cubic).
    layers : int
        Node layers through the thickness.
    youngs, poisson : float
        Elastic constants (Young's modulus, Poisson ratio).
    drag : float
        ``eta / dt`` per unit surface area, in units of ``youngs * spacing``. Small values give
        the ill-conditioning of a slow, stiff tissue.
    indefinite : bool
        Subtract ``sigma * M`` so that ``num_negative`` eigenvalues are negative.
    num_negative : int
        How many negative eigenvalues the indefinite variant has.
    seed : int or None
        Seed of the random node renumbering; ``None`` keeps the banded tensor numbering.
    shift_invert : callable or None
        ``shift_invert(K)`` returns a function ``b -> K^{-1} b`` for the eigenvalue search of
        the indefinite variant; default SuperLU (minutes at 400k DOF: pass a faster one).

    Returns
    -------
    SheetMatrix
    """
    from skfem import Basis, ElementWedge1

    rng = None if seed is None else np.random.default_rng(seed)
    mesh = _extruded_wedge_mesh(n, layers, rng)
    # A scalar basis with an 18-point rule (skfem's default for wedges has 108 points, and its
    # generic elasticity form loops over 18 x 18 local pairs in Python: minutes at 400k DOF).
    basis = Basis(mesh, ElementWedge1(), intorder=2)
    grads = np.stack([phi[0].grad for phi in basis.basis])  # (6, 3, E, Q)
    dx = basis.dx  # (E, Q)
    lam, mu = youngs * poisson / ((1 + poisson) * (1 - 2 * poisson)), youngs / (2 * (1 + poisson))
    # K_e[a, i, b, j] = int lam dN_a/dx_i dN_b/dx_j + mu (delta_ij gradN_a . gradN_b
    #                   + dN_a/dx_j dN_b/dx_i)
    ke = lam * np.einsum("aieq,bjeq,eq->eaibj", grads, grads, dx)  # (E, 6, 3, 6, 3)
    ke += mu * np.einsum("ajeq,bieq,eq->eaibj", grads, grads, dx)
    lap = np.einsum("akeq,bkeq,eq->eab", grads, grads, dx)  # (E, 6, 6)
    ke += mu * lap[:, :, None, :, None] * np.eye(3)[None, None, :, None, :]
    dofs = (3 * mesh.t.T[:, :, None] + np.arange(3)).reshape(-1, 18)  # (E, 18) interleaved
    rows = np.broadcast_to(dofs[:, :, None], dofs.shape + (18,)).reshape(-1)  # (E * 324,)
    cols = np.broadcast_to(dofs[:, None, :], dofs.shape[:1] + (18, 18)).reshape(-1)
    ndof = 3 * mesh.p.shape[1]
    diag = np.arange(ndof)
    stiffness = _assemble(ndof, [(ke.reshape(-1), rows, cols)])
    d = _surface_drag(mesh, layers, drag * youngs)
    mass = None
    sigma = 0.0
    matrix = _assemble(ndof, [(ke.reshape(-1), rows, cols), (d, diag, diag)])
    if indefinite:
        phi = np.stack([np.asarray(p[0]) for p in basis.basis])  # (6, E, Q)
        me = np.einsum("aeq,beq,eq->eab", phi, phi, dx)  # (E, 6, 6) scalar mass
        me = me[:, :, None, :, None] * np.eye(3)[None, None, :, None, :]  # (E, 6, 3, 6, 3)
        mass = _assemble(ndof, [(me.reshape(-1), rows, cols)])
        # Shift-invert Lanczos around 0 for the smallest generalised eigenvalues of (K, M):
        # K is SPD here, so one LU of K drives it.
        if shift_invert is None:
            inverse = spla.splu(
                matrix.tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                options={"SymmetricMode": True},
            ).solve
        else:
            inverse = shift_invert(matrix)
        op = spla.LinearOperator(matrix.shape, matvec=inverse, dtype=np.float64)
        lam_k = spla.eigsh(
            matrix, k=num_negative + 1, M=mass, sigma=0.0, OPinv=op, which="LM",
            return_eigenvectors=False, tol=1e-10,
        )
        lam_k = np.sort(lam_k)
        sigma = 0.5 * (lam_k[num_negative - 1] + lam_k[num_negative])
        # Same triplets, so the same pattern as the SPD variant (morphofold assembles into a fixed
        # pattern too).
        matrix = _assemble(
            ndof,
            [(ke.reshape(-1), rows, cols), (d, diag, diag), (-sigma * me.reshape(-1), rows, cols)],
        )
    return SheetMatrix(
        matrix=sp.csr_array(matrix),
        stiffness=stiffness,
        drag=d,
        mass=mass,
        sigma=float(sigma),
        num_negative=num_negative if indefinite else 0,
    )


def grid_for_dofs(ndof: int, layers: int = NODE_LAYERS) -> int:
    """Nodes per side ``n`` whose sheet has about ``ndof`` DOF."""
    return max(2, int(round(np.sqrt(ndof / (3 * layers)))))


def sheet_matrix_for_dofs(size: str | int, **kwargs) -> SheetMatrix:
    """``sheet_matrix`` for a named size (``"25k"``, see ``SIZES``) or a DOF count."""
    n = SIZES[size] if isinstance(size, str) else grid_for_dofs(int(size))
    return sheet_matrix(n, **kwargs)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", default="25k", help=f"one of {list(SIZES)} or a DOF count")
    parser.add_argument("--indefinite", action="store_true")
    parser.add_argument("--drag", type=float, default=1e-3)
    parser.add_argument("--out", required=True, help="output .npz (scipy.sparse.save_npz)")
    args = parser.parse_args(argv)
    size = args.size if args.size in SIZES else int(args.size)
    sm = sheet_matrix_for_dofs(size, indefinite=args.indefinite, drag=args.drag)
    sp.save_npz(args.out, sp.csr_matrix(sm.matrix))
    print(f"{args.out}: {sm.ndof} DOF, nnz {sm.matrix.nnz}, sigma {sm.sigma:.3e}")


if __name__ == "__main__":
    main()
