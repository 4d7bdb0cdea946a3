"""Path following: equilibria of a problem along its load parameter ``t``.

Each step costs about one factorisation of the Hessian, which serves four
purposes at the converged state (``u_k``, ``t_k``):

* its **inertia** is the state's stability (:mod:`.spectrum`), and the same
  factorisation preconditions the warm-started smallest eigenpairs;
* one more solve gives the **tangent** ``du/dt = -H^-1 dg/dt``
  (``problem.load_derivative``), from which the next step is predicted, so
  the corrector needs few iterations (Allgower & Georg, *Introduction to
  Numerical Continuation Methods*, SIAM 2003, ch. 2);
* the **corrector** (Newton at fixed ``t`` with the exact Hessian at every
  iterate, :func:`.newton.solve`; ``reuse = "chord"`` or ``"first"`` keep a
  factorisation instead) may take its first iteration on it (``"first"``). A
  corrector that fails falls back to the robust minimiser
  (:func:`.newton.minimize`), from the predictor and then from the last
  equilibrium.

**Predictor.** The Hermite cubic through the last two equilibria and their
tangents (the tangent line after a jump): the membrane of a thin shell
makes a linear predictor's second-order error in the in-plane displacement
expensive (its residual is larger than the last equilibrium's), the cubic's
third-order error is not (docs/performance.md).

**Steps.** The step in ``t`` grows by ``grow`` after an easy step (at most
``easy_iterations`` Newton iterations, no cut), is halved when the corrector
fails, and lands on every landing point (the schedule's keyframes) and, while
it is not larger than ``step``, on the grid ``t0 + k step``. Up to the first
critical point it is at most ``step`` whenever an eigenvalue is falling
toward zero, as the paper's schedule is; afterwards (and while no eigenvalue
falls) it may grow to ``max_step``. A step is held to half the load in which
the smallest eigenvalues, extrapolated, would reach zero (never below
``step``): a step must not jump over a critical point or a fold.

**Folds** (limit points). When the smallest eigenvalue is about to reach zero
along a mode the load moves (``|v . dg/dt|`` large: a fold; at a symmetric
bifurcation it vanishes), or a load step fails near one, the path is followed
by **pseudo-arclength continuation** (Keller 1977): unknowns ``(u, t)``, the
arclength ``ds^2 = du^T M du + w^2 dt^2``, a tangent predictor, and a
corrector on the bordered system ``[H  dg/dt; (M tau_u)^T  w^2 tau_t]``
solved by block elimination (two solves per factorisation) with iterative
refinement on the bordered residual where ``H`` is near singular (Govaerts,
*Numerical Methods for Bifurcations of Dynamical Equilibria*, SIAM 2000,
ch. 3). The fold is where the tangent's ``t``-component changes sign; it is
refined by secant on that component to the critical tolerance and recorded
(:class:`.records.Fold`). Then:

* ``path = "load"`` (a lamp controls the load): the curve is followed on past
  the fold until it is stable again and back at the fold's load, where the
  structure lands (:class:`.records.Snap`, both ends and the energy
  released); steps are only written on the stable path;
* ``path = "arclength"``: every point of the curve is a step, marked
  ``stable`` or not, and load stepping resumes where the curve is stable and
  runs forward again.

The curve is followed until it is stable again, leaves the schedule, turns
forward at a second limit point more unstable than it was past the first (it
leads away from the stable states), or after ``MAX_ARCLENGTH_STEPS``; then,
unless it came back stable, the structure snaps by minimisation from the
fold's state at the fold's load.

**Critical points** of a symmetric branch are found by :mod:`.bifurcation`
when a ``monitor`` is given. Nothing here writes files: every step is handed
to ``on_step`` as a :class:`.records.StepRecord`, and every event is a typed
record in :attr:`Follower.events`.
"""

from __future__ import annotations

import json
import math
import time as _time
from dataclasses import dataclass, fields

import numpy as np

from ..errors import ConvergenceError
from . import records as rec_
from . import spectrum as sp
from .bifurcation import BifurcationOptions, SymmetricBranch
from .newton import Factor, NewtonOptions, minimize, solve
from .problem import hessian_matrix
from .records import Fold, Return, Snap, StepRecord

#: Times closer than this (relative to the span of the path) are the same time.
TIME_EPS = 1e-12
#: A step ending this close (relative to the span) before a landing point ends on it.
LANDING_EPS = 1e-9
#: A time this close (in schedule steps) to a grid point of ``light.step`` is on it.
GRID_EPS = 1e-9
#: Amplitude of the perturbation along an unstable mode, relative to the problem's size.
ESCAPE_AMPLITUDE = 1e-3
#: Attempts to leave a saddle before accepting it as it is.
ESCAPE_ATTEMPTS = 3
#: The smallest eigenvalue's mode is a fold's (not a symmetric bifurcation's) when its
#: alignment with the load derivative, |v . dg/dt| / (||v||_M ||dg/dt||_{M^-1}), is above this.
FOLD_ALIGNMENT = 1e-3
#: A converged corrector that lands farther than this times the predictor's own step from
#: the predictor has left the branch (only checked where the smallest mode is a fold's).
JUMP = 1.0
#: A fold is "near" when a mode the load moves is expected to reach zero within this many steps.
FOLD_HORIZON = 4.0
#: Arclength steps of the curve past a fold: written (``path = "arclength"``), and looked along
#: for a stable state back at the fold's load (``"load"``); then the structure snaps by minimisation.
MAX_ARCLENGTH_STEPS = 400
MAX_SNAP_STEPS = 20
#: A snap by minimisation may take this many times ``solver.max_iterations``.
SNAP_ITERATIONS = 20
#: Push off a fold's state along the curve's way, relative to the problem's size, before a snap.
SNAP_PUSH = 1e-4
#: Growth of the arclength step by the corrector's iterations (more: ``ARCLENGTH_SHRINK``).
ARCLENGTH_GROWTH = {0: 2.0, 1: 2.0, 2: 2.0, 3: 1.5, 4: 1.0}
ARCLENGTH_SHRINK = 0.7
#: Halvings of an arclength step whose corrector failed.
ARCLENGTH_CUTS = 8
#: Corrector iterations of one arclength step (at most ``solver.max_iterations``): from the
#: tangent predictor it converges in a few; one that needs more is cut, not iterated on.
ARCLENGTH_ITERATIONS = 8
#: An arclength corrector that converges farther than this times the step from its predictor
#: has jumped to another branch of the curve (near a fold two branches lie close): the step
#: is cut. The predictor's own error is of higher order in the step.
ARCLENGTH_DRIFT = 0.5
#: Iterative-refinement sweeps on the bordered system, and the residual they aim at.
BORDER_REFINEMENTS = 3
BORDER_RESIDUAL = 1e-10
#: Secant evaluations of a fold's position.
MAX_FOLD_EVALUATIONS = 30


@dataclass(frozen=True)
class PathOptions:
    """How the path is followed (the case's ``[light]``, ``[solver]`` and ``[stability]``)."""

    step: float
    min_step: float
    max_step: float
    grow: float
    easy_iterations: int
    max_cuts: int
    path: str
    newton: NewtonOptions
    check_stability: bool
    eigenvalues: int
    eigensolver: str
    predictor: str   # "tangent" or "none" (each step starts from the last equilibrium)
    stop_after_split: bool
    bifurcation: BifurcationOptions


@dataclass
class _State:
    """A converged point of the path with what the next step needs."""

    u: np.ndarray
    t: float
    result: object                  # the Newton (or arclength) result that found it
    spectrum: sp.Spectrum | None
    tangent: np.ndarray | None      # du/dt at (u, t), on the side of increasing t
    load_derivative: np.ndarray | None = None


class Follower:
    """Follows a problem's equilibria from ``start`` to ``end`` in ``t`` (module doc)."""

    def __init__(self, problem, solver, options: PathOptions, *, start: float, end: float,
                 landings=(), monitor=None):
        self.problem = problem
        self.options = options
        self.start = float(start)
        self.end = float(end)
        self.span = max(abs(self.end - self.start), 1.0)
        self.landings = np.unique(np.asarray(list(landings) + [self.end], dtype=float))
        self.monitor = monitor
        self.factor = Factor(solver, problem.pattern)
        self.eigensolver = sp.eigensolver_for(problem, options.eigensolver)
        self.symmetric = None
        if monitor is not None and options.check_stability and options.eigenvalues > 0:
            self.symmetric = SymmetricBranch(problem, monitor, self.factor, options.newton, options.bifurcation,
                                             step=options.step, eigensolver=options.eigensolver)
        #: typed records of what happened on the path (summary.json ``bifurcations``)
        self.events: list[rec_.Record] = []
        self.branch = "primary"
        self.critical_seen = False   # a critical point or fold has been passed
        self.dt = options.step
        self.stopped = ""            # why the path ended before ``end``, if it did
        self._spectra: list[tuple[float, np.ndarray]] = []  # (t, smallest eigenvalues), recent
        self._last_split = None      # (t, asymmetry) of the last step, for split and return
        self._here: _State | None = None
        self._previous: _State | None = None  # the equilibrium before ``_here`` on the same piece
        self._fold_state: _State | None = None
        self._path_time = 0.0        # the load travelled along the path (the XDMF's clock)
        self._last_time = None
        self._reset_accounts()

    # -- accounting ----------------------------------------------------------------
    def _reset_accounts(self):
        self._acc = dict.fromkeys(("factorizations", "time_stability", "time_assembly", "time_factorization",
                                   "time_solve", "time_line_search", "time_tangent"), 0.0)
        self._acc["factorizations"] = self._acc["valley_walks"] = 0
        self._count0 = self.factor.count

    def _absorb(self, result):
        for k, v in result.timings.items():
            self._acc["time_" + k] += v
        self._acc["valley_walks"] += getattr(result, "valley_walks", 0)

    # -- pieces --------------------------------------------------------------------
    def _minimize(self, u0, t, **kw):
        r = minimize(self.problem, u0, t, self.factor, self.options.newton, eigensolver=self.eigensolver, **kw)
        self._absorb(r)
        return r

    def _landing_between(self, t0, t1):
        """The first landing point in ``(t0, t1]`` (``t1 > t0``), or None."""
        hits = self.landings[(self.landings > t0 + TIME_EPS * self.span) & (self.landings <= t1)]
        return float(hits[0]) if len(hits) else None

    def _correct_from(self, start, t_next, *, minimise=True):
        """The equilibrium at ``t_next`` next to ``start`` (the predictor): Newton on
        ``g = 0`` (:func:`.newton.solve`), and a minimisation from the predictor if that
        fails and ``minimise``."""
        here = self._here
        if here is not None and start is not here.u:
            moved = self.problem.improve(here.u, t_next)
            if moved is not here.u:
                # the problem moved the last equilibrium by a large motion of its own (a pinned
                # sheet turned rigidly to the light): that, not the tangent, is the start
                start = moved
        if self.options.predictor == "tangent":
            r = solve(self.problem, start, t_next, self.factor, self.options.newton, eigensolver=self.eigensolver)
            self._absorb(r)
            if r.converged or not minimise:
                return r
        self.factor.valid = False
        r = self._minimize(start, t_next)
        if not r.converged and self._here is not None and start is not self._here.u:
            self.factor.valid = False
            r = self._minimize(self._here.u, t_next)  # the last equilibrium, not the predictor
        return r

    def _hessian_at(self, result, t):
        if result.hessian_fresh and result.evaluation.hessian is not None:
            return result.evaluation
        t0 = _time.perf_counter()
        ev = self.problem.evaluate(result.u, t, 2)
        self._acc["time_assembly"] += _time.perf_counter() - t0
        return ev

    def _analyse(self, u, t, ev) -> sp.Spectrum | None:
        """Factorise the exact Hessian at a converged state: inertia, smallest
        eigenpairs (warm-started), and the factorisation held for the tangent."""
        o = self.options
        t0 = _time.perf_counter()
        start = None if self._here is None or self._here.spectrum is None else self._here.spectrum.vectors
        k = o.eigenvalues if o.check_stability else 0
        spec = sp.analyse_or_inertia(self.problem, u, t, ev.hessian, self.factor, k, start=start,
                                     method=o.eigensolver, state=("state", t))
        self._acc["time_stability"] += _time.perf_counter() - t0
        return spec

    def _tangent(self, u, t):
        """``(du/dt, dg/dt)`` at a converged state, on the factorisation held (of H there)."""
        if not self.factor.valid or self.factor.state != ("state", t):
            return None, None
        t0 = _time.perf_counter()
        gt = self.problem.load_derivative(u, t)
        z = -self.factor.solve(gt)
        self._acc["time_tangent"] += _time.perf_counter() - t0
        if not np.all(np.isfinite(z)):
            return None, gt
        return z, gt

    def _settle(self, u, t, result) -> _State:
        """Stability and tangent at a converged state."""
        ev = self._hessian_at(result, t)
        spec = self._analyse(u, t, ev) if (self.options.check_stability or self.options.predictor == "tangent") \
            else None
        if spec is not None and not self.options.check_stability:
            spec = sp.Spectrum(np.empty(0), None, spec.negative, spec.null_modes, spec.shift)
        z, gt = (None, None)
        if self.options.predictor == "tangent":
            z, gt = self._tangent(u, t)
            if z is not None and spec is not None and spec.null is not None:
                # the null modes (free rigid rotations) cost nothing: the tangent has none of them
                N = spec.null
                z = z - N @ (N.T @ (self.problem.mass * z))
        return _State(u, t, result, spec, z, gt)

    def _remember_spectrum(self, t, spec):
        if spec is None or not len(spec.eigenvalues):
            self._spectra.clear()
            return
        self._spectra.append((t, np.asarray(spec.eigenvalues, float), spec.vectors))
        del self._spectra[:-2]

    def _matched(self):
        """``(t0, lam0, t1, lam1)`` of the last two spectra, the earlier eigenvalues
        reordered to match the later modes (by M-overlap of the eigenvectors), or None."""
        if len(self._spectra) < 2:
            return None
        (t0, l0, V0), (t1, l1, V1) = self._spectra
        if len(l0) != len(l1):
            return None
        if V0 is not None and V1 is not None and V0.shape == V1.shape:
            l0 = l0[sp.mode_matching(V0, V1, self.problem.mass)]
        return t0, l0, t1, l1

    def _reach(self) -> float:
        m = self._matched()
        return math.inf if m is None else sp.zero_reach(*m)

    def _step_limit(self) -> float:
        o = self.options
        reach = self._reach()
        if self.critical_seen or (self._spectra and not math.isfinite(reach)):
            limit = o.max_step
        else:
            limit = o.step
        if math.isfinite(reach):
            limit = min(limit, max(0.5 * reach, o.step))
        return limit

    def _land(self, t, dt) -> float:
        """The end of a step of ``dt`` from ``t``: on a landing point it would reach or
        just miss, and on the grid while ``dt <= step``."""
        o = self.options
        t_next = t + dt
        ahead = self.landings[self.landings > t + TIME_EPS * self.span]
        if len(ahead):
            kf = float(ahead[0])
            if t_next >= kf - LANDING_EPS * self.span:
                t_next = kf
        if dt <= o.step * (1 + GRID_EPS):
            k = math.floor((t - self.start) / o.step + GRID_EPS) + 1
            t_next = min(t_next, self.start + k * o.step)
        return min(t_next, self.end)

    def _alignments(self, spec, gt) -> np.ndarray:
        """|v . dg/dt| / (||v||_M ||dg/dt||_{M^-1}) of each of the smallest modes: 0 at a
        symmetric bifurcation, of order 1 at a fold."""
        if spec is None or spec.vectors is None or gt is None or not spec.vectors.shape[1]:
            return np.zeros(0)
        V = spec.vectors
        mass = self.problem.mass
        den = np.sqrt(np.sum(V * V * mass[:, None], axis=0)) * math.sqrt(float(gt @ (gt / mass)))
        return np.abs(V.T @ gt) / np.where(den > 0, den, np.inf)

    def _fold_mode(self, spec, gt) -> tuple[float, float]:
        """The eigenvalue and load alignment of a fold's mode: of the modes the load moves
        (alignment above ``FOLD_ALIGNMENT``) the one whose eigenvalue is nearest zero, else
        the eigenvalue nearest zero (near a fold its eigenvalue goes like the square root of
        the load's distance to it, and may still exceed a soft mode the load does not move);
        NaNs without eigenpairs."""
        a = self._alignments(spec, gt)
        if not len(a):
            return math.nan, math.nan
        vals = np.abs(np.asarray(spec.eigenvalues[:len(a)]))
        moved = a > FOLD_ALIGNMENT
        j = int(np.argmin(np.where(moved, vals, np.inf))) if moved.any() else int(np.argmin(vals))
        return float(spec.eigenvalues[j]), float(a[j])

    def _fold_reach(self) -> float:
        """The load beyond the last equilibrium at which a fold is expected: the smallest,
        over the modes the load moves (alignment above ``FOLD_ALIGNMENT``), of the load
        where the eigenvalue reaches zero, its square extrapolated linearly (near a
        fold an eigenvalue goes like ``sqrt(t_fold - t)``); inf when none falls."""
        m = self._matched()
        here = self._here
        if m is None or here is None:
            return math.inf
        t0, l0, t1, l1 = m
        align = self._alignments(here.spectrum, here.load_derivative)
        best = math.inf
        for j in range(min(len(align), len(l1))):
            a, b = l0[j] * abs(l0[j]), l1[j] * abs(l1[j])
            if align[j] > FOLD_ALIGNMENT and t1 != t0 and 0.0 < b < a:
                best = min(best, b * abs(t1 - t0) / (a - b))
        return best

    def _fold_like(self) -> bool:
        """Is a fold near: a mode the load moves falling to zero within a few steps?"""
        return self._fold_reach() <= FOLD_HORIZON * max(self.dt, self.options.step)

    def _fold_ahead(self, dt) -> bool:
        """Is a fold expected within the next step of ``dt``?"""
        return self._fold_like() and self._fold_reach() <= dt

    def _jumped(self, r, t_next) -> bool:
        """Did the corrector leave the branch (at a fold: it slid to another one)?"""
        here = self._here
        start = self._predict(t_next)
        mass = self.problem.mass
        step = math.sqrt(float((start - here.u) @ (mass * (start - here.u))))
        miss = math.sqrt(float((r.u - start) @ (mass * (r.u - start))))
        return miss > JUMP * max(step, 1e-300)

    def _predict(self, t_next) -> np.ndarray:
        """The start of the corrector at ``t_next``: the Hermite cubic through the last
        two equilibria and their tangents (third-order accurate), or the tangent
        line from the last one, or the last one itself."""
        here, prev = self._here, self._previous
        if here.tangent is None or self.options.predictor == "none":
            return here.u
        if getattr(here.result, "reason", "") == "stress-free":
            return here.u  # a certified zero-energy state: its tangent carries nothing, start from it
        dt = t_next - here.t
        if prev is None or prev.tangent is None or not prev.t < here.t:
            return here.u + dt * here.tangent
        h = here.t - prev.t
        s = (t_next - prev.t) / h
        h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
        h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
        return h00 * prev.u + h10 * h * prev.tangent + h01 * here.u + h11 * h * here.tangent

    # -- the record of a step ------------------------------------------------------
    def _record(self, index, state: _State, cuts, wall0, path="load") -> StepRecord:
        self._acc["factorizations"] = self.factor.count - self._count0
        return rec_.step_record(index, state.t, state.result, state.spectrum, cuts=cuts, branch=self.branch,
                                wall_time=_time.perf_counter() - wall0, path=path, **self._acc)

    # -- the loop ------------------------------------------------------------------
    def _prime(self):
        """Factorise the Hessian of the reference state (``u = 0``) at ``start`` first: a
        sparse solver fixes its ordering and scaling (PARDISO's matching) on the first
        matrix it sees, so a run and its resume see the same first matrix and take the
        same steps to the same numbers."""
        ev = self.problem.evaluate(np.zeros(self.problem.n), self.start, 2)
        try:
            self.factor.exact(ev.hessian)
        except (FloatingPointError, RuntimeError):
            pass
        self.factor.valid = False

    def initial(self, u0, on_step):
        """The equilibrium at ``start`` (step 0); returns it."""
        wall0 = _time.perf_counter()
        self._reset_accounts()
        self._prime()
        r = self._minimize(u0, self.start)
        if not r.converged:
            raise ConvergenceError(f"Newton failed at the first keyframe: {r.reason}", step=0, time=self.start)
        state = self._settle(r.u, self.start, r)
        state = self._after_step(state, self.start, 0)
        self._here = state
        self._emit(0, state, on_step, wall0)
        return state.u

    def run(self, u, t, index, on_step, should_stop=lambda: False) -> str:
        """Advance from the equilibrium ``u`` at ``t`` (step ``index`` done) to ``end``.

        Returns ``"complete"`` or ``"interrupted"``; raises ConvergenceError."""
        o = self.options
        if self._here is None or self._here.t != t:
            r = self._minimize(u, t)
            self._here = self._settle(r.u, t, r)
        while t < self.end - TIME_EPS * self.span:
            if should_stop():
                return "interrupted"
            wall0 = _time.perf_counter()
            self._reset_accounts()
            here = self._here
            dt = min(self.dt, self._step_limit())
            if self._fold_ahead(dt):
                out = self._through_fold(index, on_step, wall0)
                if out is not None:
                    index = out
                    t = self._here.t
                    if self._stop_now():
                        return "complete"
                    continue
            cuts = 0
            near_fold = self._fold_like()
            while True:
                t_next = self._land(t, dt)
                # near a fold a minimiser slides off to another branch: Newton only
                r = self._correct_from(self._predict(t_next), t_next, minimise=not near_fold)
                if r.converged and not (near_fold and self._jumped(r, t_next)):
                    break
                if r.converged:
                    r.converged, r.reason = False, "the corrector left the branch (a fold is near)"
                cuts += 1
                dt = 0.5 * (t_next - t)
                if near_fold or cuts > o.max_cuts or dt < o.min_step:
                    held = (self._here, self._previous, list(self._spectra))
                    out = self._through_fold(index, on_step, wall0, failed=(t_next, r.reason, cuts - 1))
                    if out is None and near_fold and cuts <= o.max_cuts and dt >= o.min_step:
                        # no fold after all: back to the last equilibrium (and the spectra the
                        # step limit reads), and cut the step as any failed step is cut (the
                        # minimiser allowed again)
                        self._here, self._previous, self._spectra = held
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
                index = out
                t = self._here.t
                if self._stop_now():
                    return "complete"
                continue
            taken = t_next - t
            state = self._settle(r.u, t_next, r)
            branch = self.branch
            state = self._after_step(state, t, index + 1)
            # the last two equilibria of one smooth piece of the path make the next predictor
            # (not across a landing point: the schedule's rate jumps there, u(t) has a kink)
            on_landing = bool(np.any(np.abs(self.landings - t_next) <= TIME_EPS * self.span))
            self._previous = here if self.branch == branch and state.result is r and not on_landing else None
            self._here = state
            t = t_next
            index += 1
            self._emit(index, state, on_step, wall0, cuts)
            if self._stop_now():
                return "complete"
            easy = r.iterations <= o.easy_iterations and cuts == 0
            self.dt = min(max(taken, dt) * o.grow, o.max_step) if easy else max(taken, o.min_step)
        return "complete"

    def _stop_now(self) -> bool:
        if not self.options.stop_after_split:
            return False
        if any(getattr(e, "first_split_time", None) is not None for e in self.events):
            self.stopped = "stopped after the first bifurcation (stability.stop = \"bifurcation\")"
            return True
        return False

    # -- after a converged step: bifurcations, saddles, split and return ---------------
    def _after_step(self, state: _State, t_prev: float, index: int) -> _State:
        spec = state.spectrum
        self._remember_spectrum(state.t, spec)
        if spec is None or not len(spec.eigenvalues) or self.symmetric is None:
            if spec is not None and spec.unstable and (self.branch != "primary" or self.symmetric is None):
                state = self._escape_saddle(state)
            return state
        sym = self.symmetric
        asym = self.monitor.asymmetry(state.u)
        if self.branch == "primary":
            if not sym.triggered(spec, asym):
                sym.remember(state.t, state.u, spec, asym)
                self._last_split = (state.t, asym)
                return state
            t0 = _time.perf_counter()
            found = sym.locate(state.t, index)
            self.branch = "secondary"
            self.critical_seen = True
            if found is not None:
                record, critical = found
                if critical is not None:
                    record.natural = {"curvature_direction_deg": self.monitor.orientation(state.u)[0],
                                      "asymmetry": asym}
                    if sym.options.switch == "mode":
                        switched = sym.switch(record, critical, self._minimize_at, state.t, state.u)
                        if switched is not None:
                            t_sw, res = switched
                            res = res if t_sw == state.t else self._minimize_at(state.t, res.u)
                            if res is not None:
                                state = self._settle(res.u, state.t, res)
                                self._remember_spectrum(state.t, state.spectrum)
                self.events.append(record)
            self._acc["time_stability"] += _time.perf_counter() - t0
            spec = state.spectrum
            asym = self.monitor.asymmetry(state.u)
        if self.branch == "secondary" and spec is not None and spec.unstable:
            state = self._escape_saddle(state)
            asym = self.monitor.asymmetry(state.u)
        self._split_and_return(state, t_prev, index, asym)
        return state

    def _split_and_return(self, state, t_prev, index, asym):
        split = self.symmetric.options.split
        last = next((e for e in reversed(self.events)
                     if e.kind in ("loss_of_stability", "no_crossing")), None)
        prev = self._last_split
        self._last_split = (state.t, asym)
        if last is not None and last.first_split_time is None and asym > split:
            last.first_split_time, last.first_split_step = state.t, index
            last.split_time = _crossing(prev, self._last_split, split)
        if (self.branch == "secondary" and last is not None and prev is not None and prev[1] >= split > asym):
            down = _crossing(prev, self._last_split, split)
            up = last.split_time
            self.events.append(Return(
                time=down if down is not None else state.t, step=index, step_time=state.t, asymmetry=asym,
                rose_time=up if down is not None else None,
                note=f"the asymmetry falls below {split:g} at `time` (linear between the two steps): the "
                     "state is symmetric again; `hysteresis` is the intensity at which it rose above it on "
                     "the way up (`rose_intensity`) minus `intensity`"))
            self.branch = "primary"
            self.symmetric.history.clear()

    def _minimize_at(self, t, u0):
        self.factor.valid = False
        r = self._minimize(u0, t)
        return r if r.converged else None

    def _escape_saddle(self, state: _State) -> _State:
        """Perturb along the unstable mode and minimise again."""
        for _ in range(ESCAPE_ATTEMPTS):
            spec = state.spectrum
            if spec is None or not spec.unstable or spec.vectors is None or not spec.vectors.shape[1]:
                return state
            self.factor.valid = False
            trial = self._minimize(escape_start(self.problem, state.u, spec), state.t)
            if not trial.converged:
                return state
            self.branch = "secondary"
            state = self._settle(trial.u, state.t, trial)
            self._remember_spectrum(state.t, state.spectrum)
        return state

    # -- folds ---------------------------------------------------------------------
    def _arc_tangent(self, z, w, previous=None):
        """Unit tangent ``(tau_u, tau_t)`` in the metric ``du^T M du + w^2 dt^2`` along
        ``(z, 1)``, signed to continue ``previous`` (or toward increasing ``t``)."""
        mass = self.problem.mass
        norm = math.sqrt(float(z @ (mass * z)) + w * w)
        tu, tt = z / norm, 1.0 / norm
        if previous is not None:
            pu, pt = previous
            if float(tu @ (mass * pu)) + w * w * tt * pt < 0.0:
                tu, tt = -tu, -tt
        return tu, tt

    def _arclength_correct(self, u0, t0, tau, w, ds, back=None):
        """Pseudo-arclength corrector from the predictor ``(u0, t0) + ds tau``, or, with
        ``back = (u_b, t_b, tau_b, h)`` (the point before, its tangent and the arclength
        between the two), the Hermite cubic through both points and tangents.

        Newton on ``g(u, t) = 0`` and ``(M tau_u).(u - u_p) + w^2 tau_t (t - t_p) = 0``:
        the bordered system is solved by block elimination (``H a = -g``,
        ``H b = -dg/dt``: two solves per factorisation) and refined on its own
        residual while that is above ``BORDER_RESIDUAL``. Returns
        ``(u, t, result-like, converged)``."""
        problem, o = self.problem, self.options
        mass = problem.mass
        tu, tt = tau
        c = mass * tu
        d = w * w * tt
        u = u0 + ds * tu
        t = t0 + ds * tt
        if back is not None:
            ub, tb, (bu, bt), h = back
            sig = 1.0 + ds / h
            h00, h10 = 2 * sig**3 - 3 * sig**2 + 1, sig**3 - 2 * sig**2 + sig
            h01, h11 = -2 * sig**3 + 3 * sig**2, sig**3 - sig**2
            u = h00 * ub + h10 * h * bu + h01 * u0 + h11 * h * tu
            t = h00 * tb + h10 * h * bt + h01 * t0 + h11 * h * tt
            # the corrector's plane goes through this predictor, normal to the last tangent
        u_pred, t_pred = u, t
        iterations = 0
        budget = min(o.newton.max_iterations, ARCLENGTH_ITERATIONS)
        ev = problem.evaluate(u, t, 2)
        res = ev.residual
        t_start = _time.perf_counter()
        while True:
            if res <= o.newton.tolerance and iterations > 0:
                break
            if iterations >= budget or not np.isfinite(res):
                return u, t, _ArcResult(u, ev, iterations, res, False, "no convergence"), False
            if ev.hessian is None:
                ev = problem.evaluate(u, t, 2)
            try:
                self.factor.exact(ev.hessian, state=("arc", t))
            except (FloatingPointError, RuntimeError) as exc:
                return u, t, _ArcResult(u, ev, iterations, res, False, str(exc)), False
            gt = problem.load_derivative(u, t)
            H = None
            rhs_u, rhs_t = -ev.gradient, 0.0
            du = np.zeros_like(u)
            dtt = 0.0
            for sweep in range(BORDER_REFINEMENTS + 1):
                ab = self.factor.solve(np.column_stack([rhs_u, gt]))
                a, b = ab[:, 0], -ab[:, 1]
                den = float(c @ b) + d
                step_t = (rhs_t - float(c @ a)) / den if den != 0.0 else 0.0
                du += a + b * step_t
                dtt += step_t
                # residual of the bordered system [H gt; c^T d] [du; dt] = [-g; 0]
                if H is None:
                    H = hessian_matrix(problem, ev.hessian)
                ru = -ev.gradient - (H @ du + gt * dtt)
                rt = -(float(c @ du) + d * dtt)
                scale = float(np.linalg.norm(ev.gradient)) or 1.0
                if math.hypot(float(np.linalg.norm(ru)), rt * math.sqrt(float(np.mean(mass)))) \
                        <= BORDER_RESIDUAL * scale:
                    break
                rhs_u, rhs_t = ru, rt
            alpha = 1.0
            for _ in range(ARCLENGTH_CUTS):  # trials without their Hessian: only the accepted one needs it
                ev_t = problem.evaluate(u + alpha * du, t + alpha * dtt, 1)
                if np.isfinite(ev_t.energy) and (ev_t.residual < res or ev_t.residual <= o.newton.tolerance):
                    break
                alpha *= 0.5
            else:
                return u, t, _ArcResult(u, ev, iterations, res, False, "no damped step lowers the residual"), False
            u, t, ev = u + alpha * du, t + alpha * dtt, ev_t
            res = ev.residual
            iterations += 1
        drift = math.sqrt(float((u - u_pred) @ (mass * (u - u_pred))) + (w * (t - t_pred)) ** 2)
        if drift > ARCLENGTH_DRIFT * abs(ds):
            # converged, but far from the predictor: on another branch of the curve
            return u, t, _ArcResult(u, ev, iterations, res, False, "left the curve"), False
        if ev.hessian is None:  # the converged state's Hessian: its stability and tangent
            ev = problem.evaluate(u, t, 2)
        self._acc["time_assembly"] += _time.perf_counter() - t_start
        return u, t, _ArcResult(u, ev, iterations, res, True, ""), True

    def _emit(self, index, state, on_step, wall0, cuts=0, path="load"):
        """Hand a step to ``on_step`` (with its place along the path) and start new accounts."""
        rec = self._record(index, state, cuts, wall0, path=path)
        if self._last_time is None:
            self._path_time = state.t
        else:
            self._path_time += abs(state.t - self._last_time)
        self._last_time = state.t
        rec.path_time = self._path_time
        on_step(rec, state.u)
        self._reset_accounts()
        return _time.perf_counter()

    def _through_fold(self, index, on_step, wall0, failed=None):
        """Follow the curve with pseudo-arclength from the last equilibrium past a fold
        (module doc). Returns the new step index, or None when nothing could be done."""
        o = self.options
        here = self._here
        if here is None or here.tangent is None:
            return None
        clock = _time.perf_counter()
        # is there a sign of a fold at the last equilibrium (an eigenvalue about to reach zero)?
        evidence = min(self._reach(), self._fold_reach()) <= FOLD_HORIZON * o.step
        self._previous = None
        mass = self.problem.mass
        z = here.tangent
        w = math.sqrt(float(z @ (mass * z))) or 1.0      # the load and the shape weigh alike at the start
        tau = self._arc_tangent(z, w)
        ds = math.sqrt(2.0) * w * min(self.dt, o.step) * 0.5
        emit = o.path == "arclength"
        budget = MAX_ARCLENGTH_STEPS if emit else MAX_SNAP_STEPS
        prev = (here.u, here.t, tau)
        back = None   # (u, t, tau, arclength to prev) of the point before prev, for the predictor
        fold = None
        turned = None
        unstable_index = None   # negative eigenvalues of the curve just past the fold
        emitted = index
        for _ in range(budget):
            u0, t0, tau0 = prev
            ok = False
            for _cut in range(ARCLENGTH_CUTS):
                u1, t1, r1, ok = self._arclength_correct(u0, t0, tau0, w, ds, back=back)
                if ok:
                    break
                ds *= 0.5
            if not ok:
                break
            landing = self._landing_between(t0, t1) if tau0[1] > 0.0 and emit else None
            if landing is None and emit and t1 < self.start < t0:
                landing = self.start  # the curve runs back out of the schedule: it ends on its start
            if landing is not None:
                # the curve crosses a landing point (a keyframe, the end; the start): land on it
                frac = (landing - t0) / (t1 - t0)
                r_l = self._correct_from(u0 + frac * (u1 - u0), landing, minimise=False)
                if r_l.converged:
                    u1, t1, r1 = r_l.u, landing, r_l
            state = self._settle(u1, t1, r1)
            if state.tangent is None:
                break
            tau1 = self._arc_tangent(state.tangent, w, previous=tau0)
            self._here = state
            self._remember_spectrum(t1, state.spectrum)
            if fold is None and tau1[1] < 0.0 <= tau0[1]:
                fold = self._locate_fold((u0, t0, tau0), w, ds, emitted)
                self.critical_seen = True
            if emit:
                emitted += 1
                wall0 = self._emit(emitted, state, on_step, wall0, path="arclength")
            negative = None if state.spectrum is None else state.spectrum.negative
            stable = negative == 0
            if fold is not None and turned is None and tau1[1] > 0.0 >= tau0[1]:
                turned = t1
            if fold is not None and negative is not None and unstable_index is None and not stable:
                unstable_index = negative
            if turned is not None and negative is not None and unstable_index is not None \
                    and negative > unstable_index:
                # turned forward again at a second limit point, and more unstable than past the
                # first: the curve leads away from the stable states; the structure snaps
                break
            if fold is None and tau1[1] > 0.0 and stable and len(self._spectra) and not self._fold_like():
                # no fold after all (the load step failed for another reason): load steps resume
                if emit or failed is None:
                    self.dt = o.step
                    return emitted if emitted > index else self._resume_from(state, index, on_step, wall0)
                break
            if fold is not None and turned is not None and stable:
                if emit:
                    self.dt = o.step
                    return emitted  # the curve runs forward and is stable again: load steps resume
                if t1 >= fold.time - TIME_EPS * self.span:
                    return self._land_after_snap((u0, t0), (u1, t1), fold, turned, index, on_step, wall0,
                                                 clock)
            if t1 >= self.end - TIME_EPS * self.span or t1 <= self.start:
                break  # the curve leaves the schedule
            mass_ = self.problem.mass
            h = math.sqrt(float((u1 - u0) @ (mass_ * (u1 - u0))) + (w * (t1 - t0)) ** 2)
            back = None if landing is not None or h == 0.0 else (u0, t0, tau0, h)
            prev = (u1, t1, tau1)
            grow = ARCLENGTH_GROWTH.get(r1.iterations, ARCLENGTH_SHRINK)
            ds *= grow
        if fold is None:
            if failed is not None and o.path == "load" and evidence:
                # an eigenvalue was about to reach zero (a fold the curve could not be
                # followed round): the structure snaps; without that, the failure is Newton's
                return self._snap_by_minimisation(index, on_step, wall0, clock, failed)
            return emitted if emitted > index else None
        return self._snap_by_minimisation(emitted, on_step, wall0, clock, failed, fold=fold)

    def _resume_from(self, state, index, on_step, wall0):
        """An arclength point that is a plain stable equilibrium: make it the next step."""
        state = self._after_step(state, state.t, index + 1)
        self._here = state
        self._emit(index + 1, state, on_step, wall0)
        return index + 1

    def _locate_fold(self, before, w, ds_total, index) -> Fold:
        """Refine the fold between ``before`` and the arclength point ``ds_total`` from it
        (held in ``_here``) by regula falsi on the tangent's ``t``-component as a
        function of the arclength, until the load bracket is below the tolerance."""
        clock = _time.perf_counter()
        u0, t0, tau_b = before
        hi_pt = self._here
        lo, f_lo, t_lo = 0.0, tau_b[1], t0
        hi, f_hi, t_hi = ds_total, self._arc_tangent(hi_pt.tangent, w, previous=tau_b)[1], hi_pt.t
        best = hi_pt
        n = 0
        while n < MAX_FOLD_EVALUATIONS and abs(t_hi - t_lo) > self.options.bifurcation.tolerance:
            s = lo + f_lo / (f_lo - f_hi) * (hi - lo) if f_lo != f_hi else 0.5 * (lo + hi)
            s = min(max(s, lo + 0.05 * (hi - lo)), hi - 0.05 * (hi - lo))
            u1, t1, r1, ok = self._arclength_correct(u0, t0, tau_b, w, s)
            n += 1
            if not ok:
                break
            st = self._settle(u1, t1, r1)
            if st.tangent is None:
                break
            f = self._arc_tangent(st.tangent, w, previous=tau_b)[1]
            if f > 0.0:
                lo, f_lo, t_lo = s, f, t1
            else:
                hi, f_hi, t_hi = s, f, t1
            if abs(f) <= abs(self._arc_tangent(best.tangent, w, previous=tau_b)[1]):
                best = st
        # the load is largest at the fold: the higher end of the bracket is nearest to it
        spec = best.spectrum
        eigenvalue, alignment = (math.nan, math.nan) if spec is None else \
            self._fold_mode(spec, best.load_derivative)
        fold = Fold(time=float(max(t_lo, t_hi)), step=index, bracket_time=(float(min(t_lo, t_hi)), float(max(t_lo, t_hi))),
                    tolerance=float(abs(t_hi - t_lo)),
                    smallest_eigenvalue=eigenvalue,
                    load_alignment=alignment,
                    energy=float(self.problem.evaluate(best.u, best.t, 0).energy), evaluations=n,
                    wall_time=_time.perf_counter() - clock)
        self.events.append(fold)
        self._fold_state = best
        self._here = hi_pt  # the arclength point after the fold goes on from where it was
        return fold

    def _land_after_snap(self, a, b, fold, turned, index, on_step, wall0, clock):
        """The curve is stable again at or past the fold's load: land on the fold's load."""
        (ua, ta), (ub, tb) = a, b
        target = fold.time
        frac = (target - ta) / (tb - ta) if tb != ta else 1.0
        frac = min(max(frac, 0.0), 1.0)
        r = self._correct_from(ua + frac * (ub - ua), target)
        if not r.converged:
            return self._snap_by_minimisation(index, on_step, wall0, clock, None, fold=fold)
        fs = self._fold_state
        snap = Snap(time=float(target), step=index + 1, from_time=float(fs.t),
                    energy_before=float(self.problem.evaluate(fs.u, target, 0).energy),
                    energy_after=float(r.energy), jump=_jump(r.u, fs.u), how="arclength",
                    path_steps=0, turned_at_time=float(turned), newton_iterations=int(r.iterations),
                    smallest_eigenvalue_before=fold.smallest_eigenvalue, wall_time=_time.perf_counter() - clock,
                    note="followed the equilibrium curve past the fold until it was stable again at the "
                         "fold's load (`time`); `jump` is the largest change of a vertex's displacement")
        snap.energy_released = snap.energy_before - snap.energy_after
        return self._after_snap(snap, r, target, index, on_step, wall0)

    def _after_snap(self, snap, r, target, index, on_step, wall0):
        self.events.append(snap)
        self.critical_seen = True
        self.branch = "secondary"  # the snap left the branch the path was on
        self._spectra.clear()
        state = self._settle(r.u, target, r)
        state = self._after_step(state, target, index + 1)
        self._here = state
        self._previous = None
        self._emit(index + 1, state, on_step, wall0)
        self.dt = self.options.step
        return index + 1

    def _snap_by_minimisation(self, index, on_step, wall0, clock, failed, fold=None):
        """Minimise from the last state on the branch (at a fold: the fold's state, pushed
        along the way the curve leaves it, just past the fold's load; else one schedule
        step beyond the last equilibrium): the energy only falls, so what it reaches is
        a stable state the structure snaps to."""
        o = self.options
        if fold is not None:
            fs = self._fold_state
            u_from, t_from = fs.u, fs.t
            t_target = min(fold.time + max(fold.tolerance, TIME_EPS * self.span), self.end)
            start = fs.u
            if fs.tangent is not None:  # a small push the way the unstable branch goes
                mass = self.problem.mass
                v = fs.tangent / math.sqrt(float(fs.tangent @ (mass * fs.tangent)))
                if float(v @ fs.load_derivative) > 0.0:  # toward lower energy as the load grows
                    v = -v
                start = fs.u + SNAP_PUSH * self.problem.size * v / max(float(np.max(np.abs(v))), 1e-300)
        else:
            here = self._here
            u_from, t_from = here.u, here.t
            t_target = min(here.t + o.step, self.end)
            start = here.u
        budget = NewtonOptions(**{**{f.name: getattr(o.newton, f.name) for f in fields(o.newton)},
                                  "max_iterations": SNAP_ITERATIONS * o.newton.max_iterations,
                                  "max_curvature_steps": SNAP_ITERATIONS * o.newton.max_iterations})
        self.factor.valid = False
        r = minimize(self.problem, start, t_target, self.factor, budget, eigensolver=self.eigensolver)
        self._absorb(r)
        if not r.converged:
            return None
        e_before = float(self.problem.evaluate(u_from, t_target, 0).energy)
        snap = Snap(time=float(t_target), step=index + 1, from_time=float(t_from), energy_before=e_before,
                    energy_after=float(r.energy), energy_released=e_before - float(r.energy),
                    jump=_jump(r.u, u_from), how="minimisation", newton_iterations=int(r.iterations),
                    smallest_eigenvalue_before=None if fold is None else fold.smallest_eigenvalue,
                    wall_time=_time.perf_counter() - clock,
                    note=("the equilibrium curve past the fold did not come back to a stable state near its "
                          "load: minimised from the fold's state just past it" if fold is not None else
                          "no equilibrium near the last state: minimised from it one schedule step beyond")
                    + " (`time`); `jump` is the largest change of a vertex's displacement")
        return self._after_snap(snap, r, t_target, index, on_step, wall0)

    # -- resume ----------------------------------------------------------------------
    def state(self) -> dict:
        """Everything the next step needs, as arrays and one JSON string (for state.npz)."""
        h = self._here
        spec = h.spectrum
        out = {"u": h.u, "time": h.t}
        if h.tangent is not None:
            out["tangent"] = h.tangent
        if h.load_derivative is not None:
            out["load_derivative"] = h.load_derivative
        p = self._previous
        if p is not None and p.tangent is not None:
            out["previous_u"], out["previous_time"], out["previous_tangent"] = p.u, p.t, p.tangent
        if spec is not None:
            out["eigenvalues"] = spec.eigenvalues
            if spec.vectors is not None:
                out["eigenvectors"] = spec.vectors
        sym = self.symmetric
        hist = [] if sym is None else sym.history
        for i, p in enumerate(hist):
            out[f"anchor{i}_u"] = p.u
            out[f"anchor{i}_eigenvalues"] = p.eigenvalues
            if p.vectors is not None:
                out[f"anchor{i}_vectors"] = p.vectors
        for i, (tt, lam, vecs) in enumerate(self._spectra):
            out[f"spectrum{i}"] = np.concatenate([[tt], lam])
            if vecs is not None and i == 0:
                out["spectrum0_vectors"] = vecs
        meta = {"branch": self.branch, "critical_seen": self.critical_seen, "dt": self.dt,
                "path_time": self._path_time, "last_time": self._last_time,
                "negative": None if spec is None else spec.negative,
                "null_modes": 0 if spec is None else spec.null_modes, "shift": 0.0 if spec is None else spec.shift,
                "anchors": [{"time": p.time, "asymmetry": p.asymmetry} for p in hist],
                "last_split": self._last_split,
                "events": rec_.dump_events(self.events),
                "result": {"iterations": int(h.result.iterations), "residual": float(h.result.residual)}}
        out["meta"] = np.array(json.dumps(meta, default=_json_default))
        return out

    def restore(self, data) -> tuple[np.ndarray, float]:
        """Take up a :meth:`state` again; returns ``(u, t)``."""
        from .bifurcation import PrimaryState

        meta = json.loads(str(data["meta"]))
        u, t = np.array(data["u"]), float(data["time"])
        self.branch, self.critical_seen, self.dt = meta["branch"], meta["critical_seen"], float(meta["dt"])
        self._path_time, self._last_time = float(meta["path_time"]), meta["last_time"]
        self._last_split = None if meta["last_split"] is None else tuple(meta["last_split"])
        spec = None
        if "eigenvalues" in data:
            spec = sp.Spectrum(np.array(data["eigenvalues"]),
                               np.array(data["eigenvectors"]) if "eigenvectors" in data else None,
                               meta["negative"], meta["null_modes"], meta["shift"])
        self._spectra = [(float(data[f"spectrum{i}"][0]), np.array(data[f"spectrum{i}"][1:]),
                          np.array(data["spectrum0_vectors"]) if i == 0 and "spectrum0_vectors" in data
                          else (None if spec is None else spec.vectors))
                         for i in range(2) if f"spectrum{i}" in data]
        if self.symmetric is not None:
            self.symmetric.history = [
                PrimaryState(a["time"], np.array(data[f"anchor{i}_u"]), np.array(data[f"anchor{i}_eigenvalues"]),
                             np.array(data[f"anchor{i}_vectors"]) if f"anchor{i}_vectors" in data else None,
                             a["asymmetry"]) for i, a in enumerate(meta["anchors"])]
        self._prime()
        self.events = rec_.load_events(meta["events"])
        ev = self.problem.evaluate(u, t, 2)
        result = _ArcResult(u, ev, meta["result"]["iterations"], meta["result"]["residual"], True, "")
        # the held factorisation for the first corrector iteration: the same matrix as before
        if spec is not None:
            data_h = ev.hessian
            if spec.shift:
                data_h = ev.hessian.copy()
                data_h[self.factor.diagonal] += spec.shift * self.problem.mass
            self.factor.exact(data_h, state=("state", t))
        tangent = np.array(data["tangent"]) if "tangent" in data else None
        gt = np.array(data["load_derivative"]) if "load_derivative" in data else None
        self._here = _State(u, t, result, spec, tangent, gt)
        self._previous = None
        if "previous_u" in data:
            self._previous = _State(np.array(data["previous_u"]), float(data["previous_time"]), None, None,
                                    np.array(data["previous_tangent"]))
        return u, t


@dataclass
class _ArcResult:
    """A converged (or failed) corrector, shaped like a Newton result for the records."""

    u: np.ndarray
    evaluation: object
    iterations: int
    residual: float
    converged: bool
    reason: str
    shifted_iterations: int = 0
    hessian_fresh: bool = True

    @property
    def energy(self):
        return self.evaluation.energy

    @property
    def timings(self):
        return {}


def escape_start(problem, u, spectrum) -> np.ndarray:
    """``u`` moved along the spectrum's lowest mode by ``ESCAPE_AMPLITUDE`` of the problem's
    size (in the largest component): where a minimisation that leaves an unstable state starts."""
    v = spectrum.vectors[:, 0]
    return u + ESCAPE_AMPLITUDE * problem.size / max(float(np.max(np.abs(v))), 1e-300) * v


def _jump(a, b) -> float:
    """The largest change of a vertex's displacement (3 unknowns per vertex), or of an unknown."""
    d = np.asarray(a) - np.asarray(b)
    if len(d) % 3 == 0:
        return float(np.max(np.linalg.norm(d.reshape(-1, 3), axis=1)))
    return float(np.max(np.abs(d)))


def _json_default(x):
    if hasattr(x, "item"):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    raise TypeError(type(x))


def _crossing(a, b, level):
    """Load at which the asymmetry passes ``level`` between two (t, asymmetry) states
    (linear), or None."""
    if a is None or b is None or (a[1] - level) * (b[1] - level) > 0 or a[1] == b[1]:
        return None
    return float(a[0] + (level - a[1]) * (b[0] - a[0]) / (b[1] - a[1]))
