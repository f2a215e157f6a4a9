"""Large growth increments: 20 % per step, and one step carrying several nominal ones.

1. Uniform in-plane growth of a slab, 20 % per step along x and y (symmetry planes hold it, no
   drag): compatible growth is stress-free, so the area grows by exactly 1.2^2 per step at any
   step length. Five steps of 20 %, and one step of 149 % (five nominal steps at once): the area
   is 1.2^10 to 1e-9 either way, with no halving.
2. The bilayer strip (tests/stability/bilayer_strip.py, nu = 0.29, no drag) whose top layer grows
   20 % per step: 44 % in one step, two steps of 20 %, four steps of 9.5 %. The strip rolls up
   (end displacement 11 µm on a 10 µm strip); Newton cannot take 20 % at once and the step
   control halves (measured 8-10 halvings per run), but the end state is the same to 1e-6 µm:
   hyperelastic and quasi-static, the path does not matter.
"""

from __future__ import annotations

import numpy as np
import pytest
from bilayer_strip import solve_strip
from healthy import assert_healthy
from slab import SuperLUSolver, slab_mesh

from morphofold.constraints import DofConstraints
from morphofold.growth import UniformGrowth
from morphofold.simulation.stepper import advance
from morphofold.state import TissueState

RATE_PER_H = float(np.log(1.2))  # 20 % per hour


def _grow_slab(engine_class, steps: int, step_s: float):
    mesh = slab_mesh(4, 4, 2, lx=8.0, ly=8.0, lz=4.0)
    P = mesh.positions_um
    c = DofConstraints(mesh.num_dofs)
    c = c.fix(3 * np.flatnonzero(np.isclose(P[:, 0], 0.0)), 0.0).fix(3 * np.flatnonzero(np.isclose(P[:, 1], 0.0)) + 1, 0.0)
    c = c.fix(3 * np.flatnonzero(np.isclose(P[:, 2], 0.0)) + 2, 0.0)
    model = engine_class(mesh, youngs_modulus_pa=100.0, poisson_ratio=0.3, constraints=c,
                         growth_sources=[UniformGrowth((RATE_PER_H, RATE_PER_H, 0.0), 0.0, 0.0, 1e9,
                                                       np.ones(mesh.num_elements, bool))])
    state = TissueState.initial(P, mesh.num_elements)
    reports = []
    for _ in range(steps):
        state, report = advance(model, state, step_s, linear_solver=SuperLUSolver())
        reports.append(report)
    basal = mesh.node_surface == 0
    area = np.ptp(state.positions_um[basal, 0]) * np.ptp(state.positions_um[basal, 1])
    return model, state, reports, area / 64.0


def test_uniform_growth_of_20_percent_per_step_is_exact_at_any_step(engine_class):
    for steps, step_s in ((5, 3600.0), (1, 5 * 3600.0)):
        model, state, reports, area_ratio = _grow_slab(engine_class, steps, step_s)
        assert_healthy(model, state)
        assert area_ratio == pytest.approx(1.2**10, rel=1e-9)
        assert sum(r.halvings for r in reports) == 0
        assert all(r.newton_iterations <= 8 for r in reports)


def test_bilayer_growing_20_percent_per_step_ends_in_the_same_state_whatever_the_step(engine_class):
    runs = {steps: solve_strip(engine_class, rows_per_h=3, poisson_ratio=0.29, eps=1.2**2 - 1.0, steps=steps)
            for steps in (1, 2)}
    for r in runs.values():
        det_f, _ = assert_healthy(r.model, r.state)
        assert det_f > 0.9  # measured 0.924: bending, not crushing
        assert r.halvings <= 12  # measured 10 (one step of 44 %) and 8 (two of 20 %)
    x1, x2 = runs[1].state.positions_um, runs[2].state.positions_um
    assert np.abs(x1 - x2).max() < 1e-6
    assert np.abs(x2 - runs[2].model.mesh.positions_um).max() > 10.0  # it really rolled up
