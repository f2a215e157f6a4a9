"""The ``morphofold`` command line: run, resume, validate, import-tissuefolding, analyze, plot, sweep,
growth-map, demo.

Exit codes: 0 success; 2 bad input (scenario, mesh, outline, data file, output folder,
checkpoint), reported as ONE line on stderr naming the file and the key or line, no traceback
(``--debug`` adds it); 1 a simulation step that failed (one line) or an internal error
(traceback: a bug, please report it); 130 interrupted (Ctrl-C or SIGTERM; resume with
``morphofold resume DIR``).

Everything heavy is imported inside the commands, so ``morphofold --help`` does not load JAX.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
import traceback
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Annotated, NoReturn, Optional, TypeVar

import typer

__all__ = ["app", "main"]

T = TypeVar("T")

EXIT_INPUT = 2
EXIT_FAILED = 1
EXIT_INTERRUPTED = 130

app = typer.Typer(
    name="morphofold",
    help=(
        "Finite-element simulation of growing epithelial tissue (prism mesh, neo-Hookean, "
        "external drag), after Tozluoglu et al., Dev Cell 2019. "
        "Start with: morphofold run demos/default.toml --out outputs/default"
    ),
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    context_settings={"help_option_names": ["-h", "--help"]},
)

# Modules whose ValueErrors describe bad input (as opposed to a bug elsewhere).
_INPUT_MODULES = ("morphofold.config", "morphofold.mesh", "morphofold.datadir", "morphofold.io", "morphofold.simulation.setup",
                  "morphofold.analysis", "morphofold.plot.run")


# ---------------------------------------------------------------------------------------------
# Errors


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def _raised_in(exc: BaseException) -> str:
    """Module of the innermost morphofold frame of the exception's traceback ('' if none)."""
    name = ""
    tb = exc.__traceback__
    while tb is not None:
        module = tb.tb_frame.f_globals.get("__name__", "")
        if module.startswith("morphofold."):
            name = module
        tb = tb.tb_next
    return name


def _is_input_error(exc: BaseException) -> bool:
    from morphofold.config.errors import ScenarioError
    from morphofold.io.atomic import OutputDirError
    from morphofold.io.checkpoint import CheckpointError
    from morphofold.mesh.errors import MeshInputError
    from morphofold.mesh.prism_mesh import InvertedElementError

    known: tuple[type[BaseException], ...] = (
        ScenarioError, MeshInputError, InvertedElementError, OutputDirError, CheckpointError, OSError,
    )
    if "morphofold.io.tissuefolding.parser" in sys.modules:
        known += (sys.modules["morphofold.io.tissuefolding.parser"].ModelInputError,)
    if isinstance(exc, known):
        return True
    # ValueError: a check of the input. ArithmeticError (overflow, division by zero): numbers
    # of the input out of the range the module can handle, reported as such.
    return isinstance(exc, (ValueError, ArithmeticError)) and _raised_in(exc).startswith(_INPUT_MODULES)


def _message(exc: BaseException) -> str:
    if isinstance(exc, OSError) and exc.filename is not None and exc.strerror:
        return f"{exc.filename}: {exc.strerror.lower()}"
    text = _one_line(str(exc)) or type(exc).__name__
    if isinstance(exc, ArithmeticError):
        return (f"a value of the input is out of the range {_raised_in(exc)} can handle "
                f"({type(exc).__name__}: {text}); --debug shows where")
    return text


def _error(message: str) -> None:
    typer.echo(f"error: {_one_line(message)}", err=True)


def _input_failure(exc: BaseException, *, debug: bool, context: str | None = None) -> NoReturn:
    if debug:
        traceback.print_exception(exc)
    message = _message(exc)
    if context and context not in message:
        message += f" (scenario {context})"
    _error(message)
    raise typer.Exit(EXIT_INPUT)


def _guard(fn: Callable[[], T], *, debug: bool, context: str | None = None) -> T:
    """Call ``fn``; bad input becomes one line on stderr and exit code 2. Anything else
    propagates (a bug: Python prints the traceback, exit code 1)."""
    if debug:  # --debug: the JIT compiler's lines on the console too
        from morphofold.compiler_output import show_details
        show_details()
    try:
        return fn()
    except (typer.Exit, KeyboardInterrupt):
        raise
    except Exception as exc:
        if _is_input_error(exc):
            _input_failure(exc, debug=debug, context=context)
        raise


def _resolve_data_dir(option: Path | None) -> Path | None:
    """The data directory the command passes on: ``--data-dir``, else MORPHOFOLD_DATA_DIR; both
    override the scenario's ``scenario.data_dir`` key; with neither, the key, then
    ``../shared/data`` apply (``morphofold.datadir``). A ``--data-dir`` that does not exist: exit 2."""
    from morphofold.datadir import ENV_VAR

    env = os.environ.get(ENV_VAR)
    if option is not None:
        folder, named = option.expanduser(), f"--data-dir {option}"
    elif env:
        folder, named = Path(env).expanduser(), f"{ENV_VAR}={env}"
        if not folder.is_dir():
            return None  # matters only to a scene that reads data: the loader says what to mount
    else:
        return None
    if not folder.is_dir():
        _error(f"{named}: data directory not found")
        raise typer.Exit(EXIT_INPUT)
    return folder


# ---------------------------------------------------------------------------------------------
# Progress display


def _clock(seconds: float) -> str:
    seconds = max(0, int(round(seconds)))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}"


class _ProgressBar:
    """A rich progress bar fed by the runner's RunProgress events (on stderr)."""

    def __init__(self, label: str):
        from rich.console import Console
        from rich.progress import BarColumn, Progress, SpinnerColumn, TextColumn

        self.console = Console(stderr=True)
        self.progress = Progress(
            SpinnerColumn(),
            TextColumn("[bold]{task.description}"),
            BarColumn(bar_width=30),
            TextColumn("{task.fields[sim]}"),
            TextColumn("{task.fields[steps]}"),
            TextColumn("{task.fields[newton]}"),
            TextColumn("wall {task.fields[wall]}"),
            TextColumn("ETA {task.fields[eta]}"),
            console=self.console,
            transient=False,
        )
        self.task = self.progress.add_task(
            label, total=None, sim="building mesh and model", steps="", newton="", wall="0:00:00", eta="-"
        )
        self.progress.start()

    def __call__(self, p) -> None:
        done = p.time_s - p.segment_start_time_s
        left = p.end_s - p.time_s
        eta = _clock(p.wall_s * left / done) if done > 0 and p.event != "end" else ("0:00:00" if p.event == "end" else "-")
        newton = "" if p.newton_iterations is None else f"Newton {p.newton_iterations}" + (
            f" ({p.halvings} halvings)" if p.halvings else ""
        )
        self.progress.update(
            self.task,
            total=p.num_steps,
            completed=p.step_index,
            sim=f"t = {p.time_s / 3600:.2f}/{p.end_s / 3600:.2f} h",
            steps=f"step {p.step_index}/{p.num_steps}",
            newton=newton,
            wall=_clock(p.wall_s),
            eta=eta,
        )

    def close(self, *, keep: bool) -> None:
        """Stop; ``keep=False`` erases the bar (after an error, so that the error is the one
        line on stderr)."""
        self.progress.live.transient = not keep
        self.progress.stop()


@contextlib.contextmanager
def _progress(quiet: bool, label: str) -> Iterator[Callable | None]:
    if quiet:
        yield None
        return
    bar = _ProgressBar(label)
    try:
        yield bar
    except BaseException:
        bar.close(keep=False)
        raise
    bar.close(keep=True)


@contextlib.contextmanager
def _sigterm_as_interrupt() -> Iterator[None]:
    """SIGTERM (a job manager stopping the run) stops like Ctrl-C: checkpoint, then exit."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


# ---------------------------------------------------------------------------------------------
# Running


def _shown(out: Path, given: Path) -> Path:
    """The output folder as the user wrote it (relative stays relative)."""
    return given if not given.is_absolute() else out


def _report(result, given_out: Path) -> None:
    from morphofold.io.summary import SUMMARY_NAME

    out = _shown(result.out_dir, given_out)
    typer.echo(
        f"Completed {result.step_index} steps to t = {result.time_s / 3600:.2f} h in {result.wall_s:.1f} s "
        f"({result.newton_iterations} Newton iterations)."
    )
    typer.echo(f"Outputs in {out}/:")
    typer.echo(f"  series.pvd, series.xdmf  time series for ParaView ({result.frames} frames)")
    typer.echo("  final.vtu                the last state")
    typer.echo(f"  {SUMMARY_NAME}, log.txt    every step: time, Newton iterations, residual, wall time")
    pictures = [p for p in result.pictures if not p.name[len("tissue_"):][:1].isdigit()]
    per_frame = len(result.pictures) - len(pictures)
    if pictures:
        typer.echo("Pictures:")
        for p in pictures:
            typer.echo(f"  {out / p.relative_to(result.out_dir)}")
        if per_frame:
            typer.echo(f"  and {per_frame} per frame: {out}/pictures/tissue_NNNNNN.png")
    for w in result.warnings:
        typer.echo(f"warning: {w}", err=True)


def _execute(call: Callable, *, out: Path, quiet: bool, debug: bool, context: str | None, label: str) -> None:
    from morphofold.simulation.stepper import StepFailedError

    try:
        with _sigterm_as_interrupt(), _progress(quiet, label) as bar:
            result = _guard(lambda: call(bar), debug=debug, context=context)
    except KeyboardInterrupt:
        import json

        try:
            totals = json.loads((out / "summary.json").read_text(encoding="utf-8"))["totals"]
        except (OSError, ValueError, KeyError):
            typer.echo("interrupted before the run started; nothing written", err=True)
            raise typer.Exit(EXIT_INTERRUPTED) from None
        t = totals.get("final_time_s") or 0.0
        typer.echo(
            f"interrupted at t = {t / 3600:.2f} h (step {totals.get('steps', 0)}); checkpoint written. "
            f"Continue with: morphofold resume {out}",
            err=True,
        )
        raise typer.Exit(EXIT_INTERRUPTED) from None
    except StepFailedError as exc:
        if debug:
            traceback.print_exception(exc)
        _error(f"{_message(exc)}; the last good state is in {out} (final.vtu, checkpoint; summary.json status 'failed')")
        raise typer.Exit(EXIT_FAILED) from None
    if not quiet:
        _report(result, out)


DataDirOption = Annotated[
    Optional[Path],
    typer.Option(
        "--data-dir",
        help="Data directory holding tissuefolding/ (overrides MORPHOFOLD_DATA_DIR and the scenario's data_dir).",
        show_default=False,
    ),
]
DebugOption = Annotated[bool, typer.Option("--debug", help="Show the Python traceback of errors.")]
QuietOption = Annotated[bool, typer.Option("--quiet", "-q", help="Print nothing but errors.")]


@app.command()
def run(
    file: Annotated[Path, typer.Argument(metavar="FILE", help="Scenario TOML file.", show_default=False)],
    out: Annotated[Path, typer.Option("--out", "-o", help="Output folder (created; must be empty).", show_default=False)],
    overwrite: Annotated[bool, typer.Option("--overwrite", help="Replace an existing morphofold output folder.")] = False,
    quiet: QuietOption = False,
    data_dir: DataDirOption = None,
    debug: DebugOption = False,
) -> None:
    """Run a scenario: frames, checkpoints, summary and pictures go into --out."""
    from morphofold.config.loader import load_scenario
    from morphofold.simulation.runner import run_to_directory

    data = _resolve_data_dir(data_dir)
    scenario = _guard(lambda: load_scenario(file, data_dir=data), debug=debug)
    with _rank_output(out) as rank_out:
        _execute(
            lambda bar: run_to_directory(scenario, rank_out, overwrite=overwrite or rank_out != out, progress=bar,
                                         data_dir=data, source=str(file)),
            out=rank_out, quiet=quiet or rank_out != out, debug=debug, context=str(file), label=scenario.scenario.name,
        )


def _mpi_rank() -> int:
    """This process's rank under mpirun (0 without MPI), read from the launcher's environment so
    that a serial run never loads MPI."""
    for var in ("OMPI_COMM_WORLD_RANK", "PMI_RANK", "PMIX_RANK"):
        if var in os.environ:
            return int(os.environ[var])
    return 0


@contextlib.contextmanager
def _rank_output(out: Path) -> Iterator[Path]:
    """Under ``mpirun -n N morphofold run`` every rank runs the same time loop (the FEniCSx engine
    distributes the solve and keeps the whole state, in input order, on every rank): rank 0 writes
    --out and prints; the other ranks write into a scratch folder that is removed afterwards."""
    rank = _mpi_rank()
    if rank == 0:
        yield out
        return
    import shutil
    import tempfile

    scratch = Path(tempfile.mkdtemp(prefix=f"morphofold-rank{rank}-"))
    try:
        yield scratch / "out"
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


@contextlib.contextmanager
def _rank_resume_dir(directory: Path) -> Iterator[Path]:
    """Under ``mpirun -n N morphofold resume DIR``: rank 0 continues DIR; every other rank
    continues a scratch copy of it (removed afterwards), so that DIR is written once. The
    checkpoints hold the whole state in input order, so they resume on any number of ranks."""
    rank = _mpi_rank()
    if not any(var in os.environ for var in ("OMPI_COMM_WORLD_RANK", "PMI_RANK", "PMIX_RANK")):
        yield directory  # not under mpirun: no MPI loaded
        return
    import shutil
    import tempfile

    from mpi4py import MPI

    scratch = None
    try:
        if rank != 0 and directory.is_dir():
            scratch = Path(tempfile.mkdtemp(prefix=f"morphofold-rank{rank}-"))
            # pictures and the XDMF export are rewritten at the end; the rest is what resume reads
            shutil.copytree(directory, scratch / "out", ignore=shutil.ignore_patterns("*.png", "*.h5", "*.xdmf"))
        MPI.COMM_WORLD.barrier()  # every copy is taken before rank 0 touches DIR
        yield directory if scratch is None else scratch / "out"
    finally:
        if scratch is not None:
            shutil.rmtree(scratch, ignore_errors=True)


@app.command()
def resume(
    directory: Annotated[Path, typer.Argument(metavar="DIR", help="Output folder of a stopped run.", show_default=False)],
    quiet: QuietOption = False,
    data_dir: DataDirOption = None,
    debug: DebugOption = False,
) -> None:
    """Continue a stopped run from its newest checkpoint (same result as an uninterrupted run)."""
    from morphofold.simulation.runner import resume_directory

    data = _resolve_data_dir(data_dir)
    with _rank_resume_dir(directory) as rank_dir:
        _execute(
            lambda bar: resume_directory(rank_dir, progress=bar, data_dir=data),
            out=rank_dir, quiet=quiet or rank_dir != directory, debug=debug, context=None, label=f"resume {directory}",
        )


@app.command()
def validate(
    file: Annotated[Path, typer.Argument(metavar="FILE", help="Scenario TOML file.", show_default=False)],
    data_dir: DataDirOption = None,
    debug: DebugOption = False,
) -> None:
    """Check a scenario without running it: load it, build the mesh and the model, and list the
    effects that will run with what each touches."""
    from morphofold.config.loader import load_scenario
    from morphofold.simulation.runner import check_scenario

    data = _resolve_data_dir(data_dir)
    scenario = _guard(lambda: load_scenario(file, data_dir=data), debug=debug)
    check = _guard(lambda: check_scenario(scenario, data_dir=data, source=str(file)), debug=debug, context=str(file))
    half = "simulated half, symmetric about y = 0" if check.half_domain else "whole tissue"
    typer.echo(f"{file}: OK, scenario '{check.name}'")
    typer.echo(f"  mesh      {check.mesh_source} ({half})")
    typer.echo(
        f"  size      {check.num_nodes} nodes, {check.num_elements} prisms, {check.num_dofs} DOFs "
        f"({check.num_free_dofs} free after constraints)"
    )
    typer.echo("  layers    " + ", ".join(f"{n} {k}" for n, k in check.layers.items()))
    typer.echo("  compart.  " + ", ".join(f"{n} {k}" for n, k in check.compartments.items()))
    typer.echo(
        f"  time      {check.start_s / 3600:g} h to {check.end_s / 3600:g} h, step {check.step_s:g} s: "
        f"{check.num_steps} steps, {check.num_frames} frames"
    )
    typer.echo(f"  effects   {len(check.effects)} (nothing else is built or called):")
    for effect in check.effects:
        typer.echo(f"    {effect.describe()}")


@app.command("import-tissuefolding")
def import_tissuefolding(
    modelinput: Annotated[Path, typer.Argument(metavar="MODELINPUT", help="TissueFolding .modelinput file.", show_default=False)],
    out: Annotated[Path, typer.Option("--out", "-o", help="Scenario TOML file to write.", show_default=False)],
    mesh: Annotated[
        Optional[str],
        typer.Option("--mesh", help="Mesh file to use (data-relative, e.g. tissuefolding/meshes/Exp48hr-noPeri_04.mesh).",
                     show_default=False),
    ] = None,
    overwrite: Annotated[bool, typer.Option("--overwrite", help="Replace an existing FILE.toml.")] = False,
    data_dir: DataDirOption = None,
    debug: DebugOption = False,
) -> None:
    """Convert a TissueFolding .modelinput into a morphofold scenario (prints what is not mapped)."""
    from morphofold.io.tissuefolding import convert_modelinput, write_scenario_toml

    data = _resolve_data_dir(data_dir)
    if out.exists() and not overwrite:
        _error(f"{out} already exists; pass --overwrite to replace it")
        raise typer.Exit(EXIT_INPUT)
    if out.exists() and not out.is_file():
        _error(f"{out} exists and is not a file")
        raise typer.Exit(EXIT_INPUT)
    scenario, warnings = _guard(lambda: convert_modelinput(modelinput, mesh_file=mesh, data_dir=data), debug=debug)
    header = "\n".join([f"Imported by morphofold import-tissuefolding from {modelinput.name}.", *warnings])
    _guard(lambda: write_scenario_toml(scenario, out, comment=header), debug=debug)
    for w in warnings:
        typer.echo(f"warning: {_one_line(w)}", err=True)
    typer.echo(f"wrote {out}; check it with: morphofold validate {out}")


def _floats(text: str | None, what: str) -> tuple[float, ...] | None:
    """Comma-separated numbers of an option, or exit 2 with one line."""
    if text is None:
        return None
    from morphofold.analysis.score import parse_positions

    try:
        return parse_positions(text)
    except ValueError as exc:
        _error(f"{what} {exc}")
        raise typer.Exit(EXIT_INPUT) from None


ExperimentalOption = Annotated[
    Optional[str],
    typer.Option("--experimental", help="Relative DV positions (0..1) of the experimental folds, e.g. 0.3,0.5,0.7; "
                 "gives the fold-position score.", show_default=False),
]
ThresholdOption = Annotated[
    Optional[float],
    typer.Option("--threshold-um", help="Fold detection distance (µm; default: the scenario's "
                 "analysis.fold_distance_um, else 3; 6 for loose folds).", show_default=False),
]
TimesOption = Annotated[
    Optional[str],
    typer.Option("--times", help="Simulation times in hours, e.g. 64,72,84 (nearest frames).", show_default=False),
]


def _threshold(directory: Path, given: float | None) -> float:
    from morphofold.analysis.run import open_run

    if given is not None:
        return given
    return open_run(directory).fold_distance_um or 3.0


@app.command()
def analyze(
    directory: Annotated[Path, typer.Argument(metavar="DIR", help="Output folder of a run (finished or running).",
                                              show_default=False)],
    experimental: ExperimentalOption = None,
    threshold_um: ThresholdOption = None,
    times: TimesOption = None,
    debug: DebugOption = False,
) -> None:
    """Detect the folds (section 3.1), score their midline positions (3.2): DIR/folds.csv, summary.json."""
    from morphofold.analysis.run import analyze_run, write_analysis

    exp = _floats(experimental, "--experimental")
    at = _floats(times, "--times")
    threshold = _guard(lambda: _threshold(directory, threshold_um), debug=debug)
    result = _guard(lambda: analyze_run(directory, experimental_positions=exp, threshold_um=threshold, times_h=at),
                    debug=debug)
    csv_path, _ = _guard(lambda: write_analysis(result), debug=debug)
    tracked = result.tracks.alive_counts
    for i, t in enumerate(result.times):
        where = ", ".join(f"{f.relative_position:.3f}" for f in t.folds) or "-"
        score = "" if t.score is None else f"; score {t.score.score_percent:.1f} %"
        typer.echo(f"t = {t.time_h:7.2f} h: {t.detection.num_folds} fold region(s), {len(t.folds)} at the midline "
                   f"(relative DV positions {where}){score}; {tracked[i]} tracked")
    for line in result.tracks_text():
        typer.echo(line)
    from morphofold.io.provenance import provenance_caption, read_provenance

    if caption := provenance_caption(read_provenance(directory)):  # engine, ranks, versions
        typer.echo(caption)
    typer.echo(f"wrote {csv_path} and the 'analysis' entry of {directory / 'summary.json'}")


@app.command()
def plot(
    directory: Annotated[Path, typer.Argument(metavar="DIR", help="Output folder of a run, or a sweep folder "
                                              "(with sweep.json).", show_default=False)],
    times: TimesOption = None,
    out: Annotated[Optional[Path], typer.Option("--out", "-o", help="Picture folder (default DIR/pictures).",
                                                show_default=False)] = None,
    experimental: ExperimentalOption = None,
    threshold_um: ThresholdOption = None,
    field: Annotated[str, typer.Option("--field", help="What the 3D apical and basal views are coloured by: height, "
                                       "von_mises, growth_det, strain_dv or strain_ap.")] = "height",
    animation: Annotated[Optional[Path], typer.Option("--animation", help="Also write a GIF of the apical surface "
                                                      "over every frame to this file (.gif).",
                                                      show_default=False)] = None,
    debug: DebugOption = False,
) -> None:
    """Pictures of a run (3D views, indentation map, strain, kymograph, summary) or a sweep's score map."""
    exp = _floats(experimental, "--experimental")
    at = _floats(times, "--times")
    if (directory / "sweep.json").is_file():
        from morphofold.plot.sweep import plot_sweep_dir

        written = _guard(lambda: plot_sweep_dir(directory, out_dir=out), debug=debug)
    else:
        from morphofold.plot.run import plot_run

        threshold = _guard(lambda: _threshold(directory, threshold_um), debug=debug)
        written = _guard(lambda: plot_run(directory, times_h=at, out_dir=out, experimental_positions=exp,
                                          threshold_um=threshold, field=field, animation=animation), debug=debug)
    for path in written:
        typer.echo(str(path))


from morphofold.cli.growth import app as _growth_map_app  # noqa: E402 (light: typer only)

app.add_typer(_growth_map_app, name="growth-map")

from morphofold.cli.compare import compare_tissuefolding as _compare_tissuefolding  # noqa: E402 (light: typer only)

app.command("compare-tissuefolding")(_compare_tissuefolding)

from morphofold.cli.demo import demo as _demo_command  # noqa: E402 (light: typer only)

app.command("demo")(_demo_command)

from morphofold.cli.study import app as _study_app  # noqa: E402 (light: typer only)

app.add_typer(_study_app, name="study")


@app.command()
def sweep(
    file: Annotated[Path, typer.Argument(metavar="FILE", help="Sweep TOML file (docs/sweeps.md).", show_default=False)],
    out: Annotated[Path, typer.Option("--out", "-o", help="Sweep folder (created; run again to continue it).",
                                      show_default=False)],
    scheduler: Annotated[Optional[str], typer.Option("--scheduler", help="Address of a running dask scheduler, "
                                                     "tcp://HOST:PORT (docs/cluster.md).", show_default=False)] = None,
    workers: Annotated[Optional[int], typer.Option("--workers", min=1, help="Local worker processes (default: one "
                                                   "per core).", show_default=False)] = None,
    quiet: QuietOption = False,
    data_dir: DataDirOption = None,
    debug: DebugOption = False,
) -> None:
    """Run every case of a parameter sweep on dask (skips cases already done, resumes the others).

    Exit code 0 when every case is done, 1 when some failed (see cases.csv), 2 bad input, 130 interrupted.
    """
    from morphofold.sweep import load_sweep, run_sweep
    from morphofold.sweep.cli import SweepBar, report

    if scheduler is not None and workers is not None:
        _error("--workers is for the local cluster; with --scheduler the cluster's own workers run the cases")
        raise typer.Exit(EXIT_INPUT)
    data = _resolve_data_dir(data_dir)
    spec = _guard(lambda: load_sweep(file, data_dir=data), debug=debug)
    bar = None if quiet else SweepBar(spec.name)
    try:
        with _sigterm_as_interrupt():
            result = _guard(lambda: run_sweep(spec, out, scheduler=scheduler, workers=workers, progress=bar), debug=debug)
    except BaseException as exc:
        if bar is not None:
            bar.close(keep=isinstance(exc, KeyboardInterrupt))
        if isinstance(exc, KeyboardInterrupt):
            typer.echo(f"interrupted; the running cases stopped at a checkpoint. Continue with the same command "
                       f"(morphofold sweep {file} --out {out})", err=True)
            raise typer.Exit(EXIT_INTERRUPTED) from None
        raise
    if bar is not None:
        bar.close(keep=True)
    if not quiet:
        report(result, out)
    if result.counts["failed"]:
        if quiet:
            _error(f"{result.counts['failed']} of {len(result.rows)} cases failed; see {out / 'cases.csv'}")
        raise typer.Exit(EXIT_FAILED)


def _version_callback(value: bool) -> None:
    if value:
        from importlib.metadata import PackageNotFoundError, version

        try:
            typer.echo(f"morphofold {version('morphofold')}")
        except PackageNotFoundError:
            typer.echo("morphofold (not installed)")
        raise typer.Exit()


@app.callback()
def _main(
    version: Annotated[
        bool, typer.Option("--version", help="Print the version and exit.", callback=_version_callback, is_eager=True)
    ] = False,
) -> None:
    """Finite-element simulation of growing epithelial tissue."""


def main() -> None:
    """Entry point for ``python -m morphofold.cli.main``."""
    app()


if __name__ == "__main__":
    main()
