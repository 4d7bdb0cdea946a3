"""``photoshell design DESIGN [-o OUTDIR] [--set key=value ...] [--overwrite] [-q]``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from ._common import QuietOpt, SetOpt, error_boundary


@error_boundary
def design_command(
    design: Annotated[Path, typer.Argument(help="The design file (TOML).", show_default=False)],
    output: Annotated[Optional[Path], typer.Option("--output", "-o", help="Output folder "
                      "(default: design.directory, or results/<design name>).", show_default=False)] = None,
    set_: SetOpt = None,
    overwrite: Annotated[bool, typer.Option("--overwrite", help="Replace an existing design.")] = False,
    quiet: QuietOpt = False,
):
    """Optimise a design's fields (a director, a light mask) or a kinetic run's light schedule for
    its objective; write design.json, iterates.xdmf and designed_case.toml."""
    from .. import api
    from ..output.layout import INTERRUPTED

    log = None if quiet else (lambda line: typer.echo(line, err=True))
    record = api.design(design, output, overrides=list(set_ or []), overwrite=overwrite, log=log)
    typer.echo(f"{record['status']}: {len(record['iterations'])} iterations, {record['evaluations']} evaluations "
               f"in {record['wall_time']:.1f} s; {record['stop_reason']}", err=not quiet)
    if record["status"] == INTERRUPTED:
        raise typer.Exit(130)
