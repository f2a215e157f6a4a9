"""Property test: mutated scenario dicts give a Scenario or a ScenarioError, never anything else.

Mutations: delete a key, rename a key (typo), replace a value by one of another type, or by a
random value of any TOML type (huge integers, nan, inf, nested arrays and tables). When a
mutant is valid, its resolved dump must load back equal.
"""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path
from typing import Any

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from morphofold.config import Scenario, ScenarioError, dump_scenario_toml, scenario_from_dict

SCENARIOS = Path(__file__).parent / "scenarios"

SEEDS: list[dict[str, Any]] = [tomllib.loads(p.read_text()) for p in sorted(SCENARIOS.glob("*.toml"))]
SEEDS.append({"scenario": {"name": "m"}, "mesh": {"outline": "circle"}})
SEEDS.append(
    {
        "scenario": {"name": "f"},
        "mesh": {"file": "tissuefolding/meshes/Exp48hr-noPeri_04.mesh", "symmetric_y": False},
        "boundary": {"symmetry_y_fixed": False},
        "time": {"start_h": 1, "end_h": 2, "step_h": 0.5},
    }
)

scalars = st.one_of(
    st.booleans(),
    st.integers(),
    st.integers(min_value=-(10**400), max_value=10**400),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=12),
    st.sampled_from(["uniform", "ellipse", "circle", "apical", "basal", "middle", "columnar", "tissue", "x", "auto"]),
)
toml_values = st.recursive(
    scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=4),
        st.dictionaries(st.text(min_size=1, max_size=8), inner, max_size=3),
    ),
    max_leaves=8,
)


def paths(node: Any, prefix: tuple = ()) -> list[tuple]:
    """Every (container path, key-or-index) in a nested dict/list."""
    out: list[tuple] = []
    if isinstance(node, dict):
        for k, v in node.items():
            out.append((*prefix, k))
            out.extend(paths(v, (*prefix, k)))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out.append((*prefix, i))
            out.extend(paths(v, (*prefix, i)))
    return out


def parent_of(root: Any, path: tuple) -> Any:
    node = root
    for step in path[:-1]:
        node = node[step]
    return node


def typo(key: str, data: st.DataObject) -> str:
    if not key:
        return "x"
    i = data.draw(st.integers(0, len(key) - 1))
    kind = data.draw(st.sampled_from(["drop", "double", "swap", "suffix"]))
    if kind == "drop":
        return key[:i] + key[i + 1 :] or "x"
    if kind == "double":
        return key[:i] + key[i] + key[i:]
    if kind == "swap" and len(key) > 1:
        j = min(i + 1, len(key) - 1)
        chars = list(key)
        chars[i], chars[j] = chars[j], chars[i]
        return "".join(chars)
    return key + "_h"


def mutate(d: dict[str, Any], data: st.DataObject) -> dict[str, Any]:
    d = copy.deepcopy(d)
    for _ in range(data.draw(st.integers(1, 3))):
        every = paths(d)
        if not every:
            break
        path = data.draw(st.sampled_from(every))
        parent = parent_of(d, path)
        last = path[-1]
        action = data.draw(st.sampled_from(["delete", "rename", "retype", "random"]))
        if action == "delete":
            del parent[last]
        elif action == "rename" and isinstance(parent, dict):
            parent[typo(str(last), data)] = parent.pop(last)
        elif action == "retype":
            old = parent[last]
            replacement = {
                bool: lambda: data.draw(st.integers(0, 1)),
                int: lambda: float(old) if abs(old) < 1e300 else "1",
                float: lambda: str(old),
                str: lambda: data.draw(st.sampled_from([0, 1.5, True, [old], {"v": old}])),
                list: lambda: old[0] if old else {},
                dict: lambda: [old],
            }.get(type(old), lambda: None)()
            parent[last] = replacement if replacement is not None else "?"
        else:
            parent[last] = data.draw(toml_values)
    return d


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.sampled_from(SEEDS), data=st.data())
def test_mutated_scenarios_raise_only_scenario_error(seed, data, tmp_path_factory):
    mutant = mutate(seed, data)
    check_files = data.draw(st.booleans())
    try:
        s = scenario_from_dict(mutant, "fuzz.toml", check_files=check_files)
    except ScenarioError as exc:
        message = str(exc)
        assert message.startswith("fuzz.toml: ") and "\n" not in message
        assert exc.problems and all("\n" not in p for p in exc.problems)
        return
    assert isinstance(s, Scenario)
    again = scenario_from_dict(tomllib.loads(dump_scenario_toml(s)), "dump", check_files=False)
    assert again == s


def test_seeds_are_valid():
    for seed in SEEDS:
        assert isinstance(scenario_from_dict(seed, check_files=False), Scenario)
