"""The path follower: equilibria of a problem along its load parameter ``t``.

One step is five moves, each owned by a module of this package:

1. **propose** the next load (:mod:`.steps`: the step size, landing on the
   schedule's keyframes and grid) and, if a fold lies within it, follow the
   curve round it instead (:func:`.snap.through_fold`);
2. **correct** the predicted state at that load (:mod:`.point`), cutting the
   step when the corrector fails;
3. **settle** it: stability, eigenpairs and tangent on one factorisation
   (the eigenpairs only where a crossing may be within reach: past the
   first critical point the inertia alone watches the rest);
4. **observe** it with the events (:mod:`.events`: symmetry breaking, a
   saddle, split and return, a stop, the user's crossings) and let their
   actions respond (:mod:`.snap`);
5. **emit** it: a :class:`..records.StepRecord` to ``on_step``, and the
   follower's state (:mod:`.state`) for a resume.

Nothing here writes files: every step is handed to ``on_step``, and every
event is a typed record in :attr:`Follower.events`.
"""

from __future__ import annotations

import time as _time

import numpy as np

from ...errors import ConvergenceError
from .. import records as rec_
from ..bifurcation import SymmetricBranch
from ..linear import Factor
from . import snap
from . import state as state_
from .events import (MechanicalLoss, Observation, RateCrossing, Saddle, SplitAndReturn, StopAfterSplit,
                     SymmetryBreaking)
from .options import PathOptions
from .point import Accounts, Corrector
from .state import PathState, Point
from .steady import SteadyCorrector
from .steps import StepControl


class Follower:
    """Follows a problem's equilibria from ``start`` to ``end`` in ``t`` (module doc).

    ``monitor`` (:class:`..problem.Monitor`) turns on the symmetric branch's analysis;
    ``events`` are more events to watch (after the built-in ones)."""

    def __init__(self, problem, solver, options: PathOptions, *, start: float, end: float,
                 landings=(), monitor=None, events=(), mechanical_solver=None):
        self.problem = problem
        self.options = options
        self.monitor = monitor
        self.steps = StepControl(options, start=start, end=end, landings=landings)
        self.factor = Factor(solver, problem.pattern)
        potential = getattr(problem, "potential", True)
        if potential:
            self.accounts = Accounts(self.factor)
            self.corrector = Corrector(problem, self.factor, options, self.accounts)
        else:
            # a non-potential problem: ``solver`` factorises its Jacobian (non-symmetric),
            # ``mechanical_solver`` its relaxation matrix (symmetric: the mechanical inertia)
            if mechanical_solver is None:
                raise ValueError("a non-potential problem needs a mechanical_solver for its relaxation matrix")
            mechanical = Factor(mechanical_solver, problem.pattern)
            self.accounts = Accounts(self.factor, also=(mechanical,))
            self.corrector = SteadyCorrector(problem, self.factor, options, self.accounts, mechanical)
        self.eigensolver = self.corrector.eigensolver
        self.state = PathState(dt=options.step)
        self.symmetric = None
        if potential and monitor is not None and options.check_stability and options.eigenvalues > 0:
            self.symmetric = SymmetricBranch(problem, monitor, self.factor, options.newton, options.bifurcation,
                                             step=options.step, eigensolver=options.eigensolver)
            self.symmetric.history = self.state.anchors
        # the built-in events: an energy's (symmetry breaking, saddles, split and return), or a
        # steady state's (its growth rates crossing zero)
        if potential:
            self.watch = [SymmetryBreaking(), Saddle(), SplitAndReturn()]
        elif options.check_stability and options.eigenvalues > 0:
            tol = options.bifurcation.tolerance
            self.watch = [MechanicalLoss(tol), RateCrossing(tol), Saddle()]
        else:
            self.watch = []
        if options.stop_after_split:
            self.watch.append(StopAfterSplit())
        self.watch.extend(events)
        #: may a point go without eigenpairs where none is near zero (:meth:`_quiet`)? Not
        #: when an event reads them at every point (a crossing of the smallest eigenvalue),
        #: nor on a steady state's path (its rates are watched at every point)
        self._may_quiet = (potential and options.check_stability and options.eigenvalues > 0
                           and not options.every_step
                           and not any(getattr(e, "needs_spectrum", False) for e in events))
        #: why the path ended before ``end``, if it did
        self.stopped = ""
        self._stop = ""

    @property
    def events(self) -> list[rec_.Record]:
        """Typed records of what happened on the path (summary.json ``bifurcations``)."""
        return self.state.events

    # -- observe and emit ------------------------------------------------------------
    def observe(self, point: Point, t_prev: float, index: int) -> Point:
        """Let every event observe a converged step and its actions respond; returns the
        point the path goes on from."""
        st = self.state
        st.trend.remember(point.t, point.spectrum)
        spec = point.spectrum
        analysed = (spec is not None and (len(spec.eigenvalues) > 0 or spec.inertia_only)
                    and self.symmetric is not None)
        obs = Observation(point, t_prev, index, self.monitor, analysed, st.branch)
        for event in self.watch:
            out = event.observe(obs, self)
            if out is None:
                continue
            if out.record is not None:
                st.events.append(out.record)
            if out.action is not None:
                obs.point = snap.respond(self, out.action, obs.point)
            if out.stop:
                self._stop = out.stop
        return obs.point

    def emit(self, index, point: Point, on_step, wall0, cuts=0, how="load"):
        """Hand a step to ``on_step`` (with its place along the path) and start new accounts."""
        st = self.state
        rec = rec_.step_record(index, point.t, point.result, point.spectrum, cuts=cuts, branch=st.branch,
                               wall_time=_time.perf_counter() - wall0, path=how, **self.accounts.record())
        st.path_time = point.t if st.last_time is None else st.path_time + abs(point.t - st.last_time)
        st.last_time = point.t
        rec.path_time = st.path_time
        on_step(rec, point.u)
        self.accounts.reset()
        return _time.perf_counter()

    def _quiet(self, t: float) -> bool:
        """Past the first critical point (and off a watched symmetric branch), may the point
        at ``t`` go without its eigenpairs (:meth:`.steps.StepControl.quiet`)?"""
        st = self.state
        return (self._may_quiet and st.critical_seen and (st.branch != "primary" or self.symmetric is None)
                and self.steps.quiet(st.trend, self.problem.mass, t))

    def _stop_now(self) -> bool:
        if self._stop:
            self.stopped = self._stop
            return True
        return False

    # -- the loop ------------------------------------------------------------------
    def _prime(self):
        """Factorise the Hessian of the reference state (``u = 0``) at ``start`` first: a
        sparse solver fixes its ordering and scaling (PARDISO's matching) on the first
        matrix it sees, so a run and its resume see the same first matrix and take the
        same steps to the same numbers."""
        zero, start = np.zeros(self.problem.n), self.steps.start
        first = [(self.factor, self.problem.evaluate(zero, start, 2).hessian)]
        mechanical = getattr(self.corrector, "mechanical", None)
        if mechanical is not None:  # a steady state's mechanical factorisation sees its first matrix too
            first.append((mechanical, self.problem.relaxation(zero, start)))
        for factor, data in first:
            try:
                factor.exact(data)
            except (FloatingPointError, RuntimeError):
                pass

    def initial(self, u0, on_step):
        """The equilibrium at ``start`` (step 0); returns it."""
        wall0 = _time.perf_counter()
        self.accounts.reset()
        self._prime()
        start = self.steps.start
        r = self.corrector.minimize(self.corrector.improved(u0, start), start)
        if not r.converged:
            raise ConvergenceError(f"Newton failed at the first keyframe: {r.reason}", step=0, time=start)
        point = self.corrector.settle(r.u, start, r, self.state.here)
        point = self.observe(point, start, 0)
        self.state.here = point
        self.emit(0, point, on_step, wall0)
        return point.u

    def run(self, u, t, index, on_step, should_stop=lambda: False) -> str:
        """Advance from the equilibrium ``u`` at ``t`` (step ``index`` done) to ``end``.

        Returns ``"complete"`` or ``"interrupted"``; raises ConvergenceError."""
        st, steps, corrector = self.state, self.steps, self.corrector
        mass = self.problem.mass
        if st.here is None or st.here.t != t:
            r = corrector.minimize(u, t)
            st.here = corrector.settle(r.u, t, r, st.here)
        while not steps.done(t):
            if should_stop():
                return "interrupted"
            wall0 = _time.perf_counter()
            self.accounts.reset()
            here = st.here
            # propose
            dt = min(st.dt, steps.limit(st.trend, mass, st.critical_seen, t))
            if steps.fold_ahead(st.trend, here, mass, dt, st.dt):
                out = snap.through_fold(self, index, on_step, wall0)
                if out is not None:
                    index, t = out, st.here.t
                    if self._stop_now():
                        return "complete"
                    continue
            # correct
            cuts = 0
            near_fold = steps.fold_like(st.trend, here, mass, st.dt)
            while True:
                t_next = steps.land(t, dt)
                start = corrector.predict(here, st.previous, t_next)
                # near a fold a minimiser slides off to another branch: Newton only
                r = corrector.correct(here, start, t_next, minimise=not near_fold)
                if r.converged and not (near_fold and corrector.jumped(here, start, r)):
                    break
                if r.converged:
                    r.converged, r.reason = False, "the corrector left the branch (a fold is near)"
                cuts += 1
                dt = 0.5 * (t_next - t)
                if near_fold or steps.exhausted(cuts, dt):
                    held = (st.here, st.previous, list(st.trend.items))
                    out = snap.through_fold(self, index, on_step, wall0, failed=(t_next, r.reason, cuts - 1))
                    if out is None and near_fold and not steps.exhausted(cuts, dt):
                        # no fold after all: back to the last equilibrium (and the spectra the
                        # step limit reads), and cut the step as any failed step is cut (the
                        # minimiser allowed again)
                        st.here, st.previous, st.trend.items = held
                        near_fold = False
                        continue
                    if out is None:
                        raise ConvergenceError(
                            f"Newton failed at step {index + 1} (load {t_next:.6g}) after {cuts - 1} step cuts: "
                            f"{r.reason}; no fold was found there either; try a smaller light.step, a larger "
                            "solver.max_iterations or a finer mesh", step=index + 1, time=t_next)
                    r = None
                    break
            if r is None:  # the fold's way round replaced the step
                index, t = out, st.here.t
                if self._stop_now():
                    return "complete"
                continue
            # settle, observe, emit
            taken = t_next - t
            point = corrector.settle(r.u, t_next, r, st.here, quiet=self._quiet(t_next), warm=st.trend.vectors)
            branch = st.branch
            point = self.observe(point, t, index + 1)
            # the last two equilibria of one smooth piece of the path make the next predictor
            # (not across a landing point: the schedule's rate jumps there, u(t) has a kink)
            smooth = st.branch == branch and point.result is r and not steps.on_landing(t_next)
            st.previous = here if smooth else None
            st.here = point
            # the next step's size is part of the state the step hands on (a resume from it
            # takes the step the uninterrupted run takes)
            st.dt = steps.after(taken, dt, r.iterations, cuts)
            t = t_next
            index += 1
            self.emit(index, point, on_step, wall0, cuts)
            if self._stop_now():
                return "complete"
        return "complete"

    # -- resume ----------------------------------------------------------------------
    def state_arrays(self) -> dict:
        """Everything the next step needs, as arrays and one JSON string (for state.npz)."""
        self.state.shift_hint = self.factor.shift_hint
        return state_.to_arrays(self.state)

    def restore(self, data) -> tuple[np.ndarray, float]:
        """Take up a :meth:`state_arrays` again; returns ``(u, t)``."""
        self._prime()
        st = state_.from_arrays(data, self.state, lambda u, t: self.problem.evaluate(u, t, 2))
        here = st.here
        spec = here.spectrum
        if spec is not None:
            # the held factorisation for the first corrector iteration: the same matrix as before
            data_h = here.result.evaluation.hessian
            if spec.shift:
                data_h = data_h.copy()
                data_h[self.factor.diagonal] += spec.shift * self.problem.mass
            self.factor.exact(data_h, key=("state", here.t), low_rank=here.result.evaluation.low_rank)
        self.factor.shift_hint = st.shift_hint
        return here.u, here.t
