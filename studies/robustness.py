"""Stiff and extreme cases through ``photoshell run``: converged or a clean stop, and finite outputs.

    python -m studies.robustness                       # the whole table; writes the JSON and docs/report/robustness.md
    python -m studies.robustness --quick               # coarse meshes: a smoke check of a few minutes
    python -m studies.robustness --only nu_0.5 pinned_k0   # rerun some rows, merged into the JSON
    python -m studies.robustness --render              # rewrite docs/report/robustness.md from the JSON only
    python -m studies.robustness --list                # the rows and what each runs

Every row is a case file written to a scratch folder and run as a subprocess,
``photoshell run CASE -o OUT -q``, with a timeout, so the exit code and stderr
are what a user sees. Per row the JSON records the status and exit code, the
load steps, Newton iterations, step cuts, the most factorisations in one step,
shifted (non-convex) iterations, saddles and branch switches, the wall time,
the message of a failure, and whether ``summary.json`` (via
``find_nonfinite``) and every float dataset of ``shell.h5`` are finite.

A verdict per row: ``converged``; ``clean stop`` (a documented non-zero exit
with one ``photoshell: error:`` line and a summary that does not claim
``complete``); ``not supported yet`` (a case the loader refuses, e.g. a
geometry still being added); or ``BUG: ...`` for a traceback, a timeout (a
hang), a NaN or Inf written, or a ``complete`` that is not (exit code, last
time short of the schedule's end, a step's residual above the tolerance).

``--only`` merges the rows it runs into the existing ``--out`` JSON (by label)
and rewrites the page's blocks from the merged JSON. The page, docs/report/robustness.md, is
prose written by hand around the blocks this script splices in (``robustness:verdicts``,
``:rows``, ``:events``, ``:stops``, ``:thickness`` and, at its foot, ``:provenance``).
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import os
import re
import shutil
import signal
import subprocess
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from studies import lab as C

from photoshell_cli.solvers.newton import NEUTRAL_STALL

ROOT = C.ROOT
DEFAULT_OUT = C.RESULTS / "robustness.json"
DEFAULT_DOCS = C.REPORT / "robustness.md"
QUICK_OUT = C.RESULTS / "robustness_quick.json"
#: Seconds before a row counts as a hang.
DEFAULT_TIMEOUT = 20 * 60
#: Exit codes ``photoshell run`` documents for a failed run.
EXIT_CODES = {2: "case", 3: "mesh", 4: "convergence", 5: "output", 130: "interrupted"}
#: The flat disc's critical intensity at t = 0.003 (nu = 0.3), from which the thickness rows scale theirs.
I_C_0003 = 0.0324

# ------------------------------------------------------------------ the rows

#: The light ramp of the paper's scenes: I 0 -> 1, with flat_normal's step
#: control except a larger max_step (the step grows 1.5x per easy step).
RAMP_1 = {"step": 0.0025, "max_step": 0.1, "keyframes": [
    {"time": 0.0, "intensity": 0.0, "psi": 0.0, "theta": 0.0},
    {"time": 1.0, "intensity": 1.0, "psi": 0.0, "theta": 0.0}]}


def ramp(i1=1.0, *, psi=0.0, theta=0.0, step=0.0025, max_step=0.1, **extra):
    light = {"step": step, "max_step": max_step, "keyframes": [
        {"time": 0.0, "intensity": 0.0, "psi": psi, "theta": theta},
        {"time": float(i1), "intensity": float(i1), "psi": psi, "theta": theta}]}
    light.update(extra)
    return light


def describe(light: dict) -> str:
    """A short description of a schedule for the table: keyframes as I@time."""
    kf = light["keyframes"]
    text = "I " + ", ".join(f"{k['intensity']:g}@{k['time']:g}" for k in kf)
    psis = sorted({k["psi"] for k in kf})
    text += f"; psi {psis[0]:g}" if len(psis) == 1 else f"; psi {psis}"
    return text + f"; step {light['step']:g}, max {light.get('max_step', light['step']):g}"


@dataclass
class Row:
    label: str
    group: str
    what: str
    nodes: int  # the built-in mesh's mesh.nodes (or the mesh file's size)
    quick_nodes: int
    case: dict = field(default_factory=dict)  # sections merged over BASE
    light: dict = field(default_factory=lambda: dict(RAMP_1))
    mesh_file: str = ""  # the name of a mesh builder in MESH_BUILDERS


BASE = {
    "geometry": {"shape": "disc", "radius": 1.0},
    "material": {"thickness": 0.003, "young": 1.0, "poisson": 0.3},
    "boundary": {"clamp": {"nearest": 5, "point": [0.0, 0.0]}},
}

PINNED = {"clamp": {"nearest": 1, "point": [0.0, 0.0]}}


def _springs(k):
    return {"boundary": {**PINNED, "springs": {"stiffness": k, "nearest": 4, "point": [0.0, 0.0]}}}


SUNFLOWER = ramp(1.0, psi=30.0)
MESH_RAMP = ramp(0.05, step=0.005, max_step=0.01)
JUMP = {"step": 1.0, "max_step": 1.0, "keyframes": [
    {"time": 0.0, "intensity": 0.0, "psi": 0.0, "theta": 0.0},
    {"time": 1.0, "intensity": 1.0, "psi": 0.0, "theta": 0.0}]}
UP_AND_DOWN = {"step": 0.0025, "max_step": 0.5, "keyframes": [
    {"time": 0.0, "intensity": 0.0, "psi": 0.0, "theta": 0.0},
    {"time": 10.0, "intensity": 10.0, "psi": 0.0, "theta": 0.0},
    {"time": 10.0025, "intensity": 0.0, "psi": 0.0, "theta": 0.0}]}
RECTANGLE = {"geometry": {"shape": "rectangle", "width": 2.0, "height": 1.3},
             "boundary": {"clamp": {"radius": 0.25, "center": [0.0, 0.0]}}}

def thickness_ramp(t: float) -> dict:
    """The thickness rows' schedule: flat_normal's step control (0.0025, growing
    to 0.05) on a ramp to 0.25, or to 1 where the buckle (I_c ~ 0.0324 t / 0.003)
    comes later than 0.125: far past the buckle for every t, at the cost of a
    few minutes per row at 12417 vertices."""
    i_c = I_C_0003 * t / 0.003
    if t < 5e-4:  # 1e-4: to 0.25 would be 230 times its buckle and take hours at 12417 vertices;
        return ramp(0.008, max_step=0.05)  # 7.3 times it, as 0.25 is for t = 0.003
    return ramp(0.25 if 2 * i_c <= 0.25 else 1.0, max_step=0.05)


THICKNESSES = (1e-4, 1e-3, 0.003, 0.01, 0.05)
#: Vertices of the parameter rows (light, material, springs, shells): coarse
#: enough that the whole table stays well under an hour on 2 shared cores.
N = 1000
N_QUICK = 300

ROWS: list[Row] = [
    Row("intensity_10_then_0", "intensity", "I up to 10, then back to 0 within one nominal step", N, N_QUICK,
        light=UP_AND_DOWN),
    Row("intensity_jump_0_to_1", "intensity", "I 0 -> 1 in one step (light.step = max_step = 1)", N, N_QUICK,
        light=JUMP),
    Row("psi_89.9", "light angle", "psi = 89.9: grazing light (m.n ~ -0.0017)", N, N_QUICK, light=ramp(psi=89.9)),
    Row("psi_120", "light angle", "psi = 120: light from below", N, N_QUICK, light=ramp(psi=120.0)),
    Row("psi_180", "light angle", "psi = 180: light straight from below", N, N_QUICK, light=ramp(psi=180.0)),
    *[Row(f"nu_{nu:g}", "Poisson's ratio", f"nu = {nu:g}", N, N_QUICK, {"material": {"poisson": nu}})
      for nu in (0.0, 0.3, 0.49, 0.5)],
    *[Row(f"pinned_k_{k:g}", "pinned sheet", f"centre clamped, springs k = {k:g} on the 4 nearest vertices, psi = 30",
          N, N_QUICK, _springs(k), light=SUNFLOWER) for k in (1e-9, 1e-6, 3e-4, 1e-3, 1.0, 1e3)],
    Row("pinned_k0", "pinned sheet", "centre vertex clamped only, no springs (free rotations), psi = 30", N, N_QUICK,
        {"boundary": PINNED}, light=SUNFLOWER),
    Row("angled_clamp5", "pinned sheet", "control: the paper's angled scene, 5 centre vertices clamped, psi = 30",
        N, N_QUICK, light=SUNFLOWER),
    *[Row(f"mesh_{n}", "mesh size", f"{n} vertices", n, q, light=MESH_RAMP)
      for n, q in ((100, 100), (1000, 300), (3000, 1000), (12417, 1000), (50000, 3000))],
    *[Row(f"thickness_{t:g}", "thickness", f"t = {t:g} (I_c ~ {I_C_0003 * t / 0.003:.2g})", 12417, 1000,
          {"material": {"thickness": t}}, light=thickness_ramp(t)) for t in THICKNESSES],
    Row("aspect_20", "triangle shape", "rectangle 2 x 1.3, structured mesh file, triangles of aspect ratio 20, "
        "clamp radius 0.25", N, N_QUICK, RECTANGLE, mesh_file="rectangle_aspect_20"),
    Row("aspect_1", "triangle shape", "the same rectangle, built-in mesh (near-equilateral triangles)", N, N_QUICK,
        RECTANGLE),
    Row("spherical_cap_R2", "deep shell", "spherical cap, curvature radius 2 (bulging toward the light)", N, N_QUICK,
        {"geometry": {"shape": "spherical_cap", "radius": 1.0, "curvature_radius": 2.0}}),
    Row("cylindrical_shell_R2", "deep shell", "cylindrical shell, curvature radius 2, axis x", N, N_QUICK,
        {"geometry": {"shape": "cylindrical_shell", "radius": 1.0, "curvature_radius": 2.0}}),
]
ROWS_BY_LABEL = {r.label: r for r in ROWS}


# ----------------------------------------------------------------- mesh files
def _rectangle_aspect_20(path: Path, nodes: int) -> int:
    """A 2 x 1.3 rectangle on a structured grid whose cells are 20 times wider
    than tall, each cut into two right triangles (aspect ratio ~20), written
    with meshio. Returns the vertex count."""
    import meshio
    import numpy as np

    width, height, aspect = 2.0, 1.3, 20.0
    # (nx + 1)(ny + 1) ~ nodes with (width / nx) = aspect * (height / ny)
    nx = max(1, round(math.sqrt(nodes * width / (aspect * height))) - 1)
    ny = max(1, round(aspect * height * nx / width))
    x = np.linspace(-width / 2, width / 2, nx + 1)
    y = np.linspace(-height / 2, height / 2, ny + 1)
    X, Y = np.meshgrid(x, y, indexing="ij")
    points = np.column_stack([X.ravel(), Y.ravel(), np.zeros(X.size)])
    idx = np.arange(X.size).reshape(nx + 1, ny + 1)
    a, b = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
    c, d = idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    triangles = np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    meshio.write(path, meshio.Mesh(points, [("triangle", triangles)]))
    return len(points)


MESH_BUILDERS = {"rectangle_aspect_20": _rectangle_aspect_20}


# ------------------------------------------------------------------ one run
def _merge(base: dict, over: dict) -> dict:
    out = json.loads(json.dumps(base))
    for section, table in over.items():
        out.setdefault(section, {}).update(table)
    return out


def case_of(row: Row, quick: bool, scratch: Path) -> dict:
    nodes = row.quick_nodes if quick else row.nodes
    case = _merge(BASE, row.case)
    case["light"] = json.loads(json.dumps(row.light))
    if row.mesh_file:
        path = scratch / f"{row.mesh_file}.vtu"
        MESH_BUILDERS[row.mesh_file](path, nodes)
        case["mesh"] = {"file": path.name}  # relative to the case file, written next to it
    else:
        case["mesh"] = {"nodes": nodes}
    return case


def _h5_nonfinite(folder: Path) -> list[str] | None:
    """The arrays of the run's series (``shell.h5``, read by the public reader) that hold a NaN
    or an Inf, named by their HDF5 path; None when the run wrote no series."""
    import numpy as np

    from photoshell_cli.errors import OutputError
    from photoshell_cli.output.layout import CELL_DATA, H5, POINT_DATA, step_group
    from photoshell_cli.output.reader import read_series

    if not (folder / H5).exists():
        return None
    try:
        series = read_series(folder)
    except OutputError as exc:
        return [f"unreadable ({exc})"]
    bad = []
    for st in series:
        arrays = {"points": st["points"], **{f"{POINT_DATA}/{k}": v for k, v in st["point_data"].items()},
                  **{f"{CELL_DATA}/{k}": v for k, v in st["cell_data"].items()}}
        bad += [f"{step_group(st['step'])}/{name}" for name, v in arrays.items()
                if np.asarray(v).dtype.kind == "f" and not np.isfinite(v).all()]
    return bad


def solver_events(steps: list[dict], bifurcations=()) -> dict:
    """What the solver did, as numbers, from the steps and bifurcations of summary.json: shifted
    (non-convex) iterations; the steps with cuts, their cuts, the most in one step and its I; the
    I of the first step on the secondary branch; the steps that end unstable and their most
    negative pivots; the most null modes; the steps with a neutral mode; the valley walks; the
    snaps over a fold (I and theta of each, the count) and their largest jump."""
    cut = [s for s in steps if s.get("step_cuts")]
    worst = max(cut, key=lambda s: s["step_cuts"]) if cut else None
    switch = next((s for s in steps if s.get("branch") == "secondary"), None)
    unstable = [s for s in steps if s.get("negative_pivots")]
    snaps = [b for b in bifurcations if b.get("kind") == "snap"]
    return {"shifted_iterations": sum(s.get("shifted_iterations", 0) for s in steps),
            "cut_steps": len(cut), "step_cuts": sum(s["step_cuts"] for s in cut),
            "most_cuts": worst["step_cuts"] if worst else 0, "most_cuts_at": worst["intensity"] if worst else None,
            "secondary_at": switch["intensity"] if switch else None,
            "unstable_steps": len(unstable), "negative_pivots": max((s["negative_pivots"] for s in unstable), default=0),
            "null_modes": max((s.get("null_modes") or 0 for s in steps), default=0),
            "neutral_steps": sum(1 for s in steps if s.get("neutral_modes")),
            "valley_walks": sum(s.get("valley_walks", 0) for s in steps),
            "snaps": len(snaps), "snaps_at": [[b["intensity"], b.get("theta") or 0.0] for b in snaps],
            "largest_jump": max((b["jump"] for b in snaps), default=None)}


#: The phrases the table's rows held before they held :func:`solver_events` (results files
#: written then keep only these): a pattern per phrase and the events it gives.
_STORY = [
    (r"(\d+) shifted iterations", lambda m: {"shifted_iterations": int(m[1])}),
    (r"(\d+) step cuts in (\d+) steps \(most (\d+) at I = ([^)]+)\)",
     lambda m: {"step_cuts": int(m[1]), "cut_steps": int(m[2]), "most_cuts": int(m[3]), "most_cuts_at": float(m[4])}),
    (r"left a saddle to the secondary branch at I = (\S+)", lambda m: {"secondary_at": float(m[1])}),
    (r"(\d+) steps end unstable \(up to (\d+) negative pivots\)",
     lambda m: {"unstable_steps": int(m[1]), "negative_pivots": int(m[2])}),
    (r"up to (\d+) null modes", lambda m: {"null_modes": int(m[1])}),
    (r"(\d+) steps with a neutral mode", lambda m: {"neutral_steps": int(m[1])}),
    (r"(\d+) walks along a neutral valley", lambda m: {"valley_walks": int(m[1])}),
    (r"(\d+) snap\(s\) over a fold \((.*); largest jump (\S+)\)",
     lambda m: {"snaps": int(m[1]), "largest_jump": float(m[3]),
                "snaps_at": [[float(a), float(b or 0.0)] for a, b in
                             re.findall(r"I = ([-+0-9.e]+)(?: theta = ([-+0-9.e]+))?", m[2])]}),
]


def events_from_story(story: list[str]) -> dict:
    """:func:`solver_events` of a row that holds only the phrases of an older results file."""
    ev = solver_events([])
    for phrase in story:
        for pattern, read in _STORY:
            m = re.fullmatch(pattern, phrase)
            if m:
                ev.update(read(m))
                break
        else:
            raise ValueError(f"not a solver phrase of this script: {phrase!r}")
    return ev


def events(r: dict) -> dict:
    """A row's solver events, from what its results file holds."""
    if "solver_events" in r:
        return r["solver_events"]
    return events_from_story(r.get("solver_story", []))


def run_row(row: Row, *, quick: bool, scratch: Path, timeout: float) -> dict:
    folder = scratch / row.label
    if folder.exists():
        shutil.rmtree(folder)
    folder.mkdir(parents=True)
    rec: dict = {"label": row.label, "group": row.group, "what": row.what, "schedule": describe(row.light)}
    try:
        case = case_of(row, quick, folder)
    except Exception as exc:  # a mesh builder failing is the script's problem, not photoshell's
        rec.update(verdict="BUG: the script could not build the case", message=f"{type(exc).__name__}: {exc}")
        return rec
    import tomli_w

    path = folder / "case.toml"
    path.write_text(tomli_w.dumps(case))
    out = folder / "out"
    args = ["run", path.name, "-o", out.name, "-q"]  # in the row's folder
    cmd = [*C.photoshell_command(), *args]
    rec["case"] = case
    rec["command"] = C.shown(["photoshell", *args])
    rec["source_digest"] = C.source_digest()
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True, cwd=folder)
    timed_out = False
    try:
        stdout, stderr = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        timed_out = True
        os.killpg(proc.pid, signal.SIGTERM)  # photoshell stops cleanly after the current step
        try:
            stdout, stderr = proc.communicate(timeout=120)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            stdout, stderr = proc.communicate()
    wall = time.perf_counter() - t0
    rec.update(exit_code=proc.returncode, wall_time=round(wall, 2), timed_out=timed_out,
               stderr=stderr.strip().splitlines()[-20:], stdout=stdout.strip().splitlines()[-5:])
    from photoshell_cli.errors import OutputError
    from photoshell_cli.output.reader import read_summary

    summary = None
    if (out / "summary.json").exists():
        try:
            summary = read_summary(out)
        except OutputError as exc:
            rec["summary_error"] = str(exc)
    _analyse(rec, summary, out, stderr, timed_out, timeout)
    return rec


def _analyse(rec, summary, out, stderr, timed_out, timeout):
    from photoshell_cli.output.summary import find_nonfinite

    steps = summary.get("steps", []) if summary else []
    lines = [ln for ln in stderr.splitlines() if ln.strip()]
    error_lines = [ln for ln in lines if ln.startswith("photoshell: error: ")]
    rec["status"] = summary.get("status") if summary else None
    rec["message"] = error_lines[0][len("photoshell: error: "):] if error_lines else ""
    if summary:
        rec["vertices"] = summary.get("mesh", {}).get("vertices")
        rec["free_unknowns"] = summary.get("model", {}).get("free_unknowns")
        rec["backend"] = summary.get("solver", {}).get("backend")
        rec["min_angle_deg"] = summary.get("mesh", {}).get("min_angle_deg")
        tot = C.step_totals(summary)
        rec["steps"] = max(len(steps) - 1, 0)  # load steps after the initial state
        rec["newton_iterations"] = int(tot["newton_iterations"])
        rec["step_cuts"] = int(tot["step_cuts"])
        rec["max_factorizations_in_a_step"] = max((s.get("factorizations", 0) for s in steps), default=0)
        rec["factorizations"] = sum(s.get("factorizations", 0) for s in steps)
        rec["shifted_iterations"] = sum(s.get("shifted_iterations", 0) for s in steps)
        rec["solver_events"] = solver_events(steps, summary.get("bifurcations", []))
        if steps:
            last = steps[-1]
            rec["last_step"] = {k: last.get(k) for k in (
                "time", "intensity", "psi", "energy", "mean_principal_curvatures", "max_displacement",
                "mean_m_dot_n", "branch", "stable", "residual")}
        rec["summary_nonfinite"] = find_nonfinite(summary)
        rec["reason"] = summary.get("reason", "")
    rec["h5_nonfinite"] = _h5_nonfinite(out)

    problems = []
    if "Traceback" in stderr:
        problems.append("a traceback on stderr")
    if rec.get("summary_nonfinite"):
        problems.append(f"NaN/Inf in summary.json at {rec['summary_nonfinite'][:3]}")
    if rec.get("h5_nonfinite"):
        problems.append(f"NaN/Inf in shell.h5 datasets {rec['h5_nonfinite'][:3]}")
    if "summary_error" in rec:
        problems.append(f"summary.json unreadable: {rec['summary_error']}")
    code = rec["exit_code"]
    if rec["status"] == "complete":
        end = max(k["time"] for k in rec["case"]["light"]["keyframes"])
        tol = rec["case"].get("solver", {}).get("tolerance", 1e-9)
        if code != 0:
            problems.append(f"summary says complete but the exit code is {code}")
        if not steps or abs(steps[-1]["time"] - end) > 1e-9 * max(1.0, abs(end)):
            problems.append("summary says complete but the last step is not at the schedule's end")
        # a step above the tolerance is right when only neutral modes hold the rest of its residual
        # (newton.neutral_residual: accepted within NEUTRAL_STALL times the tolerance)
        neutral = [s for s in steps if tol < s.get("residual", 0.0) <= NEUTRAL_STALL * tol
                   and s.get("neutral_modes", 0) > 0]
        rec["neutral_converged_steps"] = len(neutral)
        high = [s for s in steps if s.get("residual", 0.0) > tol and s not in neutral]
        if high:
            worst = max(high, key=lambda s: s["residual"])
            problems.append(f"summary says complete but {len(high)} steps end with a residual above the "
                            f"tolerance {tol:g} (up to {worst['residual']:.3g} at I = {worst['intensity']:.4g}, "
                            f"energy {worst.get('energy', math.nan):.3g}, {worst.get('newton_iterations')} Newton "
                            "iterations)")
    elif code == 0:
        problems.append(f"exit 0 with status {rec['status']!r}")
    if code not in (0, None) and not timed_out:
        if code not in EXIT_CODES:
            problems.append(f"undocumented exit code {code}")
        if len(lines) != 1 or not error_lines:
            problems.append(f"{len(lines)} lines on stderr, expected one 'photoshell: error:' line")
    if timed_out:
        end = max(k["intensity"] for k in rec["case"]["light"]["keyframes"])
        reached = f"reached I = {steps[-1]['intensity']:.4g} of {end:g} in {len(steps) - 1} steps" if steps \
            else "no step completed"
        rec["verdict"] = f"TIMEOUT after {timeout:.0f} s ({reached})" + (
            "; BUG: " + "; ".join(problems) if problems else "")
    elif problems:
        rec["verdict"] = "BUG: " + "; ".join(problems)
    elif code == 0:
        rec["verdict"] = "converged"
    elif code == 2 and "geometry" in rec["message"]:
        rec["verdict"] = "not supported yet"
    else:
        rec["verdict"] = f"clean stop ({EXIT_CODES.get(code, code)})"


# ------------------------------------------------------------------ the page's blocks
def _fmt_time(s):
    if s is None:
        return "-"
    return f"{s:.0f}" if s >= 10 else f"{s:.1f}"


def _vertices(r: dict) -> str:
    """The vertex count, with the smallest triangle angle when the mesh is far from equilateral."""
    n = r.get("vertices", "-")
    angle = r.get("min_angle_deg")
    return f"{n} (min angle {angle:.1f} deg)" if angle is not None and angle < 20 else str(n)


def _cell(text) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def verdict_counts(rows: list[dict]) -> dict[str, int]:
    """How many rows have each verdict (its head: ``clean stop (convergence)`` counts as ``clean stop``)."""
    counts: dict[str, int] = {}
    for r in rows:
        key = r.get("verdict", "?").split(":")[0].split(" (")[0]
        counts[key] = counts.get(key, 0) + 1
    return counts


def verdicts_block(result: dict) -> str:
    rows = result["rows"]
    return C.kv_table([*[(k, f"**{n}**") for k, n in verdict_counts(rows).items()], ("rows", len(rows)),
                       ("timeout per row (s)", f"{result['timeout']:.0f}")], ("verdict", "rows"))


def _finite(r: dict) -> str:
    if "h5_nonfinite" not in r:
        return "-"
    bad = (r.get("summary_nonfinite") or []) + (r.get("h5_nonfinite") or [])
    return "yes" if not bad and (r.get("status") is not None) else ("NO" if bad else "-")


def rows_block(result: dict) -> str:
    out = ["| case | what | schedule | vertices | verdict | steps | Newton | cuts | fact. | wall (s) | finite |",
           "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in result["rows"]:
        out.append("| " + " | ".join(_cell(x) for x in (
            f"`{r['label']}`", r["what"], r["schedule"], _vertices(r),
            f"{r.get('verdict', '?')} (exit {r.get('exit_code')})", r.get("steps", "-"),
            r.get("newton_iterations", "-"), r.get("step_cuts", "-"), r.get("max_factorizations_in_a_step", "-"),
            _fmt_time(r.get("wall_time")), _finite(r))) + " |")
    return "\n".join(out)


def event_cells(ev: dict) -> list[str]:
    """The solver-events table's cells of one row (— where nothing happened)."""
    def g4(x):
        return f"{x:.4g}"

    snaps = "—"
    if ev["snaps"]:
        where = ", ".join(g4(i) + (f" (theta {g4(t)})" if t else "") for i, t in ev["snaps_at"][:3])
        snaps = f"{ev['snaps']}: {where}{', ...' if ev['snaps'] > 3 else ''}; {ev['largest_jump']:.3g}"
    return [str(ev["shifted_iterations"] or "—"),
            f"{ev['step_cuts']} in {ev['cut_steps']} (most {ev['most_cuts']} at {g4(ev['most_cuts_at'])})"
            if ev["cut_steps"] else "—",
            g4(ev["secondary_at"]) if ev["secondary_at"] is not None else "—",
            f"{ev['unstable_steps']} ({ev['negative_pivots']})" if ev["unstable_steps"] else "—",
            str(ev["null_modes"] or "—"), str(ev["neutral_steps"] or "—"), str(ev["valley_walks"] or "—"), snaps]


def events_block(result: dict) -> str:
    out = ["| case | shifted iterations | step cuts in steps (most, at I) | secondary branch from I | "
           "steps ending unstable (most negative pivots) | null modes (most) | steps with a neutral mode | "
           "valley walks | snaps: I; largest jump | last step: I | k1, k2 | max displacement |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in result["rows"]:
        last = r.get("last_step") or {}
        k = last.get("mean_principal_curvatures")
        d = last.get("max_displacement")
        out.append("| " + " | ".join(_cell(x) for x in (
            f"`{r['label']}`", *event_cells(events(r)),
            f"{last['intensity']:.4g}" if last else "—",
            f"{k[0]:.3g}, {k[1]:.3g}" if k else "—", f"{d:.3g}" if d is not None else "—")) + " |")
    return "\n".join(out)


def stops_block(result: dict) -> str:
    stops = [r for r in result["rows"] if r.get("exit_code") not in (0, None) or r.get("verdict", "").startswith("BUG")]
    out = ["| case | exit | verdict | what photoshell said |", "|---|---|---|---|"]
    for r in stops:
        msg = r.get("message") or (r.get("stderr") or ["(nothing on stderr)"])[-1]
        out.append(f"| `{r['label']}` | {r.get('exit_code')} | {r.get('verdict')} | `{_cell(msg)}` |")
    return "\n".join(out if stops else out + ["| none | | | |"])


def thickness_block(result: dict) -> str:
    """The thickness rows' ramps against each thickness's buckling intensity (I_c ~ t)."""
    out = [C.kv_table([("I_c at t = 0.003", f"{I_C_0003:g}"),
                       ("vertices", "1000 (--quick)" if result.get("quick") else "12417")], ("thickness rows", "value")),
           "", "| t | ramp: I from 0 to | I_c ~ | ramp end / I_c |", "|---|---|---|---|"]
    for t in THICKNESSES:
        end = thickness_ramp(t)["keyframes"][-1]["intensity"]
        i_c = I_C_0003 * t / 0.003
        out.append(f"| {t:g} | {end:g} | {i_c:.2g} | {end / i_c:.1f} |")
    return "\n".join(out)


def provenance_block(result: dict) -> str:
    rows = result["rows"]
    quick = result.get("quick", False)
    cmd = "python -m studies.robustness" + (" --quick" if quick else "")
    # `git status --porcelain` lines ("XY path"; older results hold the paths), photoshell_cli's only
    modified = [ln[3:] if ln[2:3] == " " else ln for ln in result["git"]["modified"]]
    modified = [p for p in modified if p.startswith("photoshell_cli/")]
    digests = {r.get("source_digest") for r in rows if r.get("source_digest")}
    return C.kv_table([
        ("regenerate", f"`{cmd}` (rows rerun with `--only LABEL...` are merged in)"),
        ("the page's blocks from the JSON only", f"`{cmd} --render`"),
        ("results file", f"`{result['out']}`"),
        ("machine", C.machine_line(result["machine"])),
        ("load average, start", str(result.get("load_average_start", result.get("load_start")))),
        ("load average, end", str(result.get("load_average_end", result.get("load_end")))),
        ("commit", f"`{result['git']['commit'][:10]}`"),
        ("uncommitted changes in", ", ".join(f"`{p}`" for p in modified) or None),
        ("versions of the sources the rows ran on (each row's `source_digest` is in the JSON)", len(digests)),
        ("run", f"{result['started']} to {result['finished']}"),
        ("row wall time (min)", f"{sum(r.get('wall_time') or 0 for r in rows) / 60:.0f}" if rows else None),
        *[(f"row `{r['label']}`", r["rerun_note"]) for r in rows if r.get("rerun_note")]],
        ("robustness", "value"))


def blocks(result: dict) -> dict[str, str]:
    """The generated blocks of docs/report/robustness.md, by name: tables and numbers; the prose
    around them is the page's, written by hand."""
    return {"robustness:verdicts": verdicts_block(result), "robustness:rows": rows_block(result),
            "robustness:events": events_block(result), "robustness:stops": stops_block(result),
            "robustness:thickness": thickness_block(result), "robustness:provenance": provenance_block(result)}


def write_blocks(docs: Path, result: dict) -> None:
    for name, text in blocks(result).items():
        C.splice(docs, name, text, "studies/robustness.py")


# ------------------------------------------------------------------ main
def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="+", metavar="LABEL", help="run only these rows (merged into --out)")
    ap.add_argument("--quick", action="store_true", help="coarse meshes (a smoke check)")
    ap.add_argument("--out", type=Path, default=None,
                    help=f"the JSON (default {DEFAULT_OUT.relative_to(ROOT)}, with --quick "
                         f"{QUICK_OUT.relative_to(ROOT)})")
    ap.add_argument("--docs", type=Path, default=None,
                    help=f"the page (default {DEFAULT_DOCS.relative_to(ROOT)}; none with --quick)")
    ap.add_argument("--scratch", type=Path, default=None, help="folder for the case files and outputs "
                    "(default: a temporary folder, removed afterwards)")
    ap.add_argument("--timeout", type=float, default=DEFAULT_TIMEOUT, help="seconds per row")
    ap.add_argument("--render", action="store_true", help="only rewrite the page's blocks from the JSON")
    ap.add_argument("--list", action="store_true", help="list the rows")
    args = ap.parse_args(argv)

    out = args.out or (QUICK_OUT if args.quick else DEFAULT_OUT)
    docs = args.docs or (None if args.quick else DEFAULT_DOCS)
    if args.list:
        for r in ROWS:
            print(f"{r.label:24s} {r.nodes:6d} ({r.quick_nodes:5d} quick)  {r.what}; {describe(r.light)}")
        return 0
    if args.render:
        result = json.loads(out.read_text())
        if docs:
            write_blocks(docs, result)
            print(f"wrote {docs}")
        return 0
    unknown = [x for x in args.only or [] if x not in ROWS_BY_LABEL]
    if unknown:
        ap.error(f"unknown row(s) {', '.join(unknown)}; see --list")
    todo = [ROWS_BY_LABEL[x] for x in args.only] if args.only else ROWS

    previous = json.loads(out.read_text()) if args.only and out.exists() else None
    result = previous or {"benchmark": "robustness", "quick": args.quick, "rows": []}
    if previous is not None and previous.get("quick", False) != args.quick:
        ap.error(f"{out} holds a {'quick' if previous.get('quick') else 'full'} table; "
                 "pass the same --quick setting or another --out")
    header = C.record("robustness")
    if previous is not None:  # the table's start is the first invocation's
        header.pop("load_average_start")
    result.update(header, timeout=args.timeout, out=C.rel(out))
    result.setdefault("started", _dt.datetime.now().isoformat(timespec="seconds"))

    scratch_ctx = tempfile.TemporaryDirectory(prefix="photoshell-robustness-") if args.scratch is None else None
    scratch = Path(scratch_ctx.name) if scratch_ctx else args.scratch
    scratch.mkdir(parents=True, exist_ok=True)
    order = [r.label for r in ROWS]
    try:
        for row in todo:
            print(f"[{_dt.datetime.now():%H:%M:%S}] {row.label} ...", flush=True)
            rec = run_row(row, quick=args.quick, scratch=scratch, timeout=args.timeout)
            rec["run_at"] = _dt.datetime.now().isoformat(timespec="seconds")
            rec["load"] = C.load_average()
            print(f"    {rec.get('verdict')} exit {rec.get('exit_code')} in {rec.get('wall_time')} s, "
                  f"{rec.get('steps')} steps {rec.get('newton_iterations')} Newton {rec.get('step_cuts')} cuts"
                  + (f": {rec['message']}" if rec.get("message") else ""), flush=True)
            rows = [r for r in result["rows"] if r["label"] != row.label] + [rec]
            rows.sort(key=lambda r: order.index(r["label"]) if r["label"] in order else len(order))
            result["rows"] = rows
            result["finished"] = _dt.datetime.now().isoformat(timespec="seconds")
            C.save(out, result)  # after every row: a partial table survives
            if docs:
                write_blocks(docs, result)
    finally:
        if scratch_ctx:
            scratch_ctx.cleanup()
    print(f"wrote {C.rel(out)}" + (f" and {C.rel(docs)}" if docs else ""))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
