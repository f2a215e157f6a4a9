"""Two rules of the step control, each on a problem built so that the rule decides the outcome:

* the residual tolerance is relative to the size of the forces that balance (force_scale), not
  only to |g_0|: a tiny sub-step starts almost balanced, and round-off in forces of size F can
  never get below residual_rtol * |g_0|;
* after a successful sub-step the next one doubles again (up to the nominal step).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import scipy.sparse as sp

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from slab import SuperLUSolver  # noqa: E402

import morphofold.simulation.stepper as stepper
from morphofold.bespoke.newton import Evaluation, newton_solve
from morphofold.constraints import DofConstraints
from morphofold.convergence import NewtonOptions
from morphofold.engine import SubstepResult
from morphofold.state import TissueState


class _NoisyLinearProblem:
    """g(x) = (x - x*) + noise of size eps at every evaluation: the round-off of summing forces
    of size force_scale; no iterate can have |g| below ~eps."""

    def __init__(self, n, eps, force_scale, seed=0):
        self.reduced = DofConstraints(n).reduce()
        self.target = np.linspace(1.0, 2.0, n)
        self.eps, self.force_scale = eps, force_scale
        self.rng = np.random.default_rng(seed)

    def evaluate(self, x, *, with_matrix):
        g = (x - self.target) + self.eps * self.rng.choice([-1.0, 1.0], size=x.size)
        K = sp.identity(x.size, format="csr") if with_matrix else None
        return Evaluation(g, K, np.ones(1), self.force_scale)


def test_the_residual_tolerance_follows_the_force_scale_not_only_the_first_residual():
    # a step that starts 1e-6 pN out of balance, with forces of 1e3 pN summing to it (round-off 1e-9)
    x0 = np.linspace(1.0, 2.0, 12) + 1e-6
    options = NewtonOptions(update_tolerance_um=1e-8, residual_rtol=1e-8, residual_atol=1e-12, max_iterations=10)
    with_scale = newton_solve(_NoisyLinearProblem(12, 1e-9, 1e3), x0, linear_solver=SuperLUSolver(), options=options)
    assert with_scale.converged and with_scale.iterations <= 2
    # the same problem judged against |g_0| alone: 1e-8 * 1e-6 pN is below the round-off, forever
    without = newton_solve(_NoisyLinearProblem(12, 1e-9, 0.0), x0, linear_solver=SuperLUSolver(), options=options)
    assert not without.converged and "no convergence in 10 Newton iterations" in without.reason


class _Model:
    state_updaters = ()


def test_the_sub_step_grows_back_after_a_success(monkeypatch):
    """A nominal 900 s step whose first 225 s only converge with sub-steps <= 225 s: 900 and 450
    fail, 225 succeeds, then the sub-step doubles back to 450 (which succeeds: the hard part is
    over) and the last 225 s close the step: sub-steps 225, 450, 225."""
    tried = []

    def fake_substep(model, state, dt, linear_solver, options):
        tried.append((state.time_s, dt))
        ok = dt <= 225.0 or state.time_s >= 225.0
        result = SubstepResult(ok, 3, state.positions_um.reshape(-1), [1.0, 0.0], [1.0], "" if ok else "no convergence")
        return state.growth_gradients, result, {}

    monkeypatch.setattr(stepper, "_substep", fake_substep)
    state = TissueState.initial(np.zeros((1, 3)), 1)
    new, report = stepper.advance(_Model(), state, 900.0, linear_solver=None, max_halvings=4)
    assert tried == [(0.0, 900.0), (0.0, 450.0), (0.0, 225.0), (225.0, 450.0), (675.0, 225.0)]
    assert report.substeps == 3 and report.halvings == 2 and new.time_s == 900.0


class _StiffDragProblem:
    """g = c (x - x*) + noise at the round-off of c |x| (a huge drag c/dt of a tiny sub-step):
    the residual cannot fall below ~c eps |x| while the updates are at the round-off of x."""

    def __init__(self, n, c):
        self.reduced = DofConstraints(n).reduce()
        self.target = np.linspace(100.0, 101.0, n)
        self.c = c
        self.rng = np.random.default_rng(1)

    def evaluate(self, x, *, with_matrix):
        floor = self.c * 1e-14 * np.abs(x)
        g = self.c * (x - self.target) + floor * self.rng.choice([-1.0, 1.0], size=x.size)
        K = (self.c * sp.identity(x.size, format="csr")) if with_matrix else None
        return Evaluation(g, K, np.ones(1), 1.0)


def test_a_residual_at_its_round_off_floor_with_vanishing_updates_is_converged():
    x0 = np.linspace(100.0, 101.0, 8) + 1e-9
    options = NewtonOptions(update_tolerance_um=1e-8, residual_rtol=1e-8, residual_atol=1e-10, max_iterations=10)
    result = newton_solve(_StiffDragProblem(8, 1e10), x0, linear_solver=SuperLUSolver(), options=options)
    # |g| ~ 1e10 * 1e-14 * 100 = 1e-2 pN can never reach 1e-8 * max(|g_0| = 10 pN, F = 1): accepted
    # as converged once the updates (~1e-14 µm) are far below the tolerance and |g| stops falling
    assert result.converged and result.iterations <= 4
    assert result.residual_norms[-1] > 1e-8 * 10.0
    np.testing.assert_allclose(result.positions_flat, np.linspace(100.0, 101.0, 8), rtol=0, atol=1e-11)
