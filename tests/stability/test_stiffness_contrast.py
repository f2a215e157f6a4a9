"""Stiffness contrast 1000:1 between a thin ECM (0.1 and 0.5 µm, one row) and the cells.

The case: a 40 µm strip in plane strain (tests/stability/bilayer_strip.py), a basal ECM of 25 kPa
under 4 µm of cells (25 Pa, four rows) that grow 2 % along x; the ECM holds them back and the
strip bends, with Timoshenko's curvature (m = 40 or 8, n = 1/1000). The ECM elements are 13:1
(0.1 µm) and 2.7:1 (0.5 µm) flat. Measured (both engines the same to 8 digits):

    ECM      30 elements along x    40 elements     (relative curvature error)
    0.1 µm        -20.8 %              -13.0 %
    0.5 µm        -44.6 %              -32.6 %

Linear prisms lock in the bending of the stiff layer (it carries the moment) far more than in the
soft cells: mesh along x is what buys accuracy here (bench/results/accuracy). Newton needs 10-25
iterations per step at this contrast and halves steps now and then (measured 0-2 halvings).
Quasi-static and hyperelastic, the result does not depend on how the growth is cut into steps:
1, 2 or 4 steps give the same curvature to 1e-7.
"""

from __future__ import annotations

import numpy as np
import pytest
from bilayer_strip import solve_strip
from healthy import assert_healthy

MEASURED_ERROR = {(0.1, 30): -0.2078, (0.1, 40): -0.1304, (0.5, 30): -0.4456, (0.5, 40): -0.3256}


def _ecm_strip(engine_class, t_ecm: float, nx: int, steps: int):
    return solve_strip(engine_class, rows_per_h=1, poisson_ratio=0.29, t_top=4.0, t_bottom=t_ecm, e_top=25.0,
                       e_bottom=25000.0, eps=0.02, length=40.0, nx=nx, layer_rows=(1, 4), steps=steps)


@pytest.mark.parametrize("t_ecm", [0.1, 0.5])
def test_thin_stiff_ecm_is_stable_step_independent_and_converges(engine_class, t_ecm):
    one, four = _ecm_strip(engine_class, t_ecm, 30, 1), _ecm_strip(engine_class, t_ecm, 30, 4)
    finer = _ecm_strip(engine_class, t_ecm, 40, 2)
    for r in (one, four, finer):
        assert_healthy(r.model, r.state)
        assert r.halvings <= 3  # measured at most 2
        assert r.kappa > 0  # bends away from the ECM: the growing cells are on the convex side
    assert one.kappa == pytest.approx(four.kappa, rel=1e-6)  # measured 1e-8
    errors = [one.error, finer.error]
    assert abs(errors[1]) < abs(errors[0])
    np.testing.assert_allclose(errors, [MEASURED_ERROR[(t_ecm, 30)], MEASURED_ERROR[(t_ecm, 40)]], rtol=0.05)
