"""The run folder, written: checked, locked, its resume state, its summary and the disk.

The folder's layout and its lock are :mod:`.layout`'s (the names are imported from
there); reading a folder is :mod:`.reader`'s. ``photoshell run`` writes through a
:class:`RunFolder`; the time series itself is :mod:`.xdmf`'s.

**The disk.** A run does not start on a disk with less than ``DISK_FLOOR`` free,
and it stops cleanly between steps (status interrupted, resumable with
``--resume``) once the space left is less than ``DISK_RESERVE_STEPS`` times what
a step writes, rather than failing in the middle of a write when the disk fills.
"""

from __future__ import annotations

import datetime as _dt
import os
import platform
import shutil
from pathlib import Path

import numpy as np

from .. import __version__
from ..errors import DiskSpaceError, OutputError
from .files import replacing, writable_folder
from .layout import H5, MODES, RESOLVED_CASE, RUNNING, SERIES, STATE, SUMMARY, XDMF, FolderLock
from .reader import read_json, read_npz
from .summary import write_json_atomic

#: The least free space a run starts with, and keeps (bytes).
DISK_FLOOR = 64 * 2**20
#: A run stops before a step once the disk holds fewer than this many steps' writes.
DISK_RESERVE_STEPS = 3


def megabytes(n: float) -> str:
    return f"{n / 2**20:.0f} MB"


# ------------------------------------------------------------------ the folder of a run
class RunFolder:
    """The output folder of one run, opened for writing: checked, locked, and the
    writer of its summary, state and resolved case."""

    def __init__(self, directory: Path, *, overwrite: bool, resume: bool):
        self.dir = writable_folder(directory)
        self.resume = resume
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
        # not fsynced (as ever): a power cut may cost the state, never the summary or the series
        with replacing(self.dir / STATE, fsync=False) as tmp:
            np.savez(tmp, index=index, **state)

    def read_state(self) -> tuple[dict, int]:
        data = read_npz(self.dir / STATE, "the state to resume")
        if "meta" not in data:
            raise OutputError(f"{self.dir / STATE}: written by an older photoshell; it cannot be resumed "
                              "(run again with --overwrite)")
        return data, int(data.pop("index"))


def _without_output(d: dict) -> dict:
    """The resolved case less what may differ between a run and its resume."""
    return {k: v for k, v in d.items() if k != "output"} | {"output": {"every": d["output"]["every"]}}


# ------------------------------------------------------------------ the summary
def now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def new_summary(case_file: str, case: dict, model: dict, mesh: dict, solver: dict, backend: str) -> dict:
    """A run's summary.json before its first step (the schema of docs/guide/output.md)."""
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
        # PARDISO's and the eigensolver's rounding depend on the thread count (docs/report/provenance.md)
        "thread_env": {k: os.environ[k] for k in THREAD_ENV if k in os.environ},
    }
