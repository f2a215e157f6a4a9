"""Convergence study for verification 9 (bilayer strip vs Timoshenko's bimetal curvature).

Uses the solver and measures of tests/verification/test_bilayer_timoshenko.py and prints tables
(element size, curvature, relative error, observed order between successive meshes):

1. uniform refinement dx = dz = h / rows (the test's sequence, extended);
2. dz refined at fixed dx, and dx refined at fixed dz: which of the two controls the error;
3. the O(eps) geometric-nonlinearity floor (eps = 1e-3 vs 1e-4) and other (m, n) pairs.

    /tmp/venv/bin/python bench/bilayer_convergence.py [--max-rows 18]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "tests"), str(ROOT / "tests" / "verification")]

from test_bilayer_timoshenko import (  # noqa: E402
    E_BOTTOM,
    E_TOP,
    EPS,
    T_BOTTOM,
    T_TOP,
    locking_error_estimate,
    solve_bilayer,
    timoshenko_curvature,
)


def table(title, runs, kappa_t, size_of):
    print(f"\n{title}\n  Timoshenko kappa = {kappa_t:.8e} 1/um")
    print(f"  {'nx':>5} {'nz':>4} {'elems':>6} {'dx':>8} {'dz':>8} {'kappa':>14} {'error':>10} {'est':>10} "
          f"{'order':>6} {'circle err':>10} {'s':>5}")
    prev = None
    for r, wall, est in runs:
        err = r.kappa_rotation / kappa_t - 1.0
        order = ""
        if prev is not None:
            order = f"{np.log(abs(prev[1] / err)) / np.log(size_of(prev[0]) / size_of(r)):6.2f}"
        print(f"  {r.nx:5d} {r.nz:4d} {r.num_elements:6d} {r.dx:8.4f} {r.dz:8.4f} {r.kappa_rotation:14.8e} "
              f"{err:+10.3e} {est:+10.3e} {order:>6} {r.kappa_circle / kappa_t - 1:+10.3e} {wall:5.1f}")
        prev = (r, err)


def timed(est_args=(T_TOP, T_BOTTOM, E_TOP, E_BOTTOM), **kw):
    t = time.perf_counter()
    r = solve_bilayer(**kw)
    return r, time.perf_counter() - t, locking_error_estimate(r.dx, *est_args)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--max-rows", type=int, default=18, help="finest rows per thickness (multiple of 3)")
    a = ap.parse_args()
    h = T_TOP + T_BOTTOM
    kt = timoshenko_curvature(EPS, h, T_TOP / T_BOTTOM, E_TOP / E_BOTTOM)
    print(f"bilayer m = t1/t2 = {T_TOP / T_BOTTOM:g}, n = E1/E2 = {E_TOP / E_BOTTOM:g}, h = {h:g}, "
          f"L = 10 h, eps = {EPS:g}, nu = 0; est = -S dx^2/D (shear-locking estimate)")

    rows = list(range(3, a.max_rows + 1, 3))
    runs = [timed(rows_per_h=n) for n in rows]
    table("1. uniform refinement dx = dz = h/rows", runs, kt, lambda r: r.dx)
    ks = np.array([r.kappa_rotation for r, _, _ in runs])
    dxs = np.array([r.dx for r, _, _ in runs])
    p = np.polyfit(np.log(dxs), np.log(np.abs(ks / kt - 1)), 1)[0]
    rr = dxs[-2] / dxs[-1]
    kinf = ks[-1] + (ks[-1] - ks[-2]) / (rr**p - 1)
    note = "" if len(runs) >= 3 else " (2 meshes: order from them, so this is not a check)"
    print(f"  least-squares order {p:.3f}; Richardson limit {kinf:.8e} (error {kinf / kt - 1:+.2e}){note}")

    runs = [timed(rows_per_h=n, aspect=n / 9.0) for n in (3, 6, 9, 12, 18)]  # dx = aspect h/n = h/9
    table("2a. dz refined at fixed dx = h/9", runs, kt, lambda r: r.dz)
    runs = [timed(rows_per_h=3, aspect=a_) for a_ in (1.0, 0.5, 1 / 3, 0.25)]  # dz fixed at h/3
    table("2b. dx refined at fixed dz = h/3", runs, kt, lambda r: r.dx)

    for eps in (1e-3, 1e-4):
        runs = [timed(rows_per_h=n, eps=eps) for n in (9, 12)]
        kt_eps = timoshenko_curvature(eps, h, T_TOP / T_BOTTOM, E_TOP / E_BOTTOM)
        table(f"3a. eps = {eps:g}", runs, kt_eps, lambda r: r.dx)

    for (t1, t2, e1, e2) in [(2 / 3, 1 / 3, 300.0, 100.0), (0.5, 0.5, 100.0, 100.0), (0.25, 0.75, 1000.0, 100.0)]:
        step = {(2 / 3, 1 / 3): 3, (0.5, 0.5): 2, (0.25, 0.75): 4}[(t1, t2)]
        runs = [timed(est_args=(t1, t2, e1, e2), rows_per_h=step * k, t_top=t1, t_bottom=t2,
                      e_top=e1, e_bottom=e2) for k in (1, 2, 3, 4)]
        table(f"3b. m = {t1 / t2:g}, n = {e1 / e2:g}", runs, timoshenko_curvature(EPS, t1 + t2, t1 / t2, e1 / e2),
              lambda r: r.dx)


if __name__ == "__main__":
    main()
