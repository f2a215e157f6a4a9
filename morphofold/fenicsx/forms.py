"""The growth-decomposed hyperelastic weak form in UFL (spec eq. 4, 7-10), on 6-node prisms.

The unknown is the P1 displacement u = x - X (µm); Fg, mu and lambda are one value per cell
(DG0). The stored energy per unit reference volume is det(Fg) W(Fe) with W per unit grown
volume, so the residual ``derivative(Pi, u)`` is the elastic nodal force of eq. (4)/(34) and
its derivative the consistent tangent of eq. (11)-(13) (the Hessian of Pi: symmetric).

Quadrature: the spec's 6-point rule (Supplementary Table 2) mapped to DOLFINx's reference prism
(zeta in [-1, 1] -> z = (1 + zeta)/2 in [0, 1], weights halved), so both engines integrate
exactly the same sums. The external drag (eq. 14) is not a UFL term: FFCx 0.5 has no facet
integrals on prisms, so ``morphofold.fenicsx.engine`` adds it to the assembled vectors.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import ufl

from morphofold.fenicsx import dolfinx_compat as compat
from morphofold.physics.prism import GAUSS_POINTS, GAUSS_WEIGHTS

__all__ = ["QUADRATURE_POINTS", "QUADRATURE_WEIGHTS", "GrownNeoHookeanForms", "grown_neo_hookean_forms"]

# the 6-point rule of Supplementary Table 2 in DOLFINx's reference prism, (6, 3) and (6,)
QUADRATURE_POINTS = np.column_stack([GAUSS_POINTS[:, :2], 0.5 * (1.0 + GAUSS_POINTS[:, 2])])
QUADRATURE_WEIGHTS = 0.5 * GAUSS_WEIGHTS


@dataclass(frozen=True, eq=False)
class GrownNeoHookeanForms:
    """The compiled forms and point expressions of one mesh."""

    residual: object  # elastic nodal forces g(u), pN
    jacobian: object  # dg/du, Pa µm
    det_fe: object  # Expression: det Fe at the 6 quadrature points of each cell
    reference_stress: object  # Expression: dPsi/dF = det(Fg) P(Fe) Fg^-T (Pa) at the 6 points, row-major


def grown_neo_hookean_forms(u, growth_gradient, mu, lam, *, quadrature_degree: int | None = None,
                            reduced_volumetric: bool = False) -> GrownNeoHookeanForms:
    """Forms of Pi(u) = sum over cells of det(Fg) W(F Fg^-1) dV for Functions u (P1 vector),
    growth_gradient (DG0 tensor), mu, lam (DG0, Pa). ``quadrature_degree``: None for the spec's
    6-point rule (both engines), else FFCx's default prism rule of that degree (the accuracy
    study's knob, morphofold.study; det Fe is still checked at the 6 points).
    ``reduced_volumetric``: the lambda term of eq. 8 at the cell centre only (selective reduced
    integration, a remedy for the volumetric locking of linear prisms at nu -> 0.5; measured
    in tests/stability/test_near_incompressible.py; not the spec's rule, off by default)."""
    mesh = u.function_space.mesh
    if quadrature_degree is None:
        dx = compat.quadrature_measure(mesh, QUADRATURE_POINTS, QUADRATURE_WEIGHTS)
    else:
        dx = ufl.dx(domain=mesh, metadata={"quadrature_degree": int(quadrature_degree)})
    v, du = ufl.TestFunction(u.function_space), ufl.TrialFunction(u.function_space)

    F = ufl.variable(ufl.Identity(3) + ufl.grad(u))           # total deformation gradient
    Fe = F * ufl.inv(growth_gradient)                         # eq. 7: F = Fe Fg
    Je = ufl.det(Fe)
    Ce = Fe.T * Fe
    W = mu / 2 * (ufl.tr(Ce) - 3) - mu * ufl.ln(Je) + lam / 2 * ufl.ln(Je) ** 2   # eq. 8
    psi = ufl.det(growth_gradient) * W                        # per unit reference volume
    if reduced_volumetric:
        W_volumetric = lam / 2 * ufl.ln(Je) ** 2
        dx_centre = compat.quadrature_measure(mesh, np.array([[1 / 3, 1 / 3, 0.5]]), np.array([0.5]))
        Pi = (psi - ufl.det(growth_gradient) * W_volumetric) * dx + ufl.det(growth_gradient) * W_volumetric * dx_centre
    else:
        Pi = psi * dx

    residual = ufl.derivative(Pi, u, v)                       # eq. 4: g = int sigma grad N dv
    jacobian = ufl.derivative(residual, u, du)                # eq. 11-13
    return GrownNeoHookeanForms(
        residual=compat.compile_form(residual),
        jacobian=compat.compile_form(jacobian),
        det_fe=compat.compile_expression(Je, QUADRATURE_POINTS),
        reference_stress=compat.compile_expression(ufl.diff(psi, F), QUADRATURE_POINTS),
    )
