"""The small scene of the gradient checks (tests/verification/test_gradients.py, the CLI tests)."""

from __future__ import annotations

import tomllib

from morphofold.config.loader import scenario_from_dict

#: a half ellipse (a few hundred prisms: 40 × 24 µm, sides 3 µm, three rows) whose rim is held in
#: x, y: one compartment grows in plane, the other's apical layer shortens along a turned axis,
#: so the tissue bends and turns (the rotation correction acts), under apical and basal drag
#: with a per-compartment override, the no-bending rim (slave DOFs) and fixed DOFs
SMALL = """
[scenario]
name = "gradient_check"
[mesh]
outline = "ellipse"
length_x_um = 40.0
width_y_um = 24.0
target_side_um = 3.0
half_domain = true
[[mesh.layers]]
name = "columnar"
thickness_um = 6.0
rows = 2
[[mesh.layers]]
name = "apical_actin"
thickness_um = 1.0
rows = 1
[[mesh.compartments]]
name = "a"
x_rel_max = 0.45
[[mesh.compartments]]
name = "b"
x_rel_max = 1.0
[[materials]]
youngs_modulus_pa = 50.0
poisson_ratio = 0.3
[[materials]]
layers = ["apical_actin"]
youngs_modulus_pa = 200.0
poisson_ratio = 0.3
[drag]
apical_pa_s_per_um = 2000.0
basal_pa_s_per_um = 100.0
[[drag.compartments]]
name = "b"
apical_pa_s_per_um = 500.0
[[growth]]
type = "uniform"
rates_per_h = [0.05, 0.02, 0.0]
compartments = ["a"]
[[growth]]
type = "uniform"
rates_per_h = [-0.1, 0.03, 0.01]
angle_deg = 20.0
compartments = ["b"]
layers = ["apical_actin"]
[boundary]
circumference_no_bending = true
[[boundary.fixed_nodes]]
region = "circumference"
axes = ["x", "y"]
[time]
end_s = 1800.0
step_s = 900.0
[solver]
engine = "bespoke"
update_tolerance_um = 1e-11
residual_tolerance = 1e-13
"""


def small_scene():
    """The scene of ``SMALL``, validated."""
    return scenario_from_dict(tomllib.loads(SMALL))
