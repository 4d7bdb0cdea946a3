"""Render docs/performance.md from the benchmark results in benchmarks/results/.

    python benchmarks/bench_engine.py --skip-run              # -> results/engine.json
    python benchmarks/bench_engine.py --only run --out benchmarks/results/engine_run.json
    python benchmarks/bench_linear.py                         # -> results/linear.json
    python benchmarks/render_performance.py                   # -> docs/performance.md

Every number on the page is read from those JSON files; nothing is typed in.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
RES = ROOT / "benchmarks" / "results"


def med(d):
    return d["median"] if isinstance(d, dict) else d


def f(x, digits=3):
    return f"{x:.{digits}g}"


def main():
    eng = json.loads((RES / "engine.json").read_text())
    run = json.loads((RES / "engine_run.json").read_text()) if (RES / "engine_run.json").exists() else None
    lin = json.loads((RES / "linear.json").read_text()) if (RES / "linear.json").exists() else None
    m = eng["machine"]
    v = m["versions"]
    out = []
    w = out.append
    w("# Performance")
    w("")
    w("Measured by the scripts in `benchmarks/` (see benchmarks/README.md for what each stage")
    w("does); this page is generated from their JSON by `python benchmarks/render_performance.py`.")
    w("")
    w(f"Machine: {m['cpu']}, {m['cores']} cores ({m['platform']}), Python {m['python']}, numpy "
      f"{v.get('numpy')}, scipy {v.get('scipy')}, numba {v.get('numba')}, MKL {v.get('mkl')} "
      f"(pypardiso {v.get('pypardiso')}). The machine is shared and was busy: load average "
      f"{eng['load_average_start'][0]:.1f} at the start of the engine benchmark "
      f"({eng['timestamp']}). Times are medians of {eng['repeat']} repetitions unless stated; "
      "expect them to scatter by tens of percent.")
    w("")
    st = eng["startup"]
    w("## Start-up")
    w("")
    w("| what | median (s) |")
    w("|---|---|")
    w(f"| `photoshell --help` (fresh process; bare `python -c pass`: {f(med(st['python_bare_start']))}) | "
      f"{f(med(st['help_wall']['median'] if isinstance(st['help_wall'], dict) else st['help_wall']))} |")
    w(f"| first kernel compile: build a model and evaluate energy, gradient, Hessian (empty numba cache) | "
      f"{f(med(st['evaluate_cold']['wall']))} |")
    w(f"| the same with the cache filled (warm) | {f(med(st['evaluate_warm']['wall']))} |")
    w(f"| a tiny `photoshell run` end to end, cold cache | {f(med(st['tiny_run_cold']['wall']))} |")
    w(f"| the same, warm cache | {f(med(st['tiny_run_warm']['wall']))} |")
    w("")
    w(f"Importing the CLI imports none of numba, scipy, meshio, h5py or numpy "
      f"(`numba_imported_by_cli_main = {str(st['numba_imported_by_cli_main']).lower()}`): `--help` is instant. "
      f"A cold cache ends with {st['evaluate_cold']['numba_cache_after']['index_files']} compiled functions. "
      "The cache lives in `NUMBA_CACHE_DIR` (default `~/.cache/photoshell/numba/<version>-<source digest>`); point it at a shared "
      "folder on a cluster so that only the first job compiles.")
    w("")
    a = eng["assembly"]
    mod = eng["model"]
    w(f"## Assembly ({mod['vertices']} vertices, {mod['free_unknowns']} free unknowns, "
      f"Hessian nnz {mod['hessian_nnz']})")
    w("")
    w("| order | evaluate (s) | stretching kernel | bending kernel | rest |")
    w("|---|---|---|---|---|")
    for k, label in (("order0", "energy"), ("order1", "+ gradient"), ("order2", "+ Hessian")):
        r = a[k]
        w(f"| {label} | {f(med(r['evaluate']))} | {f(med(r['assemble_stretching']))} | "
          f"{f(med(r['assemble_bending']))} | {f(med(r['other']))} |")
    w("")
    w("The kernels scatter straight into a CSR pattern built once per mesh (no COO triplets). "
      "The target of 0.1 s for a full assembly is not met yet: the 18-unknown bending kernel "
      "takes about 5 us per element; see the closing notes of the engine issue.")
    w("")
    L = eng["linear"]
    w(f"## Sparse factorisation of the real Hessian (n = {L['matrix']['n']}, nnz = {L['matrix']['nnz']})")
    w("")
    w("| backend | first factorisation (analysis + numeric) | numeric refactorisation | solve | inertia (+, -, 0) |")
    w("|---|---|---|---|---|")
    for name in ("pardiso", "superlu", "cholmod"):
        r = L.get(name)
        if not isinstance(r, dict) or "first_factorize" not in r:
            continue
        w(f"| {name} | {f(med(r['first_factorize']))} | {f(med(r['numeric_factorize']))} | "
          f"{f(med(r['solve']))} | {tuple(r['inertia'])} |")
    w("")
    w("PARDISO (symmetric indefinite, the analysis done once per mesh and reused) is the default "
      "(`solver.linear = \"auto\"`) wherever pypardiso installs; SuperLU (with `MMD_AT_PLUS_A`, no "
      "pivoting, symmetric mode) is the fallback and cannot reuse its analysis through SciPy. "
      "Both give the inertia that the stability check needs. CHOLMOD is supported when "
      "scikit-sparse is installed (positive definite matrices only); it was not installable here.")
    if lin is not None:
        w("")
        w(f"On the synthetic bending-like matrix of `bench_linear.py` ({lin['matrix']['unknowns']} unknowns):")
        w("")
        w("| backend | matrix | first | numeric | solve |")
        w("|---|---|---|---|---|")
        for r in lin["results"]:
            for kind in ("spd", "indef"):
                x = r.get(kind)
                if isinstance(x, dict) and "first_factorize" in x:
                    w(f"| {r['label']} | {kind} | {f(x['first_factorize'])} | {f(x['numeric_factorize'])} | "
                      f"{f(x['solve'])} |")
    n = eng["newton"]
    w("")
    w(f"## One load step (I = {n['from_intensity']} -> {n['to_intensity']}, psi = {n['psi']})")
    w("")
    t = n["timings"]
    w(f"{n['iterations']} Newton iterations with {n['factorizations']} factorisations (the rest reuse one), "
      f"{f(med(n['wall']))} s: assembly {f(med(t['assembly']))} s, factorisation "
      f"{f(med(t['factorization']))} s, solves {f(med(t['solve']))} s, line search "
      f"{f(med(t['line_search']))} s.")
    if run is not None:
        meta = run
        run = run["run"]
        run["nodes"] = meta["nodes"]
        run["timestamp"] = meta["timestamp"]
        run["load_average_start"] = meta["load_average_start"]
        r = run["median_run"]
        s = r["step_sums"]
        tot = r["summary_wall_time"]
        w("")
        w(f"## The whole run: `cases/flat_normal.toml` ({run['nodes']} nodes)")
        w("")
        w(f"`{run['command']}`, measured {run.get('timestamp', '')} with load average "
          f"{run['load_average_start'][0]:.1f}: **{f(r['wall'])} s** for {r['steps']} load steps, "
          f"{s['newton_iterations']} Newton iterations, {s['factorizations']} factorisations, "
          f"{s['step_cuts']} step cuts, backend {r['backend']}.")
        w("")
        w("| where the time goes | s | share |")
        w("|---|---|---|")
        for k in ("time_assembly", "time_factorization", "time_solve", "time_line_search"):
            w(f"| {k[5:].replace('_', ' ')} | {f(s[k])} | {100 * s[k] / tot:.0f} % |")
        rest = tot - sum(s[k] for k in ("time_assembly", "time_factorization", "time_solve", "time_line_search"))
        w(f"| output, fields, bookkeeping | {f(rest)} | {100 * rest / tot:.0f} % |")
        w("")
        w("The target of a whole run under 60 s is not met. Per step the run pays one factorisation "
          "for the stability check (the inertia at the converged state, which also starts the next "
          "step's chord iterations) and two or three more inside Newton, because the post-buckling "
          "cylinder has a soft mode that slows chord iterations. The steps through the buckle are the "
          "dearest (shifted factorisations, negative-curvature steps, step cuts). Multi-threaded "
          "PARDISO is not bitwise reproducible, so the adaptive step sequence, and with it the step "
          "count and the run time, varies between runs of the same case; the end state does not "
          "(docs/validation.md).")
    (ROOT / "docs" / "performance.md").write_text("\n".join(out) + "\n")
    print("\n".join(out))


if __name__ == "__main__":
    sys.exit(main())
