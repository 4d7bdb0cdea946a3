"""``photoshell design``: the loop of a static design (docs/guide/design.md), which the driver
(:mod:`.driver`) hands to SciPy.

One evaluation of the objective at the coefficients ``c`` (:mod:`.fields`) is

1. **a forward solve**: the first is the base case's path as ``photoshell run`` follows it
   (:func:`..run.static_follower`), from the flat sheet to the schedule's final load, at the
   start's design values; every later one is Newton at that final load from the
   equilibrium of the last *accepted* iterate (no minimiser, which could leave the branch),
   continued along the straight line in ``c`` from that iterate where Newton fails from
   it, so the design stays on one branch;
2. **its stability**, settled as the path settles a point (:meth:`~..solvers.continuation.point.Corrector.settle`):
   the inertia of the Hessian (the energy coupling) or of the mechanical Hessian (the state
   coupling), on the factorisation it then holds of the equilibrium's Jacobian;
3. **the gradient** by the adjoint (:func:`~..solvers.adjoint.adjoint_gradient`) on that
   factorisation (one solve), pulled back through the basis (``dg/dc = B^T dg/dp``).

**A bifurcation crossed** between the last accepted iterate and an evaluation (the count of
negative eigenvalues changed) is recorded, reported, and (``optimizer.on_bifurcation =
"stop"``, the default) ends the design at the last iterate before it: its gradient is not
differentiated through.
"""

from __future__ import annotations

import copy
import dataclasses
import time

import numpy as np

from ..errors import CaseError, ConvergenceError
from ..output import layout
from .evaluations import Evaluation, Evaluations, Stop
from .objective import DesignObjective, target_positions
from .spec import DesignSpec


#: Halvings of a forward solve's step in the design before the design gives up.
MAX_CUTS = 8
#: A forward solve whose equilibrium, moved back by its first-order sensitivity, misses the
#: start by more than this fraction of the step left the branch (:meth:`DesignLoop._jumped`).
JUMP = 0.5


def negative_count(spectrum, potential: bool) -> int | None:
    """The stability's count of negative eigenvalues at a settled point: the Hessian's inertia
    (the energy coupling), the mechanical Hessian's (the state coupling); None when unknown."""
    if spectrum is None:
        return None
    if potential:
        return spectrum.negative
    rates = spectrum.rates
    return None if rates is None else rates.mechanical_negative


class DesignLoop(Evaluations):
    """A design's model, fields, objective and solvers, and its evaluations (module doc).
    ``log(line)`` gets the progress lines; ``should_stop()`` (asked at each evaluation), when it
    returns a reason (a signal's name) or True, ends the design as a signal does."""

    def __init__(self, spec: DesignSpec, *, log=None, should_stop=None):
        from ..run import case_schedule, clamp_motion, path_options, static_follower, static_problem
        from ..shell.design import ShellDesign
        from .fields import Fields

        self._start(spec, log, should_stop)
        given, case, model = spec.case, self.case, self.model
        base = static_problem(case, model, case_schedule(case, model), clamp_motion(case, model))
        self.potential = base.potential
        self.options = dataclasses.replace(path_options(case), check_stability=True)
        try:
            self.design = ShellDesign(base, [v.variable for v in spec.variables])
        except ValueError as exc:
            raise CaseError(str(exc), file=spec.source, key="variables") from None
        self.fields = Fields(spec.variables, self.design, model.vertices, model.triangles, spec.smoothness)
        self.c0 = self.fields.initial(self.design.initial(), model.area)
        length = float(given.data.get("units", {}).get("length", 1.0))
        targets = {i: target_positions(term, model, spec.source, length)
                   for i, term in enumerate(spec.objective) if term.kind == "shape"}
        self.objective = DesignObjective(spec.objective, targets, self.fields)
        start = self.design.problem(self.fields.values(self.c0))
        self.follower, _ = static_follower(case, model, start.inner, self.options)
        self.t_end = start.inner.schedule.end
        self.solver_name = self.follower.factor.solver.name

    # -- the factorisations' counts ---------------------------------------------------
    def _factorizations(self) -> int:
        return sum(f.count for f in self.follower.accounts.factors)

    def _corrector(self, problem):
        from ..solvers.continuation.point import Corrector
        from ..solvers.continuation.steady import SteadyCorrector

        f = self.follower
        if self.potential:
            return Corrector(problem, f.factor, self.options, f.accounts)
        return SteadyCorrector(problem, f.factor, self.options, f.accounts, f.corrector.mechanical)

    # -- one evaluation ---------------------------------------------------------------
    def _forward(self, c, problem):
        """``(point, newton_iterations)``: the settled equilibrium of ``problem`` (the shell
        problem at the coefficients ``c``) at the final load (module doc): Newton from the
        last accepted iterate's equilibrium, continued along the straight line in ``c`` from
        that iterate's (its step halved, up to ``MAX_CUTS`` times, where Newton fails)."""
        self._cuts = 0
        if not self.evaluations:   # the base case's path
            iterations = [0]

            def on_step(rec, u):
                iterations[0] += int(rec.newton_iterations)

            f = self.follower
            u = f.initial(np.zeros(problem.n), on_step)
            status = f.run(u, f.steps.start, 0, on_step)
            here = f.state.here
            if status != "complete" or here is None or abs(here.t - self.t_end) > 1e-12 * max(1.0, abs(self.t_end)):
                raise ConvergenceError(f"the base case's path stopped before its final load ({f.stopped or status}); "
                                       "a design starts from the path's end", time=None if here is None else here.t)
            return here, iterations[0]
        previous = self.accepted[-1]
        u, s, ds, cuts, iterations = previous.u, 0.0, 1.0, 0, 0
        p_here = self.fields.values(previous.c)
        while True:
            s_next = min(1.0, s + ds)
            p_next = self.fields.values(previous.c + s_next * (c - previous.c))
            at = problem if s_next == 1.0 else self.design.problem(p_next)
            corrector = self._corrector(at.inner)
            r = self._newton(corrector, u)
            iterations += int(r.iterations)
            why = r.reason
            if r.converged and not self._jumped(at, u, r.u, p_next - p_here):
                u, s, p_here = r.u, s_next, p_next
                if s == 1.0:
                    break
                continue
            if r.converged:
                why = "the equilibrium found is not the continuation of the last one (another branch)"
            cuts += 1
            ds *= 0.5
            if cuts > MAX_CUTS:
                raise Stop(f"the forward solve failed at evaluation {len(self.evaluations)} after {cuts - 1} cuts "
                            f"of the step in the design (at {s:.4g} of it): {why}")
        point = corrector.settle(r.u, self.t_end, r, previous.point, quiet=True, rates=False)
        self._cuts = cuts
        return point, iterations

    def _jumped(self, designed, u_before, u_after, dp) -> bool:
        """Did Newton leave the branch? The equilibrium ``u_after`` at ``p + dp``, moved back by
        its own first-order sensitivity (``u - du/dp dp``, ``du/dp = -J^-1 F_p``, one solve on
        the factorisation Newton left, of its last iterate), should land near ``u_before``:
        it misses by the step's second-order part on one smooth branch, by the whole step when
        Newton went to another branch (``JUMP``)."""
        mass = designed.inner.mass
        step = u_after - u_before
        size = float(np.sqrt(step @ (mass * step)))
        if size == 0.0:
            return False
        back = self.follower.factor.solve(designed.parameter_jacobian(u_after, self.t_end, dp))
        miss = u_after + back - u_before
        if not np.all(np.isfinite(miss)):
            return True
        return float(np.sqrt(miss @ (mass * miss))) > JUMP * size

    def _newton(self, corrector, u0):
        """Newton on the equilibrium at the final load from ``u0`` (no minimiser: it could
        leave the branch)."""
        from ..solvers.newton import solve

        if not self.potential:
            return corrector.minimize(u0, self.t_end)   # a steady state's: Newton
        r = solve(corrector.problem, u0, self.t_end, self.follower.factor, self.options.newton,
                  eigensolver=corrector.eigensolver)
        self.follower.accounts.absorb(r)
        return r

    def _evaluate(self, c) -> Evaluation:
        from ..solvers.adjoint import adjoint_gradient

        t0, count0 = time.perf_counter(), self._factorizations()
        designed = self.design.problem(self.fields.values(c))
        point, iterations = self._forward(c, designed)
        objective = self.objective.at(designed)
        r = point.result
        fresh = r is not None and r.hessian_fresh and r.evaluation is not None and r.evaluation.hessian is not None
        out = adjoint_gradient(designed, point.u, self.t_end, objective, self.follower.factor,
                               key=("state", self.t_end), evaluation=r.evaluation if fresh else None)
        gradient = self.fields.pull(out.gradient)
        model = self.model
        positions = model.vertices + model.displacement(point.u, designed.inner.boundary(self.t_end))
        return Evaluation(len(self.evaluations), c, out.value, dict(objective.parts), gradient, point.u, point,
                          negative_count(point.spectrum, self.potential), positions,
                          {"newton_iterations": iterations, "factorizations": self._factorizations() - count0,
                           "adjoint_solves": out.solves, "adjoint_factorizations": out.factorizations,
                           "step_cuts": self._cuts,
                           "wall_time": time.perf_counter() - t0})

    def _check(self, ev: Evaluation) -> None:
        """A bifurcation crossed since the last accepted iterate (module doc)."""
        if not self.accepted:
            return
        before = self.accepted[-1].negative
        if ev.negative is not None and before is not None and ev.negative != before:
            self._crossed(ev, {"negative_before": before, "negative_after": ev.negative},
                         "a bifurcation was crossed", f"{before} -> {ev.negative} negative eigenvalues")

    # -- what run_design writes -------------------------------------------------------
    def describe(self) -> dict:
        """design.json's entries of this loop: the coupling, the mesh, the final load, the variables."""
        model = self.model
        return {"coupling": "energy" if self.potential else "state",
                "mesh": {"vertices": len(model.vertices), "faces": len(model.triangles)},
                "final_load": self.t_end, "variables": [f.record() for f in self.fields.fields]}

    def cell_fields(self, c) -> dict:
        """The designed fields at ``c`` per face, for the iterates' series."""
        return _cell_fields(self, c)

    def designed_case(self, best: Evaluation):
        """``(case, director or None, mask or None)`` of the best design (:func:`designed_case`)."""
        return designed_case(self, best)


def _cell_fields(loop: DesignLoop, c) -> dict:
    """The designed fields at ``c`` per face, for the iterates' series."""
    p = loop.fields.values(c)
    out = {}
    for f in loop.fields.fields:
        values = p[f.target]
        if f.variable.kind == "director_angle":
            out["director_angle_deg"] = np.degrees(values)
        else:
            out["light_weight"] = values
    return out


def designed_case(loop: DesignLoop, best: Evaluation) -> tuple[dict, np.ndarray | None, np.ndarray | None]:
    """The base case (its resolved tables) with the best design's fields as files:
    ``(case, director (F, 3) or None, mask (F,) or None)``."""
    from ..shell.design import DIRECTOR, WEIGHT, director_from_angles

    design = loop.design
    p = loop.fields.values(best.c)
    data = copy.deepcopy(loop.spec.case.data)
    data["output"]["directory"] = ""
    director = mask = None
    if DIRECTOR in design.variables:
        director = director_from_angles(design.frame, p[design.slice(DIRECTOR)])
        data["director"] = {"pattern": "file", "file": layout.DESIGNED_DIRECTOR}
    if WEIGHT in design.variables:
        mask = np.clip(p[design.slice(WEIGHT)], 0.0, 1.0)
        data["light"]["mask"] = layout.DESIGNED_MASK
    return data, director, mask
