"""A fold closing onto itself, with contact (packing, spec 2.6.1; the IPC barrier, issue 21) and
without.

The case: a U-fold (tests/folded_sheet.py: a 3 µm sheet, 6 µm walls whose apical faces stand
2 µm apart) taken as the reference shape, its flat ends held, the two walls pushed towards each
other by nodal forces (1 pN per node, drag 10 Pa·s/µm on both surfaces), 16 steps of 0.5 s.
The gap is the mean x distance between the two walls' apical nodes (2 µm at the start, < 0 once
they crossed). Measured, step 1, 4, 8, 9, 12, 16 (the two engines agree to the digits shown):

    packing on    1.71  1.04  0.48  0.45  0.17  -0.23 µm   (50-127 packing pairs, 2 halvings)
    contact off   1.71  1.05  0.42  0.29  -0.03 -0.37 µm   (no halving)

- Contact off (both engines): nothing stops the walls; they pass through each other and the run
  still completes: each element stays valid, the engine simply does not see the other wall. The
  result is a tissue through itself, a state without physical meaning that no element check
  flags: the reason contact is on wherever folds close (demos/wing_disc_ecm.toml).
- Contact on (both engines: the FEniCSx engine calls the same packing terms): packing engages
  and stalls the walls at ~0.45 µm (about 2 Δpack) for two steps, then lets them through, two
  steps behind the run without contact. A defect, recorded by the strict xfail below: node-based
  packing (2.6.1) with a saturating force does not hold a fold pushed shut with 1 pN per node.
- The IPC barrier ([contact.barrier], both engines): the walls stop at a gap of 0.23 µm (1 pN)
  and 0.085 µm (10 pN per node), the surface intersection-free after every step (the frame
  check of analysis/intersections.py, mirror half included): the strict xfail is packing's only.
"""

from __future__ import annotations

from dataclasses import replace

import folded_sheet as fs
import numpy as np
import pytest
from healthy import assert_healthy
from slab import SuperLUSolver

from morphofold.analysis.intersections import FrameIntersections
from morphofold.constraints import DofConstraints
from morphofold.convergence import NewtonOptions
from morphofold.simulation.stepper import advance
from morphofold.state import TissueState

PUSH_PN = 1.0
STEPS, DT_S = 16, 0.5


def _closing_fold(engine_class, *, packing: bool | None, barrier: bool = False, push_pn: float = PUSH_PN,
                  steps: int = STEPS, options: NewtonOptions | None = None):
    flat, folded = fs.folded_sheet(1)
    mesh = replace(flat, positions_um=folded).check()
    s = flat.positions_um[:, 0]  # arc length along the sheet
    wall1_start = fs.FLAT + np.pi * fs.RC / 2
    wall2_start = wall1_start + fs.WALL + np.pi * fs.R
    wall1 = (s > wall1_start + 0.5) & (s < wall1_start + fs.WALL)
    wall2 = (s > wall2_start) & (s < wall2_start + fs.WALL - 0.5)
    forces = np.zeros((mesh.num_nodes, 3))
    forces[wall1, 0] = push_pn  # wall 1 is on the low-x side of the fold
    forces[wall2, 0] = -push_pn
    held = np.flatnonzero((s < 3.0) | (s > s.max() - 3.0))
    c = DofConstraints(mesh.num_dofs)
    for k in range(3):
        c = c.fix(3 * held + k, mesh.positions_um[held, k])
    kw = dict(youngs_modulus_pa=100.0, poisson_ratio=0.3, apical_viscosity_pa_s_per_um=10.0,
              basal_viscosity_pa_s_per_um=10.0, constraints=c, applied_forces_pn=forces)
    if packing is not None:
        from morphofold.config.schema.contact import ContactSection

        kw["contact"] = ContactSection(packing={"force_per_volume_pa_per_um": 100.0} if packing else None)
    if barrier:
        from morphofold.config.schema.contact import ContactSection

        kw["contact"] = ContactSection(barrier={})
    model = engine_class(mesh, **kw)
    state = TissueState.initial(mesh.positions_um, mesh.num_elements)
    apical = mesh.node_surface == 1
    a1, a2 = np.flatnonzero(apical & wall1), np.flatnonzero(apical & wall2)
    check = FrameIntersections.of_mesh(mesh)
    halvings, iterations, gaps, crossed = 0, 0, [], []
    for _ in range(steps):
        state, report = advance(model, state, DT_S, linear_solver=SuperLUSolver(), options=options or NewtonOptions())
        halvings += report.halvings
        iterations += report.newton_iterations
        x = state.positions_um
        gaps.append(float((x[a2, 0].mean() - x[a1, 0].mean())))  # signed: < 0 when the walls crossed
        crossed.append(check.intersects(x, state.extras))  # the whole surface, mirror half included
    return model, state, np.array(gaps), halvings, np.array(crossed), iterations


@pytest.fixture(scope="module")
def with_packing(engine_class):
    return _closing_fold(engine_class, packing=True)


def test_closing_fold_with_packing_completes_and_packing_resists(engine_class, with_packing):
    model, state, gaps, halvings, _, _ = with_packing
    assert_healthy(model, state)
    assert halvings <= 3  # measured 2
    _, _, free, _, _, _ = _closing_fold(engine_class, packing=False)
    # packing stalls the closure near 0.45 µm: at step 9 the walls are 0.16 µm further apart
    # than without contact (measured 0.45 against 0.29)
    assert gaps[8] - free[8] > 0.1
    assert np.all(gaps[:8] - free[:8] > -0.02)  # and never closer (round-off aside)


@pytest.mark.xfail(strict=True, reason="defect: packing lets a fold pushed shut with 1 pN per node pass through "
                   "itself (gap -0.23 µm at step 16); see the module docstring")
def test_closing_fold_with_packing_never_crosses(with_packing):
    _, _, gaps, _, crossed, _ = with_packing
    assert gaps.min() > 0.0 and not crossed.any()


def test_closing_fold_without_contact_passes_through_itself(engine_class):
    model, state, gaps, halvings, crossed, _ = _closing_fold(engine_class, packing=False)
    assert_healthy(model, state)
    assert halvings == 0
    assert crossed[-1]  # the frame check sees it
    assert gaps[0] == pytest.approx(1.71, abs=0.02)
    assert gaps.min() < -0.3  # the apical faces crossed (measured -0.37 µm at step 16)


# --- the IPC barrier ([contact.barrier], issue 21) -----------------------------------------------
# Newton with the barrier: the PSD-projected pair Hessians converge linearly once the walls touch;
# the exact ones, used once Newton has settled (contact/barrier.py, PreparedBarrier._settled),
# restore quadratic convergence near the solution. Measured (both engines alike): 1 pN 99 Newton
# iterations in 16 steps (at most 19 a step; projected only: 195, at most 31), 10 pN 61 in
# 3 steps (29, 18, 14; projected only: 146, 67 in the first). The pushed-harder case gets 40
# iterations a sub-step, so that no step is halved, and the 3 steps in which its walls meet.
_HARDER = dict(push_pn=10.0, steps=3, options=NewtonOptions(max_iterations=40))
_MAX_ITERATIONS = {"1 pN": 130, "10 pN": 90}  # measured 99 and 61 (projected Hessian only: 195, 146)


@pytest.mark.parametrize("push", ["1 pN", "10 pN"])
def test_closing_fold_with_the_barrier_never_crosses(engine_class, push):
    """The walls close onto the barrier and stop: gap > 0 and an intersection-free surface after
    every step, pushed with 1 pN per node (16 steps) and ten times harder (3 steps, the walls
    meet in the first). Measured (bespoke): 1 pN gap 1.71, 1.05, 0.42, 0.33, 0.25, 0.23 µm at
    steps 1, 4, 8, 9, 12, 16, the smallest surface distance 0.091 µm (d̂ = 0.095 µm); 10 pN gap
    0.145, 0.088, 0.086 µm."""
    kw = _HARDER if push == "10 pN" else {}
    model, state, gaps, halvings, crossed, iterations = _closing_fold(engine_class, packing=None, barrier=True, **kw)
    assert_healthy(model, state)
    assert not crossed.any()
    assert halvings == 0 and iterations <= _MAX_ITERATIONS[push]
    assert gaps.min() > 0.05  # the mean wall gap; packing let it reach -0.23 µm
    x = state.positions_um.reshape(-1)
    barrier = model.problem.substep(state.positions_um, state.growth_gradients, DT_S, state.extras).term("barrier")
    d = barrier.min_distance_um(x)
    assert 0.0 < d < barrier.term.activation_distance_um  # in contact, never through
    if push == "1 pN":
        assert gaps[0] == pytest.approx(1.71, abs=0.02) and gaps[-1] == pytest.approx(0.23, abs=0.03)
