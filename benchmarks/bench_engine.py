"""Benchmark of the photoshell engine: start-up, kernel compilation, assembly, linear solves.

Measures whatever the installed code does when it is run (no kernel is
re-implemented here). Stages (all on the ``cases/flat_normal.toml`` model with
``mesh.nodes = --nodes``, light psi = 30 deg unless said otherwise):

1. startup    ``photoshell --help`` wall time in a fresh process; whether
              importing ``photoshell_cli.cli.main`` imports numba; cold and warm
              kernel compilation (fresh / filled ``NUMBA_CACHE_DIR``) of a small
              model's ``evaluate(u, light, 2)`` and of a tiny ``photoshell run``.
2. assembly   ``model.evaluate(u, light, order)`` for order 0, 1, 2 at a fixed
              deformed state, and the time spent inside the face kernels
              (``shell.assembly.assemble``: stretching and bending in one pass)
              during those calls.
3. linear     per backend: first factorisation (solver construction, analysis and
              numeric), a later numeric factorisation, one solve, inertia, on the
              real Hessian of that state.

Newton steps and whole runs are ``bench_path.py``'s subject. Every timing is the
median of ``--repeat`` runs (the samples are in the JSON).

    python -m benchmarks.bench_engine [--nodes 12417] [--repeat 7]
           [--only startup,assembly,linear] [--backends pardiso,superlu]
           [--out benchmarks/results/engine.json]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
import traceback
from pathlib import Path

import numpy as np

from benchmarks import RESULTS
from studies import lab as C

CASE = C.FLAT_NORMAL
STAGES = ("startup", "assembly", "linear")
PSI = 30.0           # light direction of stages 2-3 (deg; oblique: no symmetric buckling)
INTENSITY = 0.5      # light intensity of the assembly / linear-solve state
SMALL_NODES = 300    # disc of the compile benchmark
#: The functions of ``photoshell_cli.shell.assembly`` whose time inside ``evaluate`` is reported.
PART_NAMES = ("assemble",)


# ------------------------------------------------------------------ small helpers
def run_timed(cmd, env=None):
    """Run ``cmd`` (list) from the repository root; (wall seconds, stdout). Raises on failure."""
    t0 = time.perf_counter()
    p = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=C.ROOT)
    wall = time.perf_counter() - t0
    if p.returncode != 0:
        raise RuntimeError(f"{C.shown(cmd)} failed ({p.returncode}):\n{p.stderr[-3000:]}")
    return wall, p.stdout


# ------------------------------------------------------------------ model set-up
def case_model(nodes, overrides=()):
    """The ShellModel ``photoshell run`` builds for flat_normal.toml at ``nodes`` vertices."""
    from photoshell_cli.case import load_case
    from photoshell_cli.mesh.build import build_mesh
    from photoshell_cli.run import build_model

    case = load_case(C.ROOT / CASE, [f"mesh.nodes={nodes}", *overrides])
    vertices, triangles = build_mesh(case)
    return case, build_model(case, vertices, triangles)


def deformed_state(model):
    """A smooth, fixed deformation (free unknowns): a shallow bowl with a twist, drawn in."""
    X = model.vertices[model.free_vertices]
    x, y = X[:, 0], X[:, 1]
    r2 = x * x + y * y
    U = np.stack([-0.002 * x * r2, -0.002 * y * r2, 0.05 * r2 + 0.02 * x * y], axis=1)
    return U.ravel()


def the_light():
    from photoshell_cli.shell.light import Light

    return Light.of(INTENSITY, PSI, 0.0)


# ------------------------------------------------------------------ 1. start-up
def compile_worker():
    """Child process: import, build a small model, evaluate(u, light, 2) once with light on."""
    t0 = time.perf_counter()
    import photoshell_cli.shell.model  # noqa: F401  (imports numba and the kernels)
    t1 = time.perf_counter()
    _, model = case_model(SMALL_NODES)
    t2 = time.perf_counter()
    model.evaluate(deformed_state(model), the_light(), 2)
    t3 = time.perf_counter()
    print(json.dumps({"import": t1 - t0, "build_model": t2 - t1, "evaluate_order2": t3 - t2}))


def cache_files(folder):
    return {"index_files": len(list(Path(folder).rglob("*.nbi"))),
            "object_files": len(list(Path(folder).rglob("*.nbc")))}


def bench_startup(repeat):
    env0 = dict(os.environ)
    help_wall = [run_timed(C.photoshell_command() + ["--help"], env0)[0] for _ in range(repeat)]
    python_wall = [run_timed([sys.executable, "-c", "pass"], env0)[0] for _ in range(repeat)]
    probe = ("import json, sys, photoshell_cli.cli.main; "
             "print(json.dumps({m: m in sys.modules for m in ('numba', 'scipy', 'meshio', 'h5py', 'numpy')}))")
    imported = json.loads(run_timed([sys.executable, "-c", probe], env0)[1])

    out = {"help_wall": C.summarize(help_wall), "python_bare_start": C.summarize(python_wall),
           "cli_main_imports": imported, "numba_imported_by_cli_main": imported["numba"]}
    with tempfile.TemporaryDirectory(prefix="bench_engine_") as tmp:
        commands = {"evaluate": [sys.executable, "-m", "benchmarks.bench_engine", "--worker-compile"],
                    "tiny_run": C.photoshell_command() + C.run_args(CASE, Path(tmp) / "tiny_run", C.TINY_RUN_SET)}
        for label, cmd in commands.items():
            for phase in ("cold", "warm"):
                walls, inner = [], []
                for k in range(3):
                    if phase == "cold":   # a new, empty cache every time
                        cache = Path(tmp) / f"cache_{label}_{k}"
                        cache.mkdir()
                    wall, stdout = run_timed(cmd, dict(env0, NUMBA_CACHE_DIR=str(cache)))
                    walls.append(wall)
                    if label == "evaluate":
                        inner.append(json.loads(stdout.strip().splitlines()[-1]))
                entry = {"wall": C.summarize(walls)}
                if inner:
                    entry["inside"] = {k: C.summarize([d[k] for d in inner]) for k in inner[0]}
                if phase == "cold":
                    entry["numba_cache_after"] = cache_files(cache)
                out[f"{label}_{phase}"] = entry
    out["tiny_run_command"] = C.shown(["photoshell", *C.run_args(CASE, "<tmp>", C.TINY_RUN_SET)])
    return out


# ------------------------------------------------------------------ 2. assembly
class PartTimer:
    """Wraps functions of ``photoshell_cli.shell.assembly`` that ``model.evaluate`` calls,
    timing each call.

    The wrapped function is whatever the module holds at run time, called with the
    arguments ``evaluate`` passes, so this measures the parts exactly as ``evaluate`` uses
    them (and records 0 calls if it no longer calls them).
    """

    def __init__(self, names):
        from photoshell_cli.shell import assembly

        self.module = assembly
        self.names = [n for n in names if hasattr(assembly, n)]
        self.times = {n: [] for n in names}
        self._saved = []

    def __enter__(self):
        for name in self.names:
            orig = getattr(self.module, name)
            self._saved.append((name, orig))
            setattr(self.module, name, self._wrap(name, orig))
        return self

    def _wrap(self, name, fn):
        def timed(*a, **kw):
            t0 = time.perf_counter()
            try:
                return fn(*a, **kw)
            finally:
                self.times[name].append(time.perf_counter() - t0)
        return timed

    def __exit__(self, *exc):
        for name, orig in self._saved:
            setattr(self.module, name, orig)


def bench_assembly(model, u, light, repeat):
    for order in (0, 1, 2):                       # compile / load the specialisations
        model.evaluate(u, light, order)
    out = {}
    for order in (0, 1, 2):
        walls = []
        with PartTimer(PART_NAMES) as parts:
            for _ in range(repeat):
                t0 = time.perf_counter()
                model.evaluate(u, light, order)
                walls.append(time.perf_counter() - t0)
        entry = {"evaluate": C.summarize(walls)}
        inside = np.zeros(repeat)
        for name, t in parts.times.items():
            if len(t) % repeat:
                raise RuntimeError(f"{name}: {len(t)} calls in {repeat} evaluations")
            per_eval = np.reshape(t, (repeat, -1)).sum(axis=1) if t else None
            entry[name] = None if per_eval is None else C.summarize(list(per_eval))
            inside += 0.0 if per_eval is None else per_eval
        # the rest of evaluate (allocations, displacement, energies, springs), per evaluation
        entry["other"] = C.summarize(list(np.array(walls) - inside))
        out[f"order{order}"] = entry
    ev = model.evaluate(u, light, 2)
    out["state"] = {"energy": ev.energy, **{k: v for k, v in ev.parts.items()},
                    "gradient_norm": float(np.linalg.norm(ev.gradient))}
    return out


# ------------------------------------------------------------------ 3. linear solves
def bench_linear(model, u, light, backends, repeat):
    from photoshell_cli.solvers import linear

    ev = model.evaluate(u, light, 2)
    data, rhs = ev.hessian, -ev.gradient
    pattern = model.hessian_pattern
    A = model.hessian_matrix(data)
    available = linear.available_backends()
    out = {"matrix": {"n": int(pattern.shape[0]), "nnz": int(pattern.nnz)}}
    for name in backends:
        if name not in available:
            out[name] = {"skipped": f"not available (available: {available})"}
            continue
        t_make, t_first, t_num, t_solve = [], [], [], []
        for _ in range(repeat):
            t0 = time.perf_counter()
            solver = linear.make_solver(name, pattern)
            t1 = time.perf_counter()
            solver.factorize(data)
            t2 = time.perf_counter()
            solver.factorize(data)
            t3 = time.perf_counter()
            x = solver.solve(rhs)
            t4 = time.perf_counter()
            t_make.append(t1 - t0)
            t_first.append(t2 - t0)
            t_num.append(t3 - t2)
            t_solve.append(t4 - t3)
            inertia = solver.inertia()
            extra = {}
            if name == "pardiso":
                extra = {"mkl_threads": linear.get_mkl_threads(), "nnz_factor": solver.nnz_factor,
                         "perturbed_pivots": solver.n_perturbed_pivots}
            solver.close()
        out[name] = {"construct": C.summarize(t_make), "first_factorize": C.summarize(t_first),
                     "numeric_factorize": C.summarize(t_num), "solve": C.summarize(t_solve),
                     "inertia": list(inertia) if inertia else None,
                     "residual": float(np.linalg.norm(A @ x - rhs) / np.linalg.norm(rhs)), **extra}
    return out


# ------------------------------------------------------------------ report
def fmt(x, digits=3):
    return "-" if x is None else f"{x:.{digits}f}"


def med(d):
    return None if not d else d["median"]


def parts_of(entry) -> list[str]:
    """The timed parts of an assembly entry (older results name other functions)."""
    return [k for k in entry if k not in ("evaluate", "other")]


def print_report(rep):
    print(f"\n## photoshell engine benchmark\n\n{C.machine_line(rep['machine'])}; times are medians of "
          f"{rep['repeat']} repetitions unless said otherwise; load average "
          f"{rep['load_average_start'][0]:.1f} at the start\n")
    r = rep.get("startup")
    if r:
        print("### start-up (s)\n\n| what | median |\n|---|---|")
        print(f"| `photoshell --help` (fresh process) | {fmt(med(r['help_wall']))} |")
        print(f"| bare `python -c pass` | {fmt(med(r['python_bare_start']))} |")
        print(f"| numba imported by `photoshell_cli.cli.main` | {r['numba_imported_by_cli_main']} |\n")
        print("| compile benchmark (median of 3) | cold cache (s) | warm cache (s) | cold / warm |")
        print("|---|---|---|---|")
        for label, text in (("evaluate", f"process: import + model ({SMALL_NODES} nodes) + evaluate(u, light, 2)"),
                            ("tiny_run", "`photoshell run`, 200 nodes, 3 steps")):
            c, w = med(r[f"{label}_cold"]["wall"]), med(r[f"{label}_warm"]["wall"])
            print(f"| {text} | {fmt(c)} | {fmt(w)} | {c / w:.1f} |")
        c, w = r["evaluate_cold"]["inside"], r["evaluate_warm"]["inside"]
        for k in c:
            print(f"| &nbsp; inside: {k} | {fmt(med(c[k]))} | {fmt(med(w[k]))} | "
                  f"{med(c[k]) / med(w[k]):.1f} |")
        print()
    r = rep.get("assembly")
    if r:
        names = parts_of(r["order0"])
        print(f"### assembly, {rep['model']['free_unknowns']} unknowns (ms)\n")
        print("| order | evaluate | " + " | ".join(names) + " | other | vs order 0 |")
        print("|---|---|" + "---|" * len(names) + "---|---|")
        base = med(r["order0"]["evaluate"])
        for order in (0, 1, 2):
            e = r[f"order{order}"]
            tot = med(e["evaluate"])
            cells = [fmt(med(e[n]) and 1e3 * med(e[n]), 1) for n in names]
            print(f"| {order} | {fmt(1e3 * tot, 1)} | " + " | ".join(cells)
                  + f" | {fmt(1e3 * med(e['other']), 1)} | {tot / base:.2f} |")
        print()
    r = rep.get("linear")
    if r:
        print(f"### linear solves, real Hessian (n {r['matrix']['n']}, nnz {r['matrix']['nnz']}) (s)\n")
        print("| backend | first factorize (incl. construct) | construct | numeric factorize | solve "
              "| inertia (+,-,0) | rel. residual |")
        print("|---|---|---|---|---|---|---|")
        for name, e in r.items():
            if name == "matrix":
                continue
            if "skipped" in e:
                print(f"| {name} | {e['skipped']} | | | | | |")
                continue
            inert = ",".join(map(str, e["inertia"])) if e["inertia"] else "n/a"
            print(f"| {name} | {fmt(med(e['first_factorize']))} | {fmt(med(e['construct']))} "
                  f"| {fmt(med(e['numeric_factorize']))} "
                  f"| {fmt(med(e['solve']), 4)} | {inert} | {e['residual']:.1e} |")
        print()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nodes", type=int, default=12417)
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--out", type=Path, default=RESULTS / "engine.json")
    ap.add_argument("--only", default=",".join(STAGES), help="comma list of stages to run")
    ap.add_argument("--backends", default="pardiso,superlu")
    ap.add_argument("--worker-compile", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker_compile:
        return compile_worker()
    stages = [s for s in args.only.split(",") if s]
    unknown = set(stages) - set(STAGES)
    if unknown:
        ap.error(f"unknown stage(s) {sorted(unknown)}; choose from {STAGES}")

    rep = {**C.record("engine"), "nodes": args.nodes, "repeat": args.repeat, "stages": stages}

    def stage(name, fn, *a):
        print(f"[{time.strftime('%H:%M:%S')}] {name} ...", file=sys.stderr, flush=True)
        t0 = time.perf_counter()
        try:
            rep[name] = fn(*a)
        except Exception:   # the code under test changes: record, go on with the next stage
            rep.setdefault("errors", {})[name] = traceback.format_exc()
            print(rep["errors"][name], file=sys.stderr)
        print(f"    done in {time.perf_counter() - t0:.1f} s", file=sys.stderr, flush=True)

    if "startup" in stages:
        stage("startup", bench_startup, args.repeat)
    if {"assembly", "linear"} & set(stages):
        t0 = time.perf_counter()
        _, model = case_model(args.nodes)
        rep["model"] = {"vertices": len(model.vertices), "triangles": len(model.triangles),
                        "free_unknowns": model.n_dofs, "hessian_nnz": len(model.pattern.indices),
                        "terms": model.terms(), "threads": model.threads,
                        "build_seconds": time.perf_counter() - t0,
                        "state": "deformed_state(): bowl 0.05 r^2 + twist 0.02 x y, draw-in -0.002 r^2 (x, y)",
                        "light": {"intensity": INTENSITY, "psi": PSI, "theta": 0.0}}
        u, light = deformed_state(model), the_light()
        if "assembly" in stages:
            stage("assembly", bench_assembly, model, u, light, args.repeat)
        if "linear" in stages:
            stage("linear", bench_linear, model, u, light, args.backends.split(","), args.repeat)

    rep["source_digest_end"] = C.source_digest()
    if rep["source_digest_end"] != rep["source_digest"]:
        print("warning: photoshell_cli changed while the benchmark ran", file=sys.stderr)
    C.save(args.out, rep)
    print_report(rep)
    for name in rep.get("errors", {}):
        print(f"stage {name} FAILED (traceback in the JSON)")
    print(f"written {C.rel(args.out)}")


if __name__ == "__main__":
    main()
