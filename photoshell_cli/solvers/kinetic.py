"""Time integration of a problem with a history: one equilibrium per time step.

A problem with a history (photo-kinetics: a state that lags the load) offers,
besides ``n``, ``pattern``, ``mass`` and ``size`` (:mod:`.problem`),

``initial_history()``       the history at the start (opaque to this module: an array);
``step(history, u0, t0)``   the :class:`~.problem.Problem` of the time step that starts
                            from the state ``u0`` with ``history`` at ``t0``; its load
                            parameter is the step's end time ``t1 > t0``;
``advance(step, u1, t1)``   the history at ``t1`` once the step ended in ``u1``;
``state_scale``             (TR-BDF2) the scale of the differential state, the error's unit;
``potential``               (optional, True if absent) whether each step is an energy's
                            minimisation, or a non-potential problem (:mod:`.problem`):
                            the zero of a residual ``F`` with a non-symmetric Jacobian,
                            whose ``relaxation(u, t)`` is the symmetric matrix whose
                            inertia is the state's stability and whose ``held(u, t)`` is
                            the potential problem a mechanically unstable state goes down
                            on (photo-kinetics: the photo-curvature held).

and, for the scheme ``"tr_bdf2"``, the step problem ``step(history, u0, t0)`` is also the
owner of the differential state ``y`` (an array; photo-kinetics: the photo-curvature) and its
rate law ``dy/dt = f(y, u, t)``:

``step.state``              ``y0``, the differential state at the step's start;
``step.rate(y, u, t)``      ``f`` at ``y``, the state ``u`` and time ``t``;
``step.stage(known, w)``    the :class:`~.problem.Problem` of an implicit stage: its zero ``u``
                            at its load parameter ``t`` (the stage's end time) makes
                            ``y = known + w f(y, u, t)`` (``w`` in the problem's time units);
                            ``advance(stage, u, t)`` is the history there;
``stage.value(u, t)``       that ``y``.

For shooting a periodic orbit under a constant load (:mod:`.shooting`) a stage problem also
offers its linearisation (the step problem too: the backward-Euler stage ``known = state``,
``w = t - t0``):

``stage.sensitivity(u, t)`` at the stage's zero ``u`` at ``t``, ``(F_known, Y_u, Y_known)``:
                            ``F_known = dF/dknown`` (n x m) at fixed ``u`` (``F`` the residual,
                            ``evaluate(u, t).gradient``), ``Y_u = d value/du`` (m x n) and
                            ``Y_known = d value/dknown`` (m x m) at fixed ``known``; each anything
                            ``@`` applies to a vector (a dense or sparse matrix, a LinearOperator).

With ``J`` the stage's Jacobian at ``u`` (its ``hessian``), a change ``dknown`` moves the zero by
``du = -J^-1 F_known dknown`` and ``y`` by ``dy = Y_u du + Y_known dknown``: exact on the
factorisation of ``J`` the step's Newton made. Its derivative in the weight ``w`` needs nothing
more when, as the rate law states it, ``F`` depends on ``known`` and ``w`` only through ``y``
(the equilibrium at ``y`` held): ``y = known + w f(y, u(y), t)`` gives ``dy/dw = (dy/dknown) f``,
``f = (y - known) / w``.

The photo-kinetic shell (:mod:`..shell.kinetics`; ``y = c``, one factor a face, F faces) has a
stage's ``c = A known + B s(r)``, ``(A, B)`` the backward-Euler coefficients of ``h = w / tau``
(``euler_coefficients``), ``s = I v (m . n_f)`` with the step's visibility ``v`` held, and the
force ``F(r) = dE/dr (r; kappa = c K0)`` at ``c`` held. Its sensitivity is

* ``F_known = (dF/dc) A`` (n x F): ``dF/dc`` the force's derivative in each face's factor at
  fixed ``r`` (column ``f``: ``d^2E / dr dkappa_f`` applied to ``K0``; as many entries as the
  face's bending stencil has unknowns), times the scalar ``A``;
* ``Y_u = B ds/dr`` (F x n): each face's ``I v (m . dn_f/dr)``, nine entries a row (its three
  vertices' free unknowns; none on a hidden face), times ``B``;
* ``Y_known = A I`` (F x F);

the two factors of the non-symmetric part the Jacobian already holds, ``J = dF/dr|_c + (dF/dc)
B ds/dr``: a test of an implementation is that identity and central differences of ``F`` in
``known`` and of ``value`` in ``u``. A clamp's prescribed motion enters none of them (it is
the same at every step of a constant load).

The integrator owns the scheme's coefficients (a fact of the method); the problem owns what
``y`` is, how it moves, and how a stage problem holds it. **Backward Euler** (``scheme =
"backward_euler"``) is the step problem itself at ``t1``: ``y1 = y0 + dt f1``. **TR-BDF2**
(``"tr_bdf2"``; Bank et al. 1985, Hosea and Shampine 1996) is two such stages with the same
implicit weight ``gamma dt / 2`` (:data:`GAMMA` ``= 2 - sqrt(2)``): a trapezoid stage to
``t0 + gamma dt``, ``y_g = (y0 + (gamma dt / 2) f0) + (gamma dt / 2) f_g``, then a BDF2 stage
to ``t1``, ``y1 = (BDF2_NEW y_g - BDF2_OLD y0) + BDF2_WEIGHT dt f1``: one-step, self-starting,
second order and L-stable; a fixed point (``f = 0``) of the rates is a fixed point of both
stages, whatever ``dt``. ``f0`` is evaluated at the start state (nothing is kept between steps:
the history and a resume stay the backward-Euler ones). Its embedded estimate of the local
error of ``y1`` is ``est = 2 k dt (f0 / gamma - f_g / (gamma (1 - gamma)) + f1 / (1 - gamma))``,
``k =`` :data:`ERROR_CONSTANT`: ``k dt^3 y'''`` to leading order, which is ``y(t1) - y1``
(tests/solvers/test_kinetic.py checks it on ``y' = -y``). Its size is ``error = max |est| /
scale``, ``scale`` the larger of ``state_scale`` and the largest ``|y|`` at the step's ends.

With a ``tolerance``, TR-BDF2 sizes its steps by the error (the standard controller): a step
whose ``error <= tolerance`` is accepted and the next one is ``dt clamp(SAFETY (tolerance /
error)^(1/3), SHRINK_LIMIT, GROW_LIMIT)`` (within ``min_step`` and ``max_step``); a larger one is
rejected and tried again at that smaller size (at most ``REJECT_LIMIT`` of it; an error
still above ``tolerance`` below
``min_step`` is a ConvergenceError). After a landing point (the schedule's rate may jump
there) and after a snap the next step starts again at no more than ``step``. Without a
tolerance its steps are sized as backward Euler's (below), which with ``max_step = step`` is a
fixed step (the observed-order tests).

:class:`Integrator` walks the schedule with the path follower's step control
(:class:`~.continuation.steps.StepControl`: the step starts at ``step``, grows by ``grow``
after an easy step up to ``max_step``, is halved when the step fails, down
to ``min_step``; it lands on every landing point). Each step is Newton's
corrector (:func:`.newton.solve`) from a predictor, the secant through the
last two states (they are smooth in time, except across a landing point,
where the last state is the start); for an energy, :func:`.newton.minimize`
when that fails, for a residual Newton again from the last state. At the
converged state the stability is the inertia and smallest eigenpairs of the
step's Hessian (an energy) or of its relaxation matrix (a residual), on a
symmetric factorisation; an unstable state is left along its unstable mode to
the minimum below it (of the step's energy, or of the held problem's, from
which Newton then finds the step's zero) and recorded as a
:class:`~.records.Snap`. No critical point is refined: in time the state moves
on by itself.

**A fold.** Where the photo-curvature drifts a non-potential problem's mechanical equilibrium
to a fold (its relaxation matrix ``B`` goes singular and the equilibrium ends), no time step
past the fold has a zero near the last state, and halving the step only creeps toward it. When
Newton fails from the predictor and from the last state, the held problem's energy (the step's
photo-curvature at the last state held) is minimised from the last state: past the fold its
minimum there is gone and the descent lands on the next one, the snap of the fast mechanical
time scale, from which Newton finds the step's zero. Recorded as a :class:`~.records.Snap`
(``how = "held minimisation"``); a step that snapped is taken whatever TR-BDF2's error estimate
(it measures the jump of the state, not the scheme's error: the photo-curvature is continuous),
and the next one starts again at ``step``. (A held minimum that moved less than
:data:`FOLD_RATIO` times the last step's motion extrapolated, or :data:`FOLD_JUMP` of the size,
is no snap: the step fails and is cut as before.)
"""

from __future__ import annotations

import dataclasses
import json
import math
import time as _time

import numpy as np

from ..errors import ConvergenceError
from . import records as rec_
from . import spectrum as sp
from .continuation.options import PathOptions
from .continuation.point import Accounts, escape_start, jump
from .continuation.snap import ESCAPE_ATTEMPTS
from .continuation.state import json_default
from .continuation.steady import held_descent
from .continuation.steps import StepControl
from .linear import Factor
from .names import KINETIC_SCHEMES
from .newton import minimize, solve
from .records import Snap, StepRecord, code

#: A held minimisation that moves no vertex farther than this times the size is no snap.
FOLD_JUMP = 1e-4
#: ...nor one that moves it less than this many times the last step's motion extrapolated.
FOLD_RATIO = 10.0

#: A time step that would end within this fraction of itself before a landing point ends on it.
LANDING_STRETCH = 0.25
#: The schemes of a time step (module doc).
TR_BDF2, BACKWARD_EULER = KINETIC_SCHEMES
SCHEMES = (BACKWARD_EULER, TR_BDF2)
#: TR-BDF2's stage fraction: the trapezoid stage ends at ``t0 + GAMMA dt``; with this value
#: both stages have the implicit weight ``GAMMA dt / 2``, and the scheme is L-stable.
GAMMA = 2.0 - math.sqrt(2.0)
#: The BDF2 stage ``y1 = BDF2_NEW y_gamma - BDF2_OLD y0 + BDF2_WEIGHT dt f1``.
BDF2_NEW = 1.0 / (GAMMA * (2.0 - GAMMA))
BDF2_OLD = (1.0 - GAMMA) ** 2 / (GAMMA * (2.0 - GAMMA))
BDF2_WEIGHT = (1.0 - GAMMA) / (2.0 - GAMMA)
#: TR-BDF2's local error constant ``k``: ``y(t0 + dt) - y1 = k dt^3 y''' + O(dt^4)``.
ERROR_CONSTANT = (-3.0 * GAMMA**2 + 4.0 * GAMMA - 2.0) / (12.0 * (2.0 - GAMMA))
#: The order of the local error (the controller's exponent is its inverse).
ERROR_ORDER = 3
#: The error controller: the step it proposes is this fraction of the one the estimate
#: allows, and changes by at least ``SHRINK_LIMIT`` and at most ``GROW_LIMIT`` times at once.
SAFETY = 0.9
SHRINK_LIMIT = 0.2
GROW_LIMIT = 5.0
#: A rejected step is tried again at most this fraction of itself: below ``1 / (1 +
#: LANDING_STRETCH)``, so that the retry cannot stretch back onto the landing point it ended on.
REJECT_LIMIT = 0.7


def error_estimate(f0, f_gamma, f1, dt: float):
    """TR-BDF2's embedded estimate of the local error of ``y1`` over a step ``dt`` from the
    rates at its start, its trapezoid stage and its end (module doc)."""
    return (2.0 * ERROR_CONSTANT * dt) * (f0 / GAMMA - f_gamma / (GAMMA * (1.0 - GAMMA)) + f1 / (1.0 - GAMMA))


def step_factor(error: float, tolerance: float) -> float:
    """The controller's factor on the step after one of ``error`` (module doc)."""
    if error <= 0.0:
        return GROW_LIMIT
    return min(GROW_LIMIT, max(SHRINK_LIMIT, SAFETY * (tolerance / error) ** (1.0 / ERROR_ORDER)))


class Integrator:
    """Integrates a problem with a history from ``start`` to ``end`` (module doc).

    Its interface is the path follower's (``initial``, ``run``, ``state``,
    ``restore``, ``events``, ``stopped``), plus ``history``: the history of the
    last completed step. ``scheme`` is one of :data:`SCHEMES`; ``tolerance`` (TR-BDF2
    only) turns its error control on."""

    def __init__(self, problem, solver, options: PathOptions, *, start: float, end: float, landings=(),
                 mechanical_solver=None, scheme: str = BACKWARD_EULER, tolerance: float | None = None):
        if scheme not in SCHEMES:
            raise ValueError(f"scheme must be one of {SCHEMES}, not {scheme!r}")
        if tolerance is not None and not (scheme == TR_BDF2 and 0.0 < tolerance < 1.0):
            raise ValueError(f"a tolerance in (0, 1) sizes TR-BDF2's steps, got {tolerance!r} for {scheme!r}")
        self.scheme, self.tolerance = scheme, tolerance
        self.problem = problem
        self.options = options
        self.start, self.end = float(start), float(end)
        self.steps = StepControl(options, start=start, end=end, landings=landings, grid=False,
                                 stretch=LANDING_STRETCH, span_floor=1e-300)
        self.factor = Factor(solver, problem.pattern)
        #: each step an energy's minimisation, or a residual's zero (module doc)
        self.potential = getattr(problem, "potential", True)
        self.mechanical = self.factor
        if not self.potential:
            if mechanical_solver is None:
                raise ValueError("a non-potential problem needs a mechanical_solver for its relaxation matrix")
            self.mechanical = Factor(mechanical_solver, problem.pattern)
        also = () if self.mechanical is self.factor else (self.mechanical,)
        self.accounts = Accounts(self.factor, phases=("stability", "assembly", "factorization", "solve",
                                                      "line_search"), also=also)
        self.eigensolver = sp.eigensolver_for(problem, options.eigensolver)
        self.events: list[rec_.Record] = []
        self.stopped = ""
        self.branch = "primary"
        self.history = problem.initial_history()
        self.dt = options.step
        self._here = None          # (u, t) of the last completed step
        self._previous = None      # (u, t) of the one before, on the same smooth piece
        self._vectors = None       # the last step's eigenvectors (the next analysis starts from them)
        self._result = None
        self._fold_snap = None     # a snap past a fold found by the last correction (_fold)

    @property
    def here(self) -> tuple:
        """``(u, t)`` of the last completed step."""
        return self._here

    # -- pieces --------------------------------------------------------------------
    def _prime(self):
        """Factorise the step Hessian of the reference state first, as the path follower
        does: a run and its resume then see the same first matrix (PARDISO's ordering)."""
        zero = np.zeros(self.problem.n)
        step = self.problem.step(self.problem.initial_history(), zero, self.start)
        first = [(self.factor, step.evaluate(zero, self.start, 2).hessian)]
        if not self.potential:
            first.append((self.mechanical, step.relaxation(zero, self.start)))
        for factor, data in first:
            try:
                factor.exact(data)
            except (FloatingPointError, RuntimeError):
                pass

    def _predict(self, t_next) -> np.ndarray:
        u, t = self._here
        if self._previous is None:
            return u
        u0, t0 = self._previous
        return u + (u - u0) * ((t_next - t) / (t - t0))

    def _solve(self, step, u0, t):
        r = solve(step, u0, t, self.factor, self.options.newton,
                  eigensolver=self.eigensolver if self.potential else None)
        self.accounts.absorb(r)
        return r

    def _minimize(self, step, u0, t):
        """The step's equilibrium from ``u0``: its energy minimised, or (a residual) Newton."""
        if not self.potential:
            return self._solve(step, u0, t)
        r = minimize(step, u0, t, self.factor, self.options.newton, eigensolver=self.eigensolver)
        self.accounts.absorb(r)
        return r

    def _correct(self, step, start, t_next):
        start = step.improve(start, t_next)  # once a step: Newton and the minimiser take it as it is
        r = self._solve(step, start, t_next)
        if r.converged:
            return r
        if self.potential:
            r = self._minimize(step, start, t_next)
        if not r.converged and start is not self._here[0]:
            r = self._minimize(step, self._here[0], t_next)
        if not r.converged and not self.potential:
            r = self._fold(step, t_next) or r
        return r

    def _fold_threshold(self, t) -> float:
        """How far a held minimisation must move the state to be a snap: ``FOLD_RATIO`` times
        what the last step's motion extrapolates to over ``t - t_here``, and at least
        ``FOLD_JUMP`` of the size (a big step moves the held minimum too: it is no snap)."""
        floor = FOLD_JUMP * self.problem.size
        if self._previous is None:
            return floor
        (u0, t0), (u1, t1) = self._previous, self._here
        if t1 <= t0:
            return floor
        return max(floor, FOLD_RATIO * jump(u1, u0) * (t - t1) / (t1 - t0))

    def _fold(self, step, t):
        """Past a fold of the mechanical equilibrium (module doc, "A fold"): the held problem's
        minimum from the last state, then Newton on the step from it; the step's result, with a
        :class:`~.records.Snap` kept for :meth:`_complete`, or None (no snap: the held minimum
        did not move, or a solve failed)."""
        wall0 = _time.perf_counter()
        u0 = self._here[0]
        down, _ = held_descent(step, u0, t, u0, self.mechanical, self.options.newton,
                               method=self.options.eigensolver)
        self.accounts.absorb(down)
        if not down.converged or jump(down.u, u0) <= self._fold_threshold(t):
            return None
        r = self._solve(step, down.u, t)
        if not r.converged:
            return None
        before = float(self._result.energy) if self._result is not None else math.nan
        self._fold_snap = Snap(
            time=t, from_time=self._here[1], energy_before=before, energy_after=float(r.energy),
            energy_released=before - float(r.energy), jump=jump(r.u, u0), how="held minimisation",
            newton_iterations=int(down.iterations + r.iterations), wall_time=_time.perf_counter() - wall0,
            code=code("held_no_equilibrium"))
        return r

    def _analyse(self, step, r, t):
        """The stability at a converged step: of the step's Hessian (an energy), or of its
        relaxation matrix on the mechanical factorisation (a residual)."""
        o = self.options
        if not o.check_stability:
            return None
        t0 = _time.perf_counter()
        if self.potential:
            ev = r.evaluation if r.hessian_fresh and r.evaluation.hessian is not None else step.evaluate(r.u, t, 2)
            matrix = ev.hessian
        else:
            matrix = step.relaxation(r.u, t)
        spec = sp.analyse_or_inertia(step, r.u, t, matrix, self.mechanical, o.eigenvalues, start=self._vectors,
                                     method=o.eigensolver, key=("state", t))
        self.accounts.add("stability", _time.perf_counter() - t0)
        return spec

    def _leave(self, step, r, t, spec):
        """The equilibrium below an unstable state, from its unstable mode: the step's energy
        minimised, or (a residual) the held problem's, then Newton on the step from there."""
        start = escape_start(self.problem, r.u, spec)
        if self.potential:
            return self._minimize(step, start, t)
        down, _ = held_descent(step, r.u, t, start, self.mechanical, self.options.newton,
                               method=self.options.eigensolver)
        self.accounts.absorb(down)
        if not down.converged:
            return down
        return self._solve(step, down.u, t)

    def _escape(self, step, r, t, spec, index, wall0):
        """Leave an unstable state along its unstable mode (recorded as a snap)."""
        for _ in range(ESCAPE_ATTEMPTS):
            if spec is None or not spec.unstable or spec.vectors is None or not spec.vectors.shape[1]:
                break
            trial = self._leave(step, r, t, spec)
            if not trial.converged:
                break
            self.events.append(Snap(
                time=t, step=index, from_time=t, energy_before=float(r.energy), energy_after=float(trial.energy),
                energy_released=float(r.energy - trial.energy), jump=jump(trial.u, r.u), how="minimisation",
                newton_iterations=int(trial.iterations), smallest_eigenvalue_before=spec.smallest,
                wall_time=_time.perf_counter() - wall0,
                code=code("unstable_step")))
            self.branch = "secondary"
            r = trial
            spec = self._analyse(step, r, t)
        return r, spec

    def _record(self, index, r, t, spec, cuts, wall0, error=None, rejected=0) -> StepRecord:
        return rec_.step_record(index, t, r, spec, cuts=cuts, branch=self.branch,
                                wall_time=_time.perf_counter() - wall0, path="time", path_time=t,
                                scheme=self.scheme, error_estimate=error, rejected_steps=rejected,
                                **self.accounts.record())

    def _complete(self, step, r, t, spec, index, cuts, wall0, on_step, sizes=None, next_dt=None, error=None,
                  rejected=0):
        """Commit a converged step: the history, the record, the next start, and (``sizes =
        (taken, tried)``, or the error control's ``next_dt``) the next step's size, before the
        step is handed on with the state."""
        events = len(self.events)
        if self._fold_snap is not None:
            self.events.append(dataclasses.replace(self._fold_snap, step=index))
            self._fold_snap = None
            self.branch = "secondary"
        r, spec = self._escape(step, r, t, spec, index, wall0)
        snapped = len(self.events) > events
        if sizes is not None:
            self.dt = self.steps.after(*sizes, r.iterations, cuts)
        elif next_dt is not None:
            # after a landing point (the schedule's rate may jump) or a snap: start again small
            restart = snapped or self.steps.on_landing(t)
            self.dt = min(next_dt, self.options.step) if restart else next_dt
        self.history = self.problem.advance(step, r.u, t)
        self._vectors = None if spec is None else spec.vectors
        self._result = r
        on_landing = self.steps.on_landing(t)
        # the secant through the last two states predicts the next, unless the schedule's rate
        # jumps here (a landing point) or the state jumped (a snap)
        self._previous = None if on_landing or snapped or self._here is None else self._here
        self._here = (r.u, t)
        on_step(self._record(index, r, t, spec, cuts, wall0, error, rejected), r.u)
        self.accounts.reset()
        return r

    # -- the loop ------------------------------------------------------------------
    def initial(self, u0, on_step):
        """The state at ``start`` (step 0: the history's own, no time has passed)."""
        wall0 = _time.perf_counter()
        self.accounts.reset()
        self._prime()
        step = self.problem.step(self.history, u0, self.start)
        r = self._minimize(step, step.improve(u0, self.start), self.start)
        if not r.converged:
            raise ConvergenceError(f"Newton failed at the start: {r.reason}", step=0, time=self.start)
        spec = self._analyse(step, r, self.start)
        return self._complete(step, r, self.start, spec, 0, 0, wall0, on_step).u

    def run(self, u, t, index, on_step, should_stop=lambda: False) -> str:
        """Advance from the state ``u`` at ``t`` (step ``index`` done) to ``end``.

        Returns ``"complete"`` or ``"interrupted"``; raises ConvergenceError."""
        o = self.options
        if self._here is None:
            self._here = (u, t)
        while not self.steps.done(t):
            if should_stop():
                return "interrupted"
            wall0 = _time.perf_counter()
            self.accounts.reset()
            step = self.problem.step(self.history, u, t)
            if self.scheme == TR_BDF2:
                last, r, t_next, cuts, rejected, error, next_dt = self._tr_bdf2(step, u, t, index)
                spec = self._analyse(last, r, t_next)
                index += 1
                r = self._complete(last, r, t_next, spec, index, cuts, wall0, on_step, next_dt=next_dt, error=error,
                                   rejected=rejected)
                u, t = r.u, t_next
                continue
            dt, cuts = self.dt, 0
            while True:
                t_next = self.steps.land(t, dt)
                self._fold_snap = None
                r = self._correct(step, self._predict(t_next), t_next)
                if r.converged:
                    break
                cuts += 1
                dt = 0.5 * (t_next - t)
                if self.steps.exhausted(cuts, dt):
                    raise ConvergenceError(
                        f"Newton failed at step {index + 1} (time {t_next:.6g}) after {cuts - 1} step cuts: "
                        f"{r.reason}; try a smaller light.step or a larger solver.max_iterations",
                        step=index + 1, time=t_next)
            taken = t_next - t
            spec = self._analyse(step, r, t_next)
            index += 1
            r = self._complete(step, r, t_next, spec, index, cuts, wall0, on_step, sizes=(taken, dt))
            u, t = r.u, t_next
        return "complete"

    def _tr_bdf2(self, step, u, t, index):
        """One accepted TR-BDF2 step from ``u`` at ``t`` (module doc): ``(last stage, its
        result, t1, cuts, rejected tries, error, next step)``. A stage whose Newton fails
        halves the step (a cut), an error above the tolerance shrinks it (a rejection)."""
        o = self.options
        y0 = step.state
        f0 = step.rate(y0, u, t)
        dt, cuts, rejected = self.dt, 0, 0
        while True:
            t_next = self.steps.land(t, dt)
            taken = t_next - t
            t_mid = t + GAMMA * taken
            self._fold_snap = None
            first = step.stage(y0 + (0.5 * GAMMA * taken) * f0, 0.5 * GAMMA * taken)
            r = self._correct(first, self._predict(t_mid), t_mid)
            if r.converged:
                y_mid = first.value(r.u, t_mid)
                f_mid = step.rate(y_mid, r.u, t_mid)
                u_mid, iterations = r.u, r.iterations
                last = step.stage(BDF2_NEW * y_mid - BDF2_OLD * y0, BDF2_WEIGHT * taken)
                r = self._correct(last, u_mid + (u_mid - u) * ((t_next - t_mid) / (t_mid - t)), t_next)
            if not r.converged:
                cuts += 1
                dt = 0.5 * taken
                if self.steps.exhausted(cuts, dt):
                    raise ConvergenceError(
                        f"Newton failed at step {index + 1} (time {t_next:.6g}) after {cuts - 1} step cuts: "
                        f"{r.reason}; try a smaller light.step or a larger solver.max_iterations",
                        step=index + 1, time=t_next)
                continue
            r = dataclasses.replace(r, iterations=iterations + r.iterations)  # both stages'
            y1 = last.value(r.u, t_next)
            est = error_estimate(f0, f_mid, step.rate(y1, r.u, t_next), taken)
            scale = max(float(self.problem.state_scale), float(np.abs(y0).max(initial=0.0)),
                        float(np.abs(y1).max(initial=0.0))) or 1.0
            error = float(np.abs(est).max(initial=0.0)) / scale
            if self._fold_snap is not None:
                # the state jumped: the estimate measures the jump, not the scheme; the photo-
                # curvature itself is continuous. Taken, and the next step starts again small.
                return last, r, t_next, cuts, rejected, error, o.step
            if self.tolerance is None:
                return last, r, t_next, cuts, rejected, error, self.steps.after(taken, dt, r.iterations, cuts)
            factor = step_factor(error, self.tolerance)
            if error <= self.tolerance:
                # a step cut short by a landing point says little about the next one's size
                proposed = max(taken * factor, dt) if taken < dt else taken * factor
                return last, r, t_next, cuts, rejected, error, min(max(proposed, o.min_step), o.max_step)
            rejected += 1
            dt = taken * min(factor, REJECT_LIMIT)
            if dt < o.min_step:
                raise ConvergenceError(
                    f"the time step's error estimate {error:.3g} exceeds the tolerance {self.tolerance:.3g} at "
                    f"step {index + 1} (time {t:.6g}) even at the smallest step; try a smaller light.min_step "
                    "or a larger light.kinetics.tolerance", step=index + 1, time=t_next)

    # -- resume ----------------------------------------------------------------------
    def state_arrays(self) -> dict:
        """Everything the next step needs (for state.npz)."""
        u, t = self._here
        out = {"u": u, "time": t, "history": self.history}
        if self._previous is not None:
            out["previous_u"], out["previous_time"] = self._previous
        if self._vectors is not None:
            out["eigenvectors"] = self._vectors
        meta = {"branch": self.branch, "dt": self.dt, "shift_hint": self.factor.shift_hint,
                "events": rec_.dump_events(self.events),
                "result": {"iterations": int(self._result.iterations), "residual": float(self._result.residual)}}
        out["meta"] = np.array(json.dumps(meta, default=json_default))
        return out

    def restore(self, data) -> tuple[np.ndarray, float]:
        """Take up a :meth:`state_arrays` again; returns ``(u, t)``."""
        meta = json.loads(str(data["meta"]))
        u, t = np.array(data["u"]), float(data["time"])
        self.history = np.array(data["history"])
        self.branch, self.dt = meta["branch"], float(meta["dt"])
        self._here = (u, t)
        self._previous = (np.array(data["previous_u"]), float(data["previous_time"])) if "previous_u" in data else None
        self._vectors = np.array(data["eigenvectors"]) if "eigenvectors" in data else None
        self.events = rec_.load_events(meta["events"])
        self._prime()
        self.factor.shift_hint = float(meta.get("shift_hint", 0.0))  # (none in an older state file)
        return u, t

