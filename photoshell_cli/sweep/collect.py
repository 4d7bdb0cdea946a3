"""Gather a sweep's results into one table: ``collected.csv``, ``collected.json`` and,
when matplotlib is installed, ``collected.png``, in the sweep's output folder.

One row per member (whether it ran or not): its index, folder and varied
values, its status, wall time and time to first step, the last load step's
light, curvatures, shape observables (axis direction, tracking error, rim
height, anisotropy) and energy, the first entry of ``summary["bifurcations"]``
if the run recorded one, and the first critical intensity (``loss_of_stability``).
Everything is read from the members' ``summary.json`` and ``member.json``;
nothing is run. Missing or partial files give empty cells.

``collected.png`` draws what a sweep is about against its first varied
parameter: the last step's axis direction, tracking error, rim height and mean
principal curvatures, and the critical intensity where it varies between
members (a theta sweep turns the light after the buckle: its I_c is the same
for every member and is left out).
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path
from typing import Any

from ..output.layout import COMPLETE
from .member import MEMBER_FILE, NOT_RUN, SUMMARY, read_json_or_none, run_wall_time
from .spec import Member, Sweep

CSV = "collected.csv"
JSON = "collected.json"
PNG = "collected.png"
#: The oscillation map: the members in the plane of the two light parameters a Hopf curve lives
#: in, marked by whether their time runs settled onto a limit cycle, and the curve over them.
OSCILLATION_PNG = "collected_oscillation.png"

#: The columns after ``index``, ``folder`` and the varied parameters.
COLUMNS = (
    "status", "reason", "steps", "wall_time", "time_to_first_step", "first_step_wall_time",
    "final_time", "final_intensity", "final_psi", "final_theta",
    "final_mean_principal_curvature_1", "final_mean_principal_curvature_2",
    "final_curvature_direction_deg", "final_axis_direction_deg", "final_tracking_error_deg",
    "final_rim_height", "final_anisotropy", "final_energy", "final_stable",
    "bifurcation_kind", "bifurcation_intensity", "bifurcation_time", "bifurcation_psi", "bifurcation_theta",
    "critical_intensity", "backend",
    "limit_cycle", "limit_cycle_period", "limit_cycle_cycles", "motion",
)
#: The step observables copied from the last step as ``final_<key>``.
FINAL_OBSERVABLES = ("curvature_direction_deg", "axis_direction_deg", "tracking_error_deg", "rim_height",
                     "anisotropy", "energy")
#: The panels of collected.png: (columns, y label); a panel is drawn when some member has a value.
PANELS = (
    (("critical_intensity",), "critical intensity I_c"),
    (("final_axis_direction_deg",), "axis direction (deg)"),
    (("final_tracking_error_deg",), "tracking error (deg)"),
    (("final_rim_height",), "rim height"),
    (("final_mean_principal_curvature_1", "final_mean_principal_curvature_2"), "mean principal\ncurvatures"),
)
#: I_c is drawn only where it varies between members by more than this, relative to its size.
CRITICAL_VARIES = 1e-3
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
    summary = read_json_or_none(directory / SUMMARY)
    record = read_json_or_none(directory / MEMBER_FILE)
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
        row["status"], row["reason"] = NOT_RUN, ""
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
        for name in FINAL_OBSERVABLES:
            row[f"final_{name}"] = _number(last.get(name))
        stable = last.get("stable")
        row["final_stable"] = stable if isinstance(stable, bool) else None
    bifurcations = summary.get("bifurcations")
    if isinstance(bifurcations, list) and bifurcations and isinstance(bifurcations[0], dict):
        row["bifurcation_kind"] = bifurcations[0].get("kind")
        for name in ("intensity", "time", "psi", "theta"):
            row[f"bifurcation_{name}"] = _number(bifurcations[0].get(name))
        loss = next((b for b in bifurcations if isinstance(b, dict) and b.get("kind") == "loss_of_stability"),
                    None)
        row["critical_intensity"] = None if loss is None else _number(loss.get("intensity"))
        cycles = [b for b in bifurcations if isinstance(b, dict) and b.get("kind") == "limit_cycle"]
        if cycles:
            row["limit_cycle_period"] = _number(cycles[-1].get("period"))
            row["limit_cycle_cycles"] = cycles[-1].get("cycles")
    if (summary.get("model") or {}).get("kinetics") and row["status"] == COMPLETE:
        settled = [b for b in (bifurcations or []) if isinstance(b, dict) and b.get("kind") == "limit_cycle"
                   and b.get("settled")]
        row["limit_cycle"] = bool(settled)
        row["motion"] = motion_of(steps)
    return row


def motion_of(steps: list[dict]) -> str:
    """How a kinetic run's last light ends (the limit-cycle detector's verdict over its steps,
    solvers/cycles.py): "cycle" (settled), "oscillating" (crossing on, not periodic within its
    tolerance: still settling, or aperiodic), "growing", "decaying" or "steady"."""
    from ..run import cycle_values
    from ..solvers.cycles import CycleDetector

    detector = CycleDetector()
    verdict = None
    for s in steps:
        if s.get("time") is None:
            continue
        load = (s.get("intensity"), s.get("psi"), s.get("theta"))
        verdict = detector.observe(float(s["time"]), cycle_values(s), load=load)
    return "steady" if verdict is None else verdict.kind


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


#: The records a run folder may hold a curve of onsets in (``stability.follow``).
CURVE_KINDS = {"hopf_curve": "Hopf curve", "fold_curve": "fold curve"}


def onset_curve_of(run_dir: Path) -> dict:
    """The ``hopf_curve`` or ``fold_curve`` record of the run in ``run_dir`` (the first;
    OutputError naming the folder when it has none)."""
    from ..errors import OutputError

    summary = read_json_or_none(Path(run_dir) / SUMMARY)
    if summary is None:
        raise OutputError(f"{run_dir}: no {SUMMARY} (a run folder with a hopf_curve or fold_curve record)")
    for b in summary.get("bifurcations") or []:
        if isinstance(b, dict) and b.get("kind") in CURVE_KINDS:
            return b
    raise OutputError(f"{run_dir}/{SUMMARY}: no hopf_curve or fold_curve record (stability.follow)")


def _light_parameter(sweep: Sweep, name: str):
    """The sweep's parameter that sets every keyframe's ``name`` (``light.keyframes[*].psi``)."""
    return next((p for p in sweep.parameters if p.key.startswith("light.keyframes") and p.key.endswith("." + name)),
                None)


def plot_oscillation(sweep: Sweep, rows: list[dict], curve: dict, path: Path) -> bool:
    """The oscillation map (:data:`OSCILLATION_PNG`): each member at (its angle, its
    intensity), filled where its time run settled onto a limit cycle and a cross where it did
    not, and the curve of onsets (``curve``, a ``hopf_curve`` or ``fold_curve`` record whose
    parameter is the sweep's angle) over them. False when matplotlib is missing or the sweep does not vary that
    angle and the intensity."""
    from ..errors import OutputError

    angle = (curve.get("parameter_name") or "light.psi").split(".")[-1]
    x, y = _light_parameter(sweep, angle), _light_parameter(sweep, "intensity")
    if x is None or y is None:
        raise OutputError(f"--curve: the sweep varies no light.keyframes[*].{angle} and "
                          "light.keyframes[*].intensity to draw the curve over")
    try:
        from matplotlib.figure import Figure
    except ImportError:
        return False
    fig = Figure(figsize=(6.4, 4.2), layout="constrained")
    ax = fig.subplots()
    label = CURVE_KINDS.get(curve.get("kind"), "curve")
    ax.plot(curve["parameter"], curve["intensity"], "-", color="C3", label=label)
    kinds = {"cycle": dict(marker="o", color="C0", label="limit cycle"),
             "oscillating": dict(marker="o", color="C0", mfc="none", label="oscillating, not settled"),
             "growing": dict(marker="^", color="C1", mfc="none", label="growing oscillation"),
             "decaying": dict(marker="x", color="0.3", label="decaying to rest"),
             "steady": dict(marker="x", color="0.3", label="at rest"),
             None: dict(marker=".", color="0.7", label="not complete")}
    for kind, style in kinds.items():
        pts = [(_number(r[x.key]), _number(r[y.key])) for r in rows
               if (r.get("motion") if r.get("status") == COMPLETE else None) == kind]
        pts = [p for p in pts if None not in p]
        if pts:
            ax.plot(*zip(*pts), linestyle="none", ms=7, **style)
    ax.set_xlabel(x.key)
    ax.set_ylabel(y.key)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"{Path(sweep.source).name}: time runs and the {label}", fontsize=10)
    fig.savefig(path, dpi=120)
    return True


def write_collected(sweep: Sweep, rows: list[dict], curve: Path | None = None) -> dict[str, Path]:
    """Write collected.csv, collected.json and (with matplotlib) collected.png into the
    sweep's folder, and with ``curve`` (a run folder holding a ``hopf_curve`` or ``fold_curve`` record) the
    oscillation map; returns the paths written, by kind."""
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
    if curve is not None and plot_oscillation(sweep, rows, onset_curve_of(curve), directory / OSCILLATION_PNG):
        written["oscillation"] = directory / OSCILLATION_PNG
    return written


def panels(rows: list[dict]) -> list[tuple[tuple[str, ...], str]]:
    """The panels of collected.png these rows have data for (:data:`PANELS`)."""
    out = []
    for cols, label in PANELS:
        values = [r[c] for r in rows for c in cols if r.get(c) is not None]
        if not values:
            continue
        if cols == ("critical_intensity",) and \
                max(values) - min(values) <= CRITICAL_VARIES * max(abs(v) for v in values):
            continue  # the same for every member: not what the sweep is about
        out.append((cols, label))
    return out


def plot(sweep: Sweep, rows: list[dict], path: Path) -> list[str]:
    """Draw :func:`panels` against the first varied parameter, one line per combination
    of the others; returns the panels' labels (empty if matplotlib is not installed or
    no member has anything to draw)."""
    try:
        from matplotlib.figure import Figure
    except ImportError:
        return []
    chosen = panels(rows)
    if not chosen:
        return []
    first, others = sweep.parameters[0], sweep.parameters[1:]
    numeric = all(_number(v) is not None for v in first.values)

    def x_of(row):
        return row[first.key] if numeric else first.labels.index(str(row[first.key])) \
            if str(row[first.key]) in first.labels else None

    fig = Figure(figsize=(6.4, 0.9 + 2.1 * len(chosen)), layout="constrained")
    axes = fig.subplots(len(chosen), 1, sharex=True, squeeze=False)[:, 0]
    groups: dict[tuple, list[dict]] = {}
    for row in rows:
        groups.setdefault(tuple(str(row[p.key]) for p in others), []).append(row)
    for ax, (cols, ylabel) in zip(axes, chosen):
        for group, members in groups.items():
            name = ", ".join(f"{p.name}={g}" for p, g in zip(others, group))
            for column in cols:
                pts = sorted((x_of(r), r[column]) for r in members
                             if r[column] is not None and x_of(r) is not None)
                if pts:
                    short = {"final_mean_principal_curvature_1": "k1",
                             "final_mean_principal_curvature_2": "k2"}.get(column, "")
                    label = ", ".join(s for s in (name, short) if s) or None
                    ax.plot([p[0] for p in pts], [p[1] for p in pts], "o-", label=label)
        ax.set_ylabel(ylabel, fontsize=9)
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
    if not numeric:
        axes[-1].set_xticks(range(len(first.labels)), first.labels)
    axes[-1].set_xlabel(first.key)
    complete = sum(1 for r in rows if r["status"] == COMPLETE)
    axes[0].set_title(f"{Path(sweep.source).name}: last step of each member ({complete} of {len(rows)} "
                      "complete)", fontsize=10)
    fig.savefig(path, dpi=120)
    return [label for _, label in chosen]
