"""Run one sweep member: the one function every executor calls.

:func:`run_member` looks at the member's folder first:

* ``summary.json`` says ``complete`` and ``case.toml`` is this member's case:
  nothing to do (``action = "skipped"``), so a re-submitted sweep resumes;
* ``complete`` with a different case: failed, unless ``overwrite`` (results of
  another case are never mixed into a sweep silently);
* ``interrupted``, or ``running`` left by a killed process, with a saved state:
  continued with ``run_case(..., resume=True)``;
* anything else (no folder, ``failed``, no state): run from the start.

Every error of the member's run becomes ``status = "failed"`` with a one-line
``reason``; nothing a member does stops the others. The outcome is returned as
a :class:`MemberResult` and written to ``member.json`` in the member's folder
(next to the run's own ``summary.json``), including the time from the
member's start to its first completed load step (the numba compile time when
the cache is cold).
"""

from __future__ import annotations

import copy
import datetime as _dt
import os
import socket
import tempfile
import time
import tomllib
import traceback
from dataclasses import asdict, dataclass
from pathlib import Path

from ..case.load import Case
from ..errors import DiskSpaceError, OutputError, PhotoshellError
from ..output import reader
from ..output.layout import COMPLETE, FAILED, INTERRUPTED, RESOLVED_CASE, RUNNING, STATE, SUMMARY

#: The sweep's own record in a member's run folder (beside the run's files).
MEMBER_FILE = "member.json"
#: The status of a member a stopped sweep never started (besides a run's statuses).
NOT_RUN = "not run"


@dataclass(frozen=True)
class MemberTask:
    """What a worker needs to run one member (picklable)."""

    index: int
    folder: str
    directory: str
    case: Case
    overwrite: bool = False

    @classmethod
    def of(cls, member, overwrite: bool = False) -> MemberTask:
        return cls(member.index, member.folder, member.directory, member.case, overwrite)


@dataclass
class MemberResult:
    index: int
    folder: str
    status: str  #: complete, interrupted, failed, or NOT_RUN
    action: str  #: ran, resumed, skipped (complete before), or "" (not run)
    reason: str = ""
    wall_time: float | None = None  #: of the run (summed over resumes), s
    time_to_first_step: float | None = None  #: from the member's start, s
    host: str = ""
    pid: int = 0

    def as_dict(self) -> dict:
        return asdict(self)


def read_json_or_none(path: Path) -> dict | None:
    """A JSON file's object (read by the run folder's reader), or None if it is missing or
    unreadable."""
    try:
        data = reader.read_json(path)
    except OutputError:
        return None
    return data if isinstance(data, dict) else None


def run_wall_time(summary: dict) -> float | None:
    """A run's wall time, including the runs it resumed."""
    w = summary.get("wall_time")
    if not isinstance(w, (int, float)):
        return None
    before = summary.get("wall_time_before_resume", 0.0)
    return float(w) + (float(before) if isinstance(before, (int, float)) else 0.0)


def _comparable(data: dict) -> dict:
    """A resolved case less its output section (where a run writes does not change it)."""
    return {k: v for k, v in data.items() if k != "output"} | {
        "output": {"every": data.get("output", {}).get("every")}}


def _with_new_defaults(previous: dict, current: dict) -> dict:
    """``previous`` (a resolved case an older photoshell wrote) with the keys it lacks and
    ``current`` holds at their schema default filled in: a key added to the schema since,
    left at its default, does not make the old result another case."""
    from ..case.schema import KEYS_BY_PATH

    out = copy.deepcopy(previous)
    for section, table in current.items():
        if not isinstance(table, dict):
            continue
        for name, value in table.items():
            key = KEYS_BY_PATH.get(f"{section}.{name}")
            if key is None or callable(key.default) or name in out.get(section, {}):
                continue
            if value == key.default and isinstance(out.setdefault(section, {}), dict):
                out[section][name] = value
    return out


def case_difference(directory: Path, case: Case) -> str | None:
    """None if the folder's ``case.toml`` is ``case`` (output folder aside, and keys added to
    the schema since it was written left at their defaults), else the first key where they
    differ (``"case.toml"`` if it cannot be read)."""
    try:
        previous = tomllib.loads((Path(directory) / RESOLVED_CASE).read_text())
    except (OSError, ValueError):
        return RESOLVED_CASE
    previous = _with_new_defaults(previous, case.data)
    return _first_difference(_comparable(previous), _comparable(case.data), "")


def _first_difference(a, b, key: str) -> str | None:
    if isinstance(a, dict) and isinstance(b, dict):
        for name in list(a) + [n for n in b if n not in a]:
            where = f"{key}.{name}" if key else name
            if name not in a or name not in b:
                return where
            found = _first_difference(a[name], b[name], where)
            if found:
                return found
        return None
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        for i, (x, y) in enumerate(zip(a, b)):
            found = _first_difference(x, y, f"{key}[{i}]")
            if found:
                return found
        return None
    return None if a == b else (key or "the case")


def prior_state(directory: Path, case: Case) -> str:
    """What the folder holds for this member: ``complete`` (this case), ``other``
    (complete, another case), ``resumable`` (interrupted, or left ``running`` by a killed
    process), or ``fresh``. A run that raised (its member.json, newer than its summary,
    says failed) starts again rather than resuming."""
    directory = Path(directory)
    summary = read_json_or_none(directory / SUMMARY)
    status = summary.get("status") if summary else None
    if status == COMPLETE:
        return COMPLETE if case_difference(directory, case) is None else "other"
    if status in (INTERRUPTED, RUNNING) and (directory / STATE).exists():
        record = read_json_or_none(directory / MEMBER_FILE)
        died = (status == RUNNING and record is not None and record.get("status") == FAILED
                and _mtime(directory / MEMBER_FILE) >= _mtime(directory / SUMMARY))
        return "fresh" if died else "resumable"
    return "fresh"


def _mtime(path: Path) -> float:
    try:
        return path.stat().st_mtime
    except OSError:
        return float("-inf")


def skipped_result(task: MemberTask) -> MemberResult:
    """The result of a member found complete (no run)."""
    summary = read_json_or_none(Path(task.directory) / SUMMARY) or {}
    record = read_json_or_none(Path(task.directory) / MEMBER_FILE) or {}
    return MemberResult(task.index, task.folder, COMPLETE, "skipped", "",
                        run_wall_time(summary), record.get("time_to_first_step"))


class _FirstStep:
    """A run reporter that notes when the first load step completes (and forwards calls)."""

    def __init__(self, t0: float, inner=None):
        self.t0, self.inner, self.seconds = t0, inner, None

    def start(self, schedule, resume_time=None):
        if self.inner is not None:
            self.inner.start(schedule, resume_time=resume_time)

    def step(self, rec):
        if self.seconds is None:
            self.seconds = time.perf_counter() - self.t0
        if self.inner is not None:
            self.inner.step(rec)

    def stop(self):
        if self.inner is not None:
            self.inner.stop()


def run_member(task: MemberTask, reporter=None) -> MemberResult:
    """Run (or skip, or resume) one member into ``task.directory``; never raises for a
    failure of the member itself (KeyboardInterrupt aside). ``reporter`` gets the run's
    progress calls (see :func:`photoshell_cli.run.run_case`)."""
    from ..run import run_case

    t0 = time.perf_counter()
    started = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
    directory = Path(task.directory)
    prior = "fresh" if task.overwrite else prior_state(directory, task.case)
    if prior == COMPLETE:
        return skipped_result(task)
    result = MemberResult(task.index, task.folder, FAILED, "ran", host=socket.gethostname(),
                          pid=os.getpid())
    detail = ""
    if prior == "other":
        result.reason = (f"{directory}: holds a complete result of a different case (its "
                         f"{RESOLVED_CASE} differs from this member's at "
                         f"{case_difference(directory, task.case)}); rerun with --overwrite")
    else:
        resume = prior == "resumable"
        result.action = "resumed" if resume else "ran"
        first = _FirstStep(t0, reporter)
        try:
            summary = run_case(task.case, directory, overwrite=not resume, resume=resume,
                               reporter=first)
            result.status, result.reason = summary["status"], summary.get("reason", "")
            result.wall_time = run_wall_time(summary)
        except PhotoshellError as exc:
            result.reason = " ".join(str(exc).split())
            if isinstance(exc, DiskSpaceError):  # stopped (or not started) on a full disk: resumable
                result.status = INTERRUPTED
        except Exception as exc:  # noqa: BLE001  (a bug must not stop the other members)
            result.reason = f"internal error: {type(exc).__name__}: {' '.join(str(exc).split())}"
            detail = traceback.format_exc()
        result.time_to_first_step = first.seconds
    if result.wall_time is None:
        result.wall_time = time.perf_counter() - t0
    _write_record(directory, task, result, started, detail)
    return result


def _write_record(directory: Path, task: MemberTask, result: MemberResult, started: str,
                  detail: str) -> None:
    from ..output.summary import write_json_atomic

    if not directory.is_dir():
        return  # the folder could not be made: the reason says so
    record = {"index": task.index, "folder": task.folder, **result.as_dict(), "started": started,
              "finished": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")}
    if detail:
        record["traceback"] = detail
    try:
        write_json_atomic(directory / MEMBER_FILE, record)
    except OutputError:
        pass  # the result is still returned (and reported) by the caller


def warm_up(case: Case) -> float | None:
    """Fill the numba cache for ``case``'s energy terms: one load step of a coarse copy of
    it in a temporary folder. Returns the seconds it took, or None if the copy failed to
    run (the members then compile for themselves)."""
    from ..run import run_case

    data = copy.deepcopy(case.data)
    data["mesh"]["nodes"] = min(int(data["mesh"]["nodes"]), 200)
    frames = data["light"]["keyframes"]
    if len(frames) > 1:  # one step of the first ramp: Newton iterates, the kernels compile
        first, second = frames[0], frames[1]
        dt = min(float(data["light"]["step"]), float(second["time"]) - float(first["time"]))
        w = dt / (float(second["time"]) - float(first["time"]))
        frames[:] = [first, {k: first[k] + w * (second[k] - first[k]) for k in first}]
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="photoshell-warm-up-") as tmp:
        data["output"]["directory"] = tmp
        try:
            run_case(Case(data, case.source), Path(tmp) / "run")
        except Exception:  # noqa: BLE001  (only an optimisation: any failure is the members' to report)
            return None
    return time.perf_counter() - t0
