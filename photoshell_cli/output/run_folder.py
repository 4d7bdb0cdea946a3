"""The run folder: its layout, its one lock, its resume state and its summary.

Every module that reads or writes a run's output folder (``photoshell run``,
``sweep``, ``render``) takes the names from here::

    OUTDIR/case.toml      the resolved case (every default filled in)
    OUTDIR/summary.json   rewritten after every step; ``status`` running ->
                          complete / interrupted / failed (docs/output.md)
    OUTDIR/shell.xdmf     the time series (output/xdmf.py), heavy data in
    OUTDIR/shell.h5       ``/topology`` and one group ``step_NNNNNN`` per step
    OUTDIR/state.npz      everything the path follower needs for the next step
    OUTDIR/modes.xdmf     critical modes (a Hopf point's), one grid each: the state
    OUTDIR/modes.h5       there and the mode's real and imaginary parts; written only
                          when a run finds one
    OUTDIR/.lock          held (``flock``) while a process writes the folder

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

**The disk.** A run does not start on a disk with less than ``DISK_FLOOR`` free,
and it stops cleanly between steps (status interrupted, resumable with
``--resume``) once the space left is less than ``DISK_RESERVE_STEPS`` times what
a step writes, rather than failing in the middle of a write when the disk fills.
"""

from __future__ import annotations

import datetime as _dt
import errno
import json
import os
import platform
import shutil
from pathlib import Path

import numpy as np

from .. import __version__
from ..errors import DiskSpaceError, OutputError
from .summary import write_json_atomic

RESOLVED_CASE = "case.toml"
SUMMARY = "summary.json"
SERIES = "shell"
XDMF = f"{SERIES}.xdmf"
H5 = f"{SERIES}.h5"
STATE = "state.npz"
MODES = "modes"
LOCK = ".lock"
#: Summary ``status`` values.
RUNNING, COMPLETE, INTERRUPTED, FAILED = "running", "complete", "interrupted", "failed"


#: The least free space a run starts with, and keeps (bytes).
DISK_FLOOR = 64 * 2**20
#: A run stops before a step once the disk holds fewer than this many steps' writes.
DISK_RESERVE_STEPS = 3


def megabytes(n: float) -> str:
    return f"{n / 2**20:.0f} MB"


def step_group(index: int) -> str:
    """The HDF5 group of series step ``index`` in ``shell.h5``."""
    return f"step_{index:06d}"


# ------------------------------------------------------------------ the lock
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


# ------------------------------------------------------------------ the folder of a run
class RunFolder:
    """The output folder of one run, opened for writing: checked, locked, and the
    writer of its summary, state and resolved case."""

    def __init__(self, directory: Path, *, overwrite: bool, resume: bool):
        self.dir = Path(directory)
        self.resume = resume
        try:
            self.dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OutputError(f"{self.dir}: cannot create the output folder ({exc.strerror})") from None
        if not os.access(self.dir, os.W_OK | os.X_OK):
            raise OutputError(f"{self.dir}: the output folder is not writable")
        existing = (self.dir / SUMMARY).exists() or (self.dir / XDMF).exists()
        if existing and not (overwrite or resume):
            raise OutputError(f"{self.dir}: holds a previous result; pass --overwrite to replace it "
                              "or --resume to continue it")
        if resume and not (self.dir / STATE).exists():
            raise OutputError(f"{self.dir}: nothing to resume (no {STATE}); run without --resume")
        if (free := self.free_bytes()) < DISK_FLOOR:
            raise DiskSpaceError(f"{self.dir}: only {megabytes(free)} free on its disk; a run needs "
                              f"{megabytes(DISK_FLOOR)} to start")
        self.lock = FolderLock(self.dir, "another run is writing this folder").acquire()

    def release(self) -> None:
        self.lock.release()

    def free_bytes(self) -> int:
        return shutil.disk_usage(self.dir).free

    def file_bytes(self) -> dict[str, int]:
        """The sizes of the files a step writes (0 for one not there yet)."""
        return {name: (self.dir / name).stat().st_size if (self.dir / name).exists() else 0
                for name in (H5, XDMF, STATE, SUMMARY)}

    def space_short(self, step_bytes: int) -> str | None:
        """Why the disk may not hold the next step (module docstring), or None."""
        free = self.free_bytes()
        if free >= max(DISK_FLOOR, DISK_RESERVE_STEPS * step_bytes):
            return None
        return (f"{self.dir}: {megabytes(free)} left on its disk, where a step writes up to "
                f"{megabytes(step_bytes)}")

    def write_case(self, data: dict) -> None:
        """The resolved case; on resume, first checked against the one the folder was run with."""
        import tomllib

        import tomli_w

        path = self.dir / RESOLVED_CASE
        if self.resume and path.exists():
            if _without_output(tomllib.loads(path.read_text())) != _without_output(data):
                raise OutputError(f"{self.dir}: --resume with a case that differs from the one this folder "
                                  f"was run with ({RESOLVED_CASE}); use --overwrite to start again")
        path.write_text(tomli_w.dumps(data))

    def series(self, triangles):
        """The time series, new or (on resume) reopened; this folder's lock covers it."""
        from .xdmf import XdmfTimeSeries

        return XdmfTimeSeries(self.dir, triangles, mode="a" if self.resume else "w", name=SERIES, lock=False)

    def modes(self, triangles, *, resume: bool):
        """The critical modes' series (module doc): new, or reopened when it exists and the
        run is resumed; this folder's lock covers it."""
        from .xdmf import XdmfTimeSeries

        again = resume and (self.dir / f"{MODES}.h5").exists()
        return XdmfTimeSeries(self.dir, triangles, mode="a" if again else "w", name=MODES, lock=False)

    def write_summary(self, summary: dict) -> None:
        write_json_atomic(self.dir / SUMMARY, summary)

    def previous_summary(self) -> dict:
        return read_json(self.dir / SUMMARY, "the previous summary")

    def write_state(self, state: dict, index: int) -> None:
        """The follower's state after step ``index`` (everything the next step needs)."""
        tmp = self.dir / (STATE + ".tmp.npz")
        np.savez(tmp, index=index, **state)
        os.replace(tmp, self.dir / STATE)

    def read_state(self) -> tuple[dict, int]:
        try:
            with np.load(self.dir / STATE) as z:
                data = {k: z[k].copy() for k in z.files}
        except (OSError, ValueError) as exc:
            raise OutputError(f"{self.dir / STATE}: cannot read the state to resume ({exc})") from None
        if "meta" not in data:
            raise OutputError(f"{self.dir / STATE}: written by an older photoshell; it cannot be resumed "
                              "(run again with --overwrite)")
        return data, int(data.pop("index"))


def _without_output(d: dict) -> dict:
    """The resolved case less what may differ between a run and its resume."""
    return {k: v for k, v in d.items() if k != "output"} | {"output": {"every": d["output"]["every"]}}


def read_json(path: Path, what: str = "") -> dict:
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise OutputError(f"{path}: cannot read {what or 'it'} ({exc})") from None


# ------------------------------------------------------------------ the summary
def now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def new_summary(case_file: str, case: dict, model: dict, mesh: dict, solver: dict, backend: str) -> dict:
    """A run's summary.json before its first step (the schema of docs/output.md)."""
    return {
        "photoshell_version": __version__,
        "status": RUNNING,
        "reason": "",
        "case_file": case_file,
        "case": case,
        "model": model,
        "mesh": mesh,
        "solver": {"backend": backend, **solver},
        "environment": environment(backend),
        "started": now(),
        "steps": [],
        "bifurcations": [],
        "wall_time": 0.0,
        "cpu_time": 0.0,
    }


def source_digest() -> str:
    """SHA-1 (12 hex digits) of every Python source of the installed package: which code
    produced a run, also for an install without git."""
    import hashlib

    root = Path(__file__).resolve().parent.parent
    h = hashlib.sha1()
    for path in sorted(root.rglob("*.py")):
        h.update(str(path.relative_to(root)).encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:12]


#: The environment variables that set the thread counts of MKL (PARDISO), OpenMP and numba.
THREAD_ENV = ("MKL_NUM_THREADS", "OMP_NUM_THREADS", "NUMBA_NUM_THREADS", "MKL_CBWR")


def environment(backend: str) -> dict:
    """What produced a run: versions of photoshell, Python and the dependencies."""
    from importlib import metadata

    deps = {}
    for name in ("numpy", "scipy", "numba", "llvmlite", "meshio", "h5py", "pypardiso", "mkl", "typer", "rich"):
        try:
            deps[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            pass
    return {
        "photoshell": __version__,
        "source_digest": source_digest(),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "machine": platform.machine(),
        "cpus": os.cpu_count(),
        "dependencies": deps,
        "linear_solver": backend,
        "numba_cache_dir": os.environ.get("NUMBA_CACHE_DIR", ""),
        # PARDISO's and the eigensolver's rounding depend on the thread count (docs/provenance.md)
        "thread_env": {k: os.environ[k] for k in THREAD_ENV if k in os.environ},
    }
