"""Picture files written atomically, and the one place that checks matplotlib is there."""

from __future__ import annotations

from contextlib import contextmanager
from pathlib import Path

from ..errors import OutputError
from ..output.files import replacing

MISSING_MATPLOTLIB = "render needs matplotlib: pip install 'photoshell[render]'"


def require_matplotlib() -> None:
    """Import matplotlib with the Agg backend (no display), or raise a one-line :class:`OutputError`."""
    try:
        import matplotlib
    except ImportError:
        raise OutputError(MISSING_MATPLOTLIB) from None
    matplotlib.use("Agg", force=True)


@contextmanager
def atomic_output(path):
    """Yield a temporary path beside ``path`` with the same suffix; rename it over ``path`` on success.

    The package's one atomic write (:func:`photoshell_cli.output.files.replacing`), with a
    picture's errors: an interrupted or failed render leaves no file under the final name
    (and removes its temporary), so a file that exists is complete; a renderer that
    wrote nothing is an error.
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{path.parent}: cannot create the folder ({exc.strerror})") from None
    try:
        with replacing(path) as tmp:
            yield tmp
            if not tmp.is_file() or tmp.stat().st_size == 0:
                raise OutputError(f"{path}: the renderer wrote nothing")
    except OSError as exc:
        raise OutputError(f"{path}: cannot write ({exc.strerror or exc})") from None
