"""``morphofold validate FILE`` (load a scenario, build its mesh and model, list its effects) and
``morphofold import-tissuefolding MODELINPUT --out FILE`` (a TissueFolding .modelinput as a
scenario). Bad input: one line on stderr, exit code 2."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from morphofold.cli.common import DataDirOption, DebugOption, fail, guard, one_line, resolve_data_dir

__all__ = ["validate", "import_tissuefolding"]


def validate(
    file: Annotated[Path, typer.Argument(metavar="FILE", help="Scenario TOML file.", show_default=False)],
    data_dir: DataDirOption = None,
    debug: DebugOption = False,
) -> None:
    """Check a scenario without running it: load it, build the mesh and the model, and list the
    effects that will run with what each touches."""
    from morphofold.config.loader import load_scenario
    from morphofold.simulation import run_log
    from morphofold.simulation.runner import check_scenario

    data = resolve_data_dir(data_dir)
    scenario = guard(lambda: load_scenario(file, data_dir=data), debug=debug)
    check = guard(lambda: check_scenario(scenario, data_dir=data, source=str(file)), debug=debug, context=str(file))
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
        f"  time      {check.start_s / 3600:g} h to {check.end_s / 3600:g} h: "
        f"{run_log.steps_phrase(scenario.time)}, {check.num_frames} frames"
    )
    typer.echo(f"  effects   {len(check.effects)} (nothing else is built or called):")
    for effect in check.effects:
        typer.echo(f"    {effect.describe()}")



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

    data = resolve_data_dir(data_dir)
    if out.exists() and not overwrite:
        fail(f"{out} already exists; pass --overwrite to replace it")
    if out.exists() and not out.is_file():
        fail(f"{out} exists and is not a file")
    scenario, warnings = guard(lambda: convert_modelinput(modelinput, mesh_file=mesh, data_dir=data), debug=debug)
    header = "\n".join([f"Imported by morphofold import-tissuefolding from {modelinput.name}.", *warnings])
    guard(lambda: write_scenario_toml(scenario, out, comment=header), debug=debug)
    for w in warnings:
        typer.echo(f"warning: {one_line(w)}", err=True)
    typer.echo(f"wrote {out}; check it with: morphofold validate {out}")
