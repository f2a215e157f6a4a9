"""Near-incompressible layers (nu = 0.45, 0.49): no blow-up, and what P1-prism locking costs.

The case: tests/stability/bilayer_strip.py, a bilayer strip in plane strain whose top layer grows
0.1 % along x; its curvature is Timoshenko's for every nu (the closed form there), so the error
of the linear prisms can be read off directly. Measured (rows through the thickness h, dx = dz =
h/rows, both engines agree to 1e-6):

    nu      rows 3    rows 6    rows 9     (relative curvature error, 6-point rule)
    0.0     -5.1 %    -1.3 %    -0.61 %    shear locking only, -S dx^2/D (verification 9)
    0.3     -5.9 %    -1.5 %    -0.69 %
    0.45   -19.9 %    -5.9 %    -2.7 %     volumetric locking adds
    0.49   -57.0 %   -24.9 %   -12.8 %     too stiff by half at 3 rows per thickness

Remedy (FEniCSx engine, ``reduced_volumetric=True``): the lambda term of the energy (eq. 8) at
the cell centre only, the rest at the 6 points (selective reduced integration):

    0.49    +2.6 %    +0.63 %   +0.28 %    second order again
    0.3     -0.55 %   -0.14 %   -0.07 %

Integrating *everything* at one point (FFCx quadrature degree 1) is no remedy: the hourglass
modes make the tangent singular and steps fail (measured: Newton does not converge at nu = 0).
"""

from __future__ import annotations

import numpy as np
import pytest
from bilayer_strip import solve_strip
from healthy import assert_healthy

ROWS = (3, 6, 9)


@pytest.mark.parametrize("nu", [0.45, 0.49])
def test_near_incompressible_layers_do_not_blow_up_and_lock_as_measured(engine_class, nu):
    runs = [solve_strip(engine_class, rows_per_h=r, poisson_ratio=nu) for r in ROWS]
    err = np.array([r.error for r in runs])
    for r in runs:
        assert_healthy(r.model, r.state)
        # measured: no halving except one at nu = 0.45, 3 rows (10 iterations in two sub-steps)
        assert r.halvings <= 1 and r.newton_iterations <= 12
        assert r.kappa > 0
    # locking makes the strip too stiff (never too soft), less so with refinement
    assert np.all(err < 0) and np.all(np.diff(np.abs(err)) < 0)
    # the measured cost (module docstring), to +-15 % of itself
    expected = {0.45: (-0.199, -0.0586, -0.0269), 0.49: (-0.570, -0.249, -0.128)}[nu]
    np.testing.assert_allclose(err, expected, rtol=0.15)
    # it still converges, but locking slows it: fitted order (measured) 1.80 at 0.45, 1.34 at 0.49
    order = np.polyfit(np.log(1.0 / np.array(ROWS)), np.log(np.abs(err)), 1)[0]
    assert {0.45: 1.6, 0.49: 1.15}[nu] < order < {0.45: 2.0, 0.49: 1.55}[nu]


def test_reduced_volumetric_integration_removes_the_locking():
    from morphofold.fenicsx import dolfinx_compat  # noqa: F401  (DOLFINx through the compat module: it keeps VTK working)
    from morphofold.fenicsx.engine import FenicsxEngine

    def reduced(mesh, **kw):
        return FenicsxEngine(mesh, **kw, reduced_volumetric=True)

    full = [solve_strip(FenicsxEngine, rows_per_h=r, poisson_ratio=0.49).error for r in (3, 6)]
    fixed = [solve_strip(reduced, rows_per_h=r, poisson_ratio=0.49) for r in (3, 6)]
    for r in fixed:
        assert_healthy(r.model, r.state)
    err = np.array([r.error for r in fixed])
    # from -57 % / -25 % to +2.6 % / +0.63 %; converging at second order again
    assert abs(err[0]) < 0.035 and abs(err[1]) < 0.01
    assert np.all(np.abs(err) < 0.1 * np.abs(full))
    assert 1.7 < np.log(abs(err[0] / err[1])) / np.log(2.0) < 2.3
    # at nu = 0 there is no lambda term: identical to the full rule
    zero = solve_strip(reduced, rows_per_h=3, poisson_ratio=0.0).error
    assert zero == pytest.approx(solve_strip(FenicsxEngine, rows_per_h=3, poisson_ratio=0.0).error, abs=1e-9)
