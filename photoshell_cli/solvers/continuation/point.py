"""One point of the path: predict it, correct it, settle it.

* **Predict.** The Hermite cubic through the last two equilibria and their
  tangents (:func:`hermite`, third-order accurate; the tangent line after a
  jump or a landing point): the membrane of a thin shell makes a linear
  predictor's second-order error in the in-plane displacement expensive (its
  residual is larger than the last equilibrium's), the cubic's third-order
  error is not (docs/report/performance.md).
* **Correct.** Newton at fixed ``t`` with the exact Hessian at every iterate
  (:func:`.newton.solve`; ``reuse = "chord"`` or ``"first"`` keep a
  factorisation instead). A corrector that fails falls back to the robust
  minimiser (:func:`.newton.minimize`), from the predictor and then from the
  last equilibrium.
* **Settle.** At the converged state one factorisation of the exact Hessian
  serves three purposes: its inertia is the state's stability
  (:mod:`.spectrum`), the same factorisation preconditions the warm-started
  smallest eigenpairs (left out where the step control says no crossing is
  within reach and the inertia agrees: ``quiet``), and one more solve gives the tangent
  ``du/dt = -H^-1 dg/dt`` (``problem.load_derivative``) from which the next
  step is predicted (Allgower & Georg, *Introduction to Numerical
  Continuation Methods*, SIAM 2003, ch. 2).
"""

from __future__ import annotations

import math
import time as _time

import numpy as np

from .. import spectrum as sp
from ..newton import minimize, solve
from .state import Point

#: Amplitude of the perturbation along an unstable mode, relative to the problem's size.
ESCAPE_AMPLITUDE = 1e-3
#: A converged corrector that lands farther than this times the predictor's own step from
#: the predictor has left the branch (only checked where the smallest mode is a fold's).
JUMP = 1.0
#: The phases of a step's wall time that :class:`Accounts` adds up (summary.json ``time_*``).
PHASES = ("stability", "assembly", "factorization", "solve", "line_search", "tangent")


def hermite(s: float, h: float, p0, m0, p1, m1):
    """The cubic Hermite interpolant at ``s`` (0 at ``p0``, 1 at ``p1``) of two points and
    their derivatives ``m0``, ``m1`` along a parameter of length ``h`` between them."""
    h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
    h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
    return h00 * p0 + h10 * h * m0 + h01 * p1 + h11 * h * m1


def escape_start(problem, u, spectrum) -> np.ndarray:
    """``u`` moved along the spectrum's lowest mode by ``ESCAPE_AMPLITUDE`` of the problem's
    size (in the largest component): where a minimisation that leaves an unstable state starts."""
    return moved_along(problem, u, spectrum.vectors[:, 0])


def moved_along(problem, u, v) -> np.ndarray:
    """``u`` moved along the mode ``v`` by ``ESCAPE_AMPLITUDE`` of the problem's size (in the
    largest component)."""
    return u + ESCAPE_AMPLITUDE * problem.size / max(float(np.max(np.abs(v))), 1e-300) * v


def jump(a, b) -> float:
    """The largest change of a vertex's displacement (3 unknowns per vertex), or of an unknown."""
    d = np.asarray(a) - np.asarray(b)
    if len(d) % 3 == 0:
        return float(np.max(np.linalg.norm(d.reshape(-1, 3), axis=1)))
    return float(np.max(np.abs(d)))


class Accounts:
    """What a step cost: its factorisations and the wall time of each phase."""

    def __init__(self, factor, phases=PHASES, also=()):
        self.factors = (factor, *also)   # every factorisation a step makes is counted
        self.phases = phases
        self.reset()

    @property
    def _count(self) -> int:
        return sum(f.count for f in self.factors)

    def reset(self):
        self.times = dict.fromkeys(self.phases, 0.0)
        self.valley_walks = 0
        self._count0 = self._count

    def add(self, phase: str, seconds: float):
        self.times[phase] += seconds

    def absorb(self, result):
        """A Newton result's own timings and walks."""
        for k, v in result.timings.items():
            self.times[k] += v
        self.valley_walks += getattr(result, "valley_walks", 0)

    def record(self) -> dict:
        """The accounts as the step record's keyword arguments."""
        return {"factorizations": self._count - self._count0, "valley_walks": self.valley_walks,
                **{"time_" + k: v for k, v in self.times.items()}}


class Corrector:
    """Predicts, corrects and settles points of a problem's path (module doc), on one
    :class:`~..linear.Factor` whose factorisation of a settled point's Hessian is
    labelled ``("state", t)``."""

    #: a state with no equilibrium near may snap down the energy (:func:`.snap.snap_by_minimisation`)
    can_snap = True

    def __init__(self, problem, factor, options, accounts: Accounts):
        self.problem, self.factor, self.options, self.accounts = problem, factor, options, accounts
        self.eigensolver = sp.eigensolver_for(problem, options.eigensolver)

    # -- predict ----------------------------------------------------------------------
    def predict(self, here: Point, previous: Point | None, t_next: float) -> np.ndarray:
        """The start of the corrector at ``t_next``: the Hermite cubic through the last
        two equilibria and their tangents, or the tangent line from the last one, or the
        last one itself."""
        if here.tangent is None or self.options.predictor == "none":
            return here.u
        if getattr(here.result, "reason", "") == "stress-free":
            return here.u  # a certified zero-energy state: its tangent carries nothing, start from it
        dt = t_next - here.t
        if previous is None or previous.tangent is None or not previous.t < here.t:
            return here.u + dt * here.tangent
        h = here.t - previous.t
        return hermite((t_next - previous.t) / h, h, previous.u, previous.tangent, here.u, here.tangent)

    def jumped(self, here: Point, start: np.ndarray, r) -> bool:
        """Did the corrector from ``start`` leave the branch (at a fold: it slid to another one)?"""
        mass = self.problem.mass
        step = math.sqrt(float((start - here.u) @ (mass * (start - here.u))))
        miss = math.sqrt(float((r.u - start) @ (mass * (r.u - start))))
        return miss > JUMP * max(step, 1e-300)

    # -- correct ----------------------------------------------------------------------
    def minimize(self, u0, t, **kw):
        r = minimize(self.problem, u0, t, self.factor, self.options.newton, eigensolver=self.eigensolver, **kw)
        self.accounts.absorb(r)
        return r

    def leave(self, point: Point):
        """The equilibrium below an unstable ``point``, from its lowest mode (the energy
        minimised), or None when the point is stable or has no mode to leave along."""
        spec = point.spectrum
        if spec is None or not spec.unstable or spec.vectors is None or not spec.vectors.shape[1]:
            return None
        return self.minimize(escape_start(self.problem, point.u, spec), point.t)

    def minimize_at(self, t, u0):
        """A converged minimisation from ``u0`` at ``t``, or None."""
        r = self.minimize(u0, t)
        return r if r.converged else None

    def improved(self, base, t):
        """The problem's better start at ``t`` from ``base`` (``problem.improve``: a pinned
        sheet turned rigidly to the light), or ``base`` itself. The one place it is asked
        for: once a step (Newton and the minimiser take their starts as they are)."""
        t0 = _time.perf_counter()
        moved = self.problem.improve(base, t)
        self.accounts.add("line_search", _time.perf_counter() - t0)
        return moved

    def correct(self, here: Point | None, start, t_next, *, minimise=True):
        """The equilibrium at ``t_next`` next to ``start`` (the predictor): Newton on
        ``g = 0`` (:func:`.newton.solve`), and a minimisation from the predictor if that
        fails and ``minimise``, then from the last equilibrium ``here``."""
        base = start if here is None else here.u
        moved = self.improved(base, t_next)
        if moved is not base:
            # the problem moved the last equilibrium by a large motion of its own (a pinned
            # sheet turned rigidly to the light): that, not the tangent, is the start
            start = here_u = moved
        else:
            here_u = None if here is None else here.u
        if self.options.predictor == "tangent":
            held = None if here is None else ("state", here.t)
            r = solve(self.problem, start, t_next, self.factor, self.options.newton, eigensolver=self.eigensolver,
                      held_key=held)
            self.accounts.absorb(r)
            if r.converged or not minimise:
                return r
        r = self.minimize(start, t_next)
        if not r.converged and here_u is not None and start is not here_u:
            r = self.minimize(here_u, t_next)  # the last equilibrium, not the predictor
        return r

    # -- settle -----------------------------------------------------------------------
    def _hessian_at(self, result, t):
        if result.hessian_fresh and result.evaluation.hessian is not None:
            return result.evaluation
        t0 = _time.perf_counter()
        ev = self.problem.evaluate(result.u, t, 2)
        self.accounts.add("assembly", _time.perf_counter() - t0)
        return ev

    def _analyse(self, u, t, ev, start, enough=None) -> sp.Spectrum | None:
        """Factorise the exact Hessian at a converged state: inertia, smallest
        eigenpairs (warm-started from ``start``; left out where ``enough`` holds of the
        inertia), and the factorisation held for the tangent."""
        o = self.options
        t0 = _time.perf_counter()
        k = o.eigenvalues if o.check_stability else 0
        spec = sp.analyse_or_inertia(self.problem, u, t, ev.hessian, self.factor, k, start=start,
                                     method=o.eigensolver, key=("state", t), enough=enough)
        self.accounts.add("stability", _time.perf_counter() - t0)
        return spec

    def tangent(self, u, t):
        """``(du/dt, dg/dt)`` at a settled state, on the factorisation held (of H there)."""
        if not self.factor.holds(("state", t)):
            return None, None
        t0 = _time.perf_counter()
        gt = self.problem.load_derivative(u, t)
        z = -self.factor.solve(gt)
        self.accounts.add("tangent", _time.perf_counter() - t0)
        if not np.all(np.isfinite(z)):
            return None, gt
        return z, gt

    def settle(self, u, t, result, here: Point | None, *, quiet=False, warm=None, rates=True) -> Point:
        """Stability and tangent at a converged state (the eigenpairs warm-started from
        ``here``'s, or from ``warm`` where ``here`` has none); ``rates`` is a steady
        corrector's (:meth:`.steady.SteadyCorrector.settle`): an energy has none.

        ``quiet``: no crossing is within reach (:meth:`.steps.StepControl.quiet`), so the
        eigenpairs are left out if the inertia is ``here``'s and has no negative
        eigenvalue; a changed inertia brings them back (the events need them)."""
        o = self.options
        ev = self._hessian_at(result, t)
        start = None if here is None or here.spectrum is None else here.spectrum.vectors
        if start is None:
            start = warm
        enough = None
        if quiet and here is not None and here.spectrum is not None and here.spectrum.negative == 0:
            def enough(negative):
                return negative == 0
        spec = self._analyse(u, t, ev, start, enough) if (o.check_stability or o.predictor == "tangent") else None
        if spec is not None and not o.check_stability:
            spec = sp.Spectrum(np.empty(0), None, spec.negative, spec.null_modes, spec.shift)
        z, gt = (None, None)
        if o.predictor == "tangent":
            z, gt = self.tangent(u, t)
            if z is not None and spec is not None and spec.null is not None:
                # the null modes (free rigid rotations) cost nothing: the tangent has none of them
                N = spec.null
                z = z - N @ (N.T @ (self.problem.mass * z))
        return Point(u, t, result, spec, z, gt)
