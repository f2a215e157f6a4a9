"""The ``morphofold`` command line: run, resume, validate, import-tissuefolding, analyze, plot, sweep,
growth-map, compare-tissuefolding, demo, study, gradient.

This module only assembles the typer app; each command lives in its own module of
``morphofold.cli`` (run.py: run and resume; scenario.py: validate and import-tissuefolding;
analyze.py: analyze and plot; sweep.py; growth.py; compare.py; demo.py; study.py; gradient.py), the shared
error handling in common.py and the exit codes in exit_codes.py: 0 success; 2 bad input, one
line on stderr naming the file and the key or line (``--debug`` adds the traceback); 1 a step
that failed or an internal error; 130 interrupted (resume with ``morphofold resume DIR``).

Everything heavy is imported inside the commands, so ``morphofold --help`` does not load JAX.
"""

from __future__ import annotations

from typing import Annotated

import typer

from morphofold.cli.analyze import analyze, plot
from morphofold.cli.compare import compare_tissuefolding
from morphofold.cli.demo import demo
from morphofold.cli.fit import fit
from morphofold.cli.gradient import gradient
from morphofold.cli.growth import app as growth_map_app
from morphofold.cli.run import resume, run
from morphofold.cli.scenario import import_tissuefolding, validate
from morphofold.cli.study import app as study_app
from morphofold.cli.sweep import sweep

__all__ = ["app", "main"]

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

# in the order of ``morphofold --help``
app.command("run")(run)
app.command("resume")(resume)
app.command("validate")(validate)
app.command("import-tissuefolding")(import_tissuefolding)
app.command("analyze")(analyze)
app.command("plot")(plot)
app.add_typer(growth_map_app, name="growth-map")
app.command("compare-tissuefolding")(compare_tissuefolding)
app.command("demo")(demo)
app.add_typer(study_app, name="study")
app.command("sweep")(sweep)
app.command("gradient")(gradient)
app.command("fit")(fit)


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
