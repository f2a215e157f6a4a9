"""Run a scenario into an output folder, and resume a run that stopped.

:func:`run_to_directory` is what ``morphofold run`` does; :func:`resume_directory` is
``morphofold resume``. The folder they fill (described in ``docs/outputs.md``)::

    scenario.toml        the resolved scenario (every key, defaults filled in, times in s)
    log.txt              one line per event, appended to by a resumed run
    series.pvd           ParaView time series of frames/frame_NNNNNN.vtu (at start, then every
                         output.interval_s, and the last state)
    frames/              the frames: point data 'displacement', cell data per output.fields
    checkpoints/         step_NNNNNNNN.npz, every output.checkpoint_interval_steps steps
    summary.json         version, scenario hash, every step, totals, peak memory, status; with contact,
                         self_intersecting_frames: the times (s) of the frames that pass through themselves
    final.vtu            the last state (written when the run ends, completed or failed)
    series.xdmf + .h5    the series in one file (written when the run ends)
    pictures/            tissue_final.png (3D views, fold regions; pyvista), tissue_timeline.png (midline sections,
                         matplotlib), tissue_NNNNNN.png per frame (the apical surface, pyvista)

Stops. Ctrl-C (KeyboardInterrupt; the CLI maps SIGTERM onto it too) stops after a checkpoint of
the last completed step and a summary with status "interrupted", then re-raises. A step that
fails (:class:`~morphofold.simulation.stepper.StepFailedError`) keeps the last good state: it is
written as a checkpoint and as the final frame, the summary gets status "failed" with the
message, and the error is re-raised. A run killed outright (``kill -9``, power loss) leaves
complete files only (every file is written atomically); :func:`resume_directory` continues from
the newest checkpoint and reproduces the uninterrupted run exactly: frames written after that
checkpoint are dropped and written again, the summary's later steps likewise.

The parts: the frame and checkpoint schedule (``simulation.schedule``), the checks before a run
(``simulation.scenario_check``), checkpoints of the state (``simulation.checkpointing``), the log
lines and progress (``simulation.run_log``), the pictures (``plot.run_pictures``).
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from morphofold.compiler_output import write_details as write_compiler_details
from morphofold.config.loader import dump_scenario_toml, load_scenario, scenario_hash
from morphofold.config.schema import Scenario
from morphofold.io.atomic import OutputDirError, atomic_write_text, prepare_output_dir
from morphofold.io.checkpoint import CHECKPOINTS_DIR, CheckpointStore
from morphofold.io.provenance import provenance_line, provenance_of
from morphofold.io.series import SeriesWriter, export_xdmf, with_input_numbering
from morphofold.io.summary import LOG_NAME, SUMMARY_NAME, RunLog, RunSummary, package_version
from morphofold.io.vtk import write_vtu
from morphofold.plot.run_pictures import RunPictures
from morphofold.simulation import run_log
from morphofold.simulation.checkpointing import (
    CHECKPOINTS_KEPT,
    EXTRA_PREFIX,
    checkpoint_to_resume,
    mesh_hash,
    restored_state,
    save_state,
)
from morphofold.simulation.effects import effects_line, scenario_effects
from morphofold.simulation.run_log import ProgressCallback, RunProgress
from morphofold.simulation.scenario_check import MAX_PRISMS, ScenarioCheck, check_mesh_size, check_scenario
from morphofold.simulation.schedule import checkpoint_due, frame_due

__all__ = [
    "MAX_PRISMS",
    "SCENARIO_NAME",
    "FINAL_NAME",
    "PICTURES_DIR",
    "RunProgress",
    "RunResult",
    "ScenarioCheck",
    "check_scenario",
    "check_mesh_size",
    "run_to_directory",
    "resume_directory",
    "run_scenario",
    "EXTRA_PREFIX",
]

SCENARIO_NAME = "scenario.toml"
FINAL_NAME = "final.vtu"
PICTURES_DIR = "pictures"


# ---------------------------------------------------------------------------------------------
# Results


@dataclass(frozen=True)
class RunResult:
    """The outcome of :func:`run_to_directory` / :func:`resume_directory`."""

    out_dir: Path
    status: str  # "completed" (interrupted and failed runs raise)
    time_s: float
    step_index: int
    num_steps: int
    positions_um: np.ndarray  # (N, 3) final node positions
    frames: int
    final_vtu: Path
    xdmf: Path | None
    summary: Path
    pictures: tuple[Path, ...]
    wall_s: float
    newton_iterations: int  # over all steps of the run (all segments)
    warnings: tuple[str, ...] = field(default=())


def _refuse_non_empty(out_dir: Path, overwrite: bool) -> None:
    """Raise the OutputDirError prepare_output_dir would, without touching anything, so that a
    folder is never cleared for a scenario that then turns out not to build."""
    if out_dir.exists() and (not out_dir.is_dir() or (not overwrite and any(out_dir.iterdir()))):
        prepare_output_dir(out_dir, overwrite=overwrite)  # raises, changes nothing


@contextlib.contextmanager
def _signals_deferred() -> Iterator[None]:
    """Ignore further Ctrl-C / SIGTERM while the stop is being written (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {sig: signal.signal(sig, signal.SIG_IGN) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


# ---------------------------------------------------------------------------------------------
# The run loop


def _frame_intersections(sim, out: Path, *, resumed: bool):
    """The frame check of a run; a resumed run keeps the times its summary recorded up to the
    checkpoint (the frames after it are written, and checked, again)."""
    from morphofold.analysis.intersections import FrameIntersections

    times: list[float] = []
    if resumed:
        recorded = json.loads((out / SUMMARY_NAME).read_text()).get("self_intersecting_frames", [])
        times = [float(t) for t in recorded if float(t) <= sim.state.time_s]
    return FrameIntersections.of_mesh(sim.mesh, times)


class _Run:
    """One process's part of a run: a simulation writing into its output folder."""

    def __init__(self, sim, out: Path, *, summary: RunSummary, series: SeriesWriter, store: CheckpointStore,
                 log: RunLog, digest: str, progress: ProgressCallback | None):
        self.sim = sim
        self.scenario: Scenario = sim.scenario
        self.out = out
        self.summary = summary
        self.series = series
        self.store = store
        self.log = log
        self.digest = digest
        self.mesh_hash = mesh_hash(sim.mesh)
        self.progress = progress
        self.t_wall0 = time.perf_counter()
        self.t_sim0 = sim.state.time_s
        self.pictures = RunPictures(out, sim.mesh, name=self.scenario.scenario.name,
                                    fold_threshold_um=self.scenario.analysis.fold_distance_um, log=log)
        self.last_checkpoint_step: int | None = None
        self.num_steps = self.scenario.time.num_steps
        self.warnings: list[str] = []  # the run's own warnings (self-intersecting frames); the pictures keep theirs
        # runs with any contact check every output frame for self-intersection (analysis/intersections.py)
        self.intersections = _frame_intersections(sim, out, resumed=False) if self.scenario.contact.any else None

    # --- schedule ------------------------------------------------------------------------------
    def frame_due(self, step_index: int, time_s: float) -> bool:
        return frame_due(self.scenario, step_index, time_s)

    def checkpoint_due(self, step_index: int) -> bool:
        return checkpoint_due(self.scenario, step_index, self.sim.finished)

    # --- outputs -------------------------------------------------------------------------------
    def frame_data(self) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
        sim, fields = self.sim, self.scenario.output.fields
        point: dict[str, np.ndarray] = {}
        cell: dict[str, np.ndarray] = {}
        if "displacement" in fields:
            point["displacement"] = sim.displacements_um  # (N, 3) µm
        if "growth_det" in fields:
            cell["growth_det"] = np.linalg.det(sim.state.growth_gradients)  # (E,)
        if {"elastic_strain", "cauchy_stress", "von_mises"} & set(fields):
            f = sim.fields()
            if "elastic_strain" in fields:
                cell["elastic_strain"] = f.elastic_strain  # (E, 3, 3) -> 9 components
            if "cauchy_stress" in fields:
                cell["cauchy_stress"] = f.cauchy_stress_pa  # (E, 3, 3) Pa
            if "von_mises" in fields:
                cell["von_mises"] = f.von_mises_pa  # (E,) Pa
        mesh = sim.mesh
        if "layer" in fields:
            cell["layer"] = mesh.element_layer.astype(np.int32)
        if "compartment" in fields:
            cell["compartment"] = mesh.element_compartment.astype(np.int32)
        cell["placement"] = mesh.element_placement.astype(np.int32)
        # each node's / element's index in the input mesh (the engine's map, identity on the bespoke engine)
        return with_input_numbering(point, cell, sim.input_numbering, mesh.num_nodes, mesh.num_elements)

    def write_frame(self) -> None:
        state = self.sim.state
        point, cell = self.frame_data()
        frame = self.series.write_frame(state.time_s, state.positions_um, self.sim.mesh.elements, point, cell)
        if self.intersections is not None:
            warning = self.intersections.check(state.time_s, state.positions_um, state.extras)
            if warning:
                self.log.warning(warning)
                self.warnings.append(warning)
        if self.scenario.output.pictures:
            self.picture(Path(PICTURES_DIR) / f"tissue_{frame.index:06d}.png", kind="frame")

    def picture(self, relative: Path, *, kind: str) -> None:
        """Draw one picture of the current state (``kind``: "frame", "final" or "timeline")."""
        self.pictures.draw(relative, kind=kind, state=self.sim.state, frames=self.series.frames)

    def save_checkpoint(self) -> None:
        state = self.sim.state
        if self.last_checkpoint_step == state.step_index:
            return
        save_state(self.store, state, scenario_hash=self.digest, mesh_digest=self.mesh_hash)
        self.last_checkpoint_step = state.step_index

    def write_summary(self, message: str | None = None) -> None:
        doc = self.summary.to_dict()
        if self.intersections is not None:  # times (s) of the output frames whose surface intersects itself
            doc["self_intersecting_frames"] = list(self.intersections.times_s)
        if message:
            doc["message"] = message
        atomic_write_text(self.out / SUMMARY_NAME, json.dumps(doc, indent=1, allow_nan=False) + "\n")

    def notify(self, event: str) -> None:
        if self.progress is None:
            return
        last = self.sim.reports[-1] if self.sim.reports else None
        t = self.scenario.time
        self.progress(RunProgress(
            event=event, time_s=self.sim.state.time_s, start_s=t.start_s, end_s=t.end_s,
            step_index=self.sim.state.step_index, num_steps=self.num_steps,
            newton_iterations=None if last is None else last.newton_iterations,
            halvings=None if last is None else last.halvings,
            wall_s=time.perf_counter() - self.t_wall0, segment_start_time_s=self.t_sim0,
        ))

    # --- bookkeeping that must match the state ----------------------------------------------
    def settle(self) -> None:
        """Bring the summary and the series up to the simulation state (idempotent): the step
        record and the frame due at the current step, if not written yet."""
        state = self.sim.state
        last_recorded = self.summary.records[-1].step if self.summary.records else 0
        if state.step_index > last_recorded and self.sim.reports and self.sim.reports[-1].step_index == state.step_index:
            r = self.sim.reports[-1]
            self.summary.record_step(
                step=r.step_index, time_s=r.time_s, dt_s=r.dt_s, newton_iterations=r.newton_iterations,
                final_residual=r.final_residual, wall_s=r.wall_s, halvings=r.halvings, counts=r.counts,
            )
            self.log.write(run_log.step_line(r, self.num_steps))
        last_frame = self.series.last_time_s
        if self.frame_due(state.step_index, state.time_s) and (last_frame is None or last_frame < state.time_s):
            self.write_frame()

    # --- the loop ------------------------------------------------------------------------------
    def loop(self) -> None:
        from morphofold.simulation.stepper import StepFailedError

        try:
            self.settle()
            if self.checkpoint_due(self.sim.state.step_index):
                self.write_summary()
                self.save_checkpoint()
            self.notify("start")
            while not self.sim.finished:
                self.sim.step()
                self.settle()
                if self.checkpoint_due(self.sim.state.step_index):
                    self.write_summary()  # first: a summary ahead of the checkpoint is truncated on resume
                    self.save_checkpoint()
                self.notify("step")
            self.finish()
        except KeyboardInterrupt:
            with _signals_deferred():
                self.stop("interrupted", "interrupted (Ctrl-C or SIGTERM)")
            raise
        except StepFailedError as exc:
            self.stop("failed", str(exc))
            raise
        except Exception as exc:
            self.stop("failed", f"{type(exc).__name__}: {exc}")
            raise

    def stop(self, status: str, message: str) -> None:
        """Write what a stopped run needs: the last good state as a checkpoint (and, for a
        failure, as the final frame), the summary with its status and message, the log line.
        Each part is attempted even if an earlier one fails."""
        state = self.sim.state
        parts: list[Callable[[], None]] = [self.settle, self.save_checkpoint]
        if status == "failed":
            parts += [self._final_frame, self._final_outputs]
        for part in parts:
            try:
                part()
            except Exception as exc:  # keep going: the summary must still say what happened
                self.log.warning(f"while stopping: {type(exc).__name__}: {exc}")
        self.summary.finish(status)
        self.write_summary(message)
        self.log.write(
            run_log.stopped_line(status, state, self.num_steps, message),
            level="ERROR" if status == "failed" else "INFO",
        )
        self.notify("end")

    def _final_frame(self) -> None:
        last = self.series.last_time_s
        if last is None or last < self.sim.state.time_s:
            self.write_frame()

    def _final_outputs(self) -> None:
        state = self.sim.state
        point, cell = self.frame_data()
        write_vtu(self.out / FINAL_NAME, state.positions_um, self.sim.mesh.elements, point, cell)
        export_xdmf(self.out)
        if self.scenario.output.pictures:
            self.picture(Path(PICTURES_DIR) / "tissue_final.png", kind="final")
            self.picture(Path(PICTURES_DIR) / "tissue_timeline.png", kind="timeline")
            self.pictures.close()

    def finish(self) -> None:
        self._final_frame()
        self._final_outputs()
        self.summary.finish("completed")
        self.write_summary()
        totals = self.summary.totals()
        self.log.write(run_log.completed_line(totals, self.sim.state.time_s))
        self.notify("end")

    def result(self) -> RunResult:
        state = self.sim.state
        xdmf = self.out / "series.xdmf"
        return RunResult(
            out_dir=self.out, status=self.summary.status, time_s=state.time_s, step_index=state.step_index,
            num_steps=self.num_steps, positions_um=state.positions_um, frames=len(self.series.frames),
            final_vtu=self.out / FINAL_NAME, xdmf=xdmf if xdmf.exists() else None,
            summary=self.out / SUMMARY_NAME, pictures=tuple(self.pictures.paths),
            wall_s=time.perf_counter() - self.t_wall0,
            newton_iterations=sum(r.newton_iterations for r in self.summary.records),
            warnings=tuple(self.warnings) + tuple(self.pictures.warnings),
        )


# ---------------------------------------------------------------------------------------------
# Public entry points


def _as_scenario(scenario: Scenario | str | os.PathLike[str], data_dir) -> tuple[Scenario, str | None]:
    if isinstance(scenario, Scenario):
        return scenario, None
    return load_scenario(scenario, data_dir=data_dir), str(scenario)


def _has_run(out: Path) -> bool:
    return (out / SCENARIO_NAME).is_file() and (out / CHECKPOINTS_DIR).is_dir()


def run_to_directory(
    scenario: Scenario | str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    *,
    overwrite: bool = False,
    resume: bool = False,
    progress: ProgressCallback | None = None,
    data_dir: str | os.PathLike[str] | None = None,
    source: str | None = None,
) -> RunResult:
    """Run a scenario to its end, writing the outputs into ``out_dir``.

    Parameters
    ----------
    scenario:
        A validated scenario, or the path of a scenario file.
    out_dir:
        Output folder: created if missing; an existing non-empty one is refused unless
        ``overwrite`` (then cleared, only if it is a morphofold output folder) or ``resume``.
        Nothing in it is touched before the scenario has been built.
    resume:
        If ``out_dir`` already holds a run of this scenario, continue it
        (:func:`resume_directory`); otherwise start.
    progress:
        Called with a :class:`RunProgress` at the start, after each step and at the end.
    data_dir:
        Data directory for the scenario's data files (overrides ``scenario.data_dir``).
    source:
        Name of the scenario (file) for messages.

    Returns
    -------
    RunResult

    Raises
    ------
    KeyboardInterrupt
        After writing a checkpoint of the last completed step (summary status "interrupted").
    StepFailedError
        After writing the last good state (summary status "failed").
    ScenarioError, MeshInputError, InvertedElementError, OutputDirError, FileNotFoundError
        Bad input; the output folder is left as it was.
    """
    from morphofold.simulation.simulation import Simulation

    scenario, path = _as_scenario(scenario, data_dir)
    source = source or path or scenario.scenario.name
    out = Path(out_dir).expanduser().absolute()
    digest = scenario_hash(scenario)
    if resume and _has_run(out):
        stored = load_scenario(out / SCENARIO_NAME, data_dir=data_dir)
        if scenario_hash(stored) != digest:
            raise OutputDirError(
                f"{out} holds a run of another scenario (hash {scenario_hash(stored)[:12]}, this one "
                f"{digest[:12]}); choose another --out, or --overwrite it"
            )
        return resume_directory(out, progress=progress, data_dir=data_dir)
    _refuse_non_empty(out, overwrite)
    check_mesh_size(scenario, source)
    sim = Simulation(scenario, data_dir=data_dir, source=source)
    out = prepare_output_dir(out, overwrite=overwrite)
    atomic_write_text(out / SCENARIO_NAME, dump_scenario_toml(scenario))
    store = CheckpointStore(out / CHECKPOINTS_DIR, keep=CHECKPOINTS_KEPT)
    summary = RunSummary(scenario_hash=digest)
    summary.set_provenance(provenance_of(sim))
    effects = scenario_effects(scenario, sim.mesh, sim.model)
    summary.effects = [e.as_dict() for e in effects]
    with RunLog(out / LOG_NAME) as log, SeriesWriter(out, resume=False) as series:
        log.write(run_log.started_line(scenario, version=package_version(), source=source, digest=digest, mesh=sim.mesh)
                  + "; " + provenance_line(summary.provenance))
        log.write(run_log.numbering_line(sim.mesh))
        log.write(effects_line(effects))
        write_compiler_details(log)
        run = _Run(sim, out, summary=summary, series=series, store=store, log=log, digest=digest, progress=progress)
        run.loop()
        return run.result()


def resume_directory(
    out_dir: str | os.PathLike[str],
    *,
    progress: ProgressCallback | None = None,
    data_dir: str | os.PathLike[str] | None = None,
) -> RunResult:
    """Continue the run in ``out_dir`` from its newest readable checkpoint to the end.

    The scenario is the folder's ``scenario.toml``; the checkpoint must belong to it (same
    scenario hash) and to the same mesh. The final state equals that of an uninterrupted run.
    A run that already completed is finished again (final outputs rewritten), not re-run.

    Raises
    ------
    OutputDirError
        ``out_dir`` is not a morphofold output folder.
    CheckpointError
        No readable checkpoint, or one of another scenario or mesh.
    """
    from morphofold.simulation.simulation import Simulation

    out = Path(out_dir).expanduser().absolute()
    if not out.is_dir():
        raise OutputDirError(f"{out}: no such output folder to resume")
    if not (out / SCENARIO_NAME).is_file() or not (out / SUMMARY_NAME).is_file():
        raise OutputDirError(f"{out}: not a morphofold output folder (no {SCENARIO_NAME} or {SUMMARY_NAME}); nothing to resume")
    scenario = load_scenario(out / SCENARIO_NAME, data_dir=data_dir)
    digest = scenario_hash(scenario)
    store = CheckpointStore(out / CHECKPOINTS_DIR, keep=CHECKPOINTS_KEPT)
    path, arrays, meta = checkpoint_to_resume(store, scenario_file=out / SCENARIO_NAME, scenario_hash=digest)
    sim = Simulation(scenario, data_dir=data_dir, source=str(out / SCENARIO_NAME))
    sim.state = restored_state(path, arrays, meta, sim.mesh, scenario_file=out / SCENARIO_NAME)
    summary = RunSummary.from_json(out / SUMMARY_NAME, scenario_hash=digest, resume_from_time_s=sim.state.time_s)
    summary.set_provenance(provenance_of(sim))
    with RunLog(out / LOG_NAME) as log, SeriesWriter(out, resume=True) as series:
        dropped = series.truncate_after(sim.state.time_s)
        log.write(run_log.resumed_line(path, sim.state, dropped) + "; " + provenance_line(summary.provenance))
        write_compiler_details(log)
        run = _Run(sim, out, summary=summary, series=series, store=store, log=log, digest=digest, progress=progress)
        run.last_checkpoint_step = sim.state.step_index
        if run.intersections is not None:
            run.intersections = _frame_intersections(sim, out, resumed=True)
        run.loop()
        return run.result()


def run_scenario(
    scenario: Scenario | str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    **kwargs,
) -> RunResult:
    """Shorthand for :func:`run_to_directory` (a scenario or a scenario file, an output folder)."""
    return run_to_directory(scenario, out_dir, **kwargs)

