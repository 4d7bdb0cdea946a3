"""Benchmark of the photoshell engine: start-up, assembly, linear solves, Newton, a whole run.

Measures whatever the installed code does when it is run (no kernel is
re-implemented here). Stages (all on the ``cases/flat_normal.toml`` model with
``mesh.nodes = --nodes``, light psi = 30 deg unless said otherwise):

1. start-up   ``photoshell --help`` wall time in a fresh process; whether
              importing ``photoshell_cli.cli.main`` imports numba; cold and warm
              kernel compilation (fresh / filled ``NUMBA_CACHE_DIR``) of a small
              model's ``evaluate(u, 2)`` and of a tiny ``photoshell run``.
2. assembly   ``model.evaluate(u, order)`` for order 0, 1, 2 at a fixed deformed
              state, and the time spent inside ``assemble_stretching`` /
              ``assemble_bending`` during those calls.
3. linear     per backend: first factorisation (solver construction, analysis and
              numeric), a later numeric factorisation, one solve, inertia, on the
              real Hessian of that state.
4. newton     ``solvers.newton.minimize`` from an equilibrium at intensity I0 to a
              nearby intensity I1 (one load step without the predictor).
5. run        ``photoshell run cases/flat_normal.toml --set mesh.nodes=N`` and the
              per-step time accounts of its ``summary.json``.

Every timing is the median of ``--repeat`` runs (the samples are in the JSON).

    python benchmarks/bench_engine.py [--nodes 12417] [--repeat 7] [--skip-run]
           [--only startup,assembly,linear,newton,run] [--backends pardiso,superlu]
           [--repeat-run] [--out benchmarks/results/engine.json]
"""

from __future__ import annotations

import argparse
import hashlib
import inspect
import json
import os
import platform
import shlex
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import traceback
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
CASE = ROOT / "cases" / "flat_normal.toml"
STAGES = ("startup", "assembly", "linear", "newton", "run")
PSI = 30.0           # light direction of stages 2-4 (deg; oblique: no symmetric buckling)
INTENSITY = 0.5      # light intensity of the assembly / linear-solve state
SMALL_NODES = 300    # disc of the compile benchmark
# the tiny end-to-end run of the compile benchmark: 3 load steps on a 200-vertex disc
TINY_RUN_SET = ["mesh.nodes=200",
                "light.keyframes=[{time=0.0,intensity=0.0,psi=0.0,theta=0.0},"
                "{time=0.005,intensity=0.005,psi=0.0,theta=0.0}]"]
PART_NAMES = ("assemble_stretching", "assemble_bending")
# Newton benchmark: equilibrium at I0, then one load step to I1. At psi = 30 the
# disc snaps near I = 0.040 (the stepper needs ~140 s of step cuts there at
# 12417 nodes), so the default pair stays on the smooth part of the path below it.
NEWTON_INTENSITIES = "0.03,0.033"
PREP_STEP = 0.005


# ------------------------------------------------------------------ small helpers
def summarize(samples):
    """Median, min, max and the raw samples (seconds)."""
    return {"median": statistics.median(samples), "min": min(samples), "max": max(samples),
            "samples": [round(s, 6) for s in samples]}


def run_timed(cmd, env=None):
    """Run ``cmd`` (list); return (wall seconds, stdout). Raises with stderr on failure."""
    t0 = time.perf_counter()
    p = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=ROOT)
    wall = time.perf_counter() - t0
    if p.returncode != 0:
        raise RuntimeError(f"{shlex.join(map(str, cmd))} failed ({p.returncode}):\n{p.stderr[-3000:]}")
    return wall, p.stdout


def photoshell_cmd():
    exe = Path(sys.executable).parent / "photoshell"
    return [str(exe)] if exe.exists() else [shutil.which("photoshell") or "photoshell"]


def source_digest():
    """sha256 of photoshell_cli/**/*.py: which code was measured (it may be edited concurrently)."""
    h = hashlib.sha256()
    for p in sorted((ROOT / "photoshell_cli").rglob("*.py")):
        h.update(p.relative_to(ROOT).as_posix().encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:16]


def git_info():
    def git(*a):
        p = subprocess.run(["git", *a], cwd=ROOT, capture_output=True, text=True)
        return p.stdout.strip() if p.returncode == 0 else None
    status = git("status", "--porcelain")
    return {"commit": git("rev-parse", "HEAD"),
            "modified": status.splitlines() if status else []}


def machine_info():
    from importlib import metadata

    cpu = "?"
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("model name"):
            cpu = line.split(":", 1)[1].strip()
            break
    versions = {}
    for name in ("numpy", "scipy", "numba", "llvmlite", "pypardiso", "mkl", "photoshell"):
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    env = {k: os.environ[k] for k in ("MKL_NUM_THREADS", "OMP_NUM_THREADS", "NUMBA_NUM_THREADS")
           if k in os.environ}
    return {"cpu": cpu, "cores": os.cpu_count(), "platform": platform.platform(),
            "python": platform.python_version(), "versions": versions, "thread_env": env}


# ------------------------------------------------------------------ model set-up
def case_model(nodes, overrides=()):
    """The ShellModel ``photoshell run`` builds for flat_normal.toml at ``nodes`` vertices."""
    from photoshell_cli.case import load_case
    from photoshell_cli.mesh.build import build_mesh
    from photoshell_cli.run import build_model

    case = load_case(CASE, [f"mesh.nodes={nodes}", *overrides])
    vertices, triangles = build_mesh(case)
    return case, build_model(case, vertices, triangles)


def deformed_state(model):
    """A smooth, fixed deformation (free unknowns): a shallow bowl with a twist, drawn in."""
    X = model.vertices[model.free_vertices]
    x, y = X[:, 0], X[:, 1]
    r2 = x * x + y * y
    U = np.stack([-0.002 * x * r2, -0.002 * y * r2, 0.05 * r2 + 0.02 * x * y], axis=1)
    return U.ravel()




def full_pattern(model):
    return model.hessian_matrix(np.ones(len(model.pattern.indices)))


# ------------------------------------------------------------------ 1. start-up
def compile_worker():
    """Child process: import, build a small model, evaluate(u, 2) once with light on."""
    t0 = time.perf_counter()
    import photoshell_cli.model  # noqa: F401  (imports numba and the kernels)
    t1 = time.perf_counter()
    _, model = case_model(SMALL_NODES)
    t2 = time.perf_counter()
    model.set_light(INTENSITY, PSI, 0.0)
    model.evaluate(deformed_state(model), 2)
    t3 = time.perf_counter()
    print(json.dumps({"import": t1 - t0, "build_model": t2 - t1, "evaluate_order2": t3 - t2}))


def cache_files(folder):
    return {"index_files": len(list(Path(folder).rglob("*.nbi"))),
            "object_files": len(list(Path(folder).rglob("*.nbc")))}


def bench_startup(repeat):
    env0 = dict(os.environ)
    help_wall = [run_timed(photoshell_cmd() + ["--help"], env0)[0] for _ in range(repeat)]
    python_wall = [run_timed([sys.executable, "-c", "pass"], env0)[0] for _ in range(repeat)]
    probe = ("import json, sys, photoshell_cli.cli.main; "
             "print(json.dumps({m: m in sys.modules for m in ('numba', 'scipy', 'meshio', 'h5py', 'numpy')}))")
    imported = json.loads(run_timed([sys.executable, "-c", probe], env0)[1])

    out = {"help_wall": summarize(help_wall), "python_bare_start": summarize(python_wall),
           "cli_main_imports": imported, "numba_imported_by_cli_main": imported["numba"]}
    evaluate_cmd = [sys.executable, __file__, "--worker-compile"]
    run_cmd = photoshell_cmd() + ["run", str(CASE), "-q", "--overwrite"]
    for s in TINY_RUN_SET:
        run_cmd += ["--set", s]
    with tempfile.TemporaryDirectory(prefix="bench_engine_") as tmp:
        for label, cmd in (("evaluate", evaluate_cmd), ("tiny_run", run_cmd)):
            for phase in ("cold", "warm"):
                walls, inner = [], []
                for k in range(3):
                    if phase == "cold":   # a new, empty cache every time
                        cache = Path(tmp) / f"cache_{label}_{k}"
                        cache.mkdir()
                    env = dict(env0, NUMBA_CACHE_DIR=str(cache))
                    extra = ["-o", str(Path(tmp) / f"out_{label}")] if label == "tiny_run" else []
                    wall, stdout = run_timed(cmd + extra, env)
                    walls.append(wall)
                    if label == "evaluate":
                        inner.append(json.loads(stdout.strip().splitlines()[-1]))
                entry = {"wall": summarize(walls)}
                if inner:
                    entry["inside"] = {k: summarize([d[k] for d in inner]) for k in inner[0]}
                if phase == "cold":
                    entry["numba_cache_after"] = cache_files(cache)
                out[f"{label}_{phase}"] = entry
    out["tiny_run_command"] = shlex.join(run_cmd + ["-o", "<tmp>"])
    return out


# ------------------------------------------------------------------ 2. assembly
class PartTimer:
    """Wraps the assembly functions that model.evaluate calls, timing each call.

    The wrapped function is whatever ``photoshell_cli.assembly`` holds at run
    time, called with the arguments ``model.evaluate`` passes, so this measures
    the parts exactly as ``evaluate`` uses them (and records 0 calls if it no
    longer calls them).
    """

    def __init__(self, names):
        from photoshell_cli import assembly, model

        self.modules = [m for m in (assembly, model) if any(hasattr(m, n) for n in names)]
        self.names = names
        self.times = {n: [] for n in names}
        self._saved = []

    def __enter__(self):
        for mod in self.modules:
            for name in self.names:
                if hasattr(mod, name):
                    orig = getattr(mod, name)
                    self._saved.append((mod, name, orig))
                    setattr(mod, name, self._wrap(name, orig))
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
        for mod, name, orig in self._saved:
            setattr(mod, name, orig)


def bench_assembly(model, u, repeat):
    for order in (0, 1, 2):                       # compile / load the specialisations
        model.evaluate(u, order)
    out = {}
    for order in (0, 1, 2):
        walls = []
        with PartTimer(PART_NAMES) as parts:
            for _ in range(repeat):
                t0 = time.perf_counter()
                model.evaluate(u, order)
                walls.append(time.perf_counter() - t0)
        entry = {"evaluate": summarize(walls)}
        inside = np.zeros(repeat)
        for name, t in parts.times.items():
            if len(t) % repeat:
                raise RuntimeError(f"{name}: {len(t)} calls in {repeat} evaluations")
            per_eval = np.reshape(t, (repeat, -1)).sum(axis=1) if t else None
            entry[name] = None if per_eval is None else summarize(list(per_eval))
            inside += 0.0 if per_eval is None else per_eval
        # the rest of evaluate (allocations, displacement, springs), per evaluation
        entry["other"] = summarize(list(np.array(walls) - inside))
        out[f"order{order}"] = entry
    ev = model.evaluate(u, 2)
    out["state"] = {"energy": ev.energy, "stretching": ev.stretching, "bending": ev.bending,
                    "gradient_norm": float(np.linalg.norm(ev.gradient))}
    return out


# ------------------------------------------------------------------ 3. linear solves
def bench_linear(model, u, backends, repeat):
    import scipy.sparse as sp
    from photoshell_cli.solvers import linear

    ev = model.evaluate(u, 2)
    data, rhs = ev.hessian_data, -ev.gradient
    pattern = full_pattern(model)
    A = sp.csr_matrix((data, model.pattern.indices, model.pattern.indptr), shape=pattern.shape)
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
        out[name] = {"construct": summarize(t_make), "first_factorize": summarize(t_first),
                     "numeric_factorize": summarize(t_num), "solve": summarize(t_solve),
                     "inertia": list(inertia) if inertia else None,
                     "residual": float(np.linalg.norm(A @ x - rhs) / np.linalg.norm(rhs)), **extra}
    return out


# ------------------------------------------------------------------ 4. Newton / one load step
def call_minimize(model, u0, solver, diag, opts):
    """``newton.minimize`` from ``u0`` with a fresh ``HessianFactor``."""
    from photoshell_cli.solvers import newton

    return newton.minimize(model, u0, newton.HessianFactor(solver, diag), **opts)


def bench_newton(case, model, intensities, repeat):
    from photoshell_cli.solvers import newton
    from photoshell_cli.solvers.continuation import LoadStepper, Schedule, StepControl
    from photoshell_cli.solvers.linear import make_solver

    I0, I1 = intensities
    s = case.data["solver"]
    opts = {"tolerance": s["tolerance"], "max_iterations": s["max_iterations"],
            "line_search": s["line_search"], "reuse": s.get("reuse_factorization", True)}
    solver = make_solver(s["linear"], full_pattern(model))
    diag = model.pattern.diagonal
    # the equilibrium at I0: load stepping from 0 in steps of PREP_STEP (halved on failure)
    schedule = Schedule.from_keyframes([{"time": 0.0, "intensity": 0.0, "psi": PSI, "theta": 0.0},
                                        {"time": I0, "intensity": I0, "psi": PSI, "theta": 0.0}])
    step = min(PREP_STEP, I0)
    control = StepControl(step=step, max_step=step, tolerance=s["tolerance"],
                          max_iterations=s["max_iterations"], line_search=s["line_search"])
    stepper = LoadStepper(model, solver, diag, schedule, control)
    last = {}
    t0 = time.perf_counter()
    u = stepper.initial(np.zeros(model.n_dofs), lambda rec, u: None)
    stepper.run(u, 0.0, 0, lambda rec, u: last.update(u=u, rec=rec))
    prep = {"seconds": time.perf_counter() - t0, "steps": last["rec"].index,
            "newton_iterations_last_step": last["rec"].newton_iterations}
    u0 = last["u"]

    model.set_light(I1, PSI, 0.0)
    results, walls = [], []
    for _ in range(repeat):
        t0 = time.perf_counter()
        r = call_minimize(model, u0, solver, diag, opts)
        walls.append(time.perf_counter() - t0)
        results.append(r)
    mid = sorted(range(repeat), key=walls.__getitem__)[repeat // 2]   # the median repetition
    r = results[mid]
    per_iter = [w / max(x.iterations, 1) for w, x in zip(walls, results)]
    untimed = [w - sum(x.timings.values()) for w, x in zip(walls, results)]
    return {"backend": solver.name, "psi": PSI, "from_intensity": I0, "to_intensity": I1,
            "minimize_options": opts, "minimize_signature": str(inspect.signature(newton.minimize)),
            "preparation": prep, "converged": all(x.converged for x in results),
            "iterations": r.iterations, "factorizations": r.factorizations,
            "iterations_all": [x.iterations for x in results],
            "factorizations_all": [x.factorizations for x in results],
            "shifted_iterations": r.shifted_iterations,
            "curvature_steps": getattr(r, "curvature_steps", None),
            "wall": summarize(walls), "per_iteration": summarize(per_iter),
            "outside_timings": summarize(untimed),
            "median_repetition": {"wall": walls[mid], "timings": r.timings},
            "timings": {k: summarize([x.timings[k] for x in results]) for k in r.timings}}


# ------------------------------------------------------------------ 5. whole run
STEP_SUMS = ("time_assembly", "time_factorization", "time_solve", "time_line_search",
             "wall_time", "factorizations", "newton_iterations", "step_cuts")


def bench_run(nodes, repeat):
    cmd = photoshell_cmd() + ["run", str(CASE), "-q", "--set", f"mesh.nodes={nodes}"]
    # fill the numba cache for the current code first (compile time is stage 1's subject)
    with tempfile.TemporaryDirectory(prefix="bench_engine_warmup_") as tmp:
        tiny = [a for s in TINY_RUN_SET for a in ("--set", s)]
        warmup = run_timed(photoshell_cmd() + ["run", str(CASE), "-q", "-o", tmp, *tiny])[0]
    runs = []
    for _ in range(repeat):
        with tempfile.TemporaryDirectory(prefix="bench_engine_run_") as tmp:
            wall, _ = run_timed(cmd + ["-o", tmp])
            summary = json.loads((Path(tmp) / "summary.json").read_text())
        steps = summary["steps"]
        sums = {k: sum(st.get(k) or 0 for st in steps) for k in STEP_SUMS}
        runs.append({"wall": wall, "summary_wall_time": summary["wall_time"],
                     "status": summary["status"], "steps": len(steps), "step_sums": sums,
                     "backend": summary["solver"]["backend"],
                     "free_unknowns": summary["model"]["free_unknowns"]})
    mid = sorted(runs, key=lambda r: r["wall"])[len(runs) // 2]   # the median run
    return {"command": shlex.join(cmd + ["-o", "<tmp>"]), "cache_warmup_seconds": warmup,
            "wall": summarize([r["wall"] for r in runs]),
            "median_run": mid, "runs": runs}


def run_breakdown(run):
    """(label, seconds) rows of where the median run's wall time went."""
    s, wall = run["step_sums"], run["wall"]
    phases = [("assembly", s["time_assembly"]), ("factorization", s["time_factorization"]),
              ("solve", s["time_solve"]), ("line search", s["time_line_search"])]
    rows = phases + [("rest of the load steps (stepper, saddle escapes, ...)",
                      s["wall_time"] - sum(t for _, t in phases)),
                     ("outside the steps (start-up, set-up, output, ...)", wall - s["wall_time"])]
    return rows


# ------------------------------------------------------------------ report
def fmt(x, digits=3):
    return "-" if x is None else f"{x:.{digits}f}"


def med(d):
    return None if not d else d["median"]


def print_report(rep):
    m = rep["machine"]
    print(f"\n## photoshell engine benchmark\n\n{m['cpu']}, {m['cores']} cores; python {m['python']}, "
          f"numpy {m['versions']['numpy']}, numba {m['versions']['numba']}, "
          f"scipy {m['versions']['scipy']}; times are medians of {rep['repeat']} repetitions unless "
          f"said otherwise; load average {rep['load_average_start'][0]:.1f} at the start\n")
    r = rep.get("startup")
    if r:
        print("### start-up (s)\n\n| what | median |\n|---|---|")
        print(f"| `photoshell --help` (fresh process) | {fmt(med(r['help_wall']))} |")
        print(f"| bare `python -c pass` | {fmt(med(r['python_bare_start']))} |")
        print(f"| numba imported by `photoshell_cli.cli.main` | {r['numba_imported_by_cli_main']} |\n")
        print("| compile benchmark (median of 3) | cold cache (s) | warm cache (s) | cold / warm |")
        print("|---|---|---|---|")
        for label, text in (("evaluate", f"process: import + model ({SMALL_NODES} nodes) + evaluate(u, 2)"),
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
        print(f"### assembly, {rep['model']['free_unknowns']} unknowns (ms)\n")
        print("| order | evaluate | assemble_stretching | assemble_bending | other | vs order 0 |")
        print("|---|---|---|---|---|---|")
        base = med(r["order0"]["evaluate"])
        for order in (0, 1, 2):
            e = r[f"order{order}"]
            tot, st, be = med(e["evaluate"]), med(e["assemble_stretching"]), med(e["assemble_bending"])
            print(f"| {order} | {fmt(1e3 * tot, 1)} | {fmt(st and 1e3 * st, 1)} | {fmt(be and 1e3 * be, 1)} "
                  f"| {fmt(1e3 * med(e['other']), 1)} | {tot / base:.2f} |")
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
    r = rep.get("newton")
    if r:
        print(f"### one load step: minimize at I = {r['from_intensity']} -> {r['to_intensity']} "
              f"(psi {r['psi']}, {r['backend']}): {r['iterations']} iterations, "
              f"{r['factorizations']} factorizations, converged {r['converged']}\n")
        print("| phase (the median repetition) | seconds | % |\n|---|---|---|")
        mr = r["median_repetition"]
        wall = mr["wall"]
        rows = [*mr["timings"].items(), ("not in timings", wall - sum(mr["timings"].values()))]
        for k, v in rows:
            print(f"| {k} | {fmt(v)} | {100 * v / wall:.0f} |")
        print(f"| total | {fmt(wall)} | 100 |\n| per Newton iteration (median) "
              f"| {fmt(med(r['per_iteration']))} | |\n")
    r = rep.get("run")
    if r:
        mr = r["median_run"]
        s = mr["step_sums"]
        print(f"### whole run: `{r['command']}`\n\n{mr['status']}, {mr['steps']} steps, "
              f"{s['newton_iterations']} Newton iterations, {s['factorizations']} factorizations, "
              f"{s['step_cuts']} step cuts, {mr['backend']}; wall {fmt(mr['wall'], 1)} s "
              f"({len(r['runs'])} run(s))\n")
        print("| where the time goes | seconds | % of wall |\n|---|---|---|")
        for label, t in run_breakdown(mr):
            print(f"| {label} | {fmt(t, 1)} | {100 * t / mr['wall']:.1f} |")
        print(f"| total wall | {fmt(mr['wall'], 1)} | 100 |\n")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nodes", type=int, default=12417)
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--out", default=str(HERE / "results" / "engine.json"))
    ap.add_argument("--skip-run", action="store_true", help="skip the whole-run benchmark (stage 5)")
    ap.add_argument("--repeat-run", action="store_true", help="run the whole run --repeat times, not once")
    ap.add_argument("--only", default=",".join(STAGES), help="comma list of stages to run")
    ap.add_argument("--backends", default="pardiso,superlu")
    ap.add_argument("--newton-intensity", default=NEWTON_INTENSITIES, help="I0,I1 of the load-step benchmark")
    ap.add_argument("--worker-compile", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker_compile:
        return compile_worker()
    stages = [s for s in args.only.split(",") if s]
    unknown = set(stages) - set(STAGES)
    if unknown:
        ap.error(f"unknown stage(s) {sorted(unknown)}; choose from {STAGES}")
    if args.skip_run and "run" in stages:
        stages.remove("run")

    rep = {"benchmark": "engine", "command": shlex.join([sys.executable, *sys.argv]),
           "cwd": os.getcwd(), "timestamp": time.strftime("%Y-%m-%dT%H:%M:%S"),
           "machine": machine_info(), "git": git_info(), "source_digest_start": source_digest(),
           "load_average_start": os.getloadavg(), "nodes": args.nodes, "repeat": args.repeat,
           "stages": stages}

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
    if {"assembly", "linear", "newton"} & set(stages):
        t0 = time.perf_counter()
        case, model = case_model(args.nodes)
        rep["model"] = {"vertices": len(model.vertices), "triangles": len(model.triangles),
                        "free_unknowns": model.n_dofs, "hessian_nnz": len(model.pattern.indices),
                        "terms": model.terms(), "build_seconds": time.perf_counter() - t0,
                        "state": "deformed_state(): bowl 0.05 r^2 + twist 0.02 x y, draw-in -0.002 r^2 (x, y)",
                        "light": {"intensity": INTENSITY, "psi": PSI, "theta": 0.0}}
        model.set_light(INTENSITY, PSI, 0.0)
        u = deformed_state(model)
        if "assembly" in stages:
            stage("assembly", bench_assembly, model, u, args.repeat)
        if "linear" in stages:
            stage("linear", bench_linear, model, u, args.backends.split(","), args.repeat)
        if "newton" in stages:
            I0, I1 = (float(x) for x in args.newton_intensity.split(","))
            stage("newton", bench_newton, case, model, (I0, I1), args.repeat)
    if "run" in stages:
        stage("run", bench_run, args.nodes, args.repeat if args.repeat_run else 1)

    rep["load_average_end"] = os.getloadavg()
    rep["source_digest_end"] = source_digest()
    if rep["source_digest_end"] != rep["source_digest_start"]:
        print("warning: photoshell_cli changed while the benchmark ran", file=sys.stderr)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(rep, indent=2) + "\n")
    print_report(rep)
    for name in rep.get("errors", {}):
        print(f"stage {name} FAILED (traceback in the JSON)")
    print(f"written {out}")


if __name__ == "__main__":
    main()
