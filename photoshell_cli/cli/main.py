"""The ``photoshell`` command. Heavy imports live inside the commands, so
``photoshell --help`` never imports numba, scipy or meshio."""

from __future__ import annotations

import typer

from .. import __version__
from .design import design_command
from .mesh import mesh_command
from .render import render_command
from .run import run_command
from .sweep import sweep_command

app = typer.Typer(
    name="photoshell",
    help="Light-driven deformation of photoactive thin sheets and shells.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
app.command("mesh")(mesh_command)
app.command("run")(run_command)
app.command("sweep")(sweep_command)
app.command("render")(render_command)
app.command("design")(design_command)


def _version(value: bool):
    if value:
        typer.echo(f"photoshell {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(False, "--version", callback=_version, is_eager=True,
                                 help="Print the version and exit."),
):
    """Light-driven deformation of photoactive thin sheets and shells."""


def main():  # the console script
    app()


if __name__ == "__main__":
    main()
