"""One minimisation of a run's last state, iteration by iteration: for looking at how Newton
and the valley walks behave on a real shell (docs/guide/stability.md, "Neutral modes").

It loads the run folder's resolved ``case.toml`` and its ``state.npz`` (the last accepted
state ``u`` at schedule time ``t``), builds the problem as ``photoshell run`` does, and
minimises at ``t + --dt`` from ``u`` with the case's Newton options, printing each iteration
(energy, relative residual, step length, shift of the factorisation; a walk is step -2, a
negative-curvature step -1). With ``--walk`` it calls the valley walk itself from ``u``, up to
``--walks`` times, and prints how far each one moved the state and by how much it lowered
the energy.

    python -m benchmarks.probe_minimize results/neutral_valley/cap_psi30_walks8/001_psi=30 --dt 2e-5
    python -m benchmarks.probe_minimize RUN --walk --walks 3
    python -m benchmarks.probe_minimize RUN --dt 0.005 --set solver.reuse=exact
    python -m benchmarks.probe_minimize RUN --dt 0.005 --plain 6   # full steps, taken apart by eigenmode

Copy the folder first if its run is still going: the script only reads it, but the run
rewrites ``state.npz`` after every step. Nothing is written; the numbers depend on the code
version (``photoshell_cli``) the script imports.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np


def problem_at(folder: Path, sets=()):
    """``(problem, follower, options, u, t)`` of the run folder's case (with ``sets``,
    KEY=VALUE overrides as ``photoshell run --set``) and last state."""
    from photoshell_cli.case.load import Case, load_case
    from photoshell_cli.case.units import model_data
    from photoshell_cli.mesh.build import build_mesh
    from photoshell_cli.run import build_model, path_follower
    from photoshell_cli.shell.light import Schedule

    case = load_case(folder / "case.toml", sets)
    case = Case(model_data(case.data), case.source)
    if case.data["light"].get("kinetics") is not None:
        raise SystemExit(f"{folder}: a kinetics run; this script minimises static problems only")
    vertices, triangles = build_mesh(case)
    model = build_model(case, vertices, triangles)
    schedule = Schedule.from_keyframes(case.data["light"]["keyframes"])
    problem, follower, _, options = path_follower(case, model, schedule)
    from photoshell_cli.output.reader import Run

    state = Run(folder).state()
    return problem, follower, options, np.array(state["u"]), float(state["time"])


def plain(problem, follower, u, t, iterations: int, modes: int = 4) -> int:
    """Full Newton steps from ``u``, each taken apart along the smallest eigenpairs (M-orthonormal):
    where the step goes, and whether the energy along it is the quadratic model's."""
    factor, eig = follower.factor, follower.eigensolver
    M = problem.mass
    print("iteration  residual  shift  |dx|  smallest eigenvalues  the step along their modes  "
          "dE(1/2), dE(1) and the model's dE(1)")
    for it in range(iterations):
        ev = problem.evaluate(u, t, 2)
        factor.definite(ev.hessian)
        dx = -factor.solve(ev.gradient)
        vals, vecs = eig(ev.hessian, factor, modes)
        along = vecs.T @ (M * dx)
        model = float(ev.gradient @ dx) / 2.0  # g.dx + dx.K.dx / 2 for the Newton step of K
        de = [problem.evaluate(u + s * dx, t, 0).energy - ev.energy for s in (0.5, 1.0)]
        print(f"{it:3d}  {ev.residual:.3g}  {factor.shift:.2g}  {np.linalg.norm(dx):.3g}  "
              f"{np.array2string(np.asarray(vals), precision=2)}  {np.array2string(along, precision=2)}  "
              f"{de[0]:.3g} {de[1]:.3g} ({model:.3g})", flush=True)
        u = u + dx
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("folder", type=Path, help="a run folder with case.toml and state.npz")
    ap.add_argument("--dt", type=float, default=0.0, help="minimise at the state's time plus this (default 0)")
    ap.add_argument("--walk", action="store_true", help="call the valley walk itself instead of minimising")
    ap.add_argument("--walks", type=int, default=1, help="with --walk: walks in a row (default 1)")
    ap.add_argument("--plain", type=int, default=0, metavar="N",
                    help="instead: N plain Newton iterations (full steps, no line search, no walks), each with "
                         "the smallest eigenpairs, the step's components along them and the energy at half and "
                         "the full step against the quadratic model's")
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                    help="override a key of the run's case (solver.* keys change the minimisation; repeatable)")
    args = ap.parse_args(argv)
    for name in ("case.toml", "state.npz"):
        if not (args.folder / name).exists():
            raise SystemExit(f"{args.folder}: no {name} (not a run folder, or a run that has not written a step)")

    from photoshell_cli.solvers import newton

    problem, follower, options, u, t0 = problem_at(args.folder, args.sets)
    t = t0 + args.dt
    factor, eig = follower.factor, follower.eigensolver
    print(f"{args.folder}: state at t = {t0:.10g}, minimised at t = {t:.10g}; {u.size} unknowns, "
          f"tolerance {options.newton.tolerance:g}, valley_walks {options.newton.valley_walks}")
    if args.plain:
        return plain(problem, follower, u, t, args.plain)
    if not args.walk:
        t1 = time.perf_counter()
        r = newton.minimize(problem, u, t, factor, options.newton, eigensolver=eig)
        print(f"converged {r.converged} ({r.reason or 'residual below the tolerance'}): {r.iterations} iterations, "
              f"{r.valley_walks} walks, {r.factorizations} factorisations, {time.perf_counter() - t1:.1f} s")
        print("iteration  energy  residual  step  shift")
        for it, energy, res, alpha, shift in r.history:
            print(f"{it:4d}  {energy:.12g}  {res:.3g}  {alpha:g}  {shift:.3g}")
        return 0 if r.converged else 1
    for k in range(args.walks):
        ev = problem.evaluate(u, t, 2)
        spectrum = newton.smallest_pairs(ev, factor, eig)
        calls = []

        def counted(w, order, _calls=calls):
            _calls.append(order)
            return problem.evaluate(w, t, order)

        t1 = time.perf_counter()
        r = newton.valley_walk(problem, u, ev, factor, spectrum, options.newton.tolerance, counted)
        moved = ("found no valley to walk" if r is None else
                 f"moved the state by {np.linalg.norm(r[0] - u):.3g} (2-norm), energy {r[1].energy - ev.energy:+.3g} "
                 f"of {ev.energy:.6g}, residual {ev.residual:.3g} -> {r[1].residual:.3g}")
        print(f"walk {k + 1}: smallest eigenvalues {np.array2string(np.asarray(spectrum[0]), precision=3)}; "
              f"{moved}; {len(calls)} evaluations ({calls.count(2)} with a Hessian), {time.perf_counter() - t1:.1f} s")
        if r is None:
            break
        u = r[0]
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
