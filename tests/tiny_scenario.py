"""The tiny scenario (a 20 µm disc, two rows, uniform growth) shared by the CLI and runner tests."""

RATE_PER_H = 0.05


def tiny_scenario_toml(*, end_s: float, step_s: float = 900.0, interval_s: float, checkpoint_every: int,
                       pictures: bool = False) -> str:
    return f"""
[scenario]
name = "tiny"

[mesh]
outline = "circle"
length_x_um = 20.0
target_side_um = 5.0

[[mesh.layers]]
name = "columnar"
thickness_um = 4.0
rows = 2

[[growth]]
type = "uniform"
rates_per_h = [{RATE_PER_H}, {RATE_PER_H}, 0.0]

# the paper's rim condition (Fig. S1F), named: an effect is off unless the scene names it
[boundary]
circumference_no_bending = true

[time]
end_s = {end_s!r}
step_s = {step_s!r}

[output]
interval_s = {interval_s!r}
checkpoint_interval_steps = {checkpoint_every}
pictures = {"true" if pictures else "false"}
"""
