"""``photoshell run CASE [-o OUTDIR] [--set key=value ...]``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from ._common import CaseArg, QuietOpt, SetOpt, error_boundary


class Progress:
    """A rich progress bar on stderr: step, time, intensity, Newton iterations."""

    def __init__(self):
        from rich.console import Console
        from rich.progress import BarColumn, Progress as RichProgress, TextColumn, TimeElapsedColumn

        self._bar = RichProgress(
            TextColumn("[bold]{task.description}"), BarColumn(),
            TextColumn("{task.fields[info]}"), TimeElapsedColumn(),
            console=Console(stderr=True), transient=False,
        )
        self._task = None

    def start(self, schedule, resume_time=None):
        self._t0 = schedule.start
        total = max(schedule.end - schedule.start, 1e-300)
        self._bar.start()
        self._task = self._bar.add_task("compiling / step 0", total=total,
                                        completed=(resume_time or schedule.start) - schedule.start,
                                        info="")

    def step(self, entry):
        """``entry``: the step's summary.json entry."""
        self._bar.update(
            self._task, completed=entry["time"] - self._t0, description=f"step {entry['index']}",
            info=f"t={entry['time']:.4g} I={entry['intensity']:.4g} newton={entry['newton_iterations']}"
                 + ("" if entry["stable"] in (None, True) else " unstable"),
        )

    def event(self, text):
        self._bar.console.print(f"[bold]{text}[/bold]")

    def stop(self):
        self._bar.stop()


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
    from ..case import load_case
    from ..errors import OutputError
    from ..output.layout import INTERRUPTED
    from ..run import run_case

    if overwrite and resume:
        raise OutputError("--overwrite and --resume exclude each other")
    loaded = load_case(case, list(set_ or []))
    outdir = output if output is not None else loaded.output_directory()
    reporter = None if quiet else Progress()
    summary = run_case(loaded, outdir, overwrite=overwrite, resume=resume, reporter=reporter)
    last = summary["steps"][-1] if summary["steps"] else None
    msg = f"{summary['status']}: {len(summary['steps'])} steps in {summary['wall_time']:.1f} s -> {outdir}"
    if last is not None:
        k1, k2 = last["mean_principal_curvatures"]
        msg += f"\n  last step: t={last['time']:.4g} I={last['intensity']:.4g} mean principal curvatures {k1:.4g}, {k2:.4g}"
    typer.echo(msg, err=quiet is False)
    if summary["status"] == INTERRUPTED:
        typer.echo(f"photoshell: {summary['reason']}; continue with --resume", err=True)
        raise typer.Exit(130)
