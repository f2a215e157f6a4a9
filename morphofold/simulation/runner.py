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
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import signal
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from morphofold.config.errors import ScenarioError
from morphofold.config.loader import dump_scenario_toml, load_scenario, scenario_hash
from morphofold.config.schema import OutlineMesh, Scenario
from morphofold.io.atomic import OutputDirError, atomic_write_text, prepare_output_dir
from morphofold.io.checkpoint import CHECKPOINTS_DIR, CheckpointError, CheckpointStore
from morphofold.io.series import SeriesWriter, export_xdmf, with_input_numbering
from morphofold.simulation.effects import effects_line, scenario_effects
from morphofold.io.summary import LOG_NAME, SUMMARY_NAME, RunLog, RunSummary, package_version
from morphofold.io.vtk import read_vtu, write_vtu
from morphofold.mesh.prism_mesh import PrismMesh

# checkpoint member names of TissueState.extras: "extra.<owner>.<name>"
EXTRA_PREFIX = "extra."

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
]

SCENARIO_NAME = "scenario.toml"
FINAL_NAME = "final.vtu"
PICTURES_DIR = "pictures"
CHECKPOINTS_KEPT = 3
#: Generated meshes estimated larger than this are refused before meshing (a mistyped
#: target_side_um or length would otherwise exhaust the memory of the machine).
MAX_PRISMS = 5_000_000
#: Smallest outline extent or triangle side meshed (µm).
MIN_LENGTH_UM = 1e-6
# Snapshots in the timeline picture; resolution of the final pictures and of those per frame.
_TIMELINE_SNAPSHOTS = 5
_FINAL_DPI = 120
_FINAL_VIEW_PIXELS = (960, 600)  # one view of tissue_final.png (four views, two per row)
_FRAME_VIEW_PIXELS = (800, 500)  # tissue_NNNNNN.png
# The frames' pictures are drawn while the run goes, before the later states are known: their
# camera frames the first state's box widened by this fraction of its largest side (room for
# growth), and their height colours span the first state's range widened by this fraction of
# the tissue's thickness on either side; a state outside widens the part it leaves (a line in
# the log), so frames before and after that line differ in framing or colour scale.
_FRAME_BOX_MARGIN = 0.2
_FRAME_HEIGHT_MARGIN = 0.5

ProgressCallback = Callable[["RunProgress"], None]


# ---------------------------------------------------------------------------------------------
# Results and progress


@dataclass(frozen=True)
class RunProgress:
    """What a progress display needs, sent at the start, after every step and at the end.

    ``event`` is "start", "step" or "end"; times in s; ``wall_s`` is the wall time of this
    process's part of the run (a resumed run counts from its resume).
    """

    event: str
    time_s: float
    start_s: float
    end_s: float
    step_index: int
    num_steps: int
    newton_iterations: int | None  # of the last step
    halvings: int | None  # of the last step
    wall_s: float
    segment_start_time_s: float  # simulated time at which this process started (for an ETA)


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


@dataclass(frozen=True)
class ScenarioCheck:
    """What ``morphofold validate`` reports about a scenario that loads and builds."""

    name: str
    mesh_source: str
    num_nodes: int
    num_elements: int
    num_dofs: int
    num_free_dofs: int
    num_steps: int
    start_s: float
    end_s: float
    step_s: float
    num_frames: int
    half_domain: bool
    layers: dict[str, int]  # name -> elements
    compartments: dict[str, int]  # name -> elements
    effects: tuple = ()  # morphofold.simulation.effects.RunEffect, in the order a step meets them


# ---------------------------------------------------------------------------------------------
# Checks before building


def check_mesh_size(scenario: Scenario, source: str = "scenario") -> None:
    """Refuse a generated mesh estimated above :data:`MAX_PRISMS` prisms, before meshing.

    The estimate is an upper bound from the bounding box: 2 × box area / area of the
    equilateral triangle of side target_side_um, times the rows (gmsh makes about 0.8 × box
    area / that area triangles on an ellipse: sides near target_side_um).
    """
    spec = scenario.mesh
    if not isinstance(spec, OutlineMesh):
        return
    # Subnormal sizes (outlines of ~1e-300 µm) once crashed the mesh generator (Triangle, with
    # a segmentation fault); nothing below a picometre is a tissue dimension anyway.
    for key, value in (("length_x_um", spec.length_x_um), ("width_y_um", spec.width_y_um),
                       ("target_side_um", spec.target_side_um)):
        if value < MIN_LENGTH_UM:
            raise ScenarioError(source, f"must be >= {MIN_LENGTH_UM:g} µm to mesh (got {value!r})", key=f"mesh.{key}")
    if spec.target_side_um > max(spec.length_x_um, spec.width_y_um):
        raise ScenarioError(
            source,
            f"a triangle side of {spec.target_side_um:g} µm is longer than the tissue "
            f"({spec.length_x_um:g} × {spec.width_y_um:g} µm): lower target_side_um",
            key="mesh.target_side_um",
        )
    area = spec.length_x_um * spec.width_y_um * (0.5 if spec.half_domain else 1.0)
    rows = sum(layer.rows for layer in spec.layers)
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        side = np.float64(spec.target_side_um)
        estimate = float(2.0 * np.float64(area) / (math.sqrt(3.0) / 4.0 * side * side) * rows)
    if not estimate <= MAX_PRISMS:
        shown = "more than 10^300" if not math.isfinite(estimate) else f"about {estimate:.3g}"
        raise ScenarioError(
            source,
            f"the mesh would have {shown} prisms (length_x_um × width_y_um = "
            f"{spec.length_x_um:g} × {spec.width_y_um:g} µm, target_side_um = {spec.target_side_um:g} µm, "
            f"{rows} rows); morphofold refuses more than {MAX_PRISMS:,}: raise target_side_um",
            key="mesh.target_side_um",
        )


def _is_finished(scenario: Scenario, time_s: float) -> bool:
    # the tolerance of Simulation.finished
    return time_s >= scenario.time.end_s - 1e-9 * scenario.time.step_s


def _frame_due(scenario: Scenario, step_index: int, time_s: float) -> bool:
    """Frames at the start, at the first step end in each output interval, and at the end.

    A function of the step alone (the step before it ended at time_s - step_s: only the last
    step can be shorter, and it always gets a frame), so a resumed run writes the same frames.
    """
    t = scenario.time
    if step_index == 0 or _is_finished(scenario, time_s):
        return True

    def slot(x: float) -> int:
        return math.floor((x - t.start_s) / scenario.output.interval_s + 1e-9)

    return slot(time_s) > slot(max(t.start_s, time_s - t.step_s))


def _frame_count(scenario: Scenario) -> int:
    """Frames a run of the scenario writes (estimated for more than a million steps)."""
    t = scenario.time
    n = t.num_steps
    if n > 1_000_000:
        return min(n, math.floor((t.end_s - t.start_s) / scenario.output.interval_s)) + 2
    times = [min(t.start_s + k * t.step_s, t.end_s) for k in range(n + 1)]
    return sum(_frame_due(scenario, k, time) for k, time in enumerate(times))


def check_scenario(
    scenario: Scenario, *, data_dir: str | os.PathLike[str] | None = None, source: str | None = None
) -> ScenarioCheck:
    """Build the mesh and the model of a scenario without running it (``morphofold validate``).

    Raises the same errors a run would: ScenarioError (e.g. an element no material rule
    covers), MeshInputError / InvertedElementError / FileNotFoundError for bad data files.
    """
    from morphofold.simulation.setup import build_engine, build_mesh

    source = source or scenario.scenario.name
    check_mesh_size(scenario, source)
    mesh = build_mesh(scenario, data_dir=data_dir)
    model = build_engine(scenario, mesh, source)
    t = scenario.time
    return ScenarioCheck(
        name=scenario.scenario.name,
        mesh_source=mesh.source,
        num_nodes=mesh.num_nodes,
        num_elements=mesh.num_elements,
        num_dofs=mesh.num_dofs,
        num_free_dofs=int(model.reduced.num_reduced),
        num_steps=t.num_steps,
        start_s=t.start_s,
        end_s=t.end_s,
        step_s=t.step_s,
        num_frames=_frame_count(scenario),
        half_domain=scenario.mesh.is_half,
        layers={n: int(np.sum(mesh.element_layer == k)) for k, n in enumerate(mesh.layer_names)},
        compartments={n: int(np.sum(mesh.element_compartment == k)) for k, n in enumerate(mesh.compartment_names)},
        effects=scenario_effects(scenario, mesh, model),
    )


def _mesh_hash(mesh: PrismMesh) -> str:
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(mesh.positions_um, dtype="<f8").tobytes())
    h.update(np.ascontiguousarray(mesh.elements, dtype="<i8").tobytes())
    return h.hexdigest()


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
        self.mesh_hash = _mesh_hash(sim.mesh)
        self.progress = progress
        self.t_wall0 = time.perf_counter()
        self.t_sim0 = sim.state.time_s
        self.pictures: list[Path] = []
        self._renderer = None  # one pyvista plotter for all the run's 3D pictures
        self._frame_spec = None  # camera and colour range of the frames' pictures
        self._states_spec = None  # the box and ranges of every state pictured so far
        self.warnings: list[str] = []
        self.last_checkpoint_step: int | None = None
        self.num_steps = self.scenario.time.num_steps
        # runs with any contact check every output frame for self-intersection (analysis/intersections.py)
        self.intersections = _frame_intersections(sim, out, resumed=False) if self.scenario.contact.any else None

    # --- schedule ------------------------------------------------------------------------------
    def frame_due(self, step_index: int, time_s: float) -> bool:
        return _frame_due(self.scenario, step_index, time_s)

    def checkpoint_due(self, step_index: int) -> bool:
        n = self.scenario.output.checkpoint_interval_steps
        return n > 0 and (step_index % n == 0 or self.sim.finished)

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
        """Draw one picture: ``kind`` "frame" (the apical surface, 3D), "final" (the 3D views and
        the fold regions (``analysis.fold_distance_um``) of the last state, framed and coloured
        over every state pictured) or "timeline"."""
        path = self.out / relative
        try:
            if kind == "timeline":
                from morphofold.plot.tissue import plot_timeline, save_figure

                fig = plot_timeline(self.sim.mesh, self._snapshots(), name=self.scenario.scenario.name)
                save_figure(fig, path, dpi=_FINAL_DPI)
            else:
                self._picture_3d(path, final=kind == "final")
        except Exception as exc:  # a picture never costs the run
            message = f"picture {relative} not made: {type(exc).__name__}: {exc}"
            self.warnings.append(message)
            self.log.warning(message)
            return
        if path not in self.pictures:
            self.pictures.append(path)

    def _picture_3d(self, path: Path, *, final: bool) -> None:
        from dataclasses import replace

        from morphofold.plot.views3d import TissueRenderer, ViewSpec, save_png

        mesh, state, name = self.sim.mesh, self.sim.state, self.scenario.scenario.name
        this = ViewSpec.from_states(mesh, [(state.positions_um, None)])
        self._states_spec = this if self._states_spec is None else self._states_spec.union(this)
        if final:
            spec = replace(self._states_spec, window_size=_FINAL_VIEW_PIXELS)
        else:
            if self._frame_spec is None or not self._frame_spec.covers(mesh, state.positions_um):
                wide = ViewSpec.from_states(mesh, [(state.positions_um, None)], margin=_FRAME_BOX_MARGIN,
                                            window_size=_FRAME_VIEW_PIXELS)
                pad = _FRAME_HEIGHT_MARGIN * float(np.ptp(mesh.positions_um[:, 2]))  # of the thickness
                wide = replace(wide, clim=(this.clim[0] - pad, this.clim[1] + pad),
                               basal_clim=(this.basal_clim[0] - pad, this.basal_clim[1] + pad))
                if self._frame_spec is None:
                    self._frame_spec = wide
                else:
                    self._frame_spec = self._frame_spec.widened_to(wide)
                    self.log.write(f"t = {state.time_s:.6g} s: the tissue left the frame pictures' box or "
                                   "colour range; widened from this frame on")
            spec = self._frame_spec
        if self._renderer is None:
            self._renderer = TissueRenderer(mesh, spec)
        self._renderer.spec = spec
        if final:
            from morphofold.analysis.folds import detect_folds

            threshold = self.scenario.analysis.fold_distance_um
            folds = detect_folds(mesh, state.positions_um, threshold_um=threshold)
            image = self._renderer.sheet(state.positions_um, time_s=state.time_s, name=name,
                                         element_fold=folds.element_fold, fold_threshold_um=threshold)
        else:
            image = self._renderer.image("apical", state.positions_um, time_s=state.time_s, name=name)
        save_png(image, path)

    def close_pictures(self) -> None:
        """Free the plotter (its OpenGL context) of the 3D pictures."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def _snapshots(self) -> list[tuple[float, np.ndarray]]:
        frames = self.series.frames
        if len(frames) > _TIMELINE_SNAPSHOTS:
            pick = np.unique(np.round(np.linspace(0, len(frames) - 1, _TIMELINE_SNAPSHOTS)).astype(int))
            frames = [frames[i] for i in pick]
        return [(f.time_s, read_vtu(self.out / f.file)[0]) for f in frames]

    def save_checkpoint(self) -> None:
        state = self.sim.state
        if self.last_checkpoint_step == state.step_index:
            return
        self.store.save(
            state.step_index,
            arrays={
                "positions_um": state.positions_um,
                "growth_gradients": state.growth_gradients,
                **{EXTRA_PREFIX + k: v for k, v in state.extras.items()},
            },
            metadata={
                "time_s": state.time_s,
                "step_index": state.step_index,
                "scenario_hash": self.digest,
                "mesh_hash": self.mesh_hash,
                "version": package_version(),
            },
        )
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
            self.log.write(
                f"step {r.step_index}/{self.num_steps}: t = {r.time_s:.6g} s ({r.time_s / 3600:.4g} h), "
                f"dt = {r.dt_s:g} s, {r.newton_iterations} Newton iterations in {r.substeps} sub-step(s), "
                f"{r.halvings} halving(s), residual {r.final_residual:.3g} pN, {r.wall_s:.3f} s"
                + (f", {r.damped_updates} damped update(s)" if r.damped_updates else "")
                + (f"; halved because: {'; '.join(r.halving_reasons)}" if r.halving_reasons else "")
            )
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
            f"{status} at step {state.step_index}/{self.num_steps}, t = {state.time_s:.6g} s: {message}",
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
            self.close_pictures()

    def finish(self) -> None:
        self._final_frame()
        self._final_outputs()
        self.summary.finish("completed")
        self.write_summary()
        totals = self.summary.totals()
        self.log.write(
            f"completed: {totals['steps']} steps to t = {self.sim.state.time_s:.6g} s, "
            f"{totals['newton_iterations']} Newton iterations, {totals['halvings']} halvings, "
            f"wall {totals['wall_s']:.1f} s, peak memory {totals['peak_memory_mib']:.0f} MiB"
        )
        self.notify("end")

    def result(self) -> RunResult:
        state = self.sim.state
        xdmf = self.out / "series.xdmf"
        return RunResult(
            out_dir=self.out, status=self.summary.status, time_s=state.time_s, step_index=state.step_index,
            num_steps=self.num_steps, positions_um=state.positions_um, frames=len(self.series.frames),
            final_vtu=self.out / FINAL_NAME, xdmf=xdmf if xdmf.exists() else None,
            summary=self.out / SUMMARY_NAME, pictures=tuple(self.pictures),
            wall_s=time.perf_counter() - self.t_wall0,
            newton_iterations=sum(r.newton_iterations for r in self.summary.records),
            warnings=tuple(self.warnings),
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
    effects = scenario_effects(scenario, sim.mesh, sim.model)
    summary.effects = [e.as_dict() for e in effects]
    with RunLog(out / LOG_NAME) as log, SeriesWriter(out, resume=False) as series:
        m = sim.mesh
        log.write(
            f"started {scenario.scenario.name!r} (morphofold {package_version()}, scenario {source}, "
            f"hash {digest[:12]}): {m.num_nodes} nodes, {m.num_elements} prisms, "
            f"{scenario.time.num_steps} steps of {scenario.time.step_s:g} s to t = {scenario.time.end_s:g} s"
        )
        log.write("layers (cell data 'layer'): " + ", ".join(f"{k} = {n}" for k, n in enumerate(m.layer_names))
                  + "; compartments: " + ", ".join(f"{k} = {n}" for k, n in enumerate(m.compartment_names))
                  + "; placement: 0 = basal, 1 = apical, 2 = middle")
        log.write(effects_line(effects))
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
    from morphofold.state import TissueState

    out = Path(out_dir).expanduser().absolute()
    if not out.is_dir():
        raise OutputDirError(f"{out}: no such output folder to resume")
    if not (out / SCENARIO_NAME).is_file() or not (out / SUMMARY_NAME).is_file():
        raise OutputDirError(f"{out}: not a morphofold output folder (no {SCENARIO_NAME} or {SUMMARY_NAME}); nothing to resume")
    scenario = load_scenario(out / SCENARIO_NAME, data_dir=data_dir)
    digest = scenario_hash(scenario)
    store = CheckpointStore(out / CHECKPOINTS_DIR, keep=CHECKPOINTS_KEPT)
    found = store.load_latest()
    if found is None:
        raise CheckpointError(f"{out / CHECKPOINTS_DIR}: no readable checkpoint to resume from; start the run again with --overwrite")
    path, arrays, meta = found
    if meta.get("scenario_hash") != digest:
        raise CheckpointError(f"{path}: written for another scenario than {out / SCENARIO_NAME} (hash differs)")
    sim = Simulation(scenario, data_dir=data_dir, source=str(out / SCENARIO_NAME))
    if meta.get("mesh_hash") != _mesh_hash(sim.mesh):
        raise CheckpointError(
            f"{path}: written for another mesh than the one {out / SCENARIO_NAME} builds now "
            "(changed mesh file or mesh generator?)"
        )
    positions, fg = arrays.get("positions_um"), arrays.get("growth_gradients")
    if positions is None or fg is None or positions.shape != sim.mesh.positions_um.shape or fg.shape != (sim.mesh.num_elements, 3, 3):
        raise CheckpointError(f"{path}: arrays positions_um / growth_gradients missing or of the wrong shape")
    extras = {k[len(EXTRA_PREFIX):]: v for k, v in arrays.items() if k.startswith(EXTRA_PREFIX)}
    sim.state = TissueState(
        time_s=float(meta["time_s"]), step_index=int(meta["step_index"]), positions_um=positions, growth_gradients=fg,
        extras=extras,
    )
    summary = RunSummary.from_json(out / SUMMARY_NAME, scenario_hash=digest, resume_from_time_s=sim.state.time_s)
    with RunLog(out / LOG_NAME) as log, SeriesWriter(out, resume=True) as series:
        dropped = series.truncate_after(sim.state.time_s)
        log.write(
            f"resumed from {path.name} (step {sim.state.step_index}, t = {sim.state.time_s:.6g} s)"
            + (f"; dropped {len(dropped)} later frame(s)" if dropped else "")
        )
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

