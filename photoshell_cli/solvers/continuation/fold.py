"""A fold of the steady states, located at a fixed second parameter and followed in it.

A fold (a limit point) is a load ``t`` where the steady states ``F(u; t) = 0`` turn back: the
Jacobian ``J = dF/du`` is singular there with a null vector ``v`` that the load moves
(``w^T dF/dt != 0``, ``w`` the left null vector). Past it there is no steady state nearby: a
structure held at a load beyond its fold snaps, and under a constant lamp it may snap to and
fro (docs/report/oscillation.md, the strip). The path follower finds a fold on its path
(:func:`.snap.locate_fold`: a :class:`..records.Fold`). Here it is located by Newton's method
on the state and the load together (:func:`locate_fold`), and followed in a second parameter
``p`` of the problem's family (:func:`follow_fold`; ``family(p)`` builds the problem: the
model is immutable). The curve of folds is where the steady states end: one side of it has
steady states, the other has none.

**The minimally augmented system** (Govaerts, *Numerical Methods for Bifurcations of
Dynamical Equilibria*, SIAM 2000, ch. 3; Kuznetsov, *Elements of Applied Bifurcation
Theory*, 3rd ed., sec. 10.2; the real counterpart of :mod:`.hopf`'s). With two real borders
``b, c`` of unit 2-norm, the bordered matrix and its two solutions

    ``M = [[J, b], [c^T, 0]]``,  ``M [v; g] = [0; 1]``,  ``[w^T, g] M = [0, 1]``

define a scalar ``g(u, t)``, zero exactly where ``J`` is singular (``M`` stays regular while
``c`` is not orthogonal to the null vector and ``b`` not to the left one). The fold is the
root of the ``n + 1`` equations ``F(u, t) = 0, g(u, t) = 0`` in the ``n + 1`` unknowns
``(u, t)``: a regular root at a fold where the load moves the mode (its Jacobian, below, is
regular exactly when ``w^T dF/dt != 0`` and the fold is quadratic). Differentiating ``M``
gives ``dg = -w^T dJ v``:

* ``g_u = -grad_u (w^T J(u) v) = -d/de [J(u + e v)^T w]`` at ``e = 0``, exactly (each
  ``F_i``'s second derivatives are symmetric). The protocol gives no second derivatives, so
  it is the central difference of ``J^T w`` along ``v``, a step ``h`` with ``||h v||_inf =
  difference max(||u||_inf, 1)``;
* ``g_t = -w^T (dJ/dt) v`` at fixed ``u``, the central difference in ``t`` with the step
  ``difference max(|t|, 1)``.

Their truncation errors are ``h^2/6`` times a third derivative, their rounding ``eps ||J|| /
h`` (about 1e-12 and 1e-11 relative at the default 1e-5). They enter only Newton's Jacobian,
not ``F`` or ``g``: they can slow the last steps, not move the point located.

**One Newton iteration** evaluates ``F`` and ``J`` at ``(u, t)`` and factorises ``J`` (one real
factorisation; its low-rank part, where the evaluation has one, by the Woodbury identity:
:class:`..linear.Factor`). Four solves with it: ``J z = b``, ``J^T y = c``, which give ``g =
-1/(c^T z)``, ``v = z/(c^T z)``, ``w = y/(b^T y)``, and ``J x_1 = F``, ``J x_2 = dF/dt``. The
step of the bordered Newton system ``[[J, F_t], [g_u^T, g_t]] [du; dt] = -[F; g]`` is then by
block elimination,

    ``dt = (g_u . x_1 - g) / (g_t - g_u . x_2)``,  ``du = -x_1 - x_2 dt``.

Near the fold ``J`` is nearly singular and ``x_1``, ``x_2`` are large along ``v``; their
combination is not (``du`` is the step of a regular system), and what the elimination loses
to rounding grows like ``eps`` times ``J``'s condition: it too only slows the last step. The
last ``w`` and ``v``, normalised, become the next borders. At a start the borders come from
:data:`INVERSE_ITERATIONS` of inverse iteration on ``J`` and ``J^T`` from a fixed random
vector (or the start's mode).

The iteration has converged when the load's step is below ``tolerance`` (relative to
``max(|t|, 1)``), the state's step below it (relative to ``max(||u||_inf, 1)``) and the
state's relative residual ``||F|| / ||force_scale||`` below the steady state's Newton
tolerance, or when the load's step stops falling after one below :data:`NOISE_FLOOR` (the
accuracy a shell's residual allows). It fails (:class:`~photoshell_cli.errors.
ConvergenceError` from :func:`locate_fold`, naming why) when ``J`` cannot be factorised, the
bordered system is singular (``g_t - g_u . x_2 = 0``: a cusp or a branch point, where the load
does not move the mode), a step is not shorter than the one before it after
:data:`FREE_ITERATIONS` (:data:`CONTRACTION`: no fold within Newton's reach) or after
``max_iterations``.

**Following in p** is natural-parameter continuation (Allgower & Georg, *Introduction to
Numerical Continuation Methods*, SIAM 2003, ch. 1), as :func:`.hopf.follow_hopf`'s: the
point at ``p + h`` is corrected from the secant through the last two points in ``(t, u)``
(the first step: from the start itself), with the last point's modes as its borders; ``h``
grows by ``grow`` after an easy point up to ``max_step``, is halved when the correction fails
(down to ``min_step``, at most ``max_cuts`` times), and lands on the range's end. A correction
whose mode has turned away from the last one (``|c^T v| <`` :data:`.curves.MODE_OVERLAP`) has jumped
to another fold, and counts as failed. A **cusp** ends a fold curve: two folds meet and
vanish (the states' curvature at the fold, ``w^T F_uu[v, v]``, goes to zero), and past it in
``p`` there is no fold to correct to: the curve stops with ``"correction_failed"``. The other ends
are ``"end"`` and ``"max_points"``.

**Costs** (each point's in :class:`FoldPoint`; a curve point's include its failed tries):
each iteration is one real factorisation, four solves (a start's inverse iterations add
``2 INVERSE_ITERATIONS``) and five evaluations of ``F`` and ``J``.
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass

import numpy as np

from ...errors import ConvergenceError
from ..linear import Factor
from ..newton import NewtonOptions
from ..problem import hessian_matrix
from ..records import FoldCurve
from ..unsymmetric import make_unsymmetric_solver
from .curves import CurveOptions, CurvePoint, CurveResult, follow, secant
from .curves import normalised as _normalised

#: Newton steps on ``(u, t)`` below this (relative: module doc) end the iteration.
TOLERANCE = 1e-10
#: Newton iterations on ``(u, t)`` at most.
MAX_ITERATIONS = 15
#: The central differences' steps (module doc), relative.
DIFFERENCE = 1e-5
#: A state whose Jacobian is exactly singular is moved off by this, relative.
HAIR = 1e-9
#: Inverse iterations on ``J`` and ``J^T`` for a start's borders.
INVERSE_ITERATIONS = 3
#: A load step longer than this times the one before it fails the iteration...
CONTRACTION = 1.0
#: ...after this many iterations (the first steps from a start off the fold may grow)...
FREE_ITERATIONS = 3
#: ...unless the step before it was already below this (relative): the iteration has reached the
#: accuracy of the states it solves, and is converged there.
NOISE_FLOOR = 1e-7
#: The stop reasons of a curve (module doc).
STOPS = ("end", "correction_failed", "max_points")


@dataclass(frozen=True)
class FoldOptions:
    """How a fold is located (module doc). ``newton`` is the steady state's Newton (its
    ``tolerance`` is the state's residual asked for); ``solver`` the real non-symmetric
    backend (:func:`..unsymmetric.make_unsymmetric_solver`)."""

    newton: NewtonOptions
    tolerance: float = TOLERANCE
    max_iterations: int = MAX_ITERATIONS
    difference: float = DIFFERENCE
    solver: str = "superlu"


@dataclass
class FoldStart:
    """Where a fold is sought: a load ``time``, a state near the steady state there (on the
    fold's stable side, or on it), and optionally the critical mode."""

    time: float
    state: np.ndarray
    mode: np.ndarray | None = None

    @classmethod
    def from_record(cls, record) -> "FoldStart":
        """The start a path's :class:`..records.Fold` gives (the ``state`` the path follower
        keeps on it: its best point in the fold's bracket)."""
        state = getattr(record, "state", None)
        if state is None:
            raise ValueError("the fold record holds no state (one read back from a file has none): "
                             "give the steady state next to its time")
        return cls(float(record.time), np.asarray(state, float), getattr(record, "mode", None))


@dataclass(kw_only=True)
class FoldPoint(CurvePoint):
    """A located fold, and what locating it cost (:class:`.curves.CurvePoint`: ``mode`` ``v``,
    ``J v = 0``, and ``adjoint`` ``w``, ``J^T w = 0``; ``residual`` ``|g| / ||J||_1``;
    ``iterations`` of Newton on ``(u, t)``; ``history`` ``(t, |g| / ||J||_1, state residual)``
    at each iteration)."""

    #: ``|w^T dF/dt| / (||w|| ||dF/dt||)``: how much the load moves the mode (0 at a branch point)
    load_alignment: float = math.nan


@dataclass
class FoldCurveResult(CurveResult):
    """A fold followed in ``p`` (:class:`.curves.CurveResult`)."""

    def record(self) -> FoldCurve:
        """The curve as a :class:`..records.FoldCurve` (what the output layer writes)."""
        pts = self.points
        return FoldCurve(
            parameter=[float(q.parameter) for q in pts], time=[float(q.time) for q in pts],
            residual=[float(q.residual) for q in pts], state_residual=[float(q.state_residual) for q in pts],
            load_alignment=[float(q.load_alignment) for q in pts], iterations=[q.iterations for q in pts],
            factorizations=[q.factorizations for q in pts], evaluations=[q.evaluations for q in pts],
            wall_times=[float(q.wall_time) for q in pts], cuts=[q.cuts for q in pts], stops=list(self.stops),
            toward=list(self.toward), total_factorizations=int(self.total("factorizations")),
            wall_time=float(self.wall_time))


class _Failed(Exception):
    """A correction failed (the caller raises or cuts the step)."""


@dataclass
class _Solved:
    """The fold system at one ``(u, t)``, and Newton's step from there."""

    t: float
    u: np.ndarray
    v: np.ndarray
    w: np.ndarray
    g: float
    dt: float
    du: np.ndarray
    residual: float
    state_residual: float
    load_alignment: float


class _Locator:
    """Newton on ``(u, t)`` for one problem (module doc), with its own factorisation and counts."""

    def __init__(self, problem, options: FoldOptions):
        if getattr(problem, "potential", True):
            raise ValueError("a fold curve needs a non-potential problem (potential = False): the "
                             "energy coupling's folds are the path's own (docs/guide/stability.md)")
        self.problem, self.options = problem, options
        self.factor = Factor(make_unsymmetric_solver(options.solver, problem.pattern), problem.pattern)
        self.evaluations = 0

    def _jacobian(self, u, t):
        """``(J's pattern part as a sparse matrix, its low-rank part)`` at ``(u, t)``."""
        ev = self.problem.evaluate(u, t, 2)
        self.evaluations += 1
        return hessian_matrix(self.problem, ev.hessian), ev.low_rank

    @staticmethod
    def _apply(S, lr, x, transpose=False):
        y = (S.T @ x) if transpose else (S @ x)
        if lr is not None:
            U, V = lr
            y = y + ((V @ (U.T @ x)) if transpose else (U @ (V.T @ x)))
        return y

    def _start_borders(self, mode):
        n = self.problem.n
        rng = np.random.default_rng(0)
        c = _normalised(np.asarray(mode, float) if mode is not None and np.any(mode) else rng.standard_normal(n))
        b = _normalised(rng.standard_normal(n))
        for _ in range(INVERSE_ITERATIONS):
            c = _normalised(self.factor.solve(c))
            b = _normalised(self.factor.solve(b, transpose=True))
        if not (np.all(np.isfinite(b)) and np.all(np.isfinite(c))):
            raise _Failed("inverse iteration for the borders gave non-finite values")
        return b, c

    def evaluate(self, u, t, borders, mode=None) -> tuple[_Solved, tuple]:
        """The fold system and Newton's step at ``(u, t)``; ``borders`` ``(b, c)`` or None (a
        start's). Returns it and the borders it used."""
        o, problem = self.options, self.problem
        u = np.asarray(u, float)
        for nudge in (False, True):
            if nudge:
                # exactly singular (a predictor right on a toy's fold): a hair off it, along the
                # approximate null vector (the border c) or a fixed random direction
                d = borders[1] if borders is not None else np.random.default_rng(1).standard_normal(problem.n)
                u = u + HAIR * max(float(np.max(np.abs(u))), 1.0) * _normalised(d)
            ev = problem.evaluate(u, t, 2)
            self.evaluations += 1
            try:
                self.factor.exact(ev.hessian, low_rank=ev.low_rank)
                break
            except (FloatingPointError, RuntimeError) as exc:
                if nudge:
                    raise _Failed(f"the Jacobian at load {t:.12g} cannot be factorised: {exc}") from None
        F, lr = ev.gradient, ev.low_rank
        S = hessian_matrix(problem, ev.hessian)
        if borders is None:
            borders = self._start_borders(mode)
        b, c = borders
        Ft = problem.load_derivative(u, t)
        try:
            z, y = self.factor.solve(b), self.factor.solve(c, transpose=True)
            x1, x2 = self.factor.solve(F), self.factor.solve(Ft)
        except np.linalg.LinAlgError:
            raise _Failed(f"J is singular to rounding at load {t:.12g} (its low-rank part's capacitance)") from None
        cz, by = float(c @ z), float(b @ y)
        if cz == 0.0 or by == 0.0 or not all(np.all(np.isfinite(x)) for x in (z, y, x1, x2)):
            raise _Failed(f"the bordered system at load {t:.12g} is singular")
        g = -1.0 / cz
        v, w = z / cz, y / by
        # g_u = -d/de J(u + e v)^T w, g_t = -w^T dJ/dt v (module doc)
        h = o.difference * max(float(np.max(np.abs(u))), 1.0) / max(float(np.max(np.abs(v))), 1e-300)
        ht = o.difference * max(abs(t), 1.0)
        JTw = [self._apply(*self._jacobian(u + s * h * v, t), w, transpose=True) for s in (1.0, -1.0)]
        Jv = [self._apply(*self._jacobian(u, t + s * ht), v) for s in (1.0, -1.0)]
        gu = -(JTw[0] - JTw[1]) / (2.0 * h)
        gt = -float(w @ (Jv[0] - Jv[1])) / (2.0 * ht)
        den = gt - float(gu @ x2)
        if den == 0.0 or not math.isfinite(den):
            raise _Failed(f"the fold system is singular at load {t:.12g} (the load does not move the mode: "
                          "a cusp or a branch point)")
        dt = (float(gu @ x1) - g) / den
        du = -x1 - x2 * dt
        if not (math.isfinite(dt) and np.all(np.isfinite(du))):
            raise _Failed(f"the Newton step at load {t:.12g} is not finite")
        scale = float(abs(S).sum(axis=0).max())
        if lr is not None:
            scale += float(np.max(np.abs(lr[1]) @ np.abs(lr[0]).sum(axis=0)))
        wn, ftn = float(np.linalg.norm(w)), float(np.linalg.norm(Ft))
        align = abs(float(w @ Ft)) / (wn * ftn) if wn > 0 and ftn > 0 else math.nan
        return _Solved(t, u, v, w, g, dt, du, abs(g) / scale if scale > 0 else math.inf,
                       float(ev.residual), align), borders

    def locate(self, t, u0, borders=None, mode=None) -> tuple[_Solved, int, list]:
        """``(solved, iterations, history)`` of Newton on ``(u, t)``; raises :class:`_Failed`."""
        o = self.options
        u = np.asarray(u0, float).copy()
        history = []
        last_size = math.inf
        for it in range(1, o.max_iterations + 1):
            e, borders = self.evaluate(u, t, borders, mode)
            history.append((e.t, e.residual, e.state_residual))
            borders = (_normalised(e.w), _normalised(e.v))
            size = abs(e.dt) / max(abs(e.t), 1.0)
            u_size = float(np.max(np.abs(e.du))) / max(float(np.max(np.abs(e.u))), 1.0)
            if size <= o.tolerance and u_size <= math.sqrt(o.tolerance) and e.state_residual <= o.newton.tolerance:
                return e, it, history
            if it > FREE_ITERATIONS and size > CONTRACTION * last_size:
                if last_size <= NOISE_FLOOR and e.state_residual <= o.newton.tolerance:
                    return e, it, history   # the load's steps stopped falling at the states' accuracy
                raise _Failed(f"the Newton iteration does not contract at load {e.t:.12g} (a load step of "
                              f"{size:.3g} after one of {last_size:.3g}, relative)")
            last_size = size
            t, u = e.t + e.dt, e.u + e.du
        raise _Failed(f"no convergence in {o.max_iterations} iterations (last load {t:.12g})")

    def point(self, solved: _Solved, iterations, history, wall) -> FoldPoint:
        return FoldPoint(
            time=float(solved.t), state=solved.u, mode=_normalised(solved.v), adjoint=_normalised(solved.w),
            residual=float(solved.residual), state_residual=solved.state_residual,
            load_alignment=float(solved.load_alignment), iterations=iterations,
            factorizations=self.factor.count, evaluations=self.evaluations, wall_time=wall, history=history)


def locate_fold(problem, start: FoldStart, options: FoldOptions) -> FoldPoint:
    """The fold of ``problem`` (non-potential) next to ``start``, by Newton on the minimally
    augmented system (module doc). Raises :class:`~photoshell_cli.errors.ConvergenceError`
    (with ``time``) when there is none to find from there."""
    clock = _time.perf_counter()
    loc = _Locator(problem, options)
    try:
        solved, it, history = loc.locate(start.time, start.state, mode=start.mode)
    except _Failed as exc:
        raise ConvergenceError(f"no fold found from load {start.time:.12g}: {exc}", time=start.time) from None
    return loc.point(solved, it, history, _time.perf_counter() - clock)


class _FoldCorrector:
    """The fold as :func:`.curves.follow` corrects it (:class:`.curves.Corrector`)."""

    kind = "fold"
    failure_hint = "a cusp, where two folds meet and end, or a fold of the curve in p"

    def __init__(self, options: FoldOptions):
        self.options = options

    def locate(self, problem, start: FoldStart) -> FoldPoint:
        return locate_fold(problem, start, self.options)

    def correct(self, problem, last, prev, r, borders):
        if prev is None:
            t_pred, u_pred = last.time, last.state
        else:
            t_pred, u_pred = secant(last.time, prev.time, r), secant(last.state, prev.state, r)
        loc = _Locator(problem, self.options)
        try:
            solved, it, history = loc.locate(t_pred, u_pred, borders=borders)
        except _Failed as exc:
            return None, str(exc), {"factorizations": loc.factor.count, "evaluations": loc.evaluations}
        point = loc.point(solved, it, history, 0.0)
        return point, "", {"factorizations": point.factorizations, "evaluations": point.evaluations}

    def reach(self, last, prev, sign) -> float:
        return math.inf

    def reach_stop(self, points):   # never: the reach is unbounded
        raise AssertionError("a fold curve's steps have no reach")

    def finished(self, points):
        return None


def follow_fold(family, p_range: tuple, start: FoldStart, options: FoldOptions,
                curve: CurveOptions) -> FoldCurveResult:
    """Follow the fold of ``family(p)`` from ``start`` (near a fold at ``p = p_range[0]``)
    toward ``p_range[1]`` (either way) by natural-parameter continuation (module doc,
    :func:`.curves.follow`). The start is located first:
    :class:`~photoshell_cli.errors.ConvergenceError` when it is not near a fold. Later failures
    end the curve (its ``stop``, one of :data:`STOPS`, and ``note``). ``curve``'s
    Bogdanov-Takens fields are not used."""
    clock = _time.perf_counter()
    points, stop, note = follow(family, p_range, start, _FoldCorrector(options), curve)
    return FoldCurveResult(points, stop, note, wall_time=_time.perf_counter() - clock,
                           toward_end=float(p_range[1]))
