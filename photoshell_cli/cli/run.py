"""``photoshell run CASE [-o OUTDIR] [--set key=value ...]``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from ._common import CaseArg, QuietOpt, SetOpt, error_boundary


@error_boundary
def run_command(
    case: CaseArg,
    output: Annotated[Optional[Path], typer.Option("--output", "-o", help="Output folder "
                      "(default: output.directory, or results/<case name>).", show_default=False)] = None,
    set_: SetOpt = None,
    overwrite: Annotated[bool, typer.Option("--overwrite", help="Replace an existing result.")] = False,
    resume: Annotated[bool, typer.Option("--resume", help="Continue an interrupted run in OUTDIR.")] = False,
    quiet: QuietOpt = False,
):
    """Run a case along its light schedule; write shell.xdmf/.h5 and summary.json."""
    from .. import api
    from ..errors import OutputError
    from ..output.layout import INTERRUPTED

    if overwrite and resume:
        raise OutputError("--overwrite and --resume exclude each other")
    loaded = api.load_case(case, list(set_ or []))
    outdir = output if output is not None else loaded.output_directory()
    summary = api.run(loaded, outdir, overwrite=overwrite, resume=resume, quiet=quiet).summary
    last = summary["steps"][-1] if summary["steps"] else None
    msg = f"{summary['status']}: {len(summary['steps'])} steps in {summary['wall_time']:.1f} s -> {outdir}"
    if last is not None:
        k1, k2 = last["mean_principal_curvatures"]
        msg += f"\n  last step: t={last['time']:.4g} I={last['intensity']:.4g} mean principal curvatures {k1:.4g}, {k2:.4g}"
    typer.echo(msg, err=quiet is False)
    if summary["status"] == INTERRUPTED:
        typer.echo(f"photoshell: {summary['reason']}; continue with --resume", err=True)
        raise typer.Exit(130)
