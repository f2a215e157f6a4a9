"""Strongly distorted elements (TissueFolding's own meshes, made worse), and an element driven to
the edge of inversion.

1. ``data``: TissueFolding's Exp48hr-noPeri_04.mesh (198 nodes, 204 prisms, smallest footprint
   angle 33°), and the same mesh with every interior node moved at random by 35 % of the mean
   side in plane (smallest footprint angle 6.7°); the apical rows grow
   10 %/h in plane for 4 steps of 900 s under the wing disc's drag. Both meshes, both engines: no
   NaN, no inverted element, no halving; the dome the growth raises has the same height on the
   distorted mesh as on the original to 10 % (measured 0.640 against 0.660 µm, bespoke).
2. An element pushed to the edge of inversion: a block of two prisms (nu = 0, lateral faces
   free) under a compressive load of 19.95 mu on its top face. The compressible neo-Hookean
   uniaxial solution is lambda_lat = 1 and P = mu (lambda - 1/lambda), so lambda = 0.05: det F =
   0.05, and P1 prisms represent the homogeneous state exactly. Both engines reach it to 1e-6
   (Newton damps the updates that would invert an element). Prescribed beyond inversion (the top
   below the bottom), the step fails cleanly: StepFailedError naming the time and both elements.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from healthy import assert_healthy
from slab import SuperLUSolver, slab_mesh

from morphofold.constraints import DofConstraints
from morphofold.convergence import NewtonOptions
from morphofold.growth import UniformGrowth
from morphofold.mesh.quality import footprint_quality
from morphofold.physics.elastic_constants import lame_parameters
from morphofold.simulation.stepper import StepFailedError, advance
from morphofold.state import TissueState


def _distorted(mesh, fraction: float, seed: int = 3):
    """Interior nodes moved in plane by up to ``fraction`` of the mean side, column by column
    (a column keeps its xy), rejected draws that would invert a footprint triangle."""
    rng = np.random.default_rng(seed)
    P = mesh.positions_um.copy()
    cols = mesh.node_columns  # (C, levels)
    side = footprint_quality(mesh).mean_side_um
    interior = ~mesh.node_on_circumference[cols[:, 0]] & ~mesh.node_on_symmetry_line[cols[:, 0]]
    tris = mesh.elements[:, :3]
    for c in np.flatnonzero(interior):
        for _ in range(20):
            trial = P.copy()
            trial[cols[c], :2] += fraction * side * rng.uniform(-1, 1, 2)
            a = trial[tris]
            area = np.cross(a[:, 1, :2] - a[:, 0, :2], a[:, 2, :2] - a[:, 0, :2])
            if np.all(area > 0.02 * side**2):
                P = trial
                break
    return replace(mesh, positions_um=P).check()


def _dome(engine_class, mesh):
    apical = mesh.element_placement == mesh.element_placement.max()
    model = engine_class(mesh, youngs_modulus_pa=np.where(apical, 100.0, 25.0), poisson_ratio=0.29,
                         apical_viscosity_pa_s_per_um=1600.0, basal_viscosity_pa_s_per_um=10.0,
                         growth_sources=[UniformGrowth((0.1, 0.1, 0.0), 0.0, 0.0, 1e9, apical)])
    state = TissueState.initial(mesh.positions_um, mesh.num_elements)
    halvings = 0
    for _ in range(4):
        state, report = advance(model, state, 900.0, linear_solver=SuperLUSolver())
        halvings += report.halvings
    assert_healthy(model, state)
    dz = state.positions_um[:, 2] - mesh.positions_um[:, 2]
    return float(np.ptp(dz[mesh.node_surface == 1])), halvings


@pytest.mark.data
def test_tissuefolding_mesh_and_a_badly_distorted_copy_grow_alike(engine_class, tf_data):
    from morphofold.mesh.tissuefolding import read_tissuefolding_mesh

    mesh = read_tissuefolding_mesh(tf_data / "meshes" / "Exp48hr-noPeri_04.mesh", symmetric_y=True)
    bad = _distorted(mesh, 0.35)
    q0, q1 = footprint_quality(mesh), footprint_quality(bad)
    assert q0.min_angle_deg > 30 and q1.min_angle_deg < 8  # the distortion is real
    h0, k0 = _dome(engine_class, mesh)
    h1, k1 = _dome(engine_class, bad)
    assert k0 == 0 and k1 == 0
    assert h0 > 0.05  # the apical growth does raise a relief (µm)
    assert h1 == pytest.approx(h0, rel=0.10)


def _block(engine_class, top_z, load_pa: float = 0.0):
    mesh = slab_mesh(1, 1, 1)
    P = mesh.positions_um
    top = np.flatnonzero(np.isclose(P[:, 2], 1.0))
    bottom = np.flatnonzero(np.isclose(P[:, 2], 0.0))
    c = DofConstraints(mesh.num_dofs).fix(3 * bottom + 2, 0.0)
    origin = bottom[np.all(np.isclose(P[bottom], 0.0), axis=1)]
    c = c.fix(3 * origin, 0.0).fix(3 * origin + 1, 0.0)
    x_axis = bottom[np.isclose(P[bottom, 0], 1.0) & np.isclose(P[bottom, 1], 0.0)]
    c = c.fix(3 * x_axis + 1, 0.0)
    if top_z is not None:
        c = c.fix(3 * top + 2, top_z)
    forces = np.zeros((mesh.num_nodes, 3))
    # consistent nodal loads of the two top triangles (area / 3 per triangle node)
    for tri in mesh.elements[:, 3:]:
        forces[tri, 2] -= load_pa * 0.5 / 3.0
    model = engine_class(mesh, youngs_modulus_pa=100.0, poisson_ratio=0.0, constraints=c, applied_forces_pn=forces)
    return mesh, model


def test_an_element_at_the_edge_of_inversion(engine_class):
    mu, _ = lame_parameters(100.0, 0.0)
    lam_target = 0.05
    load = -mu * (lam_target - 1.0 / lam_target)  # 19.95 mu compressive
    mesh, model = _block(engine_class, None, load)
    state = TissueState.initial(mesh.positions_um, mesh.num_elements)
    state, report = advance(model, state, 1.0, linear_solver=SuperLUSolver(),
                            options=NewtonOptions(max_iterations=60), max_halvings=8)
    det_f, det_fe = assert_healthy(model, state)
    height = np.ptp(state.positions_um[:, 2])
    assert height == pytest.approx(lam_target, rel=1e-6)
    assert det_f == pytest.approx(lam_target, rel=1e-6)
    assert np.ptp(state.positions_um[:, 0]) == pytest.approx(1.0, rel=1e-6)  # lambda_lat = 1 at nu = 0
    assert report.halvings <= 8


def test_a_prescribed_inversion_fails_cleanly_naming_time_and_elements(engine_class):
    mesh, model = _block(engine_class, -0.2)  # the top face prescribed 0.2 µm below the bottom
    state = TissueState.initial(mesh.positions_um, mesh.num_elements, 3600.0)
    with pytest.raises(StepFailedError) as info:
        advance(model, state, 900.0, linear_solver=SuperLUSolver(), max_halvings=2)
    err = info.value
    assert err.time_s == pytest.approx(3600.0) and err.step_index == 1
    assert sorted(err.elements.tolist()) == [0, 1]
    assert "t = 3600 s" in str(err) and "elements involved: 0, 1" in str(err)
