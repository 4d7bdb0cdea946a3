"""The smooth shadow's low-rank Jacobian part: GMRES on the factorisation against the Woodbury
identity (photoshell_cli/solvers/linear.py, :class:`LowRank`), in one paired benchmark run.

The scene is the buckled strip of cases/strip_waves.toml at 1500 vertices, from the dark
buckling through the lamp's ramp to I = 8 and 0.1 s beyond (t = 0 to 1.6): a kinetic run whose
every step under the lamp factorises a Jacobian with a shade of some 180 penumbra faces. Each
run is a fresh ``photoshell run`` process; ``woodbury`` sets ``linear.LOW_RANK_DIRECT`` above any
shade, so that every low-rank part takes the identity (the code before GMRES), ``gmres`` is the
default. The two alternate (A B A B ...) so that the machine's load falls on both alike. Each
process counts its solves with the factorisation (the identity's ``k`` per factorisation, or
GMRES's iterations) and GMRES's iterations, and reports them with the run's own counts.

    python -m benchmarks.low_rank               # 2 pairs, writes benchmarks/results/low_rank.json
    python -m benchmarks.low_rank --repeats 3
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks import RESULTS
from studies import lab as C

RESULT = RESULTS / "low_rank.json"
CASE = "cases/strip_waves.toml"
SETS = ("mesh.nodes=1500",
        "light.keyframes=[{time=0.0,intensity=0.0,psi=65.0,theta=0.0},{time=1.0,intensity=0.0,psi=65.0,theta=0.0},"
        "{time=1.5,intensity=8.0,psi=65.0,theta=0.0},{time=1.6,intensity=8.0,psi=65.0,theta=0.0}]")
NICE = 10
#: The process each run is: photoshell's own entry point, its low-rank parts counted (and, for
#: ``woodbury``, all taken by the identity); the counts go to stderr's last line as JSON.
DRIVER = r"""
import atexit, json, sys
import photoshell_cli.solvers.linear as L
if sys.argv[1] == "woodbury":
    L.LOW_RANK_DIRECT = 10**9
made = []
init = L.LowRank.__init__
def counted(self, *a, **k):
    init(self, *a, **k)
    made.append(self)
L.LowRank.__init__ = counted
def report():
    print(json.dumps({"low_rank_factors": len(made), "k": sorted(m.k for m in made),
                      "solves": sum(m.solves for m in made), "gmres_iterations": [m.iterations for m in made],
                      "identity_built": sum(m.identity_built for m in made)}), file=sys.stderr)
atexit.register(report)
from photoshell_cli.cli.main import main
sys.argv = ["photoshell"] + sys.argv[2:]
main()
"""


def one(mode: str, out: Path) -> dict:
    args = C.run_args(CASE, out, SETS)
    cmd = ["nice", "-n", str(NICE), sys.executable, "-c", DRIVER, mode, *map(str, args)]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    p = subprocess.run(cmd, cwd=C.ROOT, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if p.returncode != 0:
        raise RuntimeError(f"{mode}: exit {p.returncode}: {p.stderr[-2000:]}")
    counts = json.loads(p.stderr.strip().splitlines()[-1])
    s = C.read_summary(out)
    k, its = counts.pop("k"), counts.pop("gmres_iterations")
    return {"mode": mode, "wall_time": wall, "cpu_time": (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime),
            "steps": len(s["steps"]), "factorizations": int(sum(e.get("factorizations", 0) for e in s["steps"])),
            "last": {key: s["steps"][-1].get(key) for key in ("time", "mean_principal_curvatures", "raised_centroid")},
            "k_median": k[len(k) // 2] if k else 0, "k_max": max(k) if k else 0,
            "identity_solves": sum(k) + counts["low_rank_factors"],
            "gmres_iterations_median": sorted(its)[len(its) // 2] if its else 0,
            "gmres_iterations_max": max(its) if its else 0, **counts}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=2, help="pairs (woodbury, gmres) to run")
    args = ap.parse_args(argv)
    print("warming the numba cache", flush=True)
    C.warm_up(CASE)
    runs = []
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.repeats):
            for mode in ("woodbury", "gmres"):
                runs.append(one(mode, Path(tmp) / f"{mode}_{r}"))
                x = runs[-1]
                print(f"  {mode}: {x['wall_time']:.1f} s wall, {x['cpu_time']:.1f} s CPU, {x['steps']} steps, "
                      f"{x['factorizations']} factorisations, {x['solves']} solves with A", flush=True)
    summary = {}
    for mode in ("woodbury", "gmres"):
        mine = [x for x in runs if x["mode"] == mode]
        summary[mode] = {"wall_time": C.summarize([x["wall_time"] for x in mine]),
                         "cpu_time": C.summarize([x["cpu_time"] for x in mine])}
    pairs = [(a, b) for a, b in zip(runs[::2], runs[1::2])]
    summary["cpu_ratio_per_pair"] = [a["cpu_time"] / b["cpu_time"] for a, b in pairs]
    C.save(RESULT, C.record("low_rank") | {"command": f"python -m benchmarks.low_rank --repeats {args.repeats}",
                                             "case": CASE, "sets": list(SETS), "nice": NICE,
                                             "runs": runs, "summary": summary})
    print(json.dumps(summary, indent=1))
    C.splice(C.REPORT / "performance.md", "low_rank", block(runs, summary, args.repeats), "benchmarks/low_rank.py")
    return 0


def block(runs: list[dict], summary: dict, repeats: int) -> str:
    rows = ["| low-rank solves | wall (s, median) | CPU (s, median) | steps | factorisations | solves with A | "
            "GMRES iterations (median, max) | k (median, max) | last mean principal curvatures |",
            "|---|---|---|---|---|---|---|---|---|"]
    for mode, name in (("woodbury", "Woodbury identity (before)"), ("gmres", "GMRES (now)")):
        x = [r for r in runs if r["mode"] == mode][-1]
        its = (f"{x['gmres_iterations_median']}, {x['gmres_iterations_max']}" if mode == "gmres" else "-")
        curv = ", ".join(f"{c:.6g}" for c in (x["last"]["mean_principal_curvatures"] or []))
        rows.append(f"| {name} | {summary[mode]['wall_time']['median']:.0f} | {summary[mode]['cpu_time']['median']:.0f} | "
                    f"{x['steps']} | {x['factorizations']} | {x['solves']} | {its} | {x['k_median']}, {x['k_max']} | "
                    f"{curv} |")
    ratios = ", ".join(f"{r:.2f}" for r in summary["cpu_ratio_per_pair"])
    m = C.machine_info()
    return "\n".join([
        f"`{CASE}` with `--set {SETS[0]}` and the keyframes to t = 1.6, {repeats} pair(s) of runs alternating in one "
        f"invocation at `nice -n {NICE}` on {C.machine_line(m)}:", "", *rows, "",
        f"CPU time of the identity over GMRES, pair by pair: {ratios}. The solves with `A` are counted in the run "
        "(the identity: `k` per factorisation and one per solve)."])


if __name__ == "__main__":
    raise SystemExit(main())
