"""``photoshell design``: the driver of a design (docs/guide/design.md). It picks the loop of the
design file's base case (:func:`make_loop`: :class:`.loop.DesignLoop` for static equilibria,
:class:`.kinetic.KineticDesignLoop` for a kinetic run) and hands it to SciPy's ``minimize``
(L-BFGS-B, or SLSQP with the loop's constraints) with the value and the gradient together
(``jac=True``). Each of its iterations is an accepted iterate: recorded in design.json and the
iterates' series, and reported on a line. A jump of the map between iterates is the loop's to
watch (:meth:`.evaluations.Evaluations._crossed`). The best accepted iterate becomes
``designed_case.toml``.
"""

from __future__ import annotations

import time

import numpy as np

from .._signals import stop_flag
from ..output import layout
from .evaluations import Stop
from .spec import DesignSpec


def _objective_record(spec) -> list[dict]:
    return [{"kind": t.kind, "label": t.label, "weight": t.weight}
            | ({"target": t.target} if t.kind == "shape" else {"name": t.name, "value": t.value})
            | ({"window": None if t.window is None else list(t.window)} if t.kind == "tracking" else {})
            for t in spec.objective]



def make_loop(spec: DesignSpec, *, log=None, should_stop=None):
    """The loop of ``spec``: a kinetic design's (:class:`.kinetic.KineticDesignLoop`) when its
    base case has ``[light.kinetics]``, a static one's (:class:`DesignLoop`) otherwise."""
    if "kinetics" in spec.case.data["light"]:
        from .kinetic import KineticDesignLoop

        return KineticDesignLoop(spec, log=log, should_stop=should_stop)
    from .loop import DesignLoop

    return DesignLoop(spec, log=log, should_stop=should_stop)


def run_design(spec: DesignSpec, directory, *, overwrite=False, log=None, should_stop=None) -> dict:
    """Run the design ``spec`` into ``directory`` (module doc); returns design.json's record."""
    from scipy.optimize import minimize

    from .. import __version__
    from ..output.design_folder import DesignFolder
    from ..output.run_folder import environment, now

    log = log or (lambda line: None)
    t_start = time.perf_counter()
    folder = DesignFolder(directory, overwrite=overwrite)
    series = None
    record = {"photoshell_version": __version__, "status": layout.RUNNING, "stop_reason": "",
              "design_file": spec.source, "base_case": spec.case.source, "started": now()}
    try:
        with stop_flag() as flag:
            def stop():
                """Why the design should stop now (a signal's name, "the caller"), or None."""
                if flag["stop"] is not None:
                    return flag["stop"]
                return "the caller" if should_stop is not None and should_stop() else None

            loop = make_loop(spec, log=log, should_stop=stop)
            model = loop.model
            record |= loop.describe() | {
                       "objective": _objective_record(spec), "smoothness": spec.smoothness,
                       "optimizer": {"method": spec.method, "max_iterations": spec.max_iterations,
                                     "tolerance": spec.tolerance, "on_bifurcation": spec.on_bifurcation},
                       "coefficients": loop.fields.size, "environment": environment(loop.solver_name),
                       "iterations": [], "bifurcations": loop.bifurcations}
            folder.write_targets(loop.objective.targets)
            series = folder.series(model.triangles)
            fixed = model.clamped.astype(np.int32)

            def write():
                best = loop.best
                record["best"] = None if best is None else {"iteration": loop.accepted.index(best),
                                                            "objective": best.value}
                record["evaluations"] = len(loop.evaluations)
                record["wall_time"] = time.perf_counter() - t_start
                folder.write_design(record)

            def iterate(c):
                ev = loop.accept(c)
                k = len(loop.accepted) - 1
                entry = {"iteration": k, "evaluation": ev.index, "objective": ev.value, "parts": ev.parts,
                         "gradient_norm": float(np.linalg.norm(ev.gradient)), "negative_eigenvalues": ev.negative,
                         "cost": ev.cost, "wall_time": time.perf_counter() - t_start}
                record["iterations"].append(entry)
                series.write_step(float(k), ev.positions, {"displacement": ev.positions - model.vertices,
                                                           "fixed": fixed}, loop.cell_fields(c))
                write()
                cost = ev.cost
                stability = "" if ev.negative is None else f", negative eigenvalues {ev.negative}"
                log(f"iteration {k}: objective {ev.value:.6g}, |gradient| {entry['gradient_norm']:.3g}"
                    f"{stability}; {cost['evaluations']} evaluation(s), "
                    f"{cost['newton_iterations']} Newton iterations, {cost['factorizations']} factorisations, "
                    f"{cost['adjoint_solves']} adjoint solves, {cost['wall_time']:.2f} s")
                why = stop()
                if why:
                    raise Stop(f"stopped by {why} after iteration {k}", interrupted=True)

            def fun(c):
                ev = loop.evaluate(c)
                return ev.value, ev.gradient

            kind = {"L-BFGS-B": {"ftol": spec.tolerance, "gtol": spec.tolerance},
                    "SLSQP": {"ftol": spec.tolerance}}[spec.method]
            extra = {"constraints": loop.fields.constraints()} if spec.method == "SLSQP" else {}
            status = layout.COMPLETE
            try:
                iterate(loop.c0)   # iteration 0: the start
                res = minimize(fun, loop.c0, jac=True, method=spec.method, bounds=loop.fields.bounds(),
                               callback=iterate, options={"maxiter": spec.max_iterations, **kind}, **extra)
                reason = f"{spec.method}: {res.message}"
                if not any(np.array_equal(e.c, res.x) for e in loop.accepted):
                    iterate(res.x)   # the optimiser's answer, when its last step was no callback's
            except Stop as stop_:
                reason = stop_.reason
                status = layout.INTERRUPTED if stop_.interrupted else layout.COMPLETE
            record["stop_reason"] = reason
            best = loop.best
            if status == layout.COMPLETE and best is not None:
                case, director, mask = loop.designed_case(best)
                folder.write_designed_case(case, director, mask)
            record["status"] = status
            record["finished"] = now()
            write()
            tail = "" if best is None else f"; best objective {best.value:.6g} at iteration {record['best']['iteration']}"
            log(f"{status}: {reason}{tail}")
            return record
    except BaseException as exc:
        if record["status"] == layout.RUNNING and "iterations" in record:
            interrupted = isinstance(exc, KeyboardInterrupt)
            record["status"] = layout.INTERRUPTED if interrupted else layout.FAILED
            record["stop_reason"] = "interrupted" if interrupted else str(exc)
            try:
                folder.write_design(record)
            except Exception:  # noqa: BLE001 - the original error matters more
                pass
        raise
    finally:
        if series is not None:
            series.close()
        folder.release()
