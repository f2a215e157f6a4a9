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


#: the apical actin of compartment b shortening along x (makes the tissue bend in every scene)
APICAL_ACTIN_GROWTH = """
[[growth]]
type = "uniform"
rates_per_h = [-0.1, 0.03, 0.0]
layers = ["apical_actin"]
compartments = ["b"]
"""

#: the explicit ECM (basal and lateral, remodelling with a half-life of 0.5 h) and the IPC barrier
#: between the boundary's primitives (d̂ 2 µm on 3 µm sides: pairs from the start)
ECM_AND_BARRIER = """
[ecm]
youngs_modulus_pa = 400.0
remodelling_half_life_h = 0.5
lateral = true

[contact.barrier]
activation_distance_um = 2.0
stiffness = 10.0
"""


def with_growth(growth: str, base: str = SMALL) -> str:
    """``base`` (a variant of SMALL) with its [[growth]] tables replaced by ``growth``."""
    return base.split("[[growth]]")[0] + growth + "[boundary]" + base.split("[boundary]")[1]


def grid_control_growth(positions: str = "pinned", extra: str = "") -> str:
    """The columnar cells grown by the experimental 48-64 h map read at ``positions`` under a
    3 × 4 control grid (not flat, so every control value matters differently), and the apical
    actin of APICAL_ACTIN_GROWTH; ``extra``: more keys of the map's table."""
    return f"""
[[growth]]
type = "grid"
file = "tissuefolding/growth_maps/Growth48-64hr"
positions = "{positions}"
layers = ["columnar"]
control = [[1.0, 1.5, 0.5, 1.0], [0.8, 1.2, 2.0, 1.0], [1.0, 0.6, 1.0, 1.4]]
{extra}""" + APICAL_ACTIN_GROWTH


def central_difference_of_runs(scene, key: str, objective, rel_step: float = 1e-4) -> float:
    """dJ/d(key) by a central difference of two whole runs of ``scene`` (key moved by ±rel_step
    of its value)."""
    from morphofold.sensitivity import gradient_of_run, parameter_value

    v = parameter_value(scene, key)
    h = rel_step * abs(v)
    up = gradient_of_run(scene, [], objective, values={key: v + h}).objective
    down = gradient_of_run(scene, [], objective, values={key: v - h}).objective
    return (up - down) / (2 * h)
