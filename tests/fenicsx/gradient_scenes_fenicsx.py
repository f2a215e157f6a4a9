"""The scenes of the FEniCSx gradient checks (tests/fenicsx/test_fenicsx_gradients.py), made from
the small scene of tests/gradient_scene.py."""

from __future__ import annotations

import sys
import tomllib
from pathlib import Path

from morphofold.config.loader import scenario_from_dict

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from gradient_scene import ECM_AND_BARRIER, grid_control_growth, with_growth  # noqa: E402

#: the small scene's tissue grown by the experimental 48-64 h map read at pinned positions under a
#: 3 × 4 control grid, with the explicit ECM (basal and lateral, remodelling with a half-life of
#: 0.5 h) and the IPC barrier between the boundary's primitives (d̂ 2 µm on 3 µm sides), two steps;
#: Newton converged less tightly (the run's PSD-projected barrier Hessian converges linearly)
GRID_ECM_BARRIER = with_growth(grid_control_growth()).replace(
    "update_tolerance_um = 1e-11", "update_tolerance_um = 1e-10\nmax_newton_iterations = 80").replace(
    "residual_tolerance = 1e-13", "residual_tolerance = 1e-12") + ECM_AND_BARRIER


def grid_ecm_barrier_scene(data_dir):
    """The scene of ``GRID_ECM_BARRIER``, validated."""
    return scenario_from_dict(tomllib.loads(GRID_ECM_BARRIER), data_dir=data_dir)
