"""Benchmark of the path following: the paper's run, and what each choice costs.

Stages (each a fresh ``photoshell run`` process unless said otherwise):

``run``      ``cases/flat_normal.toml`` at nu = 0.3 (the reference of the earlier code:
             I_c = 0.034126 at 12417 vertices), ``--repeat`` times: wall time, steps,
             Newton iterations and factorisations per step, where the time goes, the
             critical intensity and the I = 1 curvatures against the reference, and
             whether the repeats took the same steps to the same numbers (bitwise).
             In the same benchmark run, one PARDISO factorisation (analysis plus
             numeric) of the run's own Hessian (at its last state), timed in a fresh
             process: the run's wall time is quoted in units of it.
``default``  ``cases/flat_normal.toml`` as written (nu = 0.4): the README's run time.
``reuse``    ``solver.reuse`` = exact, chord, first (``--small`` vertices).
``eigen``    ``solver.eigensolver`` = lobpcg, lanczos (``--small`` vertices).
``threads``  ``solver.threads`` = 1, 2 (``--small`` vertices), and one assembly of the
             Hessian at 12417 vertices on 1 and 2 threads (median of 7, bitwise compared).
``table1``   the paper's Table 1, both rows (``cases/table1_flat.toml`` and
             ``cases/table1_cap.toml``, 12417 vertices, 5 members each) with
             ``photoshell sweep ... --jobs 2``: the wall time of each sweep, and each
             member's critical intensity.
``against``  ``cases/flat_normal.toml`` as written (``--against-nodes`` to change its mesh)
             on this code and on the code of another source tree (``--against TREE``,
             a checkout put first on ``PYTHONPATH``), in turn, ``--repeat`` pairs: each
             pair's wall times and their ratio, the steps, factorisations and critical
             intensity of each, and whether the two took the same steps to the same
             numbers (bitwise). The like-for-like comparison with an earlier version.
``sweeps``   the light-direction sweeps a turning cone must follow
             (``cases/flat_psi_sweep.toml``, ``cases/flat_theta_sweep.toml``) at each of
             ``--sweep-nodes`` with ``photoshell sweep ... --jobs 2``: each member's status,
             wall time (and its ratio to the sweep's fastest) and the last step's angle
             from the light's in-plane direction to the axis (``tracking_error_deg``). A sweep
             still running after ``--sweep-stop`` seconds is stopped (its running members
             end ``interrupted``: a member that crawls).
``plain``    a plain case, keyframes only (``flat_normal.toml``'s disc at 1000 vertices,
             the intensity from 0 to 0.5 with no ``light.max_step``): steps, factorisations,
             wall time and the critical intensity.
``nomkl``    ``cases/flat_normal.toml`` as written with ``solver.linear = "kvxopt"`` (what
             ``"auto"`` picks without pypardiso) and ``"pardiso"``, in turn, ``--repeat``
             pairs: the ratio of the wall times and the two critical intensities.
``cnr``      one factorisation with MKL's reproducible mode (``MKL_CBWR=AUTO``, the
             default photoshell sets) and without it (``MKL_CBWR=OFF``): time and
             whether repeated factorisations give bitwise the same solve.

    python -m benchmarks.bench_path [--only run,default,reuse,eigen,threads,cnr]
           [--repeat 3] [--small 3000] [--out benchmarks/results/path.json]
    python -m benchmarks.bench_path --only against --against TREE [--against-nodes N]
    python -m benchmarks.bench_path --only sweeps,plain,nomkl [--sweep-nodes 1500,3000]
    python -m benchmarks.bench_path --worker-factorize STATE.npz CASE [SET ...]   (internal)

Writes ``benchmarks/results/path.json``; ``python -m benchmarks.render_performance``
turns it into docs/report/performance.md.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks import RESULTS, shell_problem
from studies import lab as C

CASE = "cases/flat_normal.toml"
#: This script in a fresh interpreter (its ``--worker-*`` modes), run from the repository root.
WORKER = (sys.executable, "-m", "benchmarks.bench_path")
REFERENCE = {"poisson": 0.3, "critical_intensity": 0.034126, "mean_principal_curvatures_I1": [1.1727238, 0.0295497],
             "note": "the earlier code (commit aa6e989), cases/flat_normal.toml at nu = 0.3, 12417 vertices"}
NU03 = "material.poisson=0.3"
STAGES = ("run", "default", "reuse", "eigen", "threads", "cnr", "table1")
#: Stages run only when asked for by name (they need an option).
OPTIONAL_STAGES = ("against", "sweeps", "plain", "nomkl")


def _digest_steps(summary) -> list:
    """What must be the same in two runs of one case: every step's time and numbers."""
    return [[s["time"], s["energy"], s["newton_iterations"], s["residual"], s["smallest_eigenvalues"]]
            for s in summary["steps"]]


def _run_facts(wall, s) -> dict:
    tot = C.step_totals(s)
    n = tot["steps"]
    loss = C.first(s)
    last = s["steps"][-1]
    return {"wall": wall, "summary_wall_time": s["wall_time"], "status": s["status"], "steps": n,
            "newton_per_step": tot["newton_iterations"] / n, "factorizations_per_step": tot["factorizations"] / n,
            "totals": tot, "critical_intensity": None if loss is None else loss["intensity"],
            "critical_tolerance": None if loss is None else loss["tolerance"],
            "mean_principal_curvatures_last": last["mean_principal_curvatures"], "last_intensity": last["intensity"],
            "backend": s["solver"]["backend"], "free_unknowns": s["model"]["free_unknowns"],
            "threads": s["model"].get("threads"),
            # per step: load, Newton iterations, factorisations, whether the eigenpairs were computed
            "per_step": [[x["time"], x["newton_iterations"], x["factorizations"], x["smallest_eigenvalues"] is not None]
                         for x in s["steps"]]}


def factorize_worker(state, case, sets):
    """Child process: the model of ``case``, the Hessian at the state's ``u`` and ``time``;
    three fresh PARDISO solvers, each timed for its first factorisation (analysis + numeric),
    and three numeric refactorisations. Prints JSON."""
    from photoshell_cli.solvers.linear import make_solver

    problem, _, u, t = shell_problem(case, sets, state)
    ev = problem.evaluate(u, t, 2)
    first, numeric = [], []
    for _ in range(3):
        t0 = time.perf_counter()
        s = make_solver("auto", problem.pattern)
        s.factorize(ev.hessian)
        first.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        s.factorize(ev.hessian)
        numeric.append(time.perf_counter() - t0)
    print(json.dumps({"first": C.summarize(first), "numeric": C.summarize(numeric), "backend": s.name,
                      "n": int(problem.n), "nnz": int(len(ev.hessian))}))


def stage_run(args, tmp):
    runs, digests = [], []
    for k in range(args.repeat):
        out = tmp / f"run{k}"
        wall, s = C.run_photoshell(CASE, out, [NU03])
        runs.append(_run_facts(wall, s))
        digests.append(_digest_steps(s))
        print(f"  run {k}: {wall:.1f} s, {len(s['steps'])} steps", flush=True)
    p = subprocess.run([*WORKER, "--worker-factorize", str(tmp / "run0" / "state.npz"), CASE, NU03],
                       cwd=C.ROOT, capture_output=True, text=True, check=True)
    fact = json.loads(p.stdout.strip().splitlines()[-1])
    walls = [r["wall"] for r in runs]
    return {"command": C.shown(C.photoshell_command() + ["run", CASE, "--set", NU03]), "reference": REFERENCE,
            "runs": runs, "wall": C.summarize(walls), "factorization": fact,
            "wall_in_factorizations": C.summarize(walls)["median"] / fact["first"]["median"],
            "reproducible": all(d == digests[0] for d in digests[1:]), "repeats": len(digests)}


def stage_against(args, tmp):
    if args.against is None:
        raise SystemExit("bench_path.py: the against stage needs --against TREE (a source tree of photoshell)")
    tree = Path(args.against).resolve()
    if not (tree / "photoshell_cli").is_dir():
        raise SystemExit(f"bench_path.py: --against {tree}: no photoshell_cli/ there")
    sets = [] if args.against_nodes is None else [f"mesh.nodes={args.against_nodes}"]
    other = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tree), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep))
    pairs = []
    for k in range(args.repeat):
        wall_a, a = C.run_photoshell(CASE, tmp / f"this{k}", sets)
        wall_b, b = C.run_photoshell(CASE, tmp / f"other{k}", sets, env=other)
        pairs.append({"this": _run_facts(wall_a, a), "other": _run_facts(wall_b, b), "ratio": wall_a / wall_b,
                      "same_numbers": _digest_steps(a) == _digest_steps(b),
                      "other_digest": b.get("environment", {}).get("source_digest")})
        print(f"  pair {k}: {wall_a:.1f} s against {wall_b:.1f} s", flush=True)
    return {"command": C.shown(C.photoshell_command() + ["run", CASE, *[x for v in sets for x in ("--set", v)]]),
            "against": str(tree), "pairs": pairs, "ratio": C.summarize([p["ratio"] for p in pairs]),
            "wall_this": C.summarize([p["this"]["wall"] for p in pairs]),
            "wall_other": C.summarize([p["other"]["wall"] for p in pairs])}


def stage_default(args, tmp):
    wall, s = C.run_photoshell(CASE, tmp / "default")
    return {"command": C.shown(C.photoshell_command() + ["run", CASE]), **_run_facts(wall, s)}


def _variants(key, values, args, tmp):
    out = {}
    for v in values:
        wall, s = C.run_photoshell(CASE, tmp / f"{key}_{v}", [NU03, f"mesh.nodes={args.small}", f"{key}={v}"])
        out[str(v)] = _run_facts(wall, s)
        print(f"  {key}={v}: {wall:.1f} s", flush=True)
    return {"command": C.shown(C.photoshell_command() + ["run", CASE, "--set", NU03, "--set",
                                                         f"mesh.nodes={args.small}", "--set", f"{key}=..."]),
            "variants": out}


def stage_reuse(args, tmp):
    return _variants("solver.reuse", ("exact", "chord", "first"), args, tmp)


def stage_eigen(args, tmp):
    return _variants("solver.eigensolver", ("lobpcg", "lanczos"), args, tmp)


def assembly_worker(threads):
    """Child process: one order-2 assembly at 12417 vertices on ``threads`` threads (median of 7)."""
    import numpy as np

    from photoshell_cli.case import load_case
    from photoshell_cli.mesh.build import build_mesh
    from photoshell_cli.run import build_model
    from photoshell_cli.shell.light import Light

    c = load_case(CASE, [NU03, f"solver.threads={threads}"])
    X, T = build_mesh(c)
    model = build_model(c, X, T)
    Xf = model.vertices[model.free_vertices]
    r2 = (Xf[:, :2] ** 2).sum(axis=1)
    u = np.stack([-0.002 * Xf[:, 0] * r2, -0.002 * Xf[:, 1] * r2, 0.05 * r2 + 0.02 * Xf[:, 0] * Xf[:, 1]], 1).ravel()
    light = Light.of(0.5, 30.0, 0.0)
    model.evaluate(u, light, 2)
    ts = []
    for _ in range(7):
        t0 = time.perf_counter()
        ev = model.evaluate(u, light, 2)
        ts.append(time.perf_counter() - t0)
    digest = __import__("hashlib").sha1(np.concatenate([[ev.energy], ev.gradient, ev.hessian]).tobytes()).hexdigest()
    print(json.dumps({"order2": C.summarize(ts), "digest": digest}))


def stage_threads(args, tmp):
    out = _variants("solver.threads", (1, 2), args, tmp)
    asm = {}
    for th in (1, 2):
        p = subprocess.run([*WORKER, "--worker-assembly", str(th)], cwd=C.ROOT, capture_output=True,
                           text=True, check=True)
        asm[str(th)] = json.loads(p.stdout.strip().splitlines()[-1])
    out["assembly_12417"] = asm
    out["assembly_bitwise_equal"] = asm["1"]["digest"] == asm["2"]["digest"]
    return out


def cnr_worker():
    """Child process: the Hessian of flat_normal's model at a fixed smooth state, factorised
    five times by fresh solvers; the solve of each, compared bitwise."""
    import hashlib

    import numpy as np

    from photoshell_cli.case import load_case
    from photoshell_cli.mesh.build import build_mesh
    from photoshell_cli.run import build_model
    from photoshell_cli.shell.light import Light
    from photoshell_cli.solvers.linear import make_solver

    c = load_case(CASE, [NU03])
    X, T = build_mesh(c)
    model = build_model(c, X, T)
    Xf = model.vertices[model.free_vertices]
    r2 = (Xf[:, :2] ** 2).sum(axis=1)
    u = np.stack([-0.002 * Xf[:, 0] * r2, -0.002 * Xf[:, 1] * r2, 0.015 * r2 + 0.002 * Xf[:, 0] * Xf[:, 1]], 1).ravel()
    ev = model.evaluate(u, Light.of(0.03), 2)
    ts, digests = [], set()
    for _ in range(5):
        s = make_solver("pardiso", model.hessian_pattern)
        s.factorize(ev.hessian)
        t0 = time.perf_counter()
        s.factorize(ev.hessian)
        ts.append(time.perf_counter() - t0)
        digests.add(hashlib.sha1(s.solve(ev.gradient).tobytes()).hexdigest())
    print(json.dumps({"numeric": C.summarize(ts), "distinct_solutions": len(digests)}))


def stage_cnr(args, tmp):
    out = {}
    for mode in ("AUTO", "OFF"):
        env = dict(os.environ, MKL_CBWR=mode)
        p = subprocess.run([*WORKER, "--worker-cnr"], cwd=C.ROOT, capture_output=True, text=True,
                           env=env, check=True)
        out[mode] = json.loads(p.stdout.strip().splitlines()[-1])
    return out


TABLE1 = ("cases/table1_flat.toml", "cases/table1_cap.toml")


def stage_table1(args, tmp):
    """Both rows of Table 1 as a user sweeps them: ``photoshell sweep ROW --jobs 2``."""
    out = {}
    for sweep in TABLE1:
        folder = tmp / Path(sweep).stem
        argv = ["sweep", sweep, "--jobs", "2", "-o", str(folder)]
        wall, p = C.photoshell(argv)
        if p.returncode != 0:
            raise RuntimeError(f"{C.shown(['photoshell', *argv])} failed ({p.returncode}):\n{p.stderr[-3000:]}")
        members = []
        for d in sorted(x for x in folder.iterdir() if (x / "summary.json").is_file()):
            s = C.read_summary(d)
            loss = C.first(s)
            members.append({"member": d.name, "status": s["status"], "wall_time": s["wall_time"],
                            "critical_intensity": None if loss is None else loss["intensity"]})
        out[Path(sweep).stem] = {"command": C.shown(["photoshell", "sweep", sweep, "--jobs", "2"]), "wall": wall,
                                 "members": members}
        print(f"  {sweep}: {wall:.0f} s", flush=True)
    out["wall_total"] = sum(v["wall"] for v in out.values() if isinstance(v, dict))
    return out


SWEEPS = ("cases/flat_psi_sweep.toml", "cases/flat_theta_sweep.toml")


def _members(folder) -> list:
    """Each member of a finished sweep folder: status, wall time, last step's tracking error."""
    out = []
    for d in sorted(x for x in folder.iterdir() if x.is_dir()):
        f = d / "summary.json"
        if not f.is_file():
            out.append({"member": d.name, "status": "missing"})
            continue
        s = C.read_summary(d)
        last = s["steps"][-1] if s.get("steps") else {}
        out.append({"member": d.name, "status": s["status"], "reason": s.get("reason", ""),
                    "wall_time": s["wall_time"], "steps": len(s.get("steps", [])),
                    "last_intensity": last.get("intensity"), "tracking_error_deg": last.get("tracking_error_deg")})
    return out


def stage_sweeps(args, tmp):
    """The psi and theta sweeps at each ``--sweep-nodes``, as a user runs them (``--jobs 2``)."""
    out = {}
    for nodes in [int(x) for x in args.sweep_nodes.split(",") if x]:
        for sweep in SWEEPS:
            folder = tmp / f"{Path(sweep).stem}_{nodes}"
            argv = ["sweep", sweep, "--jobs", "2", "-o", str(folder), "--set", f"mesh.nodes={nodes}"]
            wall, p = C.photoshell(argv, stop_after=args.sweep_stop)
            members = _members(folder)
            done = [m["wall_time"] for m in members if m["status"] == "complete"]
            for m in members:
                m["ratio_to_fastest"] = m["wall_time"] / min(done) if done and "wall_time" in m else None
            out[f"{Path(sweep).stem}@{nodes}"] = {
                "command": C.shown(["photoshell", *argv[:4], *argv[6:]]), "wall": wall, "exit_code": p.returncode,
                "stopped_after": args.sweep_stop, "members": members}
            print(f"  {sweep} at {nodes}: {wall:.0f} s, exit {p.returncode}", flush=True)
    return out


def stage_plain(args, tmp):
    """A case a user writes first: the disc, two keyframes, ``light.max_step`` left alone."""
    import tomllib

    import tomli_w

    base = tomllib.loads((C.ROOT / CASE).read_text())
    for k in ("keyframes", "max_step"):
        base["light"].pop(k, None)
    base["mesh"]["nodes"] = 1000
    base["light"]["keyframes"] = [{"time": 0.0, "intensity": 0.0, "psi": 0.0, "theta": 0.0},
                                  {"time": 0.5, "intensity": 0.5, "psi": 0.0, "theta": 0.0}]
    base.pop("output", None)
    case = tmp / "plain.toml"
    case.write_text(tomli_w.dumps(base))
    wall, s = C.run_photoshell(str(case), tmp / "plain")
    return {"case": base, "command": "photoshell run plain.toml (the case above)", **_run_facts(wall, s)}


def stage_nomkl(args, tmp):
    """flat_normal as written on kvxopt (auto's choice without pypardiso) and on PARDISO."""
    pairs = []
    for k in range(args.repeat):
        wall_k, a = C.run_photoshell(CASE, tmp / f"kvxopt{k}", ["solver.linear=kvxopt"])
        wall_p, b = C.run_photoshell(CASE, tmp / f"pardiso{k}", ["solver.linear=pardiso"])
        pairs.append({"kvxopt": _run_facts(wall_k, a), "pardiso": _run_facts(wall_p, b), "ratio": wall_k / wall_p})
        print(f"  pair {k}: kvxopt {wall_k:.1f} s, pardiso {wall_p:.1f} s", flush=True)
    return {"command": C.shown(C.photoshell_command() + ["run", CASE, "--set", "solver.linear=kvxopt|pardiso"]),
            "pairs": pairs, "ratio": C.summarize([p["ratio"] for p in pairs])}


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--worker-factorize"]:
        return factorize_worker(argv[1], argv[2], argv[3:])
    if argv[:1] == ["--worker-assembly"]:
        return assembly_worker(int(argv[1]))
    if argv[:1] == ["--worker-cnr"]:
        return cnr_worker()
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--only", default=",".join(STAGES))
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--small", type=int, default=3000)
    ap.add_argument("--out", type=Path, default=RESULTS / "path.json")
    ap.add_argument("--against", type=Path, default=None,
                    help="a source tree of an earlier photoshell for the 'against' stage")
    ap.add_argument("--against-nodes", type=int, default=None, help="the against stage's mesh.nodes")
    ap.add_argument("--sweep-nodes", default="1500,3000", help="the sweeps stage's mesh.nodes, comma-separated")
    ap.add_argument("--sweep-stop", type=float, default=900.0,
                    help="seconds after which a sweep is stopped (SIGTERM: its running members end interrupted)")
    args = ap.parse_args(argv)
    stages = [s for s in args.only.split(",") if s]
    data = json.loads(args.out.read_text()) if args.out.exists() else {}
    header = C.record("path", ["benchmarks/bench_path.py", *argv])
    data.update(header)
    with tempfile.TemporaryDirectory(prefix="bench_path_") as tmp:
        for name in stages:
            print(f"{name} ...", flush=True)
            t0 = time.perf_counter()
            data[name] = globals()[f"stage_{name}"](args, Path(tmp))
            data[name]["stage_seconds"] = time.perf_counter() - t0
            # each stage says which invocation, code and load measured it (a file may hold
            # stages of several invocations)
            data[name]["measured"] = {k: header[k] for k in ("command", "timestamp", "git", "source_digest",
                                                              "load_average_start")}
            C.save(args.out, data)
    print(f"wrote {C.shown([args.out])}")


if __name__ == "__main__":
    main()
