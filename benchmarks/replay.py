"""Does the code as it is now reproduce runs written by earlier code versions? (docs/report/provenance.md)

The docs pages were measured over many stops, each page on the code of its day
(summary.json ``environment.source_digest``). This script reruns finished run
folders on the current code and compares what they wrote, value by value:

* ``summary.json``: the status, every step record and every bifurcation record,
  less what measures the machine rather than the model (wall times, the
  ``time_*`` accounts, the timestamps and the environment);
* ``state.npz``: every array of the last state, bitwise.

A member whose every compared value is bitwise the same is *reproduced*: the
numbers a page took from it are the current code's numbers. Otherwise the report
gives the number of differing values, the largest relative difference and the
first place they differ.

    python -m benchmarks.replay RUN_FOLDER [RUN_FOLDER ...]          # rerun each, compare
    python -m benchmarks.replay A --against B                         # compare two finished folders
    python -m benchmarks.replay --plan                                # the members of docs/report/provenance.md
    python -m benchmarks.replay --plan --report                       # its page block from the results file

Each rerun is ``photoshell run FOLDER/case.toml -o WORKDIR/NAME_tTHREADS --overwrite -q``
(``--nice``, default 10), so the folder's resolved case, with every key the
earlier code knew and the current defaults for keys added since, is what runs.
Results: ``benchmarks/results/replay.json`` with ``--plan`` (docs/report/provenance.md's data);
folders given alone write ``WORKDIR/replay.json`` instead (``--out`` for either).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from pathlib import Path

import numpy as np

from benchmarks import RESULTS
from studies import lab as C

ROOT = C.ROOT
OUT = RESULTS / "replay.json"
WORK = ROOT / "results" / "replay"
PAGE = C.REPORT / "provenance.md"
#: Counts of the work done, not of the path taken: when only these differ, the two runs visited the
#: same states (to rounding) with more or fewer factorisations or iterations.
EFFORT = {"factorizations", "newton_iterations", "shifted_iterations", "evaluations"}
#: Keys that measure the machine or the clock, not the model (never compared).
CLOCK_KEYS = {"wall_time", "started", "finished", "environment"}
#: The kinds of floating-point difference (``_category``), in the order the report gives them.
FLOAT_KINDS = ("state", "value", "eigen", "residual")

#: docs page -> the results folders (relative to the repository root) it took numbers from,
#: replayed by ``--plan``: on every page, members of every code version it quotes, the smallest
#: of each kind (the larger members of a series run the same code paths on a finer mesh).
PLAN = {
    "validation.md (the flat disc, the analytic cylinder)": ["results/scenes/paper/flat_normal"],
    "validation.md (Table 1)": [f"results/table1/{g}_psi{p}_n3000_nu0.4{s}"
                                for g, s in (("flat", ""), ("cap", "_down")) for p in (0, 30, 60)],
    "validation.md (Table 1, mid-edge angles)": ["results/table1/flat_psi0_n3000_nu0.4_midedge_angle"],
    "validation.md (the cap's radius study)": ["results/cap_radius/cap_R10.025_n1000_nu0.4"],
    "accuracy.md (the main series)": ["results/accuracy_lattice/critical_n1000",
                                      "results/accuracy_lattice/i05_n1000"],
    "accuracy.md (the two bending schemes)": ["results/bending_schemes/critical_midedge_angle_lattice_1000",
                                              "results/bending_schemes/i05_midedge_angle_lattice_1000",
                                              "results/bending_schemes/i05_midedge_angle_graded_1000"],
    "kinetics.md": ["results/kinetics/step", "results/kinetics/shadow"],
}


# ------------------------------------------------------------------ comparing
def _strip(x):
    """``x`` without the clock's keys (recursively)."""
    if isinstance(x, dict):
        return {k: _strip(v) for k, v in x.items() if k not in CLOCK_KEYS and not k.startswith("time_")}
    if isinstance(x, list):
        return [_strip(v) for v in x]
    return x


def _category(path: str, a, b) -> str:
    """What a difference at ``path`` is: ``discrete`` (a count, a flag, a name, a length: the
    path taken differs), ``state`` (a state array: the displacements, the tangent),
    ``eigen`` (an eigenvalue or eigenvector, which the eigensolver gives to its own tolerance),
    ``residual`` (a residual norm, at the rounding level of the state) or ``value`` (every other
    number: energies, observables, critical loads)."""
    if path.endswith("[shape]") or path.endswith("[len]"):
        return "discrete"
    if path.startswith("state."):
        return "eigen" if any(w in path for w in ("eigen", "vectors", "spectrum")) else "state"
    if not (isinstance(a, float) and isinstance(b, float)):
        return "discrete"
    if "eigenvalue" in path:
        return "eigen"
    return "residual" if path.rsplit(".", 1)[-1] in ("residual", "constraint_force") else "value"


def _walk(a, b, path, out, scale=None):
    """Compare ``a`` and ``b`` (JSON values), appending ``(path, a, b, relative difference,
    category)`` for every difference and counting the numbers compared in ``out["values"]``.
    The numbers of one list are measured against the list's largest (an eigenvalue near zero
    beside the others is zero to their accuracy)."""
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                # a key one version writes and the other does not: a difference only when it says something
                v = a.get(k, b.get(k))
                if v not in (None, 0, 0.0, False, "", [], {}):
                    out["diffs"].append((f"{path}.{k}", a.get(k, "<absent>"), b.get(k, "<absent>"), None, "discrete"))
                continue
            _walk(a[k], b[k], f"{path}.{k}", out)
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            out["diffs"].append((f"{path}[len]", len(a), len(b), None, "discrete"))
        numbers = [abs(x) for x in (*a, *b) if isinstance(x, (int, float)) and not isinstance(x, bool)]
        big = max(numbers) if numbers else None
        for i, (x, y) in enumerate(zip(a, b)):
            _walk(x, y, f"{path}[{i}]", out, big)
    else:
        if isinstance(a, (int, float)) and not isinstance(a, bool):
            out["values"] += 1
        if a != b and not (isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b)):
            out["diffs"].append((path, a, b, _relative(a, b, scale), _category(path, a, b)))


def _key(path: str) -> str:
    """The last key of a difference's path (``steps[13].factorizations`` -> ``factorizations``)."""
    return path.rsplit(".", 1)[-1].split("[", 1)[0]


def _numbers(summary: dict, key: str) -> list:
    """Every value of ``key`` in the summary's steps and bifurcation records."""
    return [r[key] for part in ("steps", "bifurcations") for r in summary.get(part) or []
            if isinstance(r.get(key), (int, float))]


def _relative(a, b, scale=None) -> float | None:
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
        scale = max(abs(a), abs(b), scale or 0.0)
        return 0.0 if scale == 0 else abs(a - b) / scale
    return None


def compare(old: Path, new: Path) -> dict:
    """Value-by-value comparison of two run folders' summary.json and state.npz."""
    sa, sb = C.read_summary(old), C.read_summary(new)
    if sa is None or sb is None:
        return {"reproduced": False, "error": f"no summary.json in {C.rel(old if sa is None else new)}"}
    out = {"values": 0, "diffs": []}
    for key in ("status", "steps", "bifurcations"):
        _walk(_strip(sa.get(key)), _strip(sb.get(key)), key, out)
    arrays = 0
    fa, fb = Path(old) / "state.npz", Path(new) / "state.npz"
    if fa.exists() and fb.exists():
        from photoshell_cli.output.reader import read_npz

        za, zb = read_npz(fa, "the state"), read_npz(fb, "the state")
        for k in sorted(set(za) | set(zb)):
            if k not in za or k not in zb:
                out["diffs"].append((f"state.{k}", "<absent>" if k not in za else "array",
                                     "<absent>" if k not in zb else "array", None, "discrete"))
                continue
            x, y = za[k], zb[k]
            if x.dtype.kind not in "fiub":
                continue
            arrays += 1
            out["values"] += x.size
            if x.shape != y.shape:
                out["diffs"].append((f"state.{k}[shape]", list(x.shape), list(y.shape), None, "discrete"))
            elif not np.array_equal(x, y, equal_nan=x.dtype.kind == "f"):
                scale = max(float(np.max(np.abs(x))), float(np.max(np.abs(y))), 1e-300)
                out["diffs"].append((f"state.{k}", "array", "array",
                                     float(np.max(np.abs(x.astype(float) - y.astype(float)))) / scale,
                                     _category(f"state.{k}", None, None)))
    diffs = out["diffs"]
    worst = {}  # the largest relative difference of each floating-point kind
    for d in diffs:
        if d[3] is not None and d[4] in FLOAT_KINDS:
            worst[d[4]] = max(worst.get(d[4], 0.0), d[3])
    discrete = [d for d in diffs if d[4] == "discrete"]
    path = [d for d in discrete if _key(d[0]) not in EFFORT]
    first = (path or discrete or diffs or [None])[0]
    verdict = ("bitwise" if not diffs else "different path" if path else "same path, other work" if discrete
               else "same path")
    effort = {k: [sum(_numbers(sa, k)), sum(_numbers(sb, k))] for k in sorted({_key(d[0]) for d in discrete})
              if k in EFFORT}
    return {"reproduced": not diffs, "verdict": verdict, "values": out["values"], "state_arrays": arrays,
            "differences": len(diffs), "discrete_differences": len(path), "effort": effort,
            "max_relative_difference": worst,
            "first_difference": None if first is None else [str(v) for v in first[:3]],
            "digest_old": (sa.get("environment") or {}).get("source_digest"),
            "digest_new": (sb.get("environment") or {}).get("source_digest"),
            "steps": [len(sa.get("steps", [])), len(sb.get("steps", []))],
            "vertices": (sa.get("mesh") or {}).get("vertices")}


RANK = {"bitwise": 0, "same path": 1, "same path, other work": 2, "different path": 3}


def replay(folder: Path, work: Path, nice: int, timeout: float, threads: list[int], sets=()) -> dict:
    """Rerun ``folder``'s resolved case on the current code and compare, at each thread count of
    ``threads`` in turn (into ``work/<name>_t<threads>``) until one reproduces it bitwise: PARDISO's
    and the eigensolver's rounding depend on the thread count. A run that recorded its count
    (``environment.thread_env``) is rerun at that count first. The row kept is the closest rerun."""
    case = folder / "case.toml"
    if not case.exists():
        return {"folder": C.rel(folder), "reproduced": False, "error": "no case.toml"}
    tried, rows = [], []
    recorded = ((C.read_summary(folder) or {}).get("environment") or {}).get("thread_env", {}).get("MKL_NUM_THREADS")
    if recorded and recorded.isdigit():  # the run says its thread count (photoshell since 2026-12-17)
        threads = [int(recorded)] + [n for n in threads if n != int(recorded)]
    for n in threads:
        target = work / f"{folder.name}_t{n}"
        args = C.run_args(case, target, sets)
        env = {**os.environ, "MKL_NUM_THREADS": str(n), "OMP_NUM_THREADS": str(n)}
        wall, p = C.photoshell(args, nice=nice, timeout=timeout, env=env)
        row = {"folder": C.rel(folder), "rerun": C.rel(target), "command": C.shown(["photoshell", *args]),
               "threads": n, "wall_time": round(wall, 1), "exit_code": p.returncode}
        if p.returncode != 0:
            last = p.stderr.strip().splitlines()[-1] if p.stderr.strip() else f"exit code {p.returncode}"
            row.update(reproduced=False, error=f"the rerun failed: {last}")
            tried.append({"threads": n, "wall_time": row["wall_time"], "verdict": "failed"})
            rows.append(row)
            break
        row.update(compare(folder, target))
        tried.append({k: row.get(k) for k in ("threads", "wall_time", "verdict", "max_relative_difference")})
        rows.append(row)
        if row.get("reproduced"):
            break
    row = min(rows, key=lambda r: (RANK.get(r.get("verdict"), 9), r.get("differences", 0)))
    row["tried"] = tried
    row["rerun_wall_time"] = round(sum(t["wall_time"] for t in tried), 1)
    return row


def describe(row: dict) -> str:
    if row.get("error"):
        return f"not compared: {row['error']}"
    if row["reproduced"]:
        return (f"bitwise the same: {row['values']} values ({row['steps'][0]} steps, "
                f"{row['state_arrays']} state arrays)")
    where, worst = row["first_difference"], row["max_relative_difference"]
    sizes = ", ".join(f"{k} {worst[k]:.1g}" for k in FLOAT_KINDS if k in worst)
    if row["verdict"] == "same path":
        return (f"the same path; {row['differences']} of {row['values']} values differ in rounding "
                f"(largest relative: {sizes or 'none'})")
    if row["verdict"] == "same path, other work":
        work = ", ".join(f"{k.replace('_', ' ')} {a} -> {b}" for k, (a, b) in row.get("effort", {}).items())
        if not worst:
            return f"every value bitwise the same but the work: {work} ({row['steps'][0]} steps)"
        return (f"the same path with other work ({work}); {row['differences']} of {row['values']} values "
                f"differ, the rest in rounding (largest relative: {sizes or 'none'})")
    return (f"a different path: {row['discrete_differences']} counts or flags differ, first at {where[0]}: "
            f"{where[1]} -> {where[2]} (largest relative: {sizes or 'none'})")


# ------------------------------------------------------------------ the page block
def block(data: dict) -> str:
    rows = data["rows"]
    lines = [f"Generated by `{data['command']}` on {data['timestamp'][:10]}. Machine: "
             f"{C.machine_line(data['machine'])}. Current code: source digest `{data['source_digest']}`; "
             f"threads tried in turn: {', '.join(map(str, data.get('threads', [])))}; "
             + "".join(f"every rerun with `--set {x}`; " for x in data.get("sets", []))
             + f"{sum(r.get('rerun_wall_time', 0) for r in rows):.0f} s of rerun wall time.", "",
             "| page | member | vertices | written by | threads | rerun (s) | result |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r.get('page', '')} | `{r['folder']}` | {r.get('vertices') or ''} | "
                     f"`{r.get('digest_old') or '?'}` | {r.get('threads', '')} | {r.get('rerun_wall_time', '')} | "
                     f"{describe(r)} |")
    same = sum(1 for r in rows if r.get("reproduced"))
    work = sum(1 for r in rows if r.get("verdict") == "same path, other work" and not r["max_relative_difference"])
    lines += ["", f"{same} of {len(rows)} members reproduced bitwise"
              + (f", {work} more with every value bitwise the same but the work done" if work else "") + "."]
    return "\n".join(lines)


# ------------------------------------------------------------------ main
def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("folders", nargs="*", type=Path, help="Finished run folders to rerun and compare.")
    ap.add_argument("--against", type=Path, help="Compare the one folder given with this one; run nothing.")
    ap.add_argument("--plan", action="store_true", help="The members of docs/report/provenance.md (PLAN).")
    ap.add_argument("--report", action="store_true", help="Run nothing: write the page block from --out.")
    ap.add_argument("--workdir", type=Path, default=WORK, help="Where the reruns go (default results/replay).")
    ap.add_argument("--out", type=Path, default=None,
                    help=f"The results (default: {C.rel(OUT)} with --plan or --report, which back "
                         "docs/report/provenance.md; WORKDIR/replay.json for folders given alone)")
    ap.add_argument("--page", type=Path, default=PAGE)
    ap.add_argument("--nice", type=int, default=10)
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                    help="Override a key of every rerun (e.g. a default that changed since: the rerun then "
                         "shows whether the new value changes the run).")
    ap.add_argument("--timeout", type=float, default=6 * 3600, help="Per rerun, seconds.")
    ap.add_argument("--threads", type=int, nargs="+", default=sorted({os.cpu_count() or 1, 1}, reverse=True),
                    help="MKL_NUM_THREADS and OMP_NUM_THREADS of the reruns, tried in turn until one reproduces "
                         "the run bitwise (default: the core count, what an unset environment gives, then 1). "
                         "PARDISO's and the eigensolver's rounding depend on it.")
    args = ap.parse_args(argv)
    if args.out is None:  # folders replayed by hand must not overwrite the page's results
        args.out = OUT if args.plan or args.report else Path(args.workdir) / "replay.json"

    if args.against is not None:
        if len(args.folders) != 1:
            ap.error("--against compares exactly one folder with another")
        row = {"folder": C.rel(args.folders[0]), **compare(args.folders[0], args.against)}
        print(f"{row['folder']} against {C.rel(args.against)}: {describe(row)}")
        return 0 if row["reproduced"] else 1
    if args.report:
        data = json.loads(Path(args.out).read_text())
        for row in data["rows"]:  # compared again (by this script's rules) where both folders are still there
            old, new = ROOT / row["folder"], ROOT / row.get("rerun", "-")
            if "error" not in row and (old / "summary.json").exists() and (new / "summary.json").exists():
                row.update(compare(old, new))
        C.splice(args.page, "replay", block(data), source="benchmarks/replay.py")
        print(f"wrote the replay block of {C.rel(args.page)}")
        return 0
    todo = [(page, ROOT / f) for page, fs in PLAN.items() for f in fs] if args.plan else []
    todo += [("", Path(os.path.abspath(f))) for f in args.folders]  # links not followed (C.rel)
    if not todo:
        ap.error("give run folders, or --plan")
    data = {**C.record("replay"), "threads": args.threads, "sets": args.sets, "rows": []}
    for page, folder in todo:
        if not (folder / "summary.json").exists():
            row = {"page": page, "folder": C.rel(folder), "reproduced": False, "error": "no summary.json"}
        else:
            t0 = time.perf_counter()
            print(f"{C.rel(folder)} ...", flush=True)
            row = {"page": page, **replay(folder, args.workdir, args.nice, args.timeout, args.threads, args.sets)}
            row.setdefault("rerun_wall_time", round(time.perf_counter() - t0, 1))
        print(f"  {describe(row)}", flush=True)
        data["rows"].append(row)
        C.save(args.out, data)
    if args.plan:
        C.splice(args.page, "replay", block(data), source="benchmarks/replay.py")
    return 0 if all(r.get("reproduced") for r in data["rows"]) else 1


if __name__ == "__main__":
    raise SystemExit(main())
