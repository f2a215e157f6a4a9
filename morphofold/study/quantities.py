"""Quantities of interest of the accuracy study, measured on the final state of a run.

Each quantity is a function ``(scenario, mesh, positions_um) -> dict[name, value]`` (µm, 1/µm,
dimensionless); the first entry is the primary one, whose error the study plots. ``ANALYTIC``
gives the closed-form value of the primary entry where there is one (bilayer, uniform disc),
from the scene itself, so a ladder cannot disagree with its scene.

- ``bilayer_curvature``: curvature (1/µm) of a two-layer strip, circle fitted to the deformed
  interface nodes away from the free ends (3 thicknesses each side); analytic: Timoshenko's
  bimetal formula (exact for nu = 0 and a small growth strain; tests/verification/
  test_bilayer_timoshenko.py).
- ``disc_area``: area of the basal surface over its reference area; analytic exp((r_x + r_y) t)
  for uniform in-plane growth (stress-free, exact at any mesh and step: what is left is the
  Newton tolerance and round-off).
- ``fold_depth``: depth (µm) of the deepest dip of the apical midline profile, and its relative
  DV position (0..1) (``morphofold.plot.tissue``).
- ``fold_positions``: relative DV positions of the folds detected at the midline (spec 3.1-3.2,
  ``morphofold.analysis.folds``), the count as ``folds``.
- ``displacement_rms``: root-mean-square node displacement (µm), the default of a scene with no
  ladder.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from morphofold.config.schema import Scenario
from morphofold.mesh.prism_mesh import PrismMesh

__all__ = ["QUANTITIES", "ANALYTIC", "ERROR_KIND", "timoshenko_curvature", "circle_curvature"]


def timoshenko_curvature(eps: float, h: float, m: float, n: float) -> float:
    """Timoshenko's bimetal curvature (1/µm); m = t1/t2, n = E1/E2 for the same layer 1."""
    return 6.0 * eps * (1.0 + m) ** 2 / (h * (3.0 * (1.0 + m) ** 2 + (1.0 + m * n) * (m**2 + 1.0 / (m * n))))


def circle_curvature(xz: np.ndarray) -> float:
    """1/R of the algebraic (Kasa) circle fit of (P, 2) points (centred and scaled)."""
    c = xz.mean(axis=0)
    s = np.abs(xz - c).max()
    p = (xz - c) / s
    A = np.column_stack([p[:, 0], p[:, 1], np.ones(len(p))])
    b = -(p**2).sum(axis=1)
    (D, E, F), *_ = np.linalg.lstsq(A, b, rcond=None)
    return float(1.0 / (np.sqrt(D**2 / 4.0 + E**2 / 4.0 - F) * s))


def _layer_modulus(scenario: Scenario, layer: str) -> float:
    """Young's modulus (Pa) of a layer: the last material rule that names it or names no layer."""
    E = None
    for rule in scenario.materials:
        if not rule.layers or layer in rule.layers:
            E = rule.youngs_modulus_pa
    if E is None:
        raise ValueError(f"no material rule gives layer {layer!r} a Young's modulus")
    return float(E)


def _bilayer_parameters(scenario: Scenario) -> tuple[float, float, float, float, float]:
    """(t_bottom, t_top, E_bottom, E_top, growth strain of the top layer along x)."""
    layers = scenario.mesh.layers
    if len(layers) != 2:
        raise ValueError("bilayer_curvature needs a scene of exactly two layers")
    bottom, top = layers
    rate = sum(g.rates_per_h[0] for g in scenario.growth if top.name in (g.layers or ()))
    duration_h = (scenario.time.end_s - scenario.time.start_s) / 3600.0
    return (bottom.thickness_um, top.thickness_um, _layer_modulus(scenario, bottom.name),
            _layer_modulus(scenario, top.name), float(np.expm1(rate * duration_h)))


def bilayer_curvature(scenario: Scenario, mesh: PrismMesh, x: np.ndarray) -> dict[str, float]:
    t_bottom, t_top, *_ = _bilayer_parameters(scenario)
    rows_bottom = scenario.mesh.layers[0].rows
    interface = mesh.node_columns[:, rows_bottom]  # (columns,) node at the interface of each column
    X = mesh.positions_um[interface]
    h = t_bottom + t_top
    keep = (X[:, 0] >= X[:, 0].min() + 3 * h) & (X[:, 0] <= X[:, 0].max() - 3 * h)
    return {"curvature_per_um": circle_curvature(x[interface[keep]][:, [0, 2]])}


def bilayer_analytic(scenario: Scenario) -> float:
    t_bottom, t_top, e_bottom, e_top, eps = _bilayer_parameters(scenario)
    return timoshenko_curvature(eps, t_top + t_bottom, t_top / t_bottom, e_top / e_bottom)


def _triangle_areas(x: np.ndarray, tris: np.ndarray) -> np.ndarray:
    p = x[tris]
    return 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)


def disc_area(scenario: Scenario, mesh: PrismMesh, x: np.ndarray) -> dict[str, float]:
    from morphofold.analysis.topology import exposed_faces

    _, tris = exposed_faces(mesh, "basal")
    return {"area_ratio": float(_triangle_areas(x, tris).sum() / _triangle_areas(mesh.positions_um, tris).sum())}


def disc_area_analytic(scenario: Scenario) -> float:
    rates = [g.rates_per_h for g in scenario.growth]
    if len(rates) != 1:
        raise ValueError("disc_area's analytic value needs one uniform growth source")
    t_h = (scenario.time.end_s - scenario.time.start_s) / 3600.0
    return float(np.exp((rates[0][0] + rates[0][1]) * t_h))


def fold_depth(scenario: Scenario, mesh: PrismMesh, x: np.ndarray) -> dict[str, float]:
    from morphofold.plot.tissue import fold_depth_um, midline_profile

    profile = midline_profile(mesh, x)
    z, xs = profile.apical_z_um, profile.apical_x_um
    left = np.maximum.accumulate(z)
    right = np.maximum.accumulate(z[::-1])[::-1]
    k = int(np.argmax(np.minimum(left, right) - z))
    return {"depth_um": fold_depth_um(profile), "position_rel": float((xs[k] - xs.min()) / (xs.max() - xs.min()))}


def fold_positions(scenario: Scenario, mesh: PrismMesh, x: np.ndarray) -> dict[str, float]:
    from morphofold.analysis.folds import detect_folds, midline_folds

    detection = detect_folds(mesh, x, threshold_um=scenario.analysis.fold_distance_um or 3.0)
    folds = midline_folds(mesh, x, detection)
    out = {f"fold_{i + 1}_position_rel": f.relative_position for i, f in enumerate(folds)}
    out["folds"] = float(len(folds))
    return out


def displacement_rms(scenario: Scenario, mesh: PrismMesh, x: np.ndarray) -> dict[str, float]:
    return {"displacement_rms_um": float(np.sqrt(np.mean(np.sum((x - mesh.positions_um) ** 2, axis=1))))}


QUANTITIES: dict[str, Callable[[Scenario, PrismMesh, np.ndarray], dict[str, float]]] = {
    "bilayer_curvature": bilayer_curvature,
    "disc_area": disc_area,
    "fold_depth": fold_depth,
    "fold_positions": fold_positions,
    "displacement_rms": displacement_rms,
}
#: closed form of the primary entry, from the scene
ANALYTIC: dict[str, Callable[[Scenario], float]] = {
    "bilayer_curvature": bilayer_analytic,
    "disc_area": disc_area_analytic,
}
#: how the primary error is measured: "relative" |Q/Q_ref - 1| of the primary entry, or
#: "max_abs" the largest |Q - Q_ref| over the entries (NaN when the fold counts differ)
ERROR_KIND: dict[str, str] = {
    "bilayer_curvature": "relative",
    "disc_area": "relative",
    "fold_depth": "relative",
    "fold_positions": "max_abs",
    "displacement_rms": "relative",
}
