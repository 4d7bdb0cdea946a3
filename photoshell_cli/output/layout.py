"""The run folder's layout: its file names, the series' HDF5 groups and the folder's lock.

The one owner of these facts; the writers (:mod:`.run_folder`, :mod:`.xdmf`) and
the reader (:mod:`.reader`) import them from here, and from nothing else of each
other::

    OUTDIR/case.toml      the resolved case (every default filled in)
    OUTDIR/summary.json   rewritten after every step; ``status`` running ->
                          complete / interrupted / failed (docs/guide/output.md)
    OUTDIR/shell.xdmf     the time series (output/xdmf.py), heavy data in
    OUTDIR/shell.h5       ``/topology`` and one group ``step_NNNNNN`` per step
    OUTDIR/state.npz      everything the path follower needs for the next step
    OUTDIR/modes.xdmf     critical modes (a Hopf point's), one grid each: the state
    OUTDIR/modes.h5       there and the mode's real and imaginary parts; written only
                          when a run finds one
    OUTDIR/.lock          held (``flock``) while a process writes the folder

A design's folder (``photoshell design``, :mod:`.design_folder`) holds instead::

    OUTDIR/design.json    rewritten after every iteration; ``status`` as a run's
    OUTDIR/iterates.xdmf  the shape at each iteration (a time series, its heavy
    OUTDIR/iterates.h5    data beside it), the designed fields as cell data
    OUTDIR/designed_case.toml   the best design as a case ``photoshell run`` takes,
    OUTDIR/designed_director.npy  naming these two files (the designed director
    OUTDIR/designed_mask.npy      per face, the designed light weight per face)
    OUTDIR/targets.npz    the target x* of each shape term, written once, before the
                          first iteration: one (N, 3) array per term, named by
                          :func:`target_key` (absent when no term has a shape)
    OUTDIR/.lock          as a run's

**The lock.** One exclusive ``flock`` on ``.lock``, held while a run (or a
stand-alone :class:`~photoshell_cli.output.xdmf.XdmfTimeSeries`) writes. The
kernel drops it when the process ends, however it ends (a killed run leaves no
stale lock to clean up), and it excludes other processes on the same host. On a
shared file system it is as good as the file system's locks: NFS v4 and NFS v3
with ``lockd`` turn ``flock`` into a byte-range lock seen by every client;
Lustre does so when mounted with ``-o flock``, and with ``-o localflock`` only
processes on one node see it. Where the file system has no locks at all
(``ENOLCK``, ``EOPNOTSUPP``) the folder is written unguarded, as before locks
existed: a sweep never runs two processes on one member folder anyway.
"""

from __future__ import annotations

import errno
import os
import re
from pathlib import Path

from ..errors import OutputError

RESOLVED_CASE = "case.toml"
SUMMARY = "summary.json"
SERIES = "shell"
XDMF = f"{SERIES}.xdmf"
H5 = f"{SERIES}.h5"
STATE = "state.npz"
MODES = "modes"
LOCK = ".lock"
DESIGN = "design.json"
ITERATES = "iterates"
DESIGNED_CASE = "designed_case.toml"
DESIGNED_DIRECTOR = "designed_director.npy"
DESIGNED_MASK = "designed_mask.npy"
TARGETS = "targets.npz"
#: Summary ``status`` values.
RUNNING, COMPLETE, INTERRUPTED, FAILED = "running", "complete", "interrupted", "failed"

#: The format tag and version of a series' ``.h5`` file (its root attributes).
FORMAT_NAME = "photoshell.xdmf-series"
FORMAT_VERSION = 1
#: The series' mesh (``(F, 3)`` vertex indices), once per file.
TOPOLOGY = "topology"
#: A step group's subgroups: one dataset per field, a vertex's or a triangle's.
POINT_DATA, CELL_DATA = "point_data", "cell_data"
STEP_GROUP = re.compile(r"^step_(\d{6,})$")


def target_key(term: int) -> str:
    """The array of ``targets.npz`` that holds the target of the design's objective term
    ``term`` (its index in design.json's ``objective``)."""
    return f"objective_{term}"


def step_group(index: int) -> str:
    """The HDF5 group of series step ``index`` in ``shell.h5``."""
    return f"step_{index:06d}"


class FolderLock:
    """An exclusive ``flock`` on ``directory/.lock`` (see the module's docstring).

    ``acquire()`` raises :class:`OutputError` with ``busy`` when another
    process (or another lock object of this process) holds it."""

    def __init__(self, directory: Path, busy: str):
        self.path = Path(directory) / LOCK
        self.busy = busy
        self._fd: int | None = None

    @property
    def held(self) -> bool:
        return self._fd is not None

    def acquire(self) -> FolderLock:
        try:
            import fcntl
        except ImportError:  # not POSIX: no guard
            return self
        while True:
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            except OSError as exc:
                raise OutputError(f"{self.path.parent}: cannot create {LOCK} ({exc.strerror})") from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as exc:
                os.close(fd)
                if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                    raise OutputError(f"{self.path.parent}: {self.busy}") from None
                return self  # a file system without locks: unguarded (module docstring)
            # the holder before us may have removed the file between our open and our lock
            try:
                same = os.stat(self.path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                self._fd = fd
                os.ftruncate(fd, 0)
                os.write(fd, f"{os.getpid()}\n".encode())
                return self
            os.close(fd)

    def release(self) -> None:
        fd, self._fd = self._fd, None
        if fd is not None:
            try:
                self.path.unlink(missing_ok=True)
            finally:
                os.close(fd)  # closing the descriptor releases the flock

    def __enter__(self) -> FolderLock:
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()
