"""The cost of one adjoint gradient of a static objective against one forward solve
(photoshell_cli/solvers/adjoint.py, photoshell_cli/shell/design.py).

The scene: the clamped disc (5 vertices at the centre, t = 0.02, nu = 0.4) with a director
that turns across it, a light mask of weights in [0.6, 0.9] and an oblique light (I = 0.4,
psi = 30, theta = 20), both design variables (the director angle and the weight per face),
under both couplings. Per mesh and coupling:

* **forward**: the equilibrium at the design values from the previous iterate's equilibrium
  (the design moved by 0.02 rad of angle and 0.02 of weight, rms, at random), by Newton at
  the schema's tolerance (1e-9) with exact Hessians: what a design iteration solves. Also
  the first solve, from the flat sheet.
* **gradient (Newton's factor)**: the adjoint gradient of the shape distance on the
  factorisation Newton leaves (the Jacobian of the iterate before the converged one):
  refinement sweeps against the exact Jacobian, no factorisation.
* **gradient (equilibrium's factor)**: the same on the factorisation of the Jacobian at the
  equilibrium itself (as the path follower holds it, labelled): one solve. The
  factorisation is not counted (the follower has it for the stability).

Each is timed ``--repeat`` times; the medians and the ratios gradient / forward go to
``benchmarks/results/adjoint.json``.

``--accuracy`` measures instead the gradient's error against central differences of the
equilibrium (solved to 1e-13 at ``p +- h v`` from the same start, ``v`` random of rms 1 over
the faces of one variable) at h = 2e-3 ... 2.5e-4, per coupling, variable and objective (the
shape distance, the rim height and the mean m . n), and the observed order; into
``benchmarks/results/adjoint_accuracy.json``. tests/design/test_shell_gradients.py checks the
same at every commit.

    python -m benchmarks.adjoint                     # 300 and 3000 vertices, 3 repeats
    python -m benchmarks.adjoint --nodes 300 --repeat 1
    python -m benchmarks.adjoint --accuracy --nodes 300
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from benchmarks import RESULTS as FOLDER
from studies import lab as C

RESULTS = FOLDER / "adjoint.json"
#: The forward solve's Newton: the case schema's defaults (its ``[solver]`` table).
TOLERANCE = 1e-9
MAX_ITERATIONS = 30
#: How far a design iteration moves the variables (rms per face: radians, weight).
DESIGN_STEP = 0.02


def scene(nodes: int, coupling: str):
    from photoshell_cli.mesh.generate import disc
    from photoshell_cli.shell.boundary import nearest
    from photoshell_cli.shell.design import WEIGHT, ShapeDistance, ShellDesign
    from photoshell_cli.shell.light import Schedule
    from photoshell_cli.shell.model import ShellModel
    from photoshell_cli.shell.problem import ShellProblem, StateShellProblem

    X, T = disc(1.0, nodes)
    clamped = np.zeros(len(X), bool)
    clamped[nearest(X, [0.0, 0.0], 5)] = True
    c = X[T].mean(axis=1)
    a = 0.5 + 0.8 * c[:, 0]
    director = np.stack([np.cos(a), np.sin(a), np.zeros(len(a))], 1)
    model = ShellModel(X, T, 0.02, 1.0, 0.4, clamped, director=director, threads=1)
    schedule = Schedule.from_keyframes([{"time": 0.0, "intensity": 0.4, "psi": 30.0, "theta": 20.0}])
    cls = ShellProblem if coupling == "energy" else StateShellProblem
    design = ShellDesign(cls(model, schedule))
    p = design.initial()
    p[design.slice(WEIGHT)] = 0.6 + 0.3 * np.random.default_rng(2).random(design.n_faces)
    target = X + np.stack([np.zeros(len(X)), np.zeros(len(X)), 0.15 * (X[:, 0] ** 2 - X[:, 1] ** 2)], 1)
    return model, design, p, lambda problem: ShapeDistance(problem, target)


#: The central differences' steps and the accuracy run's Newton tolerance.
STEPS = (2e-3, 1e-3, 5e-4, 2.5e-4)
EXACT_TOLERANCE = 1e-13
#: Relative errors below this are the equilibria's round-off over 2 h: the order is fitted above.
ROUNDOFF = 1e-10


def newton(problem, u0, tolerance=TOLERANCE):
    from photoshell_cli.solvers.linear import Factor, make_solver
    from photoshell_cli.solvers.newton import NewtonOptions, minimize, solve
    from photoshell_cli.solvers.unsymmetric import make_unsymmetric_solver

    make = make_solver if problem.potential else make_unsymmetric_solver
    factor = Factor(make("auto", problem.pattern), problem.pattern)
    options = NewtonOptions(tolerance=tolerance, max_iterations=max(MAX_ITERATIONS, 60), line_search=True,
                            reuse="exact", valley_walks=0)
    t0 = time.perf_counter()
    r = (minimize if problem.potential else solve)(problem, u0, 0.0, factor, options)
    seconds = time.perf_counter() - t0
    if not r.converged:
        raise RuntimeError(f"Newton did not converge: {r.reason}")
    return r, factor, seconds


def measure(nodes: int, coupling: str, repeat: int) -> dict:
    from photoshell_cli.solvers.adjoint import adjoint_gradient

    model, design, p, objective = scene(nodes, coupling)
    rng = np.random.default_rng(8)
    problem = design.problem(p)
    first, _, first_seconds = newton(problem, np.zeros(problem.n))
    rows = {"forward": [], "gradient_newton_factor": [], "gradient_equilibrium_factor": []}
    counts = {}
    for _ in range(repeat):
        step = DESIGN_STEP * rng.normal(size=design.m)
        at = design.problem(np.clip(p + step, *design.bounds()))
        r, factor, seconds = newton(at, first.u)
        rows["forward"].append(seconds)
        counts["forward"] = {"iterations": r.iterations, "factorizations": r.factorizations}
        ev = r.evaluation if r.hessian_fresh else None
        t0 = time.perf_counter()
        g = adjoint_gradient(at, r.u, 0.0, objective(at), factor, evaluation=ev)
        rows["gradient_newton_factor"].append(time.perf_counter() - t0)
        counts["gradient_newton_factor"] = {"solves": g.solves, "factorizations": g.factorizations,
                                            "residual": g.residual, "phases": g.timings}
        full = ev if ev is not None else at.evaluate(r.u, 0.0, 2)
        factor.exact(full.hessian, key=("state", 0.0), low_rank=full.low_rank)
        t0 = time.perf_counter()
        h = adjoint_gradient(at, r.u, 0.0, objective(at), factor, key=("state", 0.0), evaluation=full)
        rows["gradient_equilibrium_factor"].append(time.perf_counter() - t0)
        counts["gradient_equilibrium_factor"] = {"solves": h.solves, "factorizations": h.factorizations,
                                                 "residual": h.residual, "phases": h.timings}
        agree = float(np.linalg.norm(g.gradient - h.gradient) / np.linalg.norm(h.gradient))
        counts["gradient_newton_factor"]["relative_difference"] = agree
    med = {k: statistics.median(v) for k, v in rows.items()}
    return {"nodes": nodes, "coupling": coupling, "unknowns": problem.n, "faces": design.n_faces,
            "parameters": design.m, "first_solve_seconds": first_seconds,
            "first_solve": {"iterations": first.iterations, "factorizations": first.factorizations},
            "seconds": {k: C.summarize(v) for k, v in rows.items()}, "counts": counts,
            "ratio_newton_factor": med["gradient_newton_factor"] / med["forward"],
            "ratio_equilibrium_factor": med["gradient_equilibrium_factor"] / med["forward"]}


def accuracy(nodes: int, coupling: str) -> list[dict]:
    """The gradient's relative error against central differences (module doc)."""
    from photoshell_cli.shell.design import DESIGN_VARIABLES, MeanMDotN, RimHeight
    from photoshell_cli.solvers.adjoint import adjoint_gradient

    model, design, p, shape = scene(nodes, coupling)
    objectives = {"shape distance": shape, "rim height": RimHeight, "mean m.n": MeanMDotN}
    problem = design.problem(p)
    r, factor, _ = newton(problem, np.zeros(problem.n), EXACT_TOLERANCE)
    ev = r.evaluation if r.hessian_fresh else None
    grads = {k: adjoint_gradient(problem, r.u, 0.0, o(problem), factor, evaluation=ev).gradient
             for k, o in objectives.items()}
    rows = []
    for variable in DESIGN_VARIABLES:
        v = np.zeros(design.m)
        part = np.random.default_rng(21).normal(size=design.n_faces)
        v[design.slice(variable)] = part / np.sqrt(np.mean(part**2))
        # the mixed derivative alone, at the equilibrium (no solve): against the force's
        exact = problem.parameter_jacobian(r.u, 0.0, v)
        e = []
        for h in STEPS:
            fp = design.problem(p + h * v).evaluate(r.u, 0.0, 1).gradient
            fm = design.problem(p - h * v).evaluate(r.u, 0.0, 1).gradient
            e.append(float(np.linalg.norm((fp - fm) / (2 * h) - exact) / np.linalg.norm(exact)))
        rows.append(_row(nodes, coupling, variable, "F_p (no solve)", e))
        errors = {k: [] for k in objectives}
        for h in STEPS:
            values = []
            for sign in (1.0, -1.0):
                at = design.problem(p + sign * h * v)
                ra, _, _ = newton(at, r.u, EXACT_TOLERANCE)
                values.append({k: o(at).evaluate(ra.u, 0.0).value for k, o in objectives.items()})
            for k in objectives:
                exact = float(grads[k] @ v)
                errors[k].append(abs((values[0][k] - values[1][k]) / (2 * h) - exact) / abs(exact))
        rows.extend(_row(nodes, coupling, variable, k, e) for k, e in errors.items())
    return rows


def _row(nodes, coupling, variable, what, errors) -> dict:
    e = np.array(errors)
    above = e > ROUNDOFF
    order = float(np.polyfit(np.log(np.array(STEPS)[above]), np.log(e[above]), 1)[0]) if above.sum() >= 2 else None
    return {"nodes": nodes, "coupling": coupling, "variable": variable, "objective": what, "steps": list(STEPS),
            "errors": e.tolist(), "order": order}


def accuracy_table(rows) -> str:
    lines = ["| coupling | variable | objective | " + " | ".join(f"h = {h:g}" for h in STEPS) + " | order |",
             "|---|---|---|" + "---|" * len(STEPS) + "---|"]
    for r in rows:
        order = "round-off" if r["order"] is None else f"{r['order']:.2f}"
        lines.append(f"| {r['coupling']} | {r['variable']} | {r['objective']} | "
                     + " | ".join(f"{e:.1e}" for e in r["errors"]) + f" | {order} |")
    return "\n".join(lines)


def table(results) -> str:
    lines = ["| vertices | coupling | unknowns | parameters | forward (s) | Newton its | gradient on Newton's factor "
             "(s, solves) | gradient on the equilibrium's (s, solves) | ratio |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        s, c = r["seconds"], r["counts"]
        lines.append(f"| {r['nodes']} | {r['coupling']} | {r['unknowns']} | {r['parameters']} | "
                     f"{s['forward']['median']:.3f} | {c['forward']['iterations']} | "
                     f"{s['gradient_newton_factor']['median']:.4f}, {c['gradient_newton_factor']['solves']} | "
                     f"{s['gradient_equilibrium_factor']['median']:.4f}, "
                     f"{c['gradient_equilibrium_factor']['solves']} | "
                     f"{r['ratio_newton_factor']:.3f} / {r['ratio_equilibrium_factor']:.3f} |")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nodes", type=int, nargs="+", default=[300, 3000])
    ap.add_argument("--couplings", nargs="+", default=["energy", "state"])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--accuracy", action="store_true", help="the gradient's error, not its cost")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    if args.accuracy:
        data = C.record("adjoint_accuracy")
        rows = [row for n in args.nodes for c in args.couplings for row in accuracy(n, c)]
        data["results"] = rows
        C.save(args.out or FOLDER / "adjoint_accuracy.json", data)
        print(accuracy_table(rows))
        return
    data = C.record("adjoint")
    for coupling in args.couplings:   # every kernel compiled (or loaded) before anything is timed
        measure(200, coupling, 1)
    results = [measure(n, c, args.repeat) for n in args.nodes for c in args.couplings]
    data["results"] = results
    C.save(args.out or RESULTS, data)
    print(table(results))


if __name__ == "__main__":
    main()
