"""``morphofold gradient SCENE --param KEY ... --objective SPEC [--json]``: one run of the scene
and the gradient of an objective of its final positions with respect to the named parameters
(the discrete adjoint or forward sensitivities, ``morphofold.sensitivity.gradient_of_run``;
``--mode``; docs/fitting.md).

The objective spec is read by ``morphofold.fitting.objectives.objective_from_spec`` when that
module is installed, else by ``morphofold.sensitivity.objective.objective_from_spec``
(``positions:RUN_DIR``). Without ``--param`` only J is computed. A key that names no number of
the scene, one that cannot be differentiated, or a bad spec: one line on stderr, exit code 2; a
step of the run that fails: one line, exit code 1.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Optional

import typer

from morphofold.cli.common import DataDirOption, DebugOption, fail, guard, resolve_data_dir
from morphofold.cli.exit_codes import EXIT_FAILED

__all__ = ["gradient", "ENGINES"]

#: the engines with an adjoint (``morphofold.sensitivity.engines``)
ENGINES = ("bespoke", "fenicsx")


def _objective(spec: str, scene):
    """The objective of a spec: fit24's parser first (the objectives of ``morphofold fit``), then
    this package's own (positions:RUN_DIR)."""
    try:
        from morphofold.fitting.objectives import objective_from_spec
    except ImportError:
        from morphofold.sensitivity.objective import objective_from_spec
    return objective_from_spec(spec, scene)


def gradient(
    scene_file: Annotated[Path, typer.Argument(metavar="SCENE", help="Scenario TOML file.", show_default=False)],
    objective: Annotated[str, typer.Option("--objective", help="Objective spec, e.g. positions:RUN_DIR.",
                                           show_default=False)],
    param: Annotated[Optional[list[str]], typer.Option(
        "--param", help="Scene key path of a parameter, e.g. growth[0].rates_per_h[0] (repeatable).",
        show_default=False)] = None,
    engine: Annotated[Optional[str], typer.Option(
        "--engine", help="Engine of the run and its adjoint: bespoke or fenicsx (default: the scene's \\[solver] engine).",
        show_default=False)] = None,
    mode: Annotated[str, typer.Option("--mode", help="auto (forward up to 4 parameters, else adjoint), adjoint or "
                                      "forward (forward sensitivities over the same run; docs/fitting.md).")] = "auto",
    as_json: Annotated[bool, typer.Option("--json", help="Print {objective, gradient, parameters} as JSON.")] = False,
    data_dir: DataDirOption = None,
    debug: DebugOption = False,
) -> None:
    """The objective J of one run and dJ/d(KEY) for every --param KEY."""
    from morphofold.config.loader import load_scenario
    from morphofold.sensitivity import gradient_of_run
    from morphofold.sensitivity.adjoint import MODES
    from morphofold.sensitivity.parameters import NotDifferentiableError, ParameterError, check_differentiable, parameter_value
    from morphofold.simulation.stepper import StepFailedError

    if engine not in (None, *ENGINES):
        fail(f"--engine {engine}: not an engine (bespoke or fenicsx)")
    if mode not in MODES:
        fail(f"--mode {mode}: one of {', '.join(MODES)}")
    data = resolve_data_dir(data_dir)
    scene = guard(lambda: load_scenario(scene_file, data_dir=data), debug=debug)
    keys = list(param or [])
    for key in keys:
        try:
            parameter_value(scene, key)
            check_differentiable(key)
        except ParameterError as exc:
            fail(f"{scene_file}: {exc}")
    try:
        obj = _objective(objective, scene)
    except (ValueError, OSError) as exc:
        fail(f"--objective {objective}: {exc}")
    try:
        result = guard(lambda: gradient_of_run(scene, keys, obj, engine=engine, mode=mode), debug=debug, context=str(scene_file))
    except (ParameterError, NotDifferentiableError) as exc:
        fail(f"{scene_file}: {exc}")
    except StepFailedError as exc:  # the run itself failed: one line, exit 1 (as morphofold run)
        fail(f"{scene_file}: {exc}", EXIT_FAILED)
    out = {"objective": result.objective}
    if keys:
        out["gradient"] = result.gradient
        out["parameters"] = result.parameters
    if as_json:
        typer.echo(json.dumps(out))
        return
    typer.echo(f"J = {result.objective:.12g}")
    for key in keys:
        typer.echo(f"  dJ/d {key} = {result.gradient[key]:.12g}   (value {result.parameters[key]:.12g})")
