"""``morphofold growth-map``: build growth maps from measurements, and inspect maps.

Registered in morphofold.cli.main with one ``app.add_typer``. Bad input (a malformed CSV or map,
an unwritable output) is one line on stderr and exit code 2, like the other commands.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from morphofold.cli.common import fail

__all__ = ["app"]

app = typer.Typer(name="growth-map", help="Build and inspect TissueFolding-format growth maps.", no_args_is_help=True)


@app.command("build")
def build(
    measurements: Annotated[
        Path,
        typer.Argument(
            help="CSV with columns x_um, y_um, rx_per_h, ry_per_h, angle_deg (rz_per_h optional).", show_default=False
        ),
    ],
    out: Annotated[Path, typer.Option("--out", "-o", help="Growth map file to write.", show_default=False)],
    grid: Annotated[tuple[int, int], typer.Option("--grid", help="Grid points along x and y.")] = (60, 33),
    box: Annotated[
        Optional[tuple[float, float, float, float]],
        typer.Option(
            "--box", help="x_min x_max y_min y_max (µm) of the grid; default the data's bounding box.", show_default=False
        ),
    ] = None,
    overwrite: Annotated[bool, typer.Option("--overwrite", help="Replace an existing file.")] = False,
) -> None:
    """Grid the measurements and fill empty points from their neighbours (Fig. S3D)."""
    from morphofold.growth.mapbuild import build_growth_map_file

    if out.exists() and not overwrite:
        fail(f"{out} already exists; pass --overwrite to replace it")
    try:
        filled = build_growth_map_file(measurements, out, grid=grid, box_um=box)
    except (ValueError, OSError) as exc:
        fail(str(exc))
    gx, gy = filled.growth_map.shape
    typer.echo(f"wrote {out}: {gx} x {gy} grid, {int(filled.had_data.sum())} points from data, {len(filled.visit_order)} filled")


@app.command("info")
def info(path: Annotated[Path, typer.Argument(help="Growth map file.", show_default=False)]) -> None:
    """Grid size and the range of rates (1/h) and angles (degrees) of a map."""
    from morphofold.growth.gridmap import read_growth_map

    try:
        gm = read_growth_map(path)
    except ValueError as exc:
        fail(str(exc))
    r, a = gm.rates_per_h, gm.angles_deg
    typer.echo(f"{path}: {gm.shape[0]} x {gm.shape[1]} grid")
    for k, axis in enumerate("xyz"):
        typer.echo(f"  r{axis}  {r[..., k].min():.6g} .. {r[..., k].max():.6g} 1/h (mean {r[..., k].mean():.6g})")
    typer.echo(f"  angle {a.min():.6g} .. {a.max():.6g} deg")
