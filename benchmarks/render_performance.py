"""Render docs/report/performance.md from the benchmark results in benchmarks/results/.

    python -m benchmarks.bench_engine                         # -> results/engine.json
    python -m benchmarks.bench_linear                         # -> results/linear.json
    python -m benchmarks.bench_path                           # -> results/path.json
    python -m benchmarks.render_performance                   # -> docs/report/performance.md

Every number on the page is read from those JSON files; nothing is typed in. A
file or a stage that is missing is written as "not measured".

    python -m benchmarks.render_performance [--results benchmarks/results] [--out docs/report/performance.md]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from benchmarks import RESULTS
from studies import lab as C

NOT_MEASURED = "not measured"


def missing(command: str) -> list[str]:
    return [f"Not measured (`{command}`).", ""]
#: The phases of a run that summary.json times per step (``step_totals`` keys).
PHASES = ("time_assembly", "time_factorization", "time_solve", "time_line_search", "time_stability",
          "time_tangent")


def med(d):
    return d["median"] if isinstance(d, dict) else d


def f(x, digits=3):
    return "—" if x is None else f"{x:.{digits}g}"


def load(folder: Path, name: str) -> dict:
    path = folder / f"{name}.json"
    return json.loads(path.read_text()) if path.exists() else {}


def provenance(name: str, d: dict) -> str:
    """One line: which file, when, at which commit, on what machine and how busy."""
    if not d:
        return f"* `benchmarks/results/{name}.json`: {NOT_MEASURED}."
    git = d.get("git") or {}
    commit = (git.get("commit") or "")[:10]
    dirty = " with uncommitted changes" if git.get("modified") else ""
    load_avg = d.get("load_average_start")
    load_txt = f", load average {load_avg[0]:.1f} at the start" if load_avg else ""
    cmd = f" (`{d['command']}`)" if d.get("command") else ""
    return (f"* `benchmarks/results/{name}.json`{cmd}: {d.get('timestamp', '?')}"
            + (f", commit `{commit}`{dirty}" if commit else "") + f"{load_txt}; "
            + C.machine_line(d.get("machine", "?")) + ".")


# ------------------------------------------------------------------ engine.json
def startup(eng) -> list[str]:
    st = eng.get("startup")
    out = ["## Start-up", ""]
    if not st:
        return out + missing("python -m benchmarks.bench_engine --only startup")
    out += ["| what | median (s) |", "|---|---|",
            f"| `photoshell --help` (fresh process; bare `python -c pass`: {f(med(st['python_bare_start']))}) | "
            f"{f(med(st['help_wall']))} |",
            "| first kernel compile: build a model and evaluate energy, gradient, Hessian (empty numba cache) | "
            f"{f(med(st['evaluate_cold']['wall']))} |",
            f"| the same with the cache filled (warm) | {f(med(st['evaluate_warm']['wall']))} |",
            f"| a tiny `photoshell run` end to end, cold cache | {f(med(st['tiny_run_cold']['wall']))} |",
            f"| the same, warm cache | {f(med(st['tiny_run_warm']['wall']))} |", ""]
    imported = [m for m, yes in st.get("cli_main_imports", {}).items() if yes]
    out += [("Importing the CLI imports " + (", ".join(imported) if imported else "none of "
             + ", ".join(st.get("cli_main_imports", {}))) + ".")
            + f" A cold cache ends with {st['evaluate_cold']['numba_cache_after']['index_files']} compiled "
            "functions. The cache lives in `NUMBA_CACHE_DIR` (default "
            "`~/.cache/photoshell/numba/<version>-<source digest>`); point it at a shared folder on a cluster "
            "so that only the first job compiles.", ""]
    return out


def assembly(eng) -> list[str]:
    a, mod = eng.get("assembly"), eng.get("model")
    if not a or not mod:
        return ["## Assembly", ""] + missing("python -m benchmarks.bench_engine --only assembly")
    parts = [k for k in a["order0"] if k not in ("evaluate", "other")]
    out = [f"## Assembly ({mod['vertices']} vertices, {mod['free_unknowns']} free unknowns, "
           f"Hessian nnz {mod['hessian_nnz']})", "",
           "| order | evaluate (s) | " + " | ".join(f"`{p}`" for p in parts) + " | rest |",
           "|---|---|" + "---|" * len(parts) + "---|"]
    for k, label in (("order0", "energy"), ("order1", "+ gradient"), ("order2", "+ Hessian")):
        r = a[k]
        out.append(f"| {label} | {f(med(r['evaluate']))} | "
                   + " | ".join(f(med(r[p])) if r.get(p) else "—" for p in parts) + f" | {f(med(r['other']))} |")
    threads = mod.get("threads")
    out += ["", "The kernels scatter straight into a CSR pattern built once per mesh (no COO triplets)"
            + (f"; the assembly ran on {threads} thread(s)." if threads else "."), ""]
    return out


def factorisation(eng, lin) -> list[str]:
    L = eng.get("linear")
    out = []
    if L:
        out += [f"## Sparse factorisation of the real Hessian (n = {L['matrix']['n']}, nnz = {L['matrix']['nnz']})",
                "", "| backend | first factorisation (analysis + numeric) | numeric refactorisation | solve | "
                "inertia (+, -, 0) |", "|---|---|---|---|---|"]
        for name, r in L.items():
            if isinstance(r, dict) and "first_factorize" in r:
                out.append(f"| {name} | {f(med(r['first_factorize']))} | {f(med(r['numeric_factorize']))} | "
                           f"{f(med(r['solve']))} | {tuple(r['inertia']) if r.get('inertia') else '—'} |")
            elif isinstance(r, dict) and "skipped" in r:
                out.append(f"| {name} | {r['skipped']} | | | |")
        out.append("")
    else:
        out += ["## Sparse factorisation of the real Hessian", ""]
        out += missing("python -m benchmarks.bench_engine --only linear")
    out += ["PARDISO (symmetric indefinite, the analysis done once per mesh and reused) is the default "
            "(`solver.linear = \"auto\"`) wherever pypardiso installs; SuperLU (with `MMD_AT_PLUS_A`, no "
            "pivoting, symmetric mode) is the fallback and cannot reuse its analysis through SciPy. "
            "Both give the inertia that the stability check needs. CHOLMOD is supported when "
            "scikit-sparse is installed (positive definite matrices only).", ""]
    if not lin:
        return out + ["The synthetic bending-like matrix: " + NOT_MEASURED + " (`python -m benchmarks.bench_linear`).",
                      ""]
    out += [f"On the synthetic bending-like matrix of `bench_linear.py` ({lin['matrix']['unknowns']} unknowns):", "",
            "| backend | matrix | first | numeric | solve |", "|---|---|---|---|---|"]
    for r in lin["results"]:
        if "error" in r:
            out.append(f"| {r['label']} | — | failed | | |")
        for kind in ("spd", "indef"):
            x = r.get(kind)
            if isinstance(x, dict) and "first_factorize" in x:
                out.append(f"| {r['label']} | {kind} | {f(med(x['first_factorize']))} | "
                           f"{f(med(x['numeric_factorize']))} | {f(med(x['solve']))} |")
    return out + [""]


# ------------------------------------------------------------------ path.json
#: A step's ``time_stability`` holds the eigenpairs and inertia, and at a critical point its whole
#: refinement and branch switch, whose minimisations also add to ``time_assembly``,
#: ``time_factorization`` and ``time_solve`` (solvers/continuation/point.py).
STABILITY_LABEL = "stability (with the critical point's refinement)"
def _mid(runs):
    """The median run (by wall time) of a list of run facts."""
    return sorted(runs, key=lambda x: x["wall"])[len(runs) // 2]


def time_rows(facts) -> list[str]:
    """Where a run's wall time went, from the step sums of its summary."""
    tot, wall = facts["totals"], facts["wall"]
    rows = [(STABILITY_LABEL if k == "time_stability" else k[5:].replace("_", " "), tot[k])
            for k in PHASES if tot.get(k)]
    rest = tot["wall_time"] - sum(t for _, t in rows)
    rows.append(("rest of the load steps" if rest >= 0 else
                 "rest of the load steps: negative, since the refinement's assembly, factorisations and solves "
                 "are counted twice (in stability and in their own rows)", rest))
    rows.append(("outside the steps (start-up, set-up, output)", wall - tot["wall_time"]))
    return (["| where the time goes | s | share of the wall time |", "|---|---|---|"]
            + [f"| {label} | {f(t)} | {100 * t / wall:.0f} % |" for label, t in rows] + [""])


def run_line(facts) -> str:
    ic = facts.get("critical_intensity")
    return (f"{facts['status']}, {facts['steps']} steps, {facts['newton_per_step']:.2f} Newton iterations and "
            f"{facts['factorizations_per_step']:.2f} factorisations per step, backend {facts['backend']}, "
            f"{facts['free_unknowns']} free unknowns; critical intensity "
            + ("none" if ic is None else f"{ic:.6f} (+-{facts['critical_tolerance']:.1e})"))


def paper_run(path) -> list[str]:
    r = path.get("run")
    out = ["## The paper's run", ""]
    if not r:
        return out + missing("python -m benchmarks.bench_path --only run")
    ref = r["reference"]
    runs = r["runs"]
    mid = _mid(runs)
    fact = r["factorization"]
    k1, k2 = mid["mean_principal_curvatures_last"]
    rk1, rk2 = ref["mean_principal_curvatures_I1"]
    out += [f"`{r['command']}`, {r['repeats']} time(s): **{f(med(r['wall']))} s** (median; "
            f"{', '.join(f(x['wall']) for x in runs)} s). The median run: {run_line(mid)}.", "",
            f"The same steps to the same numbers in every repeat (bitwise): **{'yes' if r['reproducible'] else 'no'}**. "
            f"One {fact['backend']} factorisation of the run's own Hessian (n = {fact['n']}, analysis and numeric) "
            f"takes {f(med(fact['first']))} s (numeric alone {f(med(fact['numeric']))} s): the run costs "
            f"**{r['wall_in_factorizations']:.0f} factorisations**.", "",
            f"Against the reference ({ref['note']}): critical intensity "
            + ("none" if mid["critical_intensity"] is None
               else f"{mid['critical_intensity']:.6f} against {ref['critical_intensity']:.6f}")
            + f"; mean principal curvatures at I = {mid['last_intensity']:g} {k1:.7f}, {k2:.7f} against "
            f"{rk1:.7f}, {rk2:.7f}.", ""]
    return out + time_rows(mid)


def against(path) -> list[str]:
    """The case as written on this code and on an earlier one, in pairs."""
    r = path.get("against")
    out = ["## Against the code before", ""]
    if not r:
        return out + missing("python -m benchmarks.bench_path --only against --against TREE")
    out += [f"`{r['command']}` on this code and on the source tree `{r['against']}`, in turn, {len(r['pairs'])} "
            f"pair(s): wall time ratio **{med(r['ratio']):.2f}** (median; this {f(med(r['wall_this']))} s, "
            f"that {f(med(r['wall_other']))} s).", "",
            "| | steps | factorisations | Newton per step | critical intensity |", "|---|---|---|---|---|"]
    p = r["pairs"][0]
    for side in ("this", "other"):
        x = p[side]
        ic = x["critical_intensity"]
        out.append(f"| {side} | {x['steps']} | {x['totals']['factorizations']:.0f} | {x['newton_per_step']:.2f} | "
                   f"{'none' if ic is None else f'{ic:.12g}'} |")
    a, b = p["this"]["critical_intensity"], p["other"]["critical_intensity"]
    same = ("bitwise the same steps and numbers" if p["same_numbers"] else
            "not bitwise the same step digest (each step's load, energy, Newton iterations, residual and "
            "`smallest_eigenvalues`; the last is null where a step leaves its eigenpairs out, and a warm start "
            "from older vectors moves the computed ones within the eigensolver's tolerance)")
    out += ["", f"The first pair: {same}"
            + ("" if a is None or b is None else f"; the critical intensities {abs(a - b):.1e} apart") + ".", ""]
    return out


def default_run(path) -> list[str]:
    r = path.get("default")
    out = ["## The case as written", ""]
    if not r:
        return out + missing("python -m benchmarks.bench_path --only default")
    return out + [f"`{r['command']}`: **{f(r['wall'])} s**; {run_line(r)}.", ""] + time_rows(r)


def variants(path, key, title, what) -> list[str]:
    r = path.get(key)
    out = [f"## {title}", ""]
    if not r or not r.get("variants"):
        return out + missing(f"python -m benchmarks.bench_path --only {key}")
    out += [f"`{r['command']}` ({what}):", "",
            "| value | wall (s) | steps | Newton / step | factorisations / step | critical intensity | status |",
            "|---|---|---|---|---|---|---|"]
    for v, x in r["variants"].items():
        ic = x.get("critical_intensity")
        out.append(f"| {v} | {f(x['wall'])} | {x['steps']} | {x['newton_per_step']:.2f} | "
                   f"{x['factorizations_per_step']:.2f} | {'—' if ic is None else f'{ic:.6f}'} | {x['status']} |")
    out.append("")
    if key == "threads":
        asm = r.get("assembly_12417")
        if asm:
            out += ["One order-2 assembly at 12417 vertices: "
                    + ", ".join(f"{f(med(a['order2']))} s on {th} thread(s)" for th, a in asm.items())
                    + "; bitwise the same: " + ("yes" if r.get("assembly_bitwise_equal") else "no") + ".", ""]
        else:
            out += ["One assembly on 1 and 2 threads: " + NOT_MEASURED + ".", ""]
    return out


def cnr(path) -> list[str]:
    r = path.get("cnr")
    out = ["## MKL's reproducible mode", ""]
    if not r:
        return out + missing("python -m benchmarks.bench_path --only cnr")
    out += ["Numeric factorisation of flat_normal's Hessian at a fixed state by fresh PARDISO solvers, with "
            "`MKL_CBWR=AUTO` (MKL's reproducible mode, what photoshell sets) and `MKL_CBWR=OFF`; the solves of "
            "the repeats compared bitwise.", "",
            "| MKL_CBWR | numeric factorisation (s) | distinct solutions |", "|---|---|---|"]
    out += [f"| {mode} | {f(med(x['numeric']))} | {x['distinct_solutions']} |" for mode, x in r.items()
            if isinstance(x, dict) and "numeric" in x]
    return out + [""]


#: The targets of the continuation round (issue "Continuation as a small toolkit") on this
#: 2-core machine: ``cases/flat_normal.toml`` as written in at most this many seconds, with at
#: most this many factorisations a step and this many units of one factorisation of its Hessian;
TARGET_WALL, TARGET_FACT_PER_STEP, TARGET_UNITS = 60.0, 2.5, 150.0
#: the plain case in at most this many steps; Table 1 (both rows, ``--jobs 2``) in this many s;
TARGET_PLAIN_STEPS, TARGET_TABLE1 = 40, 480.0
#: without pypardiso within this factor of PARDISO's wall time, the same I_c to this;
TARGET_NOMKL, TARGET_SAME_IC = 1.5, 1e-6
#: every sweep member complete, within this factor of its sweep's fastest, the axis this close.
TARGET_SWEEP_RATIO, TARGET_AXIS_DEG = 3.0, 3.0
#: For the many-core estimate: the assembly is coloured (it scales with the cores); MKL's
#: PARDISO on a matrix of this size speeds up by at most this much, whatever the cores
#: (an assumption, not measured here: this machine has 2).
PARDISO_CEILING = 4.0


def _yes(ok) -> str:
    return "—" if ok is None else ("met" if ok else "**not met**")


def targets(path) -> list[str]:
    """The targets against what the default, run, plain, nomkl, sweeps and table1 stages measured."""
    default, run = path.get("default"), path.get("run")
    plain, nomkl, sweeps, t1 = path.get("plain"), path.get("nomkl"), path.get("sweeps"), path.get("table1")
    out = ["## Targets", ""]
    if not any((default, run, plain, nomkl, sweeps, t1)):
        return out + missing("python -m benchmarks.bench_path --only default,run,plain,nomkl,sweeps,table1")
    rows = ["| target | measured | |", "|---|---|---|"]
    unit = None if not run else med(run["factorization"]["first"])
    if default:
        rows.append(f"| `cases/flat_normal.toml` as written in at most {TARGET_WALL:.0f} s | {f(default['wall'])} s "
                    f"| {_yes(default['wall'] <= TARGET_WALL)} |")
        rows.append(f"| ... at most {TARGET_FACT_PER_STEP:g} factorisations a step | "
                    f"{default['factorizations_per_step']:.2f} ({default['totals']['factorizations']:.0f} in "
                    f"{default['steps']} steps) | {_yes(default['factorizations_per_step'] <= TARGET_FACT_PER_STEP)} |")
        if unit:
            units = default["wall"] / unit
            rows.append(f"| ... at most {TARGET_UNITS:.0f} units of one factorisation of its Hessian "
                        f"({f(unit)} s, the run stage's) | {units:.0f} | {_yes(units <= TARGET_UNITS)} |")
    if run:
        rows.append(f"| the same steps to the same numbers in repeated runs (nu = 0.3) | {run['repeats']} runs: "
                    f"{'bitwise equal' if run['reproducible'] else 'different'} | {_yes(run['reproducible'])} |")
    if plain:
        rows.append(f"| the plain case (1000 vertices, I from 0 to 0.5, keyframes only) in at most "
                    f"{TARGET_PLAIN_STEPS} steps | {plain['steps']} steps, {f(plain['wall'])} s, "
                    f"{plain['totals']['factorizations']:.0f} factorisations | {_yes(plain['steps'] <= TARGET_PLAIN_STEPS)} |")
    if nomkl:
        ratio = med(nomkl["ratio"])
        ics = [(p["kvxopt"]["critical_intensity"], p["pardiso"]["critical_intensity"]) for p in nomkl["pairs"]]
        dic = max(abs(a - b) for a, b in ics if a is not None and b is not None)
        rows.append(f"| without pypardiso (kvxopt, `auto`'s choice then) within {TARGET_NOMKL:g} times PARDISO's "
                    f"wall time | {ratio:.2f} ({len(nomkl['pairs'])} pair(s)) | {_yes(ratio <= TARGET_NOMKL)} |")
        rows.append(f"| ... the same I_c to {TARGET_SAME_IC:g} | {dic:.1e} apart | {_yes(dic <= TARGET_SAME_IC)} |")
    if sweeps:
        for name, r in sweeps.items():
            if not isinstance(r, dict) or "members" not in r:
                continue
            ms = r["members"]
            done = all(m["status"] == "complete" for m in ms)
            ratio = max((m["ratio_to_fastest"] or 0.0) for m in ms) if done else None
            errs = [abs(m["tracking_error_deg"]) for m in ms if m.get("tracking_error_deg") is not None]
            worst = max(errs) if errs else None
            ok = done and ratio <= TARGET_SWEEP_RATIO and worst is not None and worst <= TARGET_AXIS_DEG
            rows.append(f"| `{name}`: every member complete, within {TARGET_SWEEP_RATIO:g}x of the fastest, "
                        f"the axis within {TARGET_AXIS_DEG:g} deg of the light | "
                        f"{sum(m['status'] == 'complete' for m in ms)}/{len(ms)} complete"
                        + ("" if ratio is None else f", slowest {ratio:.1f}x")
                        + ("" if worst is None else f", axis up to {worst:.1f} deg") + f" | {_yes(ok)} |")
    if t1:
        rows.append(f"| Table 1, both rows at 12417 vertices with `--jobs 2`, in at most {TARGET_TABLE1 / 60:.0f} min | "
                    f"{t1['wall_total'] / 60:.1f} min | {_yes(t1['wall_total'] <= TARGET_TABLE1)} |")
    out += rows + [""] + floor(path)
    if nomkl:
        out += ["**Without pypardiso.** kvxopt's CHOLMOD factorises a positive definite Hessian about as fast as "
                "PARDISO; an indefinite one (the steps around the critical point, the constrained branch, the "
                "minimiser's trial shifts) fails the Cholesky and falls back on SciPy's SuperLU, several "
                "times slower (`python -m benchmarks.bench_linear --matrix shell`, "
                "benchmarks/results/linear_shell.json). That fallback is the gap to the target.", ""]
    if t1:
        out += ["**Table 1.** Each member follows the symmetric path at the paper's schedule step "
                "(`light.max_step = light.step`, as the rows set it) to its critical point, locates it and stops "
                "at the split: the quiet eigenpairs and the larger default step do not apply before a critical "
                "point, so nothing this round changed makes it cheaper, and its cost is the path's own, step "
                "by step. Compare it with earlier pages only on the same machine (the provenance lines above).",
                ""]
    if sweeps:
        out += sweep_table(sweeps)
    if t1:
        out += table1(t1)
    if run:
        out += many_cores(_mid(run["runs"]))
    return out


def floor(path) -> list[str]:
    """Why the case as written costs what it costs: its factorisations by kind of step, and the
    wall time that many Newton iterations cannot go below."""
    d, run = path.get("default"), path.get("run")
    if not d or "per_step" not in d:
        return []
    steps = d["per_step"]
    n, tot = len(steps), d["totals"]
    big = max(steps, key=lambda x: x[2])
    rest = [x for x in steps if x is not big]
    newton_rest = sum(x[1] for x in rest) / len(rest)
    fact_rest = sum(x[2] for x in rest) / len(rest)
    quiet = sum(1 for x in steps if not x[3])
    per_it = (tot["time_assembly"] + tot["time_factorization"]) / max(tot["newton_iterations"], 1)
    out = ["### Where the case as written stands", "",
           f"Of its {tot['factorizations']:.0f} factorisations, {big[2]} are the one step at I = {big[0]:.4g} that "
           f"locates the critical point (its {big[1]} Newton iterations, the constrained symmetric branch and the "
           f"bisection's solves). The other {n - 1} steps take {newton_rest:.2f} Newton iterations and "
           f"{fact_rest:.2f} factorisations each: one a Newton iteration (`solver.reuse = \"exact\"`: a factorisation "
           "kept from the last step, `\"first\"` or `\"chord\"`, costs more iterations and cuts than it saves, "
           "see the reuse section) and one for the settled state, whose inertia, eigenpairs and tangent share it. "
           f"{quiet} of the {n} steps went without their eigenpairs (docs/guide/stability.md, \"Where the eigenpairs are "
           "left out\").", "",
           f"At 2.5 factorisations a step, a step may take 1.5 Newton iterations. The Hermite predictor's steps take "
           f"{newton_rest:.1f}: the target asks for a corrector that converges in about half the iterations it "
           f"takes now (a step that costs one factorisation would need a quasi-Newton or a chord corrector that "
           f"converges as fast as the exact one, which the reuse variants measured here do not). One Newton "
           f"iteration (its assembly and factorisation) costs {f(per_it)} s here, so the run's "
           f"{tot['newton_iterations']:.0f} iterations alone take {f(per_it * tot['newton_iterations'])} s "
           f"against the {TARGET_WALL:.0f} s target.", ""]
    return out


def sweep_table(sweeps) -> list[str]:
    """Each sweep member: status, wall time, its ratio to the fastest, the axis from the light."""
    out = ["| sweep | member | status | wall (s) | x fastest | steps | axis from the light (deg) |",
           "|---|---|---|---|---|---|---|"]
    for name, r in sweeps.items():
        if not isinstance(r, dict) or "members" not in r:
            continue
        for m in r["members"]:
            err, ratio = m.get("tracking_error_deg"), m.get("ratio_to_fastest")
            out.append(f"| `{r['command']}` | {m['member']} | {m['status']} | {f(m.get('wall_time', float('nan')))} | "
                       f"{'—' if ratio is None else f'{ratio:.1f}'} | {m.get('steps', '—')} | "
                       f"{'—' if err is None else f'{err:.1f}'} |")
    out.append("")
    slow = [(name, m) for name, r in sweeps.items() if isinstance(r, dict) and "members" in r for m in r["members"]
            if m["status"] != "complete" or (m.get("ratio_to_fastest") or 0.0) > TARGET_SWEEP_RATIO]
    if slow:
        stop = next((r.get("stopped_after") for r in sweeps.values() if isinstance(r, dict)), None)
        out += [("A sweep still running after " + (f"{stop:.0f} s" if stop else "its time limit")
                 + " is stopped (SIGTERM: its running members end `interrupted`, resumable). ")
                + "The slow members: " + "; ".join(
                    f"`{name}` {m['member']} ({m['status']}, " + (f"at I = {m['last_intensity']:.4g}, "
                                                                  if m.get("last_intensity") is not None else "")
                    + ("" if m.get("tracking_error_deg") is None else f"axis {m['tracking_error_deg']:.1f} deg from the light, ")
                    + f"{m.get('steps', '?')} steps)" for name, m in slow) + ". "
                + "Each crawls where its buckled cone must turn toward the lamp: the cone's orientation is a "
                  "nearly neutral mode of the lattice mesh, of slightly negative eigenvalue, and the residual "
                  "along it stays just above the tolerance, so Newton fails at step after step, the "
                  "minimiser then accepts the state with that mode left neutral (docs/guide/stability.md, \"Neutral "
                  "modes\") and the step cannot grow. The cone does not turn in those steps; the valley walk, "
                  "which would turn it, starts only above 100 times the tolerance.", ""]
    return out


def _member(m) -> str:
    ic = m["critical_intensity"]
    return f"{m['member']}: {'—' if ic is None else f'{ic:.5f}'} ({m['wall_time']:.0f} s)"


def table1(t1) -> list[str]:
    """The two Table 1 sweeps: wall time and each member's critical intensity."""
    out = ["| sweep | wall | members: critical intensity (wall time of the run) |", "|---|---|---|"]
    for r in t1.values():
        if isinstance(r, dict) and "members" in r:
            out.append(f"| `{r['command']}` | {r['wall'] / 60:.1f} min | {', '.join(map(_member, r['members']))} |")
    return out + [""]


def many_cores(facts) -> list[str]:
    """An estimate for more cores from the run's own time shares (module constants say how)."""
    tot, wall = facts["totals"], facts["wall"]
    threads = facts.get("threads") or 2
    # disjoint by construction (time_stability overlaps the other accounts, STABILITY_LABEL): the rest is
    # the line search and what lies outside the steps, the PARDISO-bound part whatever else is left
    asm = tot.get("time_assembly", 0.0)
    rest = tot.get("time_line_search", 0.0) + (wall - tot["wall_time"])
    linear = wall - asm - rest
    est = {}
    for cores in (16,):
        gain = min(PARDISO_CEILING, cores) / min(PARDISO_CEILING, threads)
        est[cores] = asm * threads / cores + linear / gain + rest
    return [f"**On more cores** (an estimate, not a measurement): of the median run's {f(wall)} s on {threads} "
            f"threads, {f(asm)} s were assembly, which is coloured and scales with the cores, {f(linear)} s "
            f"the rest of the steps (factorisations, solves and the eigensolver), which lean on PARDISO (taken to gain at most "
            f"{PARDISO_CEILING:g} times over one thread, whatever the cores), and {f(rest)} s the line search "
            f"and what lies outside the steps (Python, output, set-up), which does not scale. On 16 cores that gives about "
            f"{f(est[16], 2)} s.", ""]


def stage_provenance(path) -> list[str]:
    """Which invocation measured each stage of path.json, and whether they all ran one code."""
    stages = {k: v["measured"] for k, v in path.items() if isinstance(v, dict) and "measured" in v}
    if not stages:
        return []
    out = ["  Its stages, by the invocation that measured them (time, commit, load at its start):"]
    groups: dict = {}
    for name, m in stages.items():
        git = m.get("git") or {}
        key = (m["command"], m["timestamp"], (git.get("commit") or "")[:10], bool(git.get("modified")),
               tuple(m.get("load_average_start") or ()))
        groups.setdefault(key, []).append(name)
    for (command, stamp, commit, dirty, load_avg), names in groups.items():
        out.append(f"  * {', '.join(f'`{n}`' for n in names)}: `{command}`, {stamp}, commit `{commit}`"
                   + (" with uncommitted changes" if dirty else "")
                   + (f", load average {load_avg[0]:.1f}" if load_avg else "") + ".")
    digests = {m.get("source_digest") for m in stages.values()}
    old = [k for k, v in path.items() if isinstance(v, dict) and "stage_seconds" in v and "measured" not in v]
    out.append("  " + ("All of them on one source (the same `photoshell_cli` digest)." if len(digests) == 1
                       else f"**They ran on {len(digests)} different sources.**")
               + ("" if not old else f" Stages of an earlier version of this script (no record of their own, "
                  f"measured at the file's header or before): {', '.join(f'`{k}`' for k in old)}."))
    return out


def measured(eng, lin, path) -> str:
    """The block ``performance:measured`` of docs/report/performance.md: every table of the
    engine's, the linear solvers' and the path's results."""
    out = targets(path) + default_run(path) + against(path) + paper_run(path)
    out += startup(eng) + assembly(eng) + factorisation(eng, lin)
    out += variants(path, "reuse", "Factorisation reuse in Newton (`solver.reuse`)", "each value on the small mesh")
    out += variants(path, "eigen", "Eigensolver of the stability check (`solver.eigensolver`)",
                    "each value on the small mesh")
    out += variants(path, "threads", "Threads (`solver.threads`)", "each value on the small mesh")
    out += cnr(path)
    return "\n".join(out).rstrip() + "\n"


def provenance_block(eng, lin, path) -> str:
    """The block ``performance:provenance`` (the page's foot): which invocation measured what."""
    return "\n".join([provenance("engine", eng), provenance("linear", lin), provenance("path", path),
                      *stage_provenance(path)])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--results", type=Path, default=RESULTS, help="the folder of the JSON files")
    ap.add_argument("--out", type=Path, default=C.REPORT / "performance.md")
    args = ap.parse_args(argv)
    results = load(args.results, "engine"), load(args.results, "linear"), load(args.results, "path")
    # blocks of a hand-written page: the other scripts' blocks and the prose stay as they are
    C.splice(args.out, "performance:measured", measured(*results), "benchmarks/render_performance.py")
    C.splice(args.out, "performance:provenance", provenance_block(*results), "benchmarks/render_performance.py")
    print(f"wrote the performance:measured and performance:provenance blocks of {C.rel(args.out)}",
          file=sys.stderr)


if __name__ == "__main__":
    sys.exit(main())
