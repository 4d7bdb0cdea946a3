"""Atomic picture files and the one place that checks matplotlib is there."""

from __future__ import annotations

import os
import tempfile
from contextlib import contextmanager
from pathlib import Path

from ..errors import OutputError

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

    An interrupted or failed render leaves no file under the final name (and
    removes its temporary), so a file that exists is complete. The temporary
    keeps the suffix because matplotlib's writers pick the format from it.
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{path.parent}: cannot create the folder ({exc.strerror})") from None
    try:
        fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=f".tmp{path.suffix}")
    except OSError as exc:
        raise OutputError(f"{path}: cannot write ({exc.strerror})") from None
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        if not tmp.is_file() or tmp.stat().st_size == 0:
            raise OutputError(f"{path}: the renderer wrote nothing")
        mask = os.umask(0)
        os.umask(mask)
        os.chmod(tmp, 0o666 & ~mask)  # mkstemp's 0600 would hide pictures from collaborators
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        raise OutputError(f"{path}: cannot write ({exc.strerror or exc})") from None
    finally:
        tmp.unlink(missing_ok=True)
