"""One ``morphofold fit``: the scene's [fit] section to an objective and a gradient provider, the
fit folder (new, or an earlier fit of the same scene resumed), the optimiser and the outputs.

A fit folder holds ``fit.json`` (the scenario hash and the [fit] section it belongs to, the
status), ``evaluations.jsonl`` (every run so far, ``morphofold.fitting.driver``) and, when the
fit has ended, the outputs of ``morphofold.fitting.outputs``. Running the same command again on
a stopped fit continues it; a folder of another scene or [fit] section is refused unless
``overwrite``.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path

from morphofold.config.errors import ScenarioError
from morphofold.config.loader import scenario_hash
from morphofold.config.schema import Scenario
from morphofold.fitting.driver import EVALUATIONS_NAME, FitResult, GradientProvider, run_fit
from morphofold.fitting.objectives import GridSmoothness, sum_of
from morphofold.fitting.outputs import FIT_JSON, write_fit_record, write_outputs
from morphofold.io.atomic import OutputDirError, prepare_output_dir

__all__ = ["fit_objective", "gradient_provider", "initial_values", "open_fit_dir", "fit_scene"]


def fit_objective(scene: Scenario, source: str, *, data_dir=None, base_dir=None):
    """The [fit] objective of ``scene``, with the smoothness term of its control grids."""
    from morphofold.fitting.specs import objective_from_mesh
    from morphofold.simulation.setup import build_mesh

    fit = scene.fit
    if fit is None:
        raise ScenarioError(source, "no [fit] section: name the parameters and the objective to fit (docs/fitting.md)")
    mesh = build_mesh(scene, data_dir=data_dir)
    try:
        objective = objective_from_mesh(fit.objective, mesh, base_dir=base_dir)
    except ScenarioError as exc:
        raise ScenarioError(source, str(exc), key="fit.objective") from None
    if fit.smoothness_weight > 0 and fit.control_grids:
        grids = tuple((g.parameters, g.shape) for g in fit.control_grids)
        parts = list(getattr(objective, "parts", (objective,)))
        objective = sum_of([*parts, GridSmoothness(grids, fit.smoothness_weight, mesh.num_nodes)])
    return objective


def initial_values(scene: Scenario) -> dict[str, float]:
    """Each parameter's ``initial``, else the scene's value at its key."""
    from morphofold.sensitivity import parameter_value

    assert scene.fit is not None
    return {p.key: float(p.initial) if p.initial is not None else float(parameter_value(scene, p.key))
            for p in scene.fit.parameters}


def gradient_provider(scene: Scenario, objective) -> GradientProvider:
    """values -> (J, dJ/dvalue): one run of the scene with the values put in and its adjoint
    (``morphofold.sensitivity.gradient_of_run``, the objective's parameter term included)."""
    from morphofold.sensitivity import gradient_of_run

    assert scene.fit is not None
    keys, engine = scene.fit.keys, scene.fit.engine

    def provide(values: dict[str, float]) -> tuple[float, dict[str, float]]:
        result = gradient_of_run(scene, keys, objective, engine=engine, values=values)
        return result.objective, dict(result.gradient)

    return provide


def open_fit_dir(out: Path, scene: Scenario, *, overwrite: bool) -> bool:
    """Make ``out`` the fit folder of ``scene``; True when it resumes an earlier fit there."""
    record_path = out / FIT_JSON
    if record_path.is_file() and not overwrite:
        try:
            record = json.loads(record_path.read_text(encoding="utf-8"))
        except ValueError:
            raise OutputDirError(f"{record_path}: not a fit record (use --overwrite or another --out)") from None
        assert scene.fit is not None
        same = (record.get("scenario_hash") == scenario_hash(scene)
                and record.get("fit") == scene.fit.model_dump(mode="json"))
        if not same:
            raise OutputDirError(f"{out} holds a fit of another scene or [fit] section; "
                                 "use another --out, or --overwrite to start again")
        return (out / EVALUATIONS_NAME).is_file()
    if record_path.is_file() and overwrite:
        for entry in out.iterdir():
            if entry.is_file() or entry.is_symlink():
                entry.unlink()
        return False
    prepare_output_dir(out, overwrite=False)
    return False


def fit_scene(scene: Scenario, out: str | os.PathLike[str], *, source: str, overwrite: bool = False,
              provider: GradientProvider | None = None, data_dir=None, base_dir=None,
              on_start: Callable[[bool, int], None] | None = None, on_iteration=None,
              on_evaluation=None) -> tuple[FitResult, list[Path]]:
    """Fit the scene's [fit] parameters into ``out`` (module docstring); ``provider`` replaces
    the runs (tests). ``on_start(resumed, stored_evaluations)`` is called once the folder is
    ready. KeyboardInterrupt passes through, with ``fit.json`` saying 'interrupted'."""
    from morphofold.fitting.driver import read_evaluations
    from morphofold.sensitivity import with_parameters
    from morphofold.sensitivity.parameters import check_differentiable, parameter_value

    if scene.fit is None:
        raise ScenarioError(source, "no [fit] section: name the parameters and the objective to fit (docs/fitting.md)")
    for i, p in enumerate(scene.fit.parameters):
        try:  # a key that names no number, or one without a gradient: an error before any run
            parameter_value(scene, p.key)
            check_differentiable(p.key)
        except ValueError as exc:
            raise ScenarioError(source, str(exc), key=f"fit.parameters[{i}].key") from None
    start = initial_values(scene)
    try:
        with_parameters(scene, start)  # initial values the schema refuses
    except ValueError as exc:
        raise ScenarioError(source, str(exc), key="fit.parameters") from None
    objective = fit_objective(scene, source, data_dir=data_dir, base_dir=base_dir)
    out = Path(out)
    resumed = open_fit_dir(out, scene, overwrite=overwrite)
    if provider is None:
        provider = gradient_provider(scene, objective)
    write_fit_record(out, scene, source, "running")
    if on_start is not None:
        on_start(resumed, len(read_evaluations(out / EVALUATIONS_NAME)))
    try:
        result = run_fit(scene.fit, provider, out, initial=start, on_iteration=on_iteration,
                         on_evaluation=on_evaluation)
    except KeyboardInterrupt:
        write_fit_record(out, scene, source, "interrupted")
        raise
    except Exception:
        write_fit_record(out, scene, source, "failed")
        raise
    written = write_outputs(out, scene, result, with_parameters=with_parameters, data_dir=data_dir)
    write_fit_record(out, scene, source, "converged" if result.converged else "stopped", result)
    return result, written
