"""Gather a sweep's results into one table: ``collected.csv``, ``collected.json`` and,
when matplotlib is installed, ``collected.png``, in the sweep's output folder.

One row per member (whether it ran or not): its index, folder and varied
values, its status, wall time and time to first step, the last load step's
light, curvatures and energy, and the first entry of ``summary["bifurcations"]``
if the run recorded one. Everything is read from the members' ``summary.json``
and ``member.json``; nothing is run. Missing or partial files give empty cells.
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path
from typing import Any

from .member import MEMBER_FILE, SUMMARY, read_json, run_wall_time
from .spec import Member, Sweep

CSV = "collected.csv"
JSON = "collected.json"
PNG = "collected.png"

#: The columns after ``index``, ``folder`` and the varied parameters.
COLUMNS = (
    "status", "reason", "steps", "wall_time", "time_to_first_step", "first_step_wall_time",
    "final_time", "final_intensity", "final_psi", "final_theta",
    "final_mean_principal_curvature_1", "final_mean_principal_curvature_2",
    "final_curvature_direction_deg", "final_energy", "final_stable",
    "bifurcation_intensity", "bifurcation_time", "bifurcation_psi", "bifurcation_theta",
    "backend",
)
#: Columns that describe how a run went rather than its result (they differ between runs).
TIMING_COLUMNS = ("wall_time", "time_to_first_step", "first_step_wall_time")


def _number(v: Any) -> float | None:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        return None
    return float(v)


def _mtime(path: Path) -> float:
    try:
        return path.stat().st_mtime
    except OSError:
        return -math.inf


def member_row(member: Member, sweep: Sweep) -> dict:
    """The collected row of one member (read defensively: any file may be missing)."""
    directory = Path(member.directory)
    summary = read_json(directory / SUMMARY)
    record = read_json(directory / MEMBER_FILE)
    row: dict = {"index": member.index, "folder": member.folder}
    for p in sweep.parameters:
        value = member.values[p.key]
        row[p.key] = member.labels[p.key] if isinstance(value, (list, dict)) else value
    row.update(dict.fromkeys(COLUMNS))
    newer_record = record is not None and (
        summary is None or _mtime(directory / MEMBER_FILE) >= _mtime(directory / SUMMARY))
    if newer_record:
        row["status"], row["reason"] = record.get("status"), record.get("reason") or ""
    elif summary is not None:
        row["status"], row["reason"] = summary.get("status"), summary.get("reason") or ""
    else:
        row["status"], row["reason"] = "not run", ""
    if record is not None:
        row["time_to_first_step"] = _number(record.get("time_to_first_step"))
        row["wall_time"] = _number(record.get("wall_time"))
    if summary is None:
        return row
    if not (newer_record and row["wall_time"] is not None):  # a run that died left it stale
        row["wall_time"] = _number(run_wall_time(summary))
    steps = [s for s in summary.get("steps") or [] if isinstance(s, dict)]
    row["steps"] = len(steps)
    row["backend"] = (summary.get("solver") or {}).get("backend")
    if steps:
        first, last = steps[0], steps[-1]
        row["first_step_wall_time"] = _number(first.get("wall_time"))
        for name in ("time", "intensity", "psi", "theta"):
            row[f"final_{name}"] = _number(last.get(name))
        k = last.get("mean_principal_curvatures")
        if isinstance(k, list) and len(k) == 2:
            row["final_mean_principal_curvature_1"] = _number(k[0])
            row["final_mean_principal_curvature_2"] = _number(k[1])
        row["final_curvature_direction_deg"] = _number(last.get("curvature_direction_deg"))
        row["final_energy"] = _number(last.get("energy"))
        stable = last.get("stable")
        row["final_stable"] = stable if isinstance(stable, bool) else None
    bifurcations = summary.get("bifurcations")
    if isinstance(bifurcations, list) and bifurcations and isinstance(bifurcations[0], dict):
        for name in ("intensity", "time", "psi", "theta"):
            row[f"bifurcation_{name}"] = _number(bifurcations[0].get(name))
    return row


def collect(sweep: Sweep) -> list[dict]:
    """One row per member, in index order."""
    return [member_row(m, sweep) for m in sweep.members]


def columns(sweep: Sweep) -> list[str]:
    return ["index", "folder", *(p.key for p in sweep.parameters), *COLUMNS]


def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    return str(v)


def csv_text(sweep: Sweep, rows: list[dict]) -> str:
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    cols = columns(sweep)
    writer.writerow(cols)
    for row in rows:
        writer.writerow([_cell(row.get(c)) for c in cols])
    return out.getvalue()


def write_collected(sweep: Sweep, rows: list[dict]) -> dict[str, Path]:
    """Write collected.csv, collected.json and (with matplotlib) collected.png into the
    sweep's folder; returns the paths written, by kind."""
    from ..errors import OutputError
    from ..output.files import atomic_write_text
    from ..output.summary import write_json_atomic

    directory = sweep.directory
    try:
        directory.mkdir(parents=True, exist_ok=True)
        atomic_write_text(directory / CSV, csv_text(sweep, rows))
    except OSError as exc:
        raise OutputError(f"{directory / CSV}: cannot write ({exc.strerror or exc})") from None
    write_json_atomic(directory / JSON, {
        "sweep": str(Path(sweep.source).resolve()), "base": sweep.base, "mode": sweep.mode,
        "parameters": [p.key for p in sweep.parameters], "columns": columns(sweep),
        "members": rows})
    written = {"csv": directory / CSV, "json": directory / JSON}
    if plot(sweep, rows, directory / PNG):
        written["png"] = directory / PNG
    return written


def plot(sweep: Sweep, rows: list[dict], path: Path) -> bool:
    """Critical intensity (if any member has a bifurcation) or the last step's mean
    principal curvatures against the first varied parameter, one line per combination
    of the others. False if matplotlib is not installed."""
    try:
        from matplotlib.figure import Figure
    except ImportError:
        return False
    first, others = sweep.parameters[0], sweep.parameters[1:]
    numeric = all(_number(v) is not None for v in first.values)

    def x_of(row):
        return row[first.key] if numeric else first.labels.index(str(row[first.key])) \
            if str(row[first.key]) in first.labels else None

    critical = any(r["bifurcation_intensity"] is not None for r in rows)
    ys = (("bifurcation_intensity", "critical intensity"),) if critical else (
        ("final_mean_principal_curvature_1", "k1"), ("final_mean_principal_curvature_2", "k2"))
    fig = Figure(figsize=(6.4, 4.2), layout="constrained")
    ax = fig.subplots()
    groups: dict[tuple, list[dict]] = {}
    for row in rows:
        groups.setdefault(tuple(str(row[p.key]) for p in others), []).append(row)
    for group, members in groups.items():
        name = ", ".join(f"{p.name}={g}" for p, g in zip(others, group))
        for column, short in ys:
            pts = sorted((x_of(r), r[column]) for r in members
                         if r[column] is not None and x_of(r) is not None)
            if pts:
                label = ", ".join(s for s in (name, "" if critical else short) if s) or None
                ax.plot([p[0] for p in pts], [p[1] for p in pts], "o-", label=label)
    if not numeric:
        ax.set_xticks(range(len(first.labels)), first.labels)
    ax.set_xlabel(first.key)
    ax.set_ylabel("critical intensity (first bifurcation)" if critical
                  else "mean principal curvatures, last step")
    complete = sum(1 for r in rows if r["status"] == "complete")
    ax.set_title(f"{Path(sweep.source).name}: {complete} of {len(rows)} members complete",
                 fontsize=10)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.savefig(path, dpi=120)
    return True
