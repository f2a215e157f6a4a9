"""The committed scenario reference equals the text generated from the schema."""

from __future__ import annotations

import tomllib
import typing
from pathlib import Path

from pydantic import BaseModel

from morphofold.config import Scenario, scenario_from_dict
from morphofold.config.docs import MINIMAL_EXAMPLE, render_markdown

DOC = Path(__file__).resolve().parents[2] / "docs" / "scenario.md"


def test_committed_reference_is_up_to_date():
    assert DOC.read_text(encoding="utf-8") == render_markdown(), (
        "docs/scenario.md is stale: run `python -m morphofold.config.docs > docs/scenario.md`"
    )


def _models(model, seen):
    if model in seen:
        return
    seen.add(model)
    for info in model.model_fields.values():
        stack = [info.annotation]
        while stack:
            a = stack.pop()
            if isinstance(a, type) and issubclass(a, BaseModel):
                _models(a, seen)
            stack.extend(typing.get_args(a))


def test_every_key_of_every_model_is_documented():
    text = render_markdown()
    seen: set = set()
    _models(Scenario, seen)
    assert len(seen) >= 15
    for model in seen:
        for name, info in model.model_fields.items():
            assert f"`{name}`" in text or f"[{name}]" in text or f".{name}]" in text, (model.__name__, name)
            assert info.description, f"{model.__name__}.{name} has no description (unit)"
        for quantity in getattr(model, "time_keys", ()):
            assert f"`{quantity}_s` / `{quantity}_h`" in text


def test_reference_shows_defaults_units_and_constraints():
    text = render_markdown()
    assert "| `youngs_modulus_pa` | float | **required** | Young's modulus E (Pa). | > 0 |" in text
    assert "| `poisson_ratio` | float | **required** | Poisson ratio ν (dimensionless). | > -1; < 0.5 |" in text
    assert "| `step_s` / `step_h` | float | `900.0` | Time step Δt (s); or step_h (h). | > 0; <= end - start |" in text
    assert "| `apical_pa_s_per_um` | float | `16000.0` |" in text
    assert "### `[[growth]]` with `type = \"uniform\"`" in text
    assert "### `[mesh]` with `outline`" in text and "### `[mesh]` with `file`" in text


def test_minimal_example_in_the_reference_loads():
    assert MINIMAL_EXAMPLE in render_markdown()
    s = scenario_from_dict(tomllib.loads(MINIMAL_EXAMPLE), "docs example")
    assert s.growth[0].rates_per_h == (0.0144, 0.0144, 0.0)
