"""What every command shares: option types and the error boundary."""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Annotated, Optional

import typer

from ..errors import PhotoshellError

CaseArg = Annotated[Path, typer.Argument(help="The case file (TOML).", show_default=False)]
SetOpt = Annotated[
    Optional[list[str]],
    typer.Option("--set", help="Override a case key: --set mesh.nodes=3000 (repeatable).",
                 metavar="KEY=VALUE", show_default=False),
]
QuietOpt = Annotated[bool, typer.Option("--quiet", "-q", help="No progress display.")]


def error_boundary(func):
    """Turn photoshell's errors into one line on stderr and a non-zero exit."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        try:
            return func(*args, **kwargs)
        except PhotoshellError as exc:
            typer.echo(f"photoshell: error: {exc}", err=True)
            raise typer.Exit(exc.exit_code) from None
        except KeyboardInterrupt:
            typer.echo("photoshell: interrupted", err=True)
            raise typer.Exit(130) from None

    return wrapper
