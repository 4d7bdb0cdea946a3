"""An animation of every written step (GIF with Pillow, MP4 with ffmpeg).

Two passes over the series: the first reads each frame's points and values
to fix the axis limits, the arrow length and the colour range over the whole
series; the second draws and grabs the frames. Only one frame's arrays are
in memory at a time (the GIF writer keeps the rendered images).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from ..errors import OutputError
from .files import atomic_output, require_matplotlib
from ..output.reader import Run
from .folder import FieldSpec, read_step
from .surface import (
    ColourRange,
    Frame,
    Light,
    SurfaceFigure,
    colour_stats,
    light_arrow,
    sheet_size,
)

MOVIE_SUFFIXES = (".gif", ".mp4")
DEFAULT_FPS = 5
DEFAULT_DPI = 80


def check_movie_writer(path: Path) -> None:
    """Fail fast, before any frame is drawn, when the format's writer is missing."""
    require_matplotlib()
    suffix = path.suffix.lower()
    if suffix not in MOVIE_SUFFIXES:
        raise OutputError(f"{path}: a movie is .gif or .mp4, got {suffix or 'no suffix'!r}")
    if suffix == ".mp4":
        from matplotlib.animation import FFMpegWriter

        if not FFMpegWriter.isAvailable():
            raise OutputError(f"{path}: writing .mp4 needs ffmpeg on PATH and none was found; "
                              "install ffmpeg or write a GIF instead (-o movie.gif)")


def render_movie(run: Run, spec: FieldSpec, out, *, fps: float = DEFAULT_FPS, every: int = 1,
                 dpi: int = DEFAULT_DPI, on_frame: Callable[[int, int], None] | None = None) -> Path:
    """Write an animation of every ``every``-th written step (and the last) to ``out``; return its path.

    ``on_frame(done, total)`` is called after each frame is drawn (for a progress display).
    """
    out = Path(out)
    check_movie_writer(out)
    if every < 1:
        raise OutputError(f"--every must be at least 1, got {every}")
    if not fps > 0:
        raise OutputError(f"--fps must be positive, got {fps}")
    frames = run.thinned(every)

    boxes, stats, sizes = [], [], []
    for step in frames:
        data = read_step(run, step, spec)
        boxes.append((data.points.min(axis=0), data.points.max(axis=0)))
        stats.append(colour_stats(data.values))
        sizes.append(sheet_size(data.points))
    size = max(sizes)  # one arrow length for the whole movie
    lights = [Light.of(step.entry) for step in frames]
    # Each frame's arrow sits on its bounding box; the box's corners reach at least as far
    # as the sheet, so limits made from these hold the arrows drawn below.
    arrows = [light_arrow(np.array(box), light, size) for box, light in zip(boxes, lights)]
    frame = Frame.around(boxes, arrows)
    fig = SurfaceFigure(spec, frame, ColourRange.of(spec, stats), dpi=dpi)
    try:
        writer = _writer(out, fps)
        with atomic_output(out) as tmp, writer.saving(fig.fig, str(tmp), dpi):
            for done, (step, light) in enumerate(zip(frames, lights), start=1):
                data = read_step(run, step, spec)
                fig.draw(data, light, light_arrow(data.points, light, size))
                writer.grab_frame()
                if on_frame is not None:
                    on_frame(done, len(frames))
    finally:
        fig.close()
    return out


def _writer(out: Path, fps: float):
    from matplotlib.animation import FFMpegWriter, PillowWriter

    if out.suffix.lower() == ".gif":
        return PillowWriter(fps=fps)
    return FFMpegWriter(fps=fps, codec="h264", extra_args=["-pix_fmt", "yuv420p"])
