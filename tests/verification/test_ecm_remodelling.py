"""ECM remodelling (eq. 20-23) and force relaxation (Fig. S6B) against exact solutions."""

from __future__ import annotations

import numpy as np
import pytest
from slab import SuperLUSolver, slab_mesh

from morphofold.bespoke.engine import BespokeEngine
from morphofold.constraints import DofConstraints
from morphofold.physics.remodelling import in_plane_basis, intermediate_normals, remodelling_increment
from morphofold.simulation.remodelling import ECMRemodelling, ForceRelaxation
from morphofold.simulation.stepper import advance
from morphofold.state import TissueState

HALF_LIFE_S = 8 * 3600.0
STRETCH = 1.2  # held x stretch of the membrane


def _stretched_membrane(dt_s: float, engine_class=BespokeEngine):
    """A 10 x 5 x 0.5 µm one-row membrane (1600 Pa) held at x = 1.2 X on every node; y is fixed
    on y = 0 and z on the basal surface only, so it contracts freely in y and z (uniaxial)."""
    mesh = slab_mesh(4, 2, 1, lx=10.0, ly=5.0, lz=0.5)
    X = mesh.positions_um
    x0 = X.copy()
    x0[:, 0] *= STRETCH
    nodes = np.arange(mesh.num_nodes)
    c = DofConstraints(mesh.num_dofs).fix(3 * nodes, x0[:, 0])
    on_y0 = np.flatnonzero(X[:, 1] == 0.0)
    basal = np.flatnonzero(X[:, 2] == 0.0)
    c = c.fix(3 * on_y0 + 1, np.zeros(on_y0.size)).fix(3 * basal + 2, np.zeros(basal.size))
    updater = ECMRemodelling(np.ones(mesh.num_elements, bool), HALF_LIFE_S)
    model = engine_class(
        mesh, youngs_modulus_pa=1600.0, poisson_ratio=0.29, constraints=c, state_updaters=(updater,)
    )
    state = TissueState(0.0, 0, x0, np.tile(np.eye(3), (mesh.num_elements, 1, 1)))
    return model, state


def _elastic_x_stretch(model, state) -> np.ndarray:
    F = model.deformation_gradient_at_centres(state.positions_um)
    fe = F @ np.linalg.inv(state.growth_gradients)
    return fe[:, 0, 0]


def _thickness(state) -> float:
    z = state.positions_um[:, 2]
    return float(z.max() - z.min())


@pytest.mark.parametrize("dt_s", [900.0, 2880.0])
def test_remodelling_halves_the_elastic_stretch_each_half_life_and_keeps_the_thickness(dt_s, engine_class):
    # Held at x = 1.2 X, the x stretch of Fe relaxes as (Fe_xx - 1) = 0.2 (1/2)^(n dt / t½) after
    # n steps: for a held stretch eq. 21 is the exact exponential decay sampled at the step times,
    # so the step length adds no error (32 steps of 900 s and 10 of 2880 s per t½ must agree);
    # the tolerance is that of the Newton solve (1e-8 µm on 12 µm, ~1e-9 relative) plus
    # round-off: 1e-7 on the ratio.
    model, state = _stretched_membrane(dt_s, engine_class=engine_class)
    steps_per_half_life = round(HALF_LIFE_S / dt_s)
    thickness = [_thickness(state)]
    ratios = {}
    for n in range(1, 2 * steps_per_half_life + 1):
        state, _ = advance(model, state, dt_s, linear_solver=SuperLUSolver())
        thickness.append(_thickness(state))
        if n % steps_per_half_life == 0:
            strain = _elastic_x_stretch(model, state) - 1.0
            ratios[n // steps_per_half_life] = strain / (STRETCH - 1.0)
    np.testing.assert_allclose(ratios[1], 0.5, rtol=1e-7)
    np.testing.assert_allclose(ratios[2], 0.25, rtol=1e-7)
    fg = state.growth_gradients
    # never thinned: no remodelling along z, and the z row / column of Fg stay those of I
    np.testing.assert_array_equal(fg[:, 2, :], np.tile([0.0, 0.0, 1.0], (fg.shape[0], 1)))
    np.testing.assert_array_equal(fg[:, :2, 2], 0.0)
    # the reference grew in x by 1.2 / (1 + 0.2/4) after 2 t½
    np.testing.assert_allclose(fg[:, 0, 0], STRETCH / (1.0 + 0.05), rtol=1e-7)
    # the elastic (Poisson) thinning of the held membrane recovers as the stretch relaxes:
    # thickness increases every step and never exceeds the reference 0.5 µm
    t = np.array(thickness[1:])
    assert np.all(np.diff(t) > 0)
    assert t[0] < 0.5 - 1e-3 and t[-1] <= 0.5 + 1e-12


def test_remodelling_increment_is_the_same_in_any_plane_orientation():
    # A membrane tilted by a rotation Q: Fe' = Q Fe Q^T and n' = Q n must give Fr' = Q Fr Q^T.
    rng = np.random.default_rng(3)
    fe = np.eye(3) + 0.1 * rng.standard_normal((5, 3, 3))
    n = np.tile([0.0, 0.0, 1.0], (5, 1))
    angle = 0.7
    axis = np.array([1.0, 2.0, 0.5]) / np.linalg.norm([1.0, 2.0, 0.5])
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    Q = np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K
    fr = remodelling_increment(fe, n, 0.8)
    fr_rot = remodelling_increment(Q @ fe @ Q.T, n @ Q.T, 0.8)
    np.testing.assert_allclose(fr_rot, Q @ fr @ Q.T, atol=1e-13)
    # and the normal is left alone (Fr n = n), det Fr is the product of the two in-plane ratios
    np.testing.assert_allclose(np.einsum("eij,ej->ei", fr, n), n, atol=1e-14)


def test_intermediate_normal_follows_the_cofactor_of_fg():
    # a sheared Fg tilts the plane: its normal is Fg^-T N, orthogonal to both mapped tangents
    fg = np.array([[[1.2, 0.0, 0.3], [0.0, 0.9, 0.0], [0.2, 0.0, 1.1]]])
    n = intermediate_normals(fg, np.array([[0.0, 0.0, 1.0]]))
    for tangent in ([1.0, 0.0, 0.0], [0.0, 1.0, 0.0]):
        assert abs(n[0] @ (fg[0] @ tangent)) < 1e-15
    T = in_plane_basis(n)
    np.testing.assert_allclose(np.einsum("eia,eib->eab", T, T), np.eye(2)[None], atol=1e-15)


def _slab_model(engine_class=BespokeEngine, **kwargs):
    mesh = slab_mesh(3, 2, 2, lx=6.0, ly=4.0, lz=2.0)
    return mesh, engine_class(
        mesh, youngs_modulus_pa=100.0, poisson_ratio=0.29,
        apical_viscosity_pa_s_per_um=1e3, basal_viscosity_pa_s_per_um=1e3,
        constraints=DofConstraints(mesh.num_dofs), **kwargs,
    )


def test_force_relaxation_leaves_zero_stress_and_unchanged_positions(engine_class):
    # on both engines: the per-cell callback on Fg between steps, then a solve that must not move
    relax = ForceRelaxation((3600.0,))
    mesh, model = _slab_model(engine_class, state_updaters=(relax,))
    # a stressed state: an affine deformation (stretch, shear, rotation) with a grown reference
    # that does not match it, different in every element
    A = np.array([[1.15, 0.10, 0.05], [-0.08, 0.95, 0.02], [0.03, 0.12, 1.20]])
    x = mesh.positions_um @ A.T + np.array([1.0, -2.0, 0.5])
    rng = np.random.default_rng(0)
    fg = np.eye(3) + 0.05 * rng.standard_normal((mesh.num_elements, 3, 3))
    state = TissueState(3600.0, 4, x, fg)
    before = model.fields(x, fg).cauchy_stress_pa
    assert np.abs(before).max() > 1.0  # Pa: clearly stressed
    relaxed = relax.before_step(model, state, 900.0)
    after = model.fields(relaxed.positions_um, relaxed.growth_gradients).cauchy_stress_pa
    assert np.abs(after).max() < 1e-9 * np.abs(before).max()
    np.testing.assert_array_equal(relaxed.positions_um, x)
    np.testing.assert_allclose(relaxed.growth_gradients, np.tile(A, (mesh.num_elements, 1, 1)), atol=1e-13)
    np.testing.assert_array_equal(relaxed.extras[ForceRelaxation.EXTRA_KEY], [True])
    # a step from the relaxed state (no growth) does not move the tissue, and the event is not
    # applied a second time
    new, _ = advance(model, state, 900.0, linear_solver=SuperLUSolver())
    assert np.abs(new.positions_um - x).max() < 1e-9
    np.testing.assert_array_equal(new.growth_gradients, relaxed.growth_gradients)
    again = relax.before_step(model, new, 900.0)
    assert again is new


def test_force_relaxation_waits_for_its_time():
    relax = ForceRelaxation((7200.0, 3600.0))
    mesh, model = _slab_model()
    x = mesh.positions_um * 1.1
    fg = np.tile(np.eye(3), (mesh.num_elements, 1, 1))
    early = relax.before_step(model, TissueState(2700.0, 3, x, fg), 900.0)
    np.testing.assert_array_equal(early.growth_gradients, fg)
    at = relax.before_step(model, TissueState(3600.0, 4, x, fg), 900.0)
    np.testing.assert_array_equal(at.extras[ForceRelaxation.EXTRA_KEY], [False, True])
    np.testing.assert_allclose(at.growth_gradients[:, 0, 0], 1.1)


def test_force_relaxation_of_a_buckled_disc_through_the_scenario():
    # A 2-row disc held at its rim and grown 10 %/h x 5 %/h for 1 h buckles: F varies inside the
    # prisms (bending), which one Fg per element cannot absorb; only that part is left, so the
    # elastic energy drops to ~1.5 % of its value (measured 5.7 of 384 Pa µm³ on the gmsh mesh;
    # 3.6 of 378 on Triangle's), and the element mean stresses to ~0.06 %.
    from morphofold.config import scenario_from_dict
    from morphofold.simulation.simulation import Simulation

    d = {
        "scenario": {"name": "r"},
        "mesh": {"outline": "circle", "length_x_um": 20.0, "target_side_um": 4.0,
                 "layers": [{"name": "columnar", "thickness_um": 4.0, "rows": 2}]},
        "growth": [{"type": "uniform", "rates_per_h": [0.1, 0.05, 0.0], "end_h": 1.0}],
        "boundary": {"fixed_nodes": [{"region": "circumference", "axes": ["x", "y", "z"]}]},
        "force_relaxation": [{"time_h": 1.0}],
        "time": {"end_h": 1.5, "step_h": 0.25},
        "solver": {"engine": "bespoke"},  # the energy below is the bespoke engine's (model.elastic)
    }
    sim = Simulation(scenario_from_dict(d))
    sim.run(until_s=3600.0)
    (relax,) = sim.model.state_updaters  # the one named (no contact: not named)
    assert isinstance(relax, ForceRelaxation) and relax.times_s == (3600.0,)
    before = sim.state
    relaxed = relax.before_step(sim.model, before, 900.0)
    e0 = sim.model.elastic.energy(before.positions_um, before.growth_gradients)
    e1 = sim.model.elastic.energy(relaxed.positions_um, relaxed.growth_gradients)
    vm0 = sim.model.fields(before.positions_um, before.growth_gradients).von_mises_pa.max()
    vm1 = sim.model.fields(relaxed.positions_um, relaxed.growth_gradients).von_mises_pa.max()
    assert vm0 > 5.0 and e1 < 0.02 * e0 and vm1 < 0.005 * vm0
    np.testing.assert_array_equal(relaxed.positions_um, before.positions_um)
    sim.run()
    np.testing.assert_array_equal(sim.state.extras[ForceRelaxation.EXTRA_KEY], [True])
