"""The one atomic file replacement of the package: every writer of a run folder (the
summary, the XDMF, the state, a sweep's table) and every picture goes through
:func:`replacing`.

A file is written under a temporary name beside its final one,
``.NAME.XXXXXXXX.tmpSUFFIX`` (the suffix kept, since matplotlib's writers and numpy's
``savez`` pick the format from it), then renamed over it with ``os.replace``:
readers see the old file or the new one, never a half-written one, and an
interrupted writer leaves no file under the final name. The file gets the
permissions of a normally created file (0666 less the umask), not mkstemp's 0600,
so collaborators on a cluster can read results.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from ..errors import OutputError


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def fsync_file(path: Path) -> None:
    """Make ``path``'s data durable."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def fsync_directory(path: Path) -> None:
    """Make a rename in ``path`` durable (best effort where folders cannot be opened)."""
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:
        return
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def temporaries(path: Path) -> list[Path]:
    """The temporaries :func:`replacing` left beside ``path`` (a writer killed mid-write)."""
    path = Path(path)
    return sorted(path.parent.glob(f".{path.name}.*.tmp{path.suffix}"))


@contextmanager
def replacing(path: str | os.PathLike[str], *, fsync: bool = True) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; once the body has written it, rename it over
    ``path`` (the module's docstring). ``fsync=False`` skips the ``fsync`` of the file and
    of its folder (the file still survives the death of the process, not a power cut).

    An exception in the body (KeyboardInterrupt too) removes the temporary and leaves
    ``path`` as it was; an ``OSError`` is the caller's to word.
    """
    path = Path(path)
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=f".tmp{path.suffix}")
    tmp = Path(name)
    try:
        try:
            os.fchmod(fd, 0o666 & ~_umask())
        finally:
            os.close(fd)
        yield tmp
        if fsync:
            fsync_file(tmp)
        os.replace(tmp, path)
        if fsync:
            fsync_directory(path.parent)
    finally:
        tmp.unlink(missing_ok=True)


def atomic_write_text(path: str | os.PathLike[str], text: str, *, fsync: bool = True) -> None:
    """Replace ``path`` by ``text`` (UTF-8, ``\\n`` line ends) through :func:`replacing`."""
    with replacing(path, fsync=fsync) as tmp, open(tmp, "w", encoding="utf-8", newline="\n") as fh:
        fh.write(text)


def writable_folder(directory: str | os.PathLike[str]) -> Path:
    """``directory`` as a :class:`~pathlib.Path`, created if need be and checked writable: an
    output folder (a run's, a design's). Raises a one-line :class:`OutputError` otherwise."""
    path = Path(directory)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{path}: cannot create the output folder ({exc.strerror})") from None
    if not os.access(path, os.W_OK | os.X_OK):
        raise OutputError(f"{path}: the output folder is not writable")
    return path
