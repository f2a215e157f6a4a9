"""The growth-decomposed hyperelastic weak form in UFL (spec eq. 4, 7-13), on 6-node prisms.

The unknown is the P1 displacement u = x - X (µm); Fg^-1, det Fg, mu and lambda are one value
per cell (DG0, set once per sub-step by the engine, so no kernel inverts Fg). With F = I + grad u,
Fe = F Fg^-1 (eq. 7), Je = det Fe and the stored energy det(Fg) W(Fe) per unit reference volume
(eq. 8, W per unit grown volume), the residual and its tangent are written in closed form, as
the bespoke engine's ``_element_residual_tangent``: with dFe(v) = grad v Fg^-1 and
L(v) = grad v F^-1 = dFe(v) Fe^-1 (the spatial gradient of v), mu' = mu - lambda ln Je,

    g(v)     = int det(Fg) [ mu Fe : dFe(v) - mu' tr L(v) ] dX                     (eq. 4/34)
    K(v, du) = int det(Fg) [ lambda tr L(v) tr L(du) + mu' tr(L(v) L(du))
                             + mu dFe(v) : dFe(du) ] dX                             (eq. 11-13)

(first Piola stress P = mu (Fe - Fe^-T) + lambda ln Je Fe^-T pulled back through Fg; K is its
exact linearisation, symmetric: the Hessian of the energy). FFCx's kernel of this tangent is
cheaper than that of ``ufl.derivative`` applied twice to the energy with ``ufl.inv(Fg)`` inside
(docs/performance.md; the element matrices agree to round-off); tests/fenicsx/test_engine.py
and test_cell_assembly.py check it against finite differences of the residual, and the
residual against the bespoke engine's to round-off.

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
    residual_ufl: object = None  # the UFL form of ``residual`` (its derivatives: morphofold.fenicsx.sensitivity)


def grown_neo_hookean_forms(u, growth_inverse, growth_det, mu, lam, *, quadrature_degree: int | None = None,
                            reduced_volumetric: bool = False) -> GrownNeoHookeanForms:
    """Residual and tangent of Pi(u) = sum over cells of det(Fg) W(F Fg^-1) dV for Functions u
    (P1 vector), growth_inverse = Fg^-1 (DG0 tensor), growth_det = det Fg, mu, lam (DG0, Pa).
    ``quadrature_degree``: None for the spec's 6-point rule (both engines), else FFCx's default
    prism rule of that degree (the accuracy study's knob, morphofold.study; det Fe is still
    checked at the 6 points). ``reduced_volumetric``: the lambda terms of eq. 8 at the cell
    centre only (selective reduced integration, a remedy for the volumetric locking of linear
    prisms at nu -> 0.5; measured in tests/stability/test_near_incompressible.py; not the
    spec's rule, off by default)."""
    mesh = u.function_space.mesh
    if quadrature_degree is None:
        dx = compat.quadrature_measure(mesh, QUADRATURE_POINTS, QUADRATURE_WEIGHTS)
    else:
        dx = ufl.dx(domain=mesh, metadata={"quadrature_degree": int(quadrature_degree)})
    dx_volumetric = dx
    if reduced_volumetric:
        dx_volumetric = compat.quadrature_measure(mesh, np.array([[1 / 3, 1 / 3, 0.5]]), np.array([0.5]))
    v, du = ufl.TestFunction(u.function_space), ufl.TrialFunction(u.function_space)

    F = ufl.Identity(3) + ufl.grad(u)                        # total deformation gradient
    Fe = F * growth_inverse                                   # eq. 7: F = Fe Fg
    ln_je = ufl.ln(ufl.det(Fe))
    F_inv = ufl.inv(F)
    dFe_v, dFe_du = ufl.grad(v) * growth_inverse, ufl.grad(du) * growth_inverse
    L_v, L_du = ufl.grad(v) * F_inv, ufl.grad(du) * F_inv     # spatial gradients of v, du
    Jg = growth_det
    # mu' = mu - lambda ln Je split into its shear part (mu) and its volumetric part (lambda), so
    # that reduced_volumetric can move the lambda terms (those of lambda/2 ln^2 Je) to dx_volumetric
    residual = (Jg * mu * (ufl.inner(Fe, dFe_v) - ufl.tr(L_v)) * dx
                + Jg * lam * ln_je * ufl.tr(L_v) * dx_volumetric)
    jacobian = (Jg * mu * (ufl.inner(dFe_v, dFe_du) + ufl.tr(L_v * L_du)) * dx
                + Jg * lam * (ufl.tr(L_v) * ufl.tr(L_du) - ln_je * ufl.tr(L_v * L_du)) * dx_volumetric)
    return GrownNeoHookeanForms(
        residual=compat.compile_form(residual),
        jacobian=compat.compile_form(jacobian),
        det_fe=compat.compile_expression(ufl.det(Fe), QUADRATURE_POINTS),
        residual_ufl=residual,
    )
