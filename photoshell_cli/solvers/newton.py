"""Newton's method at a fixed load: a held factorisation, a shifted Hessian and a line search.

Algorithm (Nocedal & Wright, *Numerical Optimization*, 2nd ed., Alg. 3.3 and
3.1; the chord reuse of Kelley, *Solving Nonlinear Equations with Newton's
Method*, SIAM 2003, sec. 2.3):

* The step is ``dx = -K^-1 g`` with ``K`` a factorised Hessian: the exact one
  when it is positive definite, else ``H + tau I`` with ``tau`` grown from the
  last successful shift (or a fraction of the mean |diagonal|) until the
  factorisation reports no negative pivot. ``dx`` is then a descent direction.
  When the exact Hessian is indefinite, a step along its most negative
  eigenvector (Moré & Sorensen 1979) comes first: it leaves a saddle.
* ``reuse`` chooses when to factorise: ``"exact"`` at every iterate;
  ``"first"``: the first iteration uses the factorisation the caller holds
  (the path follower's, of the last equilibrium), every later one its own;
  ``"chord"``: the held factorisation is kept while each step reduces the
  residual at least fourfold (``CHORD_RATE``). Where the Hessian is fresh it
  is assembled with the gradient at the trial point, so a converged state's
  Hessian is already there for the stability analysis.
* A backtracking (Armijo) line search on the energy keeps every iterate
  admissible (an inverted triangle has infinite energy). A fresh full Newton
  step that fails the Armijo test is still taken once (a watchdog step): the
  step from the new point must then end below the Armijo line of the old one,
  or the iteration returns there and backtracks. This keeps the fast local
  convergence that a stiff membrane would otherwise spoil (the Maratos effect:
  the step is right in its bending part but stretches to second order).

Convergence is scale-free: the residual is ``||g|| / ||f||``
(:attr:`.problem.Evaluation.residual`). Energies of thin shells are ~1e-13,
so no absolute tolerance would be right for every problem; the same energies
make the Armijo test meaningless once the energy change is at round-off
level, and a step is then accepted when it lowers the residual instead. A
state whose energy the problem certifies as a global minimum
(``problem.is_global_minimum``) is converged whatever its residual (its
forces are all round-off).

Nothing here writes files: :func:`minimize` returns a :class:`NewtonResult`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from .linear import Factor
from .problem import hessian_matrix
from .spectrum import NEUTRAL as NEUTRAL_SHIFT, neutral_mask

#: Armijo sufficient-decrease constant.
ARMIJO_C = 1e-4
#: Backtracking halvings before the line search gives up.
MAX_BACKTRACKS = 30
#: Energy differences below this (relative to the energy scale) are round-off.
ENERGY_ROUNDOFF = 1e-11
#: A held factorisation is kept (``reuse = "chord"``) while each step cuts the residual by this.
CHORD_RATE = 0.25
#: First trial length of a negative-curvature step, relative to the problem's size.
CURVATURE_STEP_START = 1e-4
#: Doublings of a negative-curvature step while the energy keeps falling.
CURVATURE_DOUBLINGS = 40
#: Negative-curvature steps per call of :func:`minimize`, unless the caller says otherwise.
MAX_CURVATURE_STEPS = 6
REUSE = ("exact", "first", "chord")


class _Clock:
    """Phase timers; the line search's own time excludes the assemblies inside it."""

    def __init__(self, timings):
        self.tm = timings
        self.t0 = 0.0
        self.a0 = 0.0

    def start(self):
        self.t0 = time.perf_counter()
        self.a0 = self.tm["assembly"]

    def stop(self, phase):
        self.tm[phase] += time.perf_counter() - self.t0 - (self.tm["assembly"] - self.a0)


class _Account:
    """What :func:`solve` and :func:`minimize` both keep: the result being built, its
    clocks, and the factorisations spent on it."""

    def __init__(self, problem, u0, t, factor):
        self.problem, self.t, self.factor = problem, t, factor
        self.out = NewtonResult(np.array(u0, dtype=float, copy=True), False, 0, math.inf, math.nan)
        self.clock = _Clock(self.out.timings)
        self.count0, self.sec0 = factor.count, factor.seconds

    def evaluate(self, u, order):
        t0 = time.perf_counter()
        ev = self.problem.evaluate(u, self.t, order)
        self.out.timings["assembly"] += time.perf_counter() - t0
        return ev

    def finish(self, converged, reason, residual, ev) -> NewtonResult:
        out = self.out
        out.converged, out.reason, out.residual = converged, reason, residual
        out.energy, out.evaluation = ev.energy, ev
        out.hessian_fresh = ev.hessian is not None
        out.factorizations = self.factor.count - self.count0
        out.timings["factorization"] = self.factor.seconds - self.sec0
        return out


#: :func:`solve` or :func:`minimize` stalling within this factor of the tolerance checks whether only
#: neutral modes hold the residual (:func:`neutral_residual`), from this many smallest eigenpairs.
NEUTRAL_STALL, NEUTRAL_MODES = 100.0, 4
#: Iterations in a row that each cut the residual by less than ``1 - SLOW_RATE`` make a stall.
SLOW_RATE, SLOW_ITERATIONS = 0.9, 3


def neutral_residual(problem, ev, factor, eigensolver) -> tuple[float, int]:
    """``(residual, modes)``: the relative residual of ``ev`` with its components along the
    neutral modes among the smallest eigenpairs removed, and how many there are.

    With ``V`` the neutral eigenvectors (M-orthonormal), ``g = M V V^T g + g_rest`` and
    ``V^T g_rest = 0``: ``g_rest`` is the force the other modes still feel. Newton (shifted
    where the neutral eigenvalue is negative) moves along a neutral mode by ``g_v / lambda``
    per iteration with ``lambda`` at round-off of the stiffness, so it cannot converge
    there; a state whose ``g_rest`` is below the tolerance is an equilibrium in every
    direction that costs energy."""
    vals, vecs = smallest_pairs(ev, factor, eigensolver)
    mask = neutral_mask(vals)
    if vecs is None or not mask.any():
        return ev.residual, 0
    V = vecs[:, mask]
    g = ev.gradient - (problem.mass[:, None] * V) @ (V.T @ ev.gradient)
    scale = float(np.linalg.norm(ev.force_scale))
    return (float(np.linalg.norm(g)) / scale if scale > 0.0 else math.inf), int(mask.sum())


def smallest_pairs(ev, factor, eigensolver):
    """The smallest ``NEUTRAL_MODES`` eigenpairs ``(values, vectors)`` at ``ev``, on a fresh
    factorisation of its Hessian: the ``spectrum`` that :func:`valley_walk` takes."""
    factor.definite(ev.hessian)
    return eigensolver(ev.hessian, factor, NEUTRAL_MODES)


#: A minimisation whose residual makes no new low in ``SLOW_ITERATIONS`` looks for a neutral
#: valley to walk along (:func:`valley_walk`) at most ``options.valley_walks`` times; a walk
#: corrects at most ``VALLEY_TRIALS`` points, each by at most ``VALLEY_CORRECTIONS`` Newton iterations.
VALLEY_TRIALS, VALLEY_CORRECTIONS = 24, 12
#: A walk's correction keeps its factorisation while each step cuts the projected gradient by this.
CHORD_HALVING = 0.5
#: Times a walk halves its step where the valley bends away before it stops there.
VALLEY_HALVINGS = 2
#: A walk's first step moves no point by more than this times ``problem.size``.
VALLEY_FIRST = 0.01


def valley_walk(problem, u, ev, factor, spectrum, tol, evaluate):
    """Travel down a neutral valley: ``(u, ev)`` of a lower state along it, or None.

    ``spectrum`` is ``(vals, vecs)``, the smallest eigenpairs at ``u``. A neutral mode
    (:func:`.spectrum.neutral_mask`) costs almost nothing to first and second order, so
    Newton, shifted or not, moves along it by ``g_v / lambda`` with ``lambda`` at the
    round-off of the stiffness and crawls (a buckled cone turning to a lamp on a nearly
    isotropic disc). A straight line along it leaves the valley, which is curved, at once.
    So the walk follows the valley: ``d`` is the neutral part of the force, downhill and
    M-normalised; each trial point ``w(s)`` minimises the energy on the hyperplane
    ``d . M (w - u) = s`` (Newton on the hyperplane, its bordered system solved on the
    Hessian shifted past the neutral band, until the projected gradient ``g - M d (d . g)``
    is below the tolerance), and ``s`` doubles
    while the energy falls and the force along the valley, ``f(s) = d . g(w(s)) = dE/ds``,
    keeps its sign. When ``f`` changes sign a secant step on it lands near the valley's
    lowest point. The caller walks again from there (with a fresh ``d``) if the valley
    turns further. Needs every computed non-neutral eigenvalue positive (a clearly
    unstable mode is :func:`curvature_step`'s)."""
    vals, vecs = spectrum
    if vecs is None:
        return None
    vals = np.asarray(vals, float)
    mask = neutral_mask(vals)
    if not mask.any() or mask.all() or np.any(vals[~mask] <= 0.0):
        return None
    M = problem.mass
    V = vecs[:, mask]
    g = ev.gradient
    d = -(V @ (V.T @ g))
    scale = float(np.linalg.norm(ev.force_scale))
    if not float(np.linalg.norm(M * d)) > tol * scale:
        return None  # no force along the valley
    d /= math.sqrt(float(d @ (M * d)))
    tau = max(0.0, -float(vals[mask].min())) + NEUTRAL_SHIFT * float(vals[~mask].min())
    diag = factor.diagonal

    def projected(e):
        return e.gradient - (M * d) * float(d @ e.gradient)

    def correct(w):
        """The energy's minimum on ``w``'s hyperplane, from ``w``; None when Newton fails. The
        shifted Hessian is factorised at ``w`` and kept while each step halves the projected
        gradient (a chord iteration), else factorised again where the iteration is."""
        e = evaluate(w, 2)
        fresh = True
        b = None
        for _ in range(VALLEY_CORRECTIONS + 1):
            if not (np.isfinite(e.energy) and np.all(np.isfinite(e.gradient))):
                return None
            norm = float(np.linalg.norm(projected(e)))
            if norm <= tol * scale:
                return w, e
            if fresh:
                if e.hessian is None:
                    e = evaluate(w, 2)
                data = e.hessian.copy()
                data[diag] += tau * M
                try:
                    factor.exact(data)
                except (FloatingPointError, RuntimeError):
                    return None
                b = factor.solve(M * d)
            # Newton on the hyperplane: [[K, M d], [d^T M, 0]] [dx, mu] = [-g, 0], by elimination
            a = factor.solve(e.gradient)
            dx = -a + b * (float(d @ (M * a)) / float(d @ (M * b)))
            for _ in range(MAX_BACKTRACKS // 3):
                trial = evaluate(w + dx, 1)
                if np.isfinite(trial.energy) and float(np.linalg.norm(projected(trial))) < norm:
                    break
                dx *= 0.5
            else:
                if fresh:
                    return None
                fresh = True  # the held factorisation gave no descent: a fresh one here
                continue
            w = w + dx
            fresh = float(np.linalg.norm(projected(trial))) > CHORD_HALVING * norm
            e = trial
        return None

    roundoff = ENERGY_ROUNDOFF * max(abs(ev.energy), 1e-300)
    f0 = float(d @ g)
    lam = float(d @ (hessian_matrix(problem, ev.hessian) @ d))
    reach = max(float(np.max(np.abs(d))), 1e-300)
    first = VALLEY_FIRST * problem.size / reach
    s = min(-f0 / lam, first) if lam > 0.0 else first
    last = (0.0, u, ev, f0)
    best = None
    halvings = 0
    for _ in range(VALLEY_TRIALS):
        s0, w0, e0, f_prev = last
        got = correct(w0 + (s - s0) * d)
        if got is None or got[1].energy > e0.energy + roundoff:
            if best is None:
                s *= 0.25  # not even the first step holds: a shorter one
                continue
            if halvings == VALLEY_HALVINGS:
                break
            halvings += 1
            s = s0 + 0.5 * (s - s0)  # the valley bends away from d here: a shorter step on
            continue
        f = float(d @ got[1].gradient)
        last = best = (s, got[0], got[1], f)
        if f >= 0.0:  # past the valley's lowest point along d: a secant step on f
            s_star = s0 - f_prev * (s - s0) / (f - f_prev) if f > f_prev else s
            got = correct(w0 + (s_star - s0) * d)
            if got is not None and got[1].energy <= best[2].energy + roundoff:
                best = (s_star, got[0], got[1], float(d @ got[1].gradient))
            break
        s = s0 + 2.0 * (s - s0) if halvings else 2.0 * s
    return None if best is None else (best[1], best[2])


#: Consecutive damped steps after which :func:`solve` gives up (it is far from an equilibrium).
MAX_DAMPED = 2
#: A full step of :func:`solve` may raise the residual by up to this factor once (a watchdog).
WATCHDOG_RISE = 1e3


@dataclass
class NewtonOptions:
    """How :func:`solve` and :func:`minimize` iterate (the case's ``[solver]``; its
    defaults are the schema's, docs/guide/cases.md)."""

    tolerance: float
    max_iterations: int
    line_search: bool
    reuse: str
    valley_walks: int
    max_curvature_steps: int = MAX_CURVATURE_STEPS


@dataclass
class NewtonResult:
    u: np.ndarray
    converged: bool
    iterations: int
    residual: float
    energy: float
    reason: str = ""
    shifted_iterations: int = 0
    evaluation: object = None   # at ``u``; holds the Hessian when ``hessian_fresh``
    hessian_fresh: bool = False
    history: list = field(default_factory=list)
    factorizations: int = 0
    curvature_steps: int = 0
    #: walks along a neutral valley (:func:`valley_walk`)
    valley_walks: int = 0
    #: wall time spent in each phase (s): assembly, factorization, solve, line_search
    timings: dict = field(default_factory=lambda: dict.fromkeys(
        ("assembly", "factorization", "solve", "line_search"), 0.0))


def _backtrack(energy_at, residual_at, u, ev, res, dx, slope, alpha, line_search, first_only=False):
    """Armijo backtracking along ``dx`` from step length ``alpha``; (accepted, alpha)."""
    escale = ENERGY_ROUNDOFF * max(abs(ev.energy), float(np.linalg.norm(ev.force_scale))
                                   * float(np.max(np.abs(dx))) + 1e-300)
    tries = 1 if (first_only or not line_search) else MAX_BACKTRACKS
    for _ in range(tries):
        trial = u + alpha * dx
        e_trial = energy_at(trial)
        if np.isfinite(e_trial):
            if not line_search or e_trial <= ev.energy + ARMIJO_C * alpha * slope:
                return True, alpha
            if abs(e_trial - ev.energy) <= escale and residual_at(trial) < res:
                return True, alpha  # round-off level: accept what lowers the residual
        alpha *= 0.5
    return False, alpha


def lowest_mode(problem, u, t, hessian, factor, eigensolver):
    """The eigenpair of ``H v = lambda M v`` nearest zero from below, by the
    analysis's eigensolver on a fresh exact factorisation. None on failure."""
    try:
        factor.exact(hessian)
        vals, vecs = eigensolver(hessian, factor, 1)
    except Exception:  # noqa: BLE001 - no eigenpair: the shifted step works alone
        return None
    return float(vals[0]), vecs[:, 0]


def curvature_step(problem, u, t, ev, factor, eigensolver):
    """Move along a direction of negative curvature (Moré & Sorensen 1979): the
    eigenvector ``v`` of the most negative eigenvalue, signed downhill
    (``g . v <= 0``), its length doubled while the energy keeps falling.
    Returns the new state or None."""
    mode = lowest_mode(problem, u, t, ev.hessian, factor, eigensolver)
    if mode is None or mode[0] >= 0.0:
        return None
    lam, v = mode
    # a shift of twice |lambda| M-scaled makes the next shifted factorisation succeed at once
    factor.hint_shift(2.0 * abs(lam) * float(np.max(problem.mass)))
    if float(ev.gradient @ v) > 0.0:
        v = -v
    s = CURVATURE_STEP_START * problem.size / max(float(np.max(np.abs(v))), 1e-300)
    best, best_e = None, ev.energy
    for _ in range(CURVATURE_DOUBLINGS):
        e = problem.evaluate(u + s * v, t, 0).energy
        if not (np.isfinite(e) and e < best_e):
            break
        best, best_e = s, e
        s *= 2.0
    return None if best is None else u + best * v


def solve(problem, u0, t, factor: Factor, options: NewtonOptions, *, max_iterations=None,
          eigensolver=None, held_key=None) -> NewtonResult:
    """Newton on the equilibrium ``g(u, t) = 0`` from ``u0``: the exact Hessian,
    whatever its inertia (factorised at every iterate, or as ``options.reuse``
    says), and the full step unless it fails to lower the residual (then halved). The corrector of the path following: from a good
    predictor it converges quadratically to the equilibrium next to it, which
    :func:`minimize` (built to go downhill from anywhere) would reach only after
    shifted or negative-curvature steps wherever the predictor sits on the wrong
    side of a soft mode. Its result is an equilibrium, not necessarily a minimum:
    the caller checks the stability. With ``eigensolver``, a stall just above the
    tolerance is converged when only neutral modes hold the residual
    (:func:`neutral_residual`), as in :func:`minimize`."""
    acc = _Account(problem, u0, t, factor)
    out, ls, evaluate = acc.out, acc.clock, acc.evaluate
    tm = out.timings
    tol = options.tolerance
    budget = options.max_iterations if max_iterations is None else max_iterations

    def finish(converged, reason=""):
        return acc.finish(converged, reason, res, ev)

    def give_up(reason):
        """Fail with ``reason``, unless only neutral modes hold the residual."""
        nonlocal ev
        ev, neutral = _neutral_check(problem, u, ev, res, tol, factor, eigensolver, evaluate)
        return finish(True, neutral) if neutral else finish(False, reason)

    u = out.u
    reuse = options.reuse
    if reuse not in REUSE:
        raise ValueError(f"reuse must be one of {REUSE}, got {reuse!r}")
    held = reuse == "first" and factor.holds(held_key)   # the caller's factorisation serves the first step
    trial_order = 1 if reuse == "chord" else 2
    ev = evaluate(u, 1 if held else 2)
    res = ev.residual
    out.history.append((0, ev.energy, res, 0.0, 0.0))
    if not np.isfinite(ev.energy):
        return finish(False, "the starting state is inverted")
    damped = 0
    watch = None
    for it in range(1, budget + 1):
        if res <= tol:
            return finish(True)
        if problem.is_global_minimum(ev.energy, t, tol):
            res = 0.0
            return finish(True, "stress-free")
        if not held:
            if ev.hessian is None:
                ev = evaluate(u, 2)
            if not (np.all(np.isfinite(ev.gradient)) and np.all(np.isfinite(ev.hessian))):
                return finish(False, "non-finite gradient or Hessian")
            try:
                factor.exact(ev.hessian, low_rank=ev.low_rank)
            except (FloatingPointError, RuntimeError) as exc:
                return finish(False, f"factorisation failed: {exc}")
        elif not np.all(np.isfinite(ev.gradient)):
            return finish(False, "non-finite gradient")
        t0 = time.perf_counter()
        dx = -factor.solve(ev.gradient)
        tm["solve"] += time.perf_counter() - t0
        if not np.all(np.isfinite(dx)):
            return finish(False, "the linear solve gave non-finite values")
        ls.start()
        alpha = 1.0
        trial = evaluate(u + dx, trial_order)
        ok = np.isfinite(trial.energy)
        # the merit is ||g||: the relative residual's denominator moves with the state
        # (near a stress-free state both shrink together and their ratio stays put)
        gnorm = float(np.linalg.norm(ev.gradient))

        def better(e, than):
            return np.isfinite(e.energy) and (float(np.linalg.norm(e.gradient)) < than or e.residual <= tol)

        if watch is not None:
            # after a watchdog step: keep going only if this step ends below the force
            # of the point the watchdog left, else go back there and damp its step
            if not better(trial, watch[4]):
                u, ev, res, dx, gnorm = watch
                alpha, ok = 0.5, False
            watch = None
        elif ok and not better(trial, gnorm) and float(np.linalg.norm(trial.gradient)) < WATCHDOG_RISE * gnorm:
            # the full step of a stiff shell along a soft mode is right to first order but
            # stretches the membrane to second order: its force may rise once, and the
            # next full step then converges (the Maratos effect, in the residual)
            watch = (u, ev, res, dx, gnorm)
        elif not better(trial, gnorm):
            alpha, ok = 0.5, False
        if not ok:
            for _ in range(MAX_BACKTRACKS):
                trial = evaluate(u + alpha * dx, trial_order)
                if better(trial, gnorm):
                    break
                alpha *= 0.5
            else:
                ls.stop("line_search")
                return give_up("no step along the Newton direction lowers the residual")
        ls.stop("line_search")
        u = out.u = u + alpha * dx
        out.iterations = it
        # a held factorisation stays (chord) while it cuts the residual fourfold per step
        held = reuse == "chord" and watch is None and trial.residual <= CHORD_RATE * res
        ev, res = trial, trial.residual
        out.history.append((it, ev.energy, res, alpha, 0.0))
        damped = damped + 1 if alpha < 1.0 else 0
        if damped >= MAX_DAMPED and res > tol:
            return give_up(f"the Newton steps stall (damped {damped} times in a row)")
    if res <= tol and watch is None:
        return finish(True)
    reason = f"no convergence in {budget} iterations (residual {res:.3g})"
    return give_up(reason) if watch is None else finish(False, reason)


def minimize(problem, u0, t, factor: Factor, options: NewtonOptions, *, eigensolver=None,
             held_key=None) -> NewtonResult:
    """Minimise ``problem``'s energy at load ``t`` from ``u0``; returns a :class:`NewtonResult`.

    ``factor`` is left holding the last factorisation; with ``options.reuse``
    "first" or "chord", the first iteration uses the one it holds when that is
    labelled ``held_key`` (the caller's factorisation of the Hessian at ``u0``). ``eigensolver(hessian,
    factor, k)`` gives negative-curvature directions (without it none are
    taken). The start is taken as it is: a caller that wants the problem's better
    start (``problem.improve``) asks for it once, before (:mod:`.continuation.point`).
    """
    acc = _Account(problem, u0, t, factor)
    out, ls, evaluate = acc.out, acc.clock, acc.evaluate
    tm = out.timings
    tol = options.tolerance
    reuse = options.reuse
    if reuse not in REUSE:
        raise ValueError(f"reuse must be one of {REUSE}, got {reuse!r}")

    def energy_at(u):
        return evaluate(u, 0).energy

    def residual_at(u):
        return evaluate(u, 1).residual

    def finish(converged, reason=""):
        return acc.finish(converged, reason, res, ev)

    def neutral():
        """A reason when only neutral modes hold the residual, else ``""``."""
        nonlocal ev
        ev, why = _neutral_check(problem, u, ev, res, tol, factor, eigensolver, evaluate)
        return why

    def walk():
        """The state (and its evaluation) a :func:`valley_walk` from ``u`` reaches, or None."""
        nonlocal ev
        if not np.all(np.isfinite(ev.gradient)):
            return None
        if ev.hessian is None:
            ev = evaluate(u, 2)
        next_shift = factor.shift_hint
        ls.start()
        try:
            walked = valley_walk(problem, u, ev, factor, smallest_pairs(ev, factor, eigensolver), tol, evaluate)
        except (FloatingPointError, RuntimeError):
            walked = None
        ls.stop("line_search")
        if walked is None:
            factor.shift_hint = next_shift  # nothing happened: the next shift as it was
        return walked

    u = out.u
    held = reuse in ("first", "chord") and factor.holds(held_key)
    fresh_order = 2 if reuse == "exact" or (reuse == "first") else 1
    ev = evaluate(u, 2 if not held else 1)
    res = ev.residual
    watch = None
    slow = stuck = 0
    best_res = res
    looks = 0 if eigensolver is not None else options.valley_walks  # for a valley to walk along
    out.history.append((0, ev.energy, res, 0.0, factor.shift))
    if not np.isfinite(ev.energy):
        return finish(False, "the starting state is inverted")
    for it in range(1, options.max_iterations + 1):
        if res <= tol:
            return finish(True)
        if problem.is_global_minimum(ev.energy, t, tol):
            # a (nearly) stress-free state: its forces are all round-off, so its own
            # relative residual means nothing; the problem certifies the minimum
            res = 0.0
            return finish(True, "stress-free")
        if not np.all(np.isfinite(ev.gradient)):
            return finish(False, "non-finite gradient")
        fresh = not held
        if fresh:
            if ev.hessian is None:
                ev = evaluate(u, 2)
            if not np.all(np.isfinite(ev.hessian)):
                return finish(False, "non-finite Hessian")
            try:
                factor.definite(ev.hessian)
            except (FloatingPointError, RuntimeError) as exc:
                return finish(False, f"factorisation failed: {exc}")
            out.shifted_iterations += factor.shift > 0.0
            if (factor.negative and eigensolver is not None
                    and out.curvature_steps < options.max_curvature_steps):
                ls.start()
                moved = curvature_step(problem, u, t, ev, factor, eigensolver)
                ls.stop("line_search")
                out.curvature_steps += 1
                if moved is not None:
                    u = out.u = moved
                    ev = evaluate(u, 2)
                    res = ev.residual
                    held = False
                    watch = _below(watch, ev)
                    out.history.append((it, ev.energy, res, -1.0, factor.shift))
                    continue
                try:  # the eigensolver replaced the shifted factorisation
                    factor.definite(ev.hessian)
                except (FloatingPointError, RuntimeError) as exc:
                    return finish(False, f"factorisation failed: {exc}")
        t0 = time.perf_counter()
        dx = -factor.solve(ev.gradient)
        tm["solve"] += time.perf_counter() - t0
        if not np.all(np.isfinite(dx)):
            return finish(False, "the linear solve gave non-finite values")
        slope = float(ev.gradient @ dx)
        if slope >= 0.0 and not fresh:
            held = False  # a stale factorisation gave no descent: refactorise
            continue
        ls.start()
        if watch is not None:
            # at a watchdog point: keep it if the step from it ends below the
            # Armijo line of the point the watchdog left; else go back there
            u0_, ev0, res0, dx0, slope0 = watch
            watch = None
            trial = u + dx
            e_trial = energy_at(trial)
            if np.isfinite(e_trial) and e_trial <= ev0.energy + ARMIJO_C * slope0:
                accepted, alpha = True, 1.0
            else:
                u, ev, res, dx, slope = u0_, ev0, res0, dx0, slope0
                accepted, alpha = _backtrack(energy_at, residual_at, u, ev, res, dx, slope, 0.5,
                                             options.line_search)
                trial = u + alpha * dx
        else:
            accepted, alpha = _backtrack(energy_at, residual_at, u, ev, res, dx, slope, 1.0,
                                         options.line_search, first_only=True)
            trial = u + alpha * dx
            if not accepted and options.line_search and np.isfinite(energy_at(u + dx)):
                # watchdog (Chamberlain et al. 1982; Nocedal & Wright sec. 15.6):
                # the full Newton step of a stiff shell is right in its bending
                # part but stretches to second order, so the energy can rise
                # (the Maratos effect); accept it for one iteration
                watch = (u, ev, res, dx, slope)
                accepted, alpha, trial = True, 1.0, u + dx
            elif not accepted:
                accepted, alpha = _backtrack(energy_at, residual_at, u, ev, res, dx, slope, 0.5,
                                             options.line_search)
                trial = u + alpha * dx
        ls.stop("line_search")
        if not accepted:
            if not fresh:
                held = False
                continue
            return finish(False, "the line search found no decrease")
        u = out.u = trial
        out.iterations = it
        keep = reuse == "chord" and watch is None
        ev_new = evaluate(u, 1 if keep else fresh_order)
        res_new = ev_new.residual
        # the held factorisation stays while it works (chord), else the next iterate gets its own
        held = keep and res_new <= CHORD_RATE * res
        slow = slow + 1 if res_new > SLOW_RATE * res else 0
        # iterations since the residual last reached a new low (by SLOW_RATE): a walk's trigger
        stuck, best_res = (0, res_new) if res_new <= SLOW_RATE * best_res else (stuck + 1, best_res)
        ev, res = ev_new, res_new
        out.history.append((it, ev.energy, res, alpha, factor.shift))
        if slow >= SLOW_ITERATIONS and res > tol:
            if why := neutral():
                return finish(True, why)
            slow = -math.inf  # checked once: iterate on
        if stuck >= SLOW_ITERATIONS and res > NEUTRAL_STALL * tol and looks < options.valley_walks:
            held, stuck = False, 0  # the eigensolver takes the factorisation
            looks += 1
            walked = walk()
            if walked is None:
                continue
            u = out.u = walked[0]
            ev = walked[1]
            res = best_res = ev.residual
            slow = stuck = 0
            watch = _below(watch, ev)
            out.valley_walks += 1
            out.history.append((it, ev.energy, res, -2.0, factor.shift))
    if res <= tol:
        return finish(True)
    if why := neutral():
        return finish(True, why)
    return finish(False, f"no convergence in {options.max_iterations} iterations (residual {res:.3g})")


def _below(watch, ev):
    """The pending watchdog after a move (a walk or a negative-curvature step) to ``ev``:
    dropped when the move ended below the point the watchdog left, whose Armijo line would
    otherwise judge the next step from the moved state and take it back there."""
    return None if watch is not None and ev.energy <= watch[1].energy else watch


def _neutral_check(problem, u, ev, res, tol, factor, eigensolver, evaluate):
    """``(ev, reason)``: a reason when a stalled minimisation just above the tolerance is
    converged in every direction but neutral modes (:func:`neutral_residual`), else ``""``."""
    if eigensolver is None or res > NEUTRAL_STALL * tol or not np.all(np.isfinite(ev.gradient)):
        return ev, ""
    if ev.hessian is None:
        ev = evaluate(u, 2)
    try:
        rest, modes = neutral_residual(problem, ev, factor, eigensolver)
    except (FloatingPointError, RuntimeError):
        return ev, ""
    if modes and rest <= tol:
        return ev, f"converged but for {modes} neutral mode(s): residual {rest:.3g} without them, {res:.3g} with them"
    return ev, ""
