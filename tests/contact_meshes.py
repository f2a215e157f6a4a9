"""Meshes for the contact tests: two slabs whose apical surfaces face each other."""

from __future__ import annotations

import numpy as np

from morphofold.mesh.prism_mesh import PrismMesh, element_placement_from_nodes
from tests.slab import slab_mesh


def facing_slabs(nx: int, ny: int, nz: int, *, lx: float, ly: float, lz: float, gap_um: float,
                 shift_xy=(0.0, 0.0)) -> PrismMesh:
    """Slab A on [0, lz] (apical face up) and its mirror image B on [lz + gap, 2 lz + gap]
    (apical face down), B shifted in-plane by ``shift_xy``; nodes of A first."""
    a = slab_mesh(nx, ny, nz, lx=lx, ly=ly, lz=lz)
    n = a.num_nodes
    xb = a.positions_um.copy()
    xb[:, 2] = 2 * lz + gap_um - xb[:, 2]
    xb[:, :2] += np.asarray(shift_xy, float)
    # mirroring z reverses the orientation; reversing the triangles' winding restores it
    eb = a.elements[:, [0, 2, 1, 3, 5, 4]] + n
    elements = np.concatenate([a.elements, eb])
    surface = np.concatenate([a.node_surface, a.node_surface])
    mesh = PrismMesh(
        positions_um=np.concatenate([a.positions_um, xb]),
        elements=elements,
        node_surface=surface,
        node_on_circumference=np.concatenate([a.node_on_circumference] * 2),
        node_on_symmetry_line=np.zeros(2 * n, dtype=bool),
        element_layer=np.zeros(len(elements), int),
        layer_names=("tissue",),
        element_compartment=np.zeros(len(elements), int),
        compartment_names=("tissue",),
        element_placement=element_placement_from_nodes(elements, surface),
        node_columns=np.concatenate([a.node_columns, a.node_columns + n]),
        source="facing slabs",
    )
    return mesh.check()


def write_tissuefolding_mesh(path, mesh: PrismMesh) -> None:
    """Write ``mesh`` in TissueFolding's .mesh format (see the data README), for scenario tests."""
    lines = [str(mesh.num_nodes)]
    for x, s, c in zip(mesh.positions_um, mesh.node_surface, mesh.node_on_circumference):
        lines.append(f"{float(x[0])!r} {float(x[1])!r} {float(x[2])!r} {int(s)} 0 {int(c)}")
    lines.append(str(mesh.num_elements))
    for el in mesh.elements:
        coords = " ".join(repr(float(v)) for v in mesh.positions_um[el].ravel())
        lines.append("1 " + " ".join(str(int(n)) for n in el) + " " + coords)
    lines.append("0")
    with open(path, "w") as f:
        f.write("\n".join(lines) + "\n")


def facing_slab_engines(gap_um: float, contact):
    """(mesh, bespoke engine, FEniCSx engine) of two small facing slabs ``gap_um`` apart, shifted
    so that their nodes do not face each other, one node fixed, with the contact section given:
    the set-up on which the engines' contact residuals and Jacobians are compared."""
    from morphofold.bespoke.engine import BespokeEngine
    from morphofold.constraints import DofConstraints
    from morphofold.fenicsx.engine import FenicsxEngine

    mesh = facing_slabs(3, 2, 1, lx=3.0, ly=2.0, lz=1.0, gap_um=gap_um, shift_xy=(0.25, 0.15))
    kw = dict(youngs_modulus_pa=100.0, poisson_ratio=0.3, apical_viscosity_pa_s_per_um=10.0,
              constraints=DofConstraints(mesh.num_dofs).fix([0, 1, 2], mesh.positions_um[0]), contact=contact)
    return mesh, BespokeEngine(mesh, **kw), FenicsxEngine(mesh, **kw)


def pushed_slab_engine(engine_class, contact, *, gap_um: float, shift_xy=(0.0, 0.0), **engine_kw):
    """(mesh, engine) of two 4 x 4 x 1 µm facing slabs ``gap_um`` apart pushed into each other by
    2 pN per node (A up, B down), their basal nodes held in x and y, E 100 Pa, ν 0.3, drag
    10 Pa·s/µm on both surfaces, with the contact section given (None: no contact)."""
    from morphofold.constraints import DofConstraints

    mesh = facing_slabs(4, 4, 1, lx=4.0, ly=4.0, lz=1.0, gap_um=gap_um, shift_xy=shift_xy)
    n_a = mesh.num_nodes // 2
    forces = np.zeros((mesh.num_nodes, 3))
    forces[:n_a, 2], forces[n_a:, 2] = 2.0, -2.0
    basal = np.flatnonzero(mesh.node_surface == 0)
    constraints = DofConstraints(mesh.num_dofs)
    for k in (0, 1):
        constraints = constraints.fix(3 * basal + k, mesh.positions_um[basal, k])
    engine = engine_class(mesh, youngs_modulus_pa=100.0, poisson_ratio=0.3, apical_viscosity_pa_s_per_um=10.0,
                          basal_viscosity_pa_s_per_um=10.0, constraints=constraints, applied_forces_pn=forces,
                          contact=contact, **engine_kw)
    return mesh, engine
