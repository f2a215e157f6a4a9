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
from gradient_scene import SMALL  # noqa: E402

_HEAD = SMALL.split("[[growth]]")[0]
_TAIL = "[boundary]" + SMALL.split("[boundary]")[1]

#: the apical actin of compartment b shortening along x (makes the tissue bend in every scene)
_APICAL = """
[[growth]]
type = "uniform"
rates_per_h = [-0.1, 0.03, 0.0]
layers = ["apical_actin"]
compartments = ["b"]
"""

#: a ring of growth about (4, 6) µm: full rate within 4 µm, fading to 0 at 14 µm (most elements
#: of the half ellipse lie in the fading band, where the rates depend on the positions)
RING = _HEAD + """
[[growth]]
type = "ring"
centre_um = [4.0, 6.0]
inner_radius_um = 4.0
outer_radius_um = 14.0
rates_per_h = [0.12, 0.04, 0.02]
angle_deg = 30.0
layers = ["columnar"]
""" + _APICAL + _TAIL


def _grid(positions: str, extra: str = "") -> str:
    return _HEAD + f"""
[[growth]]
type = "grid"
file = "tissuefolding/growth_maps/Growth48-64hr"
positions = "{positions}"
layers = ["columnar"]
control = [[1.0, 1.5, 0.5, 1.0], [0.8, 1.2, 2.0, 1.0], [1.0, 0.6, 1.0, 1.4]]
{extra}""" + _APICAL + _TAIL


#: the experimental 48-64 h map under a 3 × 4 control grid, read at the current relative positions
CURRENT_GRID = _grid("current")

#: the combined scene: the map under its control grid read at pins taken again after the first
#: step, the explicit ECM (basal and lateral) remodelling with a half-life of 0.5 h, and the IPC
#: barrier active between the boundary's primitives (d̂ 2 µm on 3 µm sides: pairs from the
#: start); two steps. Newton is converged less tightly than in the other scenes (the run's
#: PSD-projected barrier Hessian converges linearly).
COMBINED = _grid("pinned", "pin_times_s = [900.0]\n").replace(
    "update_tolerance_um = 1e-11", "update_tolerance_um = 1e-9\nmax_newton_iterations = 80").replace(
    "residual_tolerance = 1e-13", "residual_tolerance = 1e-11") + """
[ecm]
youngs_modulus_pa = 400.0
remodelling_half_life_h = 0.5
lateral = true

[contact.barrier]
activation_distance_um = 2.0
stiffness = 10.0
"""


def scene(text: str, data_dir=None):
    """The scene of one of the texts above, validated (grid maps read from ``data_dir``)."""
    return scenario_from_dict(tomllib.loads(text), data_dir=data_dir)
