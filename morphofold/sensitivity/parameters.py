"""Parameters of a run named by their scene key paths, as the TOML spells them.

A key such as ``growth[0].rates_per_h[0]`` (the first ``[[growth]]`` table's first rate),
``stiffness.ratio``, ``drag.apical_pa_s_per_um`` or ``materials[2].youngs_modulus_pa`` names one
number of the scene; ``parameter_value`` reads it, ``with_parameters`` writes values back into a
(validated) scene, so that a fitted value can be put back in the TOML.

Only keys whose value enters the run through the per-element material and drag arrays (Young's
modulus E, Poisson ratio ν, the apical and basal drag coefficients η) or through the growth
sources' planar rates and orientations (eq. 15), and the ECM's remodelling half-life (through
the remodelling's own pullback) are differentiable (``DIFFERENTIABLE``). Each of
these maps a key linearly onto those arrays (a rule's value is assigned to its elements, the
noise multiplies it, a rate is divided by 3600 s/h, a clone multiplier, a map's scale and its
control grid multiply the rates), so the derivative of the arrays with respect to a key is a
central difference, exact to round-off: of the scene set-up (``morphofold.simulation.setup``)
for the element arrays (``material_directions``), of the run's growth sources with the key's
field moved (``moved_source``) at each step for the rates (``GrowthDirections``).
"""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass

import numpy as np
from pydantic import ValidationError

from morphofold.config.schema import Scenario
from morphofold.growth.base import GrowthContext
from morphofold.growth.gridmap import _corners
from morphofold.mesh.prism_mesh import PrismMesh

__all__ = [
    "ParameterError", "NotDifferentiableError", "parse_key", "parameter_value", "with_parameters", "check_differentiable",
    "normalised_key", "moved_source", "innermost_source", "MaterialDirections", "material_directions", "GrowthDirections",
    "DIFFERENTIABLE",
]

_TOKEN = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+(?:,\d+)*\])*)")

#: the differentiable keys, as patterns over the key with every index replaced by []
DIFFERENTIABLE = (
    "materials[].youngs_modulus_pa", "materials[].poisson_ratio",
    "stiffness.youngs_modulus_pa", "stiffness.ratio", "stiffness.poisson_ratio",
    "ecm.youngs_modulus_pa", "ecm.poisson_ratio", "actin.youngs_modulus_pa", "actin.poisson_ratio",
    "drag.apical_pa_s_per_um", "drag.basal_pa_s_per_um",
    "drag.compartments[].apical_pa_s_per_um", "drag.compartments[].basal_pa_s_per_um",
    "growth[].rates_per_h[]", "growth[].angle_deg", "growth[].multiplier", "growth[].scale",
    "ecm.remodelling_half_life_s", "growth[].control[][]",
)


class ParameterError(ValueError):
    """A key that names no number of the scene, or one that cannot be differentiated."""

    def __init__(self, key: str, message: str):
        self.key = key
        super().__init__(f"parameter {key!r}: {message}")


class NotDifferentiableError(ValueError):
    """A scene whose run this build cannot differentiate (an effect without an adjoint)."""


def normalised_key(key: str) -> str:
    """The key with every multi-index [a,b] written [a][b] (``growth[1].control[3,2]`` is
    ``growth[1].control[3][2]``)."""
    return re.sub(r"\[(\d+(?:\s*,\s*\d+)+)\]", lambda m: "".join(f"[{i.strip()}]" for i in m.group(1).split(",")), key)


def parse_key(key: str) -> list[str | int]:
    """``growth[0].rates_per_h[1]`` -> ['growth', 0, 'rates_per_h', 1]."""
    path: list[str | int] = []
    for part in normalised_key(key).split("."):
        m = _TOKEN.fullmatch(part)
        if m is None:
            raise ParameterError(key, f"{part!r} is not a name with optional [index] suffixes")
        path.append(m.group(1))
        path.extend(int(i) for i in re.findall(r"\[(\d+)\]", m.group(2)))
    return path


def _pattern(key: str) -> str:
    return re.sub(r"\[\d+\]", "[]", normalised_key(key))


def check_differentiable(key: str) -> None:
    """Raise ParameterError unless ``key`` is one of ``DIFFERENTIABLE`` (indices aside)."""
    if _pattern(key) not in DIFFERENTIABLE:
        raise ParameterError(key, "not a differentiable parameter (one of: " + ", ".join(DIFFERENTIABLE) + ")")


def parameter_value(scene: Scenario, key: str) -> float:
    """The number the scene holds at ``key``."""
    node = scene
    where = ""
    for step in parse_key(key):
        where += f"[{step}]" if isinstance(step, int) else (f".{step}" if where else step)
        try:
            if isinstance(step, int):
                node = node[step]
            else:
                if not hasattr(node, step) or step.startswith("_"):
                    raise AttributeError(step)
                node = getattr(node, step)
        except (IndexError, TypeError, AttributeError, KeyError):
            raise ParameterError(key, f"the scene has no {where}") from None
    if isinstance(node, bool) or not isinstance(node, (int, float)):
        raise ParameterError(key, f"names {type(node).__name__} {node!r}, not a number")
    return float(node)


def with_parameters(scene: Scenario, values: dict[str, float]) -> Scenario:
    """A copy of the scene with each key's number replaced, validated again (a value the
    schema refuses is a ParameterError naming the key)."""
    if not values:
        return scene
    data = _lists(scene.model_dump(mode="python", exclude_none=True))
    for key, value in values.items():
        parameter_value(scene, key)  # the key names a number
        path = parse_key(key)
        node = data
        for step in path[:-1]:
            node = node[step]
        node[path[-1]] = float(value)
    try:
        return Scenario.model_validate(data)
    except ValidationError as exc:
        raise ParameterError(", ".join(values), str(exc).splitlines()[0] + ": " + str(exc.errors()[0]["msg"])) from None


def _lists(node):
    """The dump with every tuple turned into a list (so ``with_parameters`` can assign into it)."""
    if isinstance(node, dict):
        return {k: _lists(v) for k, v in node.items()}
    if isinstance(node, (list, tuple)):
        return [_lists(v) for v in node]
    return node


def _step(value: float) -> float:
    """Central-difference half step for a key whose arrays are linear in it (exact to round-off;
    small enough that a bounded value stays inside its bounds)."""
    return 1e-3 * abs(value) if value != 0.0 else 1e-3


@dataclass(frozen=True)
class MaterialDirections:
    """d(E, ν, η_apical, η_basal)/d(key) per element, (P, E) each (zero rows for other keys)."""

    youngs_modulus: np.ndarray  # Pa per unit of the key
    poisson_ratio: np.ndarray
    apical_viscosity: np.ndarray  # Pa s/µm per unit of the key
    basal_viscosity: np.ndarray


def material_directions(scene: Scenario, mesh: PrismMesh, keys: list[str]) -> MaterialDirections:
    """The element arrays' derivatives with respect to each key (central differences of the
    scene set-up, exact for these linear maps)."""
    from morphofold.simulation.setup import element_drag, element_materials

    E = mesh.num_elements
    out = np.zeros((4, len(keys), E))
    for k, key in enumerate(keys):
        if key.startswith("growth[") or key == "ecm.remodelling_half_life_s":
            continue  # these enter through the growth sources / the remodelling, not the arrays
        v = parameter_value(scene, key)
        h = _step(v)
        arrays = []
        for sign in (1.0, -1.0):
            s = with_parameters(scene, {key: v + sign * h})
            arrays.append(np.stack([*element_materials(s, mesh), *element_drag(s, mesh)]))
        out[:, k] = (arrays[0] - arrays[1]) / (2.0 * h)
    return MaterialDirections(*out)


def moved_source(source, index: int, field_path: list, value_change: float):
    """``source`` (a built growth source) with the field of ``growth[index]`` at ``field_path``
    (e.g. ['rates_per_h', 0], ['control', 2, 1], ['multiplier']) moved by ``value_change``, or the
    source itself where the key does not touch it. A clone's multiplier is the multiplier of
    every source it wraps (named ``growth[c](...)``)."""
    name, field, rest = f"growth[{index}]", field_path[0], field_path[1:]
    if hasattr(source, "inner"):  # a clone's wrapper
        if field == "multiplier" and source.name.startswith(name + "("):
            return dataclasses.replace(source, multiplier=source.multiplier + value_change)
        inner = moved_source(source.inner, index, field_path, value_change)
        return source if inner is source else dataclasses.replace(source, inner=inner)
    if source.name != name:
        return source
    current = getattr(source, field)
    if field == "control" and value_change is None:  # the map without its control grid
        moved = None
    elif field == "control":
        moved = np.array(current, float)
        moved[tuple(rest)] += value_change
    elif rest:
        moved = list(current)
        moved[rest[0]] += value_change
        moved = tuple(moved)
    else:
        moved = current + value_change
    return dataclasses.replace(source, **{field: moved})


class GrowthDirections:
    """d(rates (E, 3) 1/s, orientation (E,) rad)/d(key) of every growth source at a step, from the
    run's sources with each growth key's field moved by ±h (``moved_source``: no scene or map is
    built again)."""

    def __init__(self, scene: Scenario, sources, keys: list[str]):
        self.keys = keys
        self.sources = list(sources)
        self._paths = {k: parse_key(key) for k, key in enumerate(keys)}
        self.moved: list[tuple[int, float, list, list]] = []  # (key index, h, sources(+h), sources(-h))
        for k, key in enumerate(keys):
            if not key.startswith("growth["):
                continue
            path = parse_key(key)
            h = _step(parameter_value(scene, key))
            plus = [moved_source(src, path[1], path[2:], h) for src in sources]
            minus = [moved_source(src, path[1], path[2:], -h) for src in sources]
            if all(p is src for p, src in zip(plus, sources)):
                raise ParameterError(key, "names no field of the run's growth sources")
            self.moved.append((k, h, plus, minus))

    def _control_corners(self, context: GrowthContext, source_index: int, control: list):
        """(the source's rates (E, 3) 1/s without its control grid, the grid's shape, the four
        (node (E,), bilinear weight (E,)) corners of each element's cell): the rates are linear
        in the control grid, d rates / d control[a, b] = the rates without the grid times the
        bilinear weight of node (a, b) at the positions the map is read at."""
        plain = moved_source(self.sources[source_index], self._paths[control[0][0]][1], ["control"], None)
        rel, shape = innermost_source(plain).positions(context), np.shape(innermost_source(self.sources[source_index]).control)
        plain_rates = np.broadcast_to(np.asarray(plain.growth(context).rates_per_s, float), (context.num_elements, 3))
        i0, f = _corners(shape, rel)
        corners = [(np.ravel_multi_index((i0[:, 0] + dx, i0[:, 1] + dy), shape), wx * wy)
                   for dx, wx in ((0, 1 - f[:, 0]), (1, f[:, 0])) for dy, wy in ((0, 1 - f[:, 1]), (1, f[:, 1]))]
        return plain_rates, shape, corners

    def _differences(self, context: GrowthContext, source_index: int, base):
        """(key index, d rates/d key (E, 3) 1/s, d θ_g/d key (E,) rad) of the keys other than
        control values that move source ``source_index``: central differences of the moved
        sources (exact: the rates are linear in those keys)."""
        E = context.num_elements
        for k, h, plus, minus in self.moved:
            if plus[source_index] is minus[source_index] or self._paths[k][2] == "control":
                continue  # the key does not touch this source / is a control value
            p, m = plus[source_index].growth(context), minus[source_index].growth(context)
            if p is None or m is None:
                continue
            if not (np.array_equal(p.duration_s, base.duration_s) and np.array_equal(m.duration_s, base.duration_s)):
                raise ParameterError(self.keys[k], "moves a growth window (durations are not differentiated)")
            yield (k, (np.asarray(p.rates_per_s) - np.asarray(m.rates_per_s)) / (2.0 * h),
                   (np.broadcast_to(p.orientation_rad, (E,)) - np.broadcast_to(m.orientation_rad, (E,))) / (2.0 * h))

    def _control_keys(self, source_index: int) -> list:
        return [(k, h) for k, h, plus, minus in self.moved
                if plus[source_index] is not minus[source_index] and self._paths[k][2] == "control"]

    def pullback(self, context: GrowthContext, source_index: int, base, rates_bar: np.ndarray,
                 angles_bar: np.ndarray, rates_mask: np.ndarray) -> np.ndarray:
        """(P,) Σ r̄ · d rates/d key + θ̄ · d θ_g/d key of source ``source_index`` at the step of
        ``context``, for the cotangents r̄ (E, 3) of its rates (times ``rates_mask``) and θ̄ (E,) of its
        orientations; ``base`` its planar growth there (durations must not move)."""
        out = np.zeros(len(self.keys))
        control = self._control_keys(source_index)
        if control:
            plain_rates, shape, corners = self._control_corners(context, source_index, control)
            weighted = np.sum(plain_rates * rates_mask * rates_bar, axis=1)  # (E,)
            for node, weight in corners:
                per_node = np.bincount(node, weights=weighted * weight, minlength=shape[0] * shape[1])
                for k, _ in control:
                    a, b = self._paths[k][3:5]
                    out[k] += per_node[a * shape[1] + b]
        for k, d_rates, d_angle in self._differences(context, source_index, base):
            out[k] += np.sum(d_rates * rates_mask * rates_bar) + np.dot(d_angle, angles_bar)
        return out

    def push_forward(self, context: GrowthContext, source_index: int, base,
                     rates_mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(d rates/d key (E, 3, P) 1/s per unit of each key (times ``rates_mask``), d θ_g/d key
        (E, P) rad) of source ``source_index`` at the step of ``context``: the transpose of
        ``pullback`` (Σ r̄ · ṙ + θ̄ · θ̇ over the elements is ``pullback``'s row), for the forward
        sensitivities; ``base`` its planar growth there (durations must not move)."""
        E, P = context.num_elements, len(self.keys)
        d_rates, d_angles = np.zeros((E, 3, P)), np.zeros((E, P))
        control = self._control_keys(source_index)
        if control:
            plain_rates, shape, corners = self._control_corners(context, source_index, control)
            plain_rates = plain_rates * rates_mask
            for node, weight in corners:
                for k, _ in control:
                    a, b = self._paths[k][3:5]
                    d_rates[:, :, k] += plain_rates * (weight * (node == a * shape[1] + b))[:, None]
        for k, dr, da in self._differences(context, source_index, base):
            d_rates[:, :, k] += dr * rates_mask
            d_angles[:, k] += da
        return d_rates, d_angles


def innermost_source(source):
    """The source inside a clone's wrappers (``ScaledGrowth.inner``, possibly nested): the one
    whose class says how its rates are made."""
    while hasattr(source, "inner"):
        source = source.inner
    return source
