"""Gradients through growth that depends on the positions it is read at (a ring source, a grid map
at the current relative positions) against central finite differences of whole runs, and the
position pullbacks (morphofold.sensitivity.source_position_adjoint) against central differences
of the NumPy sources the runs use. The combined scene (pins taken again during the run, ECM
remodelling, the barrier) is tests/verification/test_gradients_combined.py."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

import morphofold.sensitivity.adjoint as adjoint
from morphofold.growth.base import GrowthContext
from morphofold.physics.tissue_growth import TissueGrowth
from morphofold.sensitivity import TargetPositions, gradient_of_run
from morphofold.sensitivity.source_position_adjoint import (
    SourcePositionCotangents,
    centres_pullback,
    grid_rates_and_angles_jax,
    relative_positions_pullback,
    source_position_pullback,
)
from morphofold.simulation.setup import build_mesh, growth_sources

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from gradient_scene import central_difference_of_runs as central_difference  # noqa: E402
from gradient_scenes_combined import CURRENT_GRID, RING, scene  # noqa: E402


def relative_errors(sc, keys, objective):
    """{key: (adjoint, central difference)} of one gradient run and two runs per key."""
    result = gradient_of_run(sc, keys, objective)
    return {key: (result.gradient[key], central_difference(sc, key, objective)) for key in keys}


def assert_match(pairs, rtol=1e-5):
    for key, (adj, fd) in pairs.items():
        assert abs(fd) > 0, key
        assert adj == pytest.approx(fd, rel=rtol), key


def random_target(mesh, seed):
    return TargetPositions(mesh.positions_um + np.random.default_rng(seed).normal(size=mesh.positions_um.shape))


def _deformed(mesh):
    """The reference turned, sheared and bent a little: relative positions and distances change, and
    no two nodes tie for an extreme of the bounding box (a central difference across a tie sees
    half the one-sided slope)."""
    c, s = np.cos(0.3), np.sin(0.3)
    X = mesh.positions_um
    x = X @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]]).T
    x[:, 0] += 0.1 * X[:, 1] + 0.003 * X[:, 0] ** 2 + 0.05 * X[:, 2]  # z: a prism column's nodes apart
    x[:, 1] += 0.03 * X[:, 2]
    x[:, 2] += 0.01 * X[:, 1] ** 2
    return x


def _context(growth, x):
    return GrowthContext(0.0, 900.0, growth.mesh.num_elements, growth.element_centres_relative(x),
                         element_centres_um=x[growth.mesh.elements].mean(axis=1))


def _objective_of_sources(growth, weights_r, weights_a):
    """x -> Σ w_r·rates + w_a·θ_g of the first source at x (the NumPy source the run uses)."""
    def value(x):
        planar = growth.growth_sources[0].growth(_context(growth, x))
        return float(np.sum(weights_r * planar.rates_per_s) + np.dot(weights_a, planar.orientation_rad))
    return value


@pytest.mark.parametrize("text", [RING, CURRENT_GRID], ids=["ring", "current_grid"])
def test_the_position_pullbacks_match_central_differences_of_the_numpy_sources(text, data_dir):
    sc = scene(text, data_dir)
    mesh = build_mesh(sc)
    growth = TissueGrowth(mesh, growth_sources(sc, mesh))
    x = _deformed(mesh)
    rng = np.random.default_rng(7)
    w_r, w_a = rng.normal(size=(mesh.num_elements, 3)) * 3600.0, rng.normal(size=mesh.num_elements)
    bars = SourcePositionCotangents(np.zeros((mesh.num_elements, 3)), np.zeros((mesh.num_elements, 2)),
                                    np.zeros((mesh.num_elements, 2)))
    source_position_pullback(growth.growth_sources[0], _context(growth, x), w_r, w_a, bars)
    x_bar = centres_pullback(mesh.elements, mesh.num_nodes, bars.centres_um)
    x_bar += relative_positions_pullback(growth, x, bars.relative)
    value = _objective_of_sources(growth, w_r, w_a)
    h = 1e-6  # µm: the sources are piecewise polynomial in x, cells and extreme nodes held
    dofs = np.argsort(np.abs(x_bar).reshape(-1))[-6:]  # the largest, the bounding box's nodes among them
    assert np.abs(x_bar).max() > 0
    for node, axis in [divmod(int(d), 3) for d in dofs]:
        up, down = x.copy(), x.copy()
        up[node, axis] += h
        down[node, axis] -= h
        fd = (value(up) - value(down)) / (2 * h)
        assert x_bar[node, axis] == pytest.approx(fd, rel=1e-6, abs=1e-8 * np.abs(x_bar).max())


@pytest.mark.parametrize("options", [{}, {"corner_quarter_turns": True},
                                     {"corner_quarter_turns": True, "isotropic_corners": "zero_angle_in_sum"},
                                     {"isotropic": True}, {"interpolation": "step"}])
def test_the_jax_grid_map_equals_the_numpy_interpolation(options, data_dir):
    import dataclasses

    from morphofold.bespoke._jax import enable_x64

    sc = scene(CURRENT_GRID, data_dir)
    mesh = build_mesh(sc)
    source = dataclasses.replace(growth_sources(sc, mesh)[0], **options)
    rel = np.random.default_rng(8).uniform(0.0, 1.0, size=(500, 2))
    rates, angles = source.rates_and_angles(rel)
    with enable_x64(True):
        jax_rates, jax_angles = (np.asarray(a) for a in grid_rates_and_angles_jax(source, rel)(rel))
    np.testing.assert_allclose(jax_rates, rates, rtol=0, atol=1e-13)
    np.testing.assert_allclose(jax_angles, angles, rtol=1e-14, atol=1e-13)  # degrees, up to 180
    assert np.ptp(angles) > 1.0 or options.get("isotropic")  # the map is oriented


def _without_position_pullback(monkeypatch, sc, keys, objective):
    """The adjoint with the sources' position dependence dropped (what the run's x̄ would miss)."""
    with monkeypatch.context() as m:
        m.setattr(adjoint, "_source_positions_pullback",
                  lambda problem, sub, *args: np.zeros_like(sub.previous_positions_um))
        return gradient_of_run(sc, keys, objective).gradient


def test_gradients_of_a_ring_source_s_rates_match_central_differences(monkeypatch):
    sc = scene(RING)
    mesh = build_mesh(sc)
    objective = random_target(mesh, 5)
    keys = ["growth[0].rates_per_h[0]", "growth[0].angle_deg"]
    pairs = relative_errors(sc, keys, objective)
    assert_match(pairs)
    # the rates' dependence on the positions matters at this tolerance: without it the test fails
    dropped = _without_position_pullback(monkeypatch, sc, keys, objective)
    assert max(abs(dropped[k] / pairs[k][1] - 1.0) for k in keys) > 1e-4


def test_gradients_of_a_grid_map_read_at_current_positions_match_central_differences(monkeypatch, data_dir):
    sc = scene(CURRENT_GRID, data_dir)
    mesh = build_mesh(sc)
    objective = random_target(mesh, 6)
    keys = ["growth[0].control[1,2]", "growth[0].scale"]
    pairs = relative_errors(sc, keys, objective)
    assert_match(pairs)
    dropped = _without_position_pullback(monkeypatch, sc, keys, objective)
    assert max(abs(dropped[k] / pairs[k][1] - 1.0) for k in keys) > 1e-4


def test_forward_sensitivities_refuse_position_dependent_growth_and_auto_takes_the_adjoint(monkeypatch):
    """The positions' part of the growth has a pullback (the adjoint), no push-forward: a forward
    sweep of a ring-source run is refused, and mode="auto" with one key (where it would take the
    forward sweep) takes the adjoint."""
    import morphofold.sensitivity.forward as forward
    from morphofold.sensitivity.parameters import NotDifferentiableError

    sc = scene(RING)
    sc = sc.model_copy(update={"solver": sc.solver.model_copy(update={"engine": "bespoke"})})
    objective = random_target(build_mesh(sc), 3)
    key = "growth[0].rates_per_h[0]"
    with pytest.raises(NotDifferentiableError, match="reads the current positions"):
        gradient_of_run(sc, [key], objective, mode="forward")
    swept = []
    monkeypatch.setattr(forward, "forward_sweep", lambda *a: swept.append(a) or pytest.fail("forward sweep"))
    auto = gradient_of_run(sc, [key], objective)
    assert swept == []
    assert auto.gradient[key] == pytest.approx(gradient_of_run(sc, [key], objective, mode="adjoint").gradient[key],
                                               rel=1e-12)
