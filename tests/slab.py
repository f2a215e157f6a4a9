"""Structured prism slabs for the verification tests (exact control over the geometry)."""

from __future__ import annotations

import numpy as np
import scipy.sparse.linalg as spla

from morphofold.mesh.prism_mesh import NodeSurface, PrismMesh, element_placement_from_nodes


def slab_mesh(
    nx: int, ny: int, nz: int, *, lx: float = 1.0, ly: float = 1.0, lz: float = 1.0,
    z_levels: np.ndarray | None = None, layer_of_row: np.ndarray | None = None,
    layer_names: tuple[str, ...] = ("tissue",), jitter: float = 0.0, seed: int = 0,
) -> PrismMesh:
    """A box [0, lx] x [0, ly] x [0, lz] of nx*ny*2 triangles per row and nz rows of prisms.

    ``z_levels`` (nz + 1,) overrides the uniform row heights; ``layer_of_row`` (nz,) gives the
    layer index of each row; ``jitter`` moves interior in-plane nodes randomly (fraction of h).
    """
    xs = np.linspace(0.0, lx, nx + 1)
    ys = np.linspace(0.0, ly, ny + 1)
    zs = np.linspace(0.0, lz, nz + 1) if z_levels is None else np.asarray(z_levels, float)
    X2, Y2 = np.meshgrid(xs, ys)  # (ny+1, nx+1)
    xy = np.column_stack([X2.ravel(), Y2.ravel()])
    if jitter:
        rng = np.random.default_rng(seed)
        ii, jj = np.meshgrid(np.arange(nx + 1), np.arange(ny + 1))
        interior = ((ii > 0) & (ii < nx) & (jj > 0) & (jj < ny)).ravel()
        xy[interior] += jitter * rng.uniform(-1, 1, (interior.sum(), 2)) * np.array([lx / nx, ly / ny])
    n2 = xy.shape[0]
    tris = []
    for j in range(ny):
        for i in range(nx):
            a = j * (nx + 1) + i
            b, c, d = a + 1, a + nx + 1, a + nx + 2
            tris += [(a, b, d), (a, d, c)]  # counter-clockwise seen from +z
    tris = np.array(tris)
    positions = np.concatenate([np.column_stack([xy, np.full(n2, z)]) for z in zs])
    elements = np.concatenate([np.hstack([tris + k * n2, tris + (k + 1) * n2]) for k in range(nz)])
    level = np.repeat(np.arange(nz + 1), n2)
    surface = np.full(positions.shape[0], NodeSurface.MID, dtype=np.int8)
    surface[level == 0] = NodeSurface.BASAL
    surface[level == nz] = NodeSurface.APICAL
    i2 = np.tile(np.arange(n2) % (nx + 1), nz + 1)
    j2 = np.tile(np.arange(n2) // (nx + 1), nz + 1)
    circ = (i2 == 0) | (i2 == nx) | (j2 == 0) | (j2 == ny)
    rows = np.repeat(np.arange(nz), len(tris))
    layer_of_row = np.zeros(nz, int) if layer_of_row is None else np.asarray(layer_of_row)
    mesh = PrismMesh(
        positions_um=positions,
        elements=elements,
        node_surface=surface,
        node_on_circumference=circ,
        node_on_symmetry_line=j2 == 0,
        element_layer=layer_of_row[rows],
        layer_names=layer_names,
        element_compartment=np.zeros(len(elements), int),
        compartment_names=("tissue",),
        element_placement=element_placement_from_nodes(elements, surface),
        node_columns=np.arange(positions.shape[0]).reshape(nz + 1, n2).T.copy(),
        source="slab",
    )
    return mesh.check()


class SuperLUSolver:
    """Minimal direct solver for tests that must not depend on the backend selection."""

    name = "test-superlu"

    def factorize(self, matrix):
        lu = spla.splu(matrix.tocsc())
        return lu
