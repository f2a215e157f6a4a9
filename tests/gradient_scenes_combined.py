"""Small scenes of the gradient checks through position-dependent growth and of the combined
scene of issue 24 (tests/verification/test_gradients_combined.py).

All are variants of ``gradient_scene.SMALL`` (a half ellipse of a few hundred prisms, rim held
in x, y, apical and basal drag, two compartments): the growth sections are replaced, the rest
kept."""

from __future__ import annotations

import sys
import tomllib
from pathlib import Path

from morphofold.config.loader import scenario_from_dict

sys.path.insert(0, str(Path(__file__).resolve().parent))
from gradient_scene import APICAL_ACTIN_GROWTH, ECM_AND_BARRIER, grid_control_growth, with_growth  # noqa: E402

#: a ring of growth about (4, 6) µm: full rate within 4 µm, fading to 0 at 14 µm (most elements
#: of the half ellipse lie in the fading band, where the rates depend on the positions)
RING = with_growth("""
[[growth]]
type = "ring"
centre_um = [4.0, 6.0]
inner_radius_um = 4.0
outer_radius_um = 14.0
rates_per_h = [0.12, 0.04, 0.02]
angle_deg = 30.0
layers = ["columnar"]
""" + APICAL_ACTIN_GROWTH)


#: the experimental 48-64 h map under a 3 × 4 control grid, read at the current relative positions
CURRENT_GRID = with_growth(grid_control_growth("current"))

#: the combined scene: the map under its control grid read at pins taken again after the first
#: step, the explicit ECM (basal and lateral) remodelling with a half-life of 0.5 h, and the IPC
#: barrier active between the boundary's primitives (d̂ 2 µm on 3 µm sides: pairs from the
#: start); two steps. Newton is converged less tightly than in the other scenes (the run's
#: PSD-projected barrier Hessian converges linearly).
COMBINED = with_growth(grid_control_growth("pinned", "pin_times_s = [900.0]\n")).replace(
    "update_tolerance_um = 1e-11", "update_tolerance_um = 1e-9\nmax_newton_iterations = 80").replace(
    "residual_tolerance = 1e-13", "residual_tolerance = 1e-11") + ECM_AND_BARRIER


def scene(text: str, data_dir=None):
    """The scene of one of the texts above, validated (grid maps read from ``data_dir``)."""
    return scenario_from_dict(tomllib.loads(text), data_dir=data_dir)
