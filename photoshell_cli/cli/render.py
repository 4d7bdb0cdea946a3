"""``photoshell render OUTDIR [--step K | --time T] [--field NAME] [-o FILE] [--movie] [--path]``,
and ``photoshell render DESIGN_FOLDER [--iteration K] [-o FILE.png]``."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Annotated

import typer

from ._common import QuietOpt, error_boundary

PICTURE_SUFFIXES = (".png", ".gif", ".mp4")
DEFAULT_FIELD = "mean_curvature"
#: The defaults of the options only a run's pictures take (a design's picture refuses others).
RUN_ONLY_DEFAULTS = {"step": None, "time": None, "field": None, "movie": False, "path": False,
                     "versus": "auto", "fps": 5.0, "every": 1}
#: A movie shorter than this shows no progress bar.
PROGRESS_MIN_FRAMES = 10


class FrameProgress:
    """A rich progress bar on stderr, one tick per movie frame."""

    def __init__(self, total: int):
        from rich.console import Console
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
        )

        self._bar = Progress(TextColumn("[bold]frames"), BarColumn(), MofNCompleteColumn(),
                             TimeElapsedColumn(), console=Console(stderr=True))
        self._task = self._bar.add_task("frames", total=total)
        self._bar.start()

    def __call__(self, done: int, total: int) -> None:
        self._bar.update(self._task, completed=done, total=total)

    def stop(self) -> None:
        self._bar.stop()


def _usage(message: str):
    typer.echo(f"photoshell: error: {message}", err=True)
    raise typer.Exit(2)


@error_boundary
def render_command(
    outdir: Annotated[Path, typer.Argument(help="The output folder of a run, or of a design "
                      "(one holding design.json).", show_default=False)],
    step: Annotated[int | None, typer.Option("--step", help="Step index as in summary.json "
                    "steps[*].index (a written one). Default: the last written step.",
                    show_default=False)] = None,
    time: Annotated[float | None, typer.Option("--time", help="Draw the written step nearest "
                    "this schedule time.", show_default=False)] = None,
    field: Annotated[str | None, typer.Option("--field", help="Colour by this field "
                     f"(default {DEFAULT_FIELD}); an unknown name lists the available ones.",
                     show_default=False)] = None,
    output: Annotated[Path | None, typer.Option("--output", "-o", help="Picture to write: .png "
                      "(one step, or --path), .gif or .mp4 (a movie of every written step). Default: "
                      "OUTDIR/render/step_XXXX_FIELD.png, movie.gif or path.png.",
                      show_default=False)] = None,
    movie: Annotated[bool, typer.Option("--movie", help="A movie of every written step "
                     "(default file OUTDIR/render/movie.gif).")] = False,
    path: Annotated[bool, typer.Option("--path", help="The load path from summary.json: rim height, "
                    "mean principal curvatures, smallest eigenvalues against intensity (or time).")] = False,
    versus: Annotated[str, typer.Option("--versus", help="x axis of --path: auto, intensity or time "
                      "(auto: intensity when it never decreases).")] = RUN_ONLY_DEFAULTS["versus"],
    fps: Annotated[float, typer.Option("--fps", help="Movie frames per second.")] = RUN_ONLY_DEFAULTS["fps"],
    every: Annotated[int, typer.Option("--every", help="Movie: every N-th written step (and the last).",
                     min=1)] = RUN_ONLY_DEFAULTS["every"],
    iteration: Annotated[int | None, typer.Option("--iteration", help="A design's iteration, as in "
                         "design.json iterations[*].iteration. Default: the best.", show_default=False)] = None,
    dpi: Annotated[int | None, typer.Option("--dpi", help="Resolution in dots per inch (default 120 "
                   "for a PNG, 80 for a movie).", min=20, max=600, show_default=False)] = None,
    quiet: QuietOpt = False,
):
    """Draw a run without ParaView: a step (PNG), a movie (GIF/MP4) or the load path; or a
    design: its fields, its shape against the target and its objective (PNG)."""
    from ..errors import OutputError
    from ..output.design_reader import is_design_folder

    suffix = output.suffix.lower() if output is not None else None
    if suffix is not None and suffix not in PICTURE_SUFFIXES:
        raise OutputError(f"{output}: the picture must end in {', '.join(PICTURE_SUFFIXES)}, "
                          f"got {suffix or 'no suffix'!r}")
    if is_design_folder(outdir):
        given = _run_options_given(step=step, time=time, field=field, movie=movie, path=path,
                                   versus=versus, fps=fps, every=every)
        if given:
            _usage(f"{outdir} is a design folder: it takes --iteration, -o and --dpi; drop {', '.join(given)}")
        if suffix not in (None, ".png"):
            _usage(f"a design's picture is a PNG, not {suffix}")
        return _design(outdir, output, iteration, dpi)
    if iteration is not None:
        _usage(f"--iteration picks a design's iteration; {outdir} is not a design folder (no design.json)")
    if step is not None and time is not None:
        _usage("--step and --time exclude each other")
    if path and movie:
        _usage("--path and --movie exclude each other")
    movie = movie or suffix in (".gif", ".mp4")
    if path:
        if suffix not in (None, ".png"):
            _usage(f"--path writes a PNG, not {suffix}")
        given = [name for name, value in (("--step", step), ("--time", time), ("--field", field))
                 if value is not None]
        if given:
            _usage(f"--path plots summary.json only; drop {', '.join(given)}")
        return _path(outdir, output, versus, dpi)
    if movie:
        if suffix == ".png":
            _usage("a movie is .gif or .mp4, not .png")
        if step is not None or time is not None:
            _usage("a movie shows every written step; drop --step/--time (thin it with --every)")
        return _movie(outdir, output, field or DEFAULT_FIELD, fps, every, dpi, quiet)
    return _step(outdir, output, field or DEFAULT_FIELD, step, time, dpi)


def _run_options_given(**options) -> list[str]:
    """The options among ``options`` (the run-only ones) given a value other than their default."""
    return [f"--{name}" for name, value in options.items() if value != RUN_ONLY_DEFAULTS[name]]


def _file_part(field: str) -> str:
    return re.sub(r"[^A-Za-z0-9_]+", "_", field)


def _step(outdir, output, field, step, time, dpi):
    from ..render.folder import field_spec, open_run
    from ..render.surface import DEFAULT_DPI, render_step

    run = open_run(outdir)
    spec = field_spec(run, field)
    chosen = run.select(step, time=time)
    target = output or outdir / "render" / f"step_{chosen.index:04d}_{_file_part(field)}.png"
    typer.echo(render_step(run, chosen, spec, target, dpi=dpi or DEFAULT_DPI))


def _movie(outdir, output, field, fps, every, dpi, quiet):
    from ..render.folder import field_spec, open_run
    from ..render.movie import DEFAULT_DPI, check_movie_writer, render_movie

    target = output or outdir / "render" / "movie.gif"
    run = open_run(outdir)
    check_movie_writer(target)
    spec = field_spec(run, field)
    total = len(run.thinned(every))
    progress = FrameProgress(total) if not quiet and total >= PROGRESS_MIN_FRAMES else None
    try:
        written = render_movie(run, spec, target, fps=fps, every=every, dpi=dpi or DEFAULT_DPI,
                               on_frame=progress)
    finally:
        if progress is not None:
            progress.stop()
    typer.echo(written)


def _path(outdir, output, versus, dpi):
    from ..render.folder import open_run
    from ..render.path import DEFAULT_DPI, render_path

    run = open_run(outdir, need_series=False)
    typer.echo(render_path(run, output or outdir / "render" / "path.png", versus=versus,
                           dpi=dpi or DEFAULT_DPI))


def _design(outdir, output, iteration, dpi):
    from ..render.design import open_design, render_design
    from ..render.surface import DEFAULT_DPI

    design = open_design(outdir)
    chosen = design.select(iteration)
    target = output or outdir / "render" / f"iteration_{chosen:04d}.png"
    typer.echo(render_design(design, target, iteration=chosen, dpi=dpi or DEFAULT_DPI))
