"""Events: what the follower watches for at every converged step, apart from what it does.

An event observes a point (an :class:`Observation`: the point, the step it
ends, and the monitor's asymmetry there) together with the follower's state,
and returns an :class:`Outcome` or None: a record for summary.json, the
action that should respond (:class:`SwitchBranch`, :class:`EscapeSaddle`,
:class:`BackToPrimary`: what to do, which :mod:`.snap` carries out, and which
returns the point the path goes on from), and a reason to stop once the step
is written. The follower asks its events in order at every step; an action's
point is what the next event observes. New physics arrives as a new event
(and, where it needs one, a new action), not as a new branch in the loop.

The events of the load path:

* :class:`SymmetryBreaking`: the primary branch's critical point
  (:class:`..bifurcation.SymmetricBranch`: trigger, symmetric branch,
  refinement); the action switches branch (:func:`.snap.switch_branch`);
* :class:`Saddle`: an unstable state off the primary branch; the action
  leaves it along its unstable mode (:func:`.snap.escape_saddle`);
* :class:`SplitAndReturn`: when the state first looks split (the asymmetry
  above ``stability.split``) and when it is symmetric again (a
  :class:`..records.Return`; the action watches the primary branch again);
* :class:`StopAfterSplit`: ``stability.stop = "bifurcation"``;
* :class:`Crossing`: a user's event, a scalar of the state crossing a value.

The events of a steady state's path (a non-potential problem, :mod:`.steady`):
:class:`MechanicalLoss` (its mechanical matrix turns indefinite; :class:`Saddle`'s
action then leaves the state), :class:`RateCrossing` (a growth rate of its
relaxation crosses zero: a Hopf point, a fold, a branch point).

Folds are watched for before a step, from the spectra's trend
(:meth:`.steps.StepControl.fold_ahead`), since a load step must not be
tried across one.
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from .. import relaxation as rx
from ..records import Crossing as CrossingRecord
from ..records import Fold, Hopf, LossOfStability, Return, code
from .point import hermite
from .state import FOLD_ALIGNMENT, Point, load_alignments


@dataclass(frozen=True)
class SwitchBranch:
    """Leave the primary branch at the critical point ``record`` (``critical``: what the
    analysis left for the switch, or None)."""

    record: object
    critical: dict | None


@dataclass(frozen=True)
class EscapeSaddle:
    """Leave an unstable state along its unstable mode."""


@dataclass(frozen=True)
class BackToPrimary:
    """The state is symmetric again: watch the primary branch anew."""


@dataclass
class Outcome:
    """What an event found: a record, the action that should respond, a reason to stop."""

    record: object = None
    action: object = None
    stop: str = ""


class Observation:
    """A converged step as the events see it: ``point`` (replaced by each action), the
    step's start ``t_prev`` and ``index``, and the monitor's asymmetry at the point."""

    def __init__(self, point: Point, t_prev: float, index: int, monitor, analysed: bool, branch: str = ""):
        self.point, self.t_prev, self.index = point, t_prev, index
        self.monitor = monitor
        #: the branch the path was on before this step's actions
        self.branch = branch
        #: the step's stability was analysed (its eigenpairs computed, or left out by choice:
        #: ``Spectrum.inertia_only``) and a symmetric branch is watched
        self.analysed = analysed
        self._asym = None

    @property
    def asymmetry(self) -> float:
        if self._asym is None or self._asym[0] is not self.point:
            self._asym = (self.point, self.monitor.asymmetry(self.point.u, t=self.point.t))
        return self._asym[1]


def fold_mode(spec, gt, mass) -> tuple[float, float]:
    """The eigenvalue and load alignment of a fold's mode: of the modes the load moves
    (alignment above ``FOLD_ALIGNMENT``) the one whose eigenvalue is nearest zero, else
    the eigenvalue nearest zero (near a fold its eigenvalue goes like the square root of
    the load's distance to it, and may still exceed a soft mode the load does not move);
    NaNs without eigenpairs."""
    a = load_alignments(spec, gt, mass)
    if not len(a):
        return math.nan, math.nan
    vals = np.abs(np.asarray(spec.eigenvalues[:len(a)]))
    moved = a > FOLD_ALIGNMENT
    j = int(np.argmin(np.where(moved, vals, np.inf))) if moved.any() else int(np.argmin(vals))
    return float(spec.eigenvalues[j]), float(a[j])


class SymmetryBreaking:
    """The primary branch loses stability: locate its critical point and switch branch."""

    def observe(self, obs: Observation, path) -> Outcome | None:
        if not obs.analysed or path.state.branch != "primary":
            return None
        sym, point = path.symmetric, obs.point
        asym = obs.asymmetry
        if not sym.triggered(point.spectrum, asym):
            sym.remember(point.t, point.u, point.spectrum, asym)  # a candidate anchor
            return None
        t0 = _time.perf_counter()
        found = sym.locate(point.t, obs.index)
        path.accounts.add("stability", _time.perf_counter() - t0)
        record, critical = found if found is not None else (None, None)
        if critical is not None:
            record.natural = {"curvature_direction_deg": obs.monitor.orientation(point.u, t=point.t)[0], "asymmetry": asym}
        return Outcome(record, SwitchBranch(record, critical))


class Saddle:
    """An unstable state where no symmetric branch explains it: leave it. (A steady state is
    left when its mechanical matrix is indefinite; a growing rate of its relaxation is the
    slow motion's, which a steady state's path records and follows.)"""

    def observe(self, obs: Observation, path) -> Outcome | None:
        spec = obs.point.spectrum
        if spec is None:
            return None
        unstable = spec.unstable if spec.rates is None else spec.rates.mechanical_negative
        if unstable and (path.state.branch != "primary" or path.symmetric is None):
            return Outcome(action=EscapeSaddle())
        return None


class SplitAndReturn:
    """The state's asymmetry passes ``stability.split``: up (the first split state of the
    last critical point's record) and down again (a :class:`..records.Return`)."""

    def observe(self, obs: Observation, path) -> Outcome | None:
        if not obs.analysed:
            return None
        st = path.state
        asym = obs.asymmetry
        point = obs.point
        if st.branch == "primary":  # on the symmetric branch (SymmetryBreaking saw no trigger)
            st.last_split = (point.t, asym)
            return None
        split = path.symmetric.options.split
        last = next((e for e in reversed(st.events) if e.kind in ("loss_of_stability", "no_crossing")), None)
        prev = st.last_split
        st.last_split = (point.t, asym)
        if last is not None and last.first_split_time is None and asym > split:
            last.first_split_time, last.first_split_step = point.t, obs.index
            last.split_time = _crossing(prev, st.last_split, split)
        if last is not None and prev is not None and prev[1] >= split > asym:
            down = _crossing(prev, st.last_split, split)
            up = last.split_time
            return Outcome(Return(
                time=down if down is not None else point.t, step=obs.index, step_time=point.t, asymmetry=asym,
                rose_time=up if down is not None else None, split_level=float(split),
                code=code("symmetric_again")), BackToPrimary())
        return None


class StopAfterSplit:
    """``stability.stop = "bifurcation"``: the run ends once a state has split."""

    REASON = "stopped after the first bifurcation (stability.stop = \"bifurcation\")"

    def observe(self, obs: Observation, path) -> Outcome | None:
        if any(getattr(e, "first_split_time", None) is not None for e in path.state.events):
            return Outcome(stop=self.REASON)
        return None


def _crossing(a, b, level):
    """Load at which the asymmetry passes ``level`` between two (t, asymmetry) states
    (linear), or None."""
    if a is None or b is None or (a[1] - level) * (b[1] - level) > 0 or a[1] == b[1]:
        return None
    return float(a[0] + (level - a[1]) * (b[0] - a[0]) / (b[1] - a[1]))


#: Evaluations of a crossing's position before its bracket stops where it is.
MAX_CROSSING_EVALUATIONS = 30
#: A bracket whose ends' values fall this many times more steeply than the two steps' do
#: holds a jump, not a crossing (its ends are on different branches).
JUMP_SLOPE = 10.0
#: The ways a watched scalar may cross its value (``direction``).
DIRECTIONS = ("up", "down", "either")


class Crossing:
    """A user's event: the scalar ``measure(point)`` crosses ``value`` between two steps.

    The crossing is located like a critical point: Illinois regula falsi on
    ``measure - value`` in ``t``, each evaluation an equilibrium solved at that
    load (Newton from the Hermite cubic between the two steps, :mod:`.point`, or,
    once that has failed, from the bracket's nearer end; settled first when
    ``needs_spectrum``), until the bracket is below
    ``tolerance``. Where the two steps are not one smooth piece of the path (a
    branch switch, a snap, a fold between them) or a solve fails, the crossing is
    interpolated linearly between the steps and recorded with ``located = False``.
    Where the measure turns out to jump inside the bracket (its ends' values do not
    shrink with it, :data:`JUMP_SLOPE`: the evaluations on either side converged to
    different branches), the refinement stops and the record has ``jump = True``,
    ``located = False`` and the bracket's midpoint.
    ``direction`` is ``"up"``, ``"down"`` or ``"either"``; ``stop`` ends the run once
    the step past it is written. The record is a :class:`..records.Crossing`."""

    def __init__(self, name: str, measure: Callable, value: float, *, tolerance: float, direction: str = "either",
                 stop: bool = False, needs_spectrum: bool = False, observable: str = "",
                 budget: int | None = None, needs_rates: bool = True):
        if direction not in DIRECTIONS:
            raise ValueError(f"direction must be one of {DIRECTIONS}, got {direction!r}")
        self.name, self.measure, self.value = name, measure, float(value)
        self.tolerance, self.direction, self.stop = tolerance, direction, stop
        self.needs_spectrum, self.observable = needs_spectrum, observable or name
        #: what an evaluation's corrector and settle are told: Newton iterations at most
        #: (``budget``; ``solver.max_iterations`` without), and no growth rates (``needs_rates``
        #: false: the inertia only); an energy's corrector is told neither
        self._correct = {} if budget is None else {"budget": budget}
        self._settle = {} if needs_rates else {"rates": False}
        self._last = None   # (point, measure - value, branch) of the last step observed
        #: the bracket's ends as points after the last crossing located: ``(below, above)``
        #: (the last evaluations on either side, or the two steps)
        self.ends = (None, None)

    def observe(self, obs: Observation, path) -> Outcome | None:
        point, branch = obs.point, path.state.branch
        here = path.state.here
        if self._last is None and here is not None and here is not point and here.result is not None:
            # taken up from a state file: the last step is the one the state holds
            self._last = (here, float(self.measure(here)) - self.value, obs.branch)
        f1 = float(self.measure(point)) - self.value
        last, self._last = self._last, (point, f1, branch)
        if last is None:
            return None
        p0, f0, branch0 = last
        if not (math.isfinite(f0) and math.isfinite(f1)):
            return None
        up = f0 < 0.0 <= f1
        if not (up or f0 > 0.0 >= f1) or self.direction == ("down" if up else "up"):
            return None
        clock = _time.perf_counter()
        self.ends = (p0, point)
        smooth = p0 is path.state.here and branch0 == branch and point.result is not None \
            and point.t > p0.t and obs.t_prev == p0.t
        t_c, bracket, located, n, jump = self._locate(path, p0, f0, point, f1) if smooth else \
            (_secant(p0.t, f0, point.t, f1), (p0.t, point.t), False, 0, False)
        record = CrossingRecord(name=self.name, observable=self.observable, value=self.value,
                                direction="up" if up else "down", time=float(t_c), step=obs.index,
                                bracket_time=(float(bracket[0]), float(bracket[1])),
                                tolerance=float(abs(bracket[1] - bracket[0])), located=located, jump=jump,
                                stop=self.stop, evaluations=n, wall_time=_time.perf_counter() - clock)
        stop = f"stopped at the event {self.name!r}: {self.observable} crossed {self.value:g}" if self.stop else ""
        return Outcome(record, stop=stop)

    def _locate(self, path, p0, f0, p1, f1):
        """``(t, bracket, located, evaluations, jump)`` of the crossing between two steps
        (Illinois: an end kept twice in a row has its value halved)."""
        corrector = path.corrector
        h = p1.t - p0.t
        both = p0.tangent is not None and p1.tangent is not None
        a, fa, b, fb = p0.t, f0, p1.t, f1
        sides = ([(p0.t, f0)], [(p1.t, f1)])   # each side's values as measured (Illinois halves fa, fb)
        steps_slope = (abs(f0) + abs(f1)) / h
        kept = 0     # +1: the last two evaluations replaced b (a was kept), -1: replaced a
        n = 0
        interpolate = True   # start from the cubic between the steps (until it fails once)
        while n < MAX_CROSSING_EVALUATIONS and b - a > self.tolerance:
            t = _secant(a, fa, b, fb)
            t = min(max(t, a + 0.01 * (b - a)), b - 0.01 * (b - a))
            n += 1
            r = None
            if interpolate:
                s = (t - p0.t) / h
                start = hermite(s, h, p0.u, p0.tangent, p1.u, p1.tangent) if both else p0.u + s * (p1.u - p0.u)
                r = corrector.correct(p0, start, t, minimise=False, **self._correct)
                interpolate = r.converged
            if r is None or not r.converged:  # from the bracket's nearer end (a state solved there)
                near = min((e for e in self.ends if e is not None), key=lambda e: abs(e.t - t))
                r = corrector.correct(p0, near.u, t, minimise=False, **self._correct)
            if not r.converged:
                return _secant(a, fa, b, fb), (a, b), False, n, False
            pt = corrector.settle(r.u, t, r, p0, **self._settle) if self.needs_spectrum else Point(r.u, t, r, None, None)
            f = float(self.measure(pt)) - self.value
            if not math.isfinite(f):
                return _secant(a, fa, b, fb), (a, b), False, n, False
            if f == 0.0:
                self.ends = (pt, pt)
                return t, (t, t), True, n, False
            if (f > 0.0) == (fb > 0.0):
                b, fb = t, f
                sides[1].append((t, f))
                self.ends = (self.ends[0], pt)
                if kept == 1:
                    fa *= 0.5
                kept = 1
            else:
                a, fa = t, f
                sides[0].append((t, f))
                self.ends = (pt, self.ends[1])
                if kept == -1:
                    fb *= 0.5
                kept = -1
            if _jumps(sides, a, b, steps_slope):
                return 0.5 * (a + b), (a, b), False, n, True
        return _secant(a, fa, b, fb), (a, b), True, n, False


def _jumps(sides, a, b, steps_slope) -> bool:
    """Does the measure jump inside the bracket ``[a, b]``, by its values measured on either
    side (``sides``: ``(t, value)`` in order of evaluation)? Yes when the ends' values fall
    :data:`JUMP_SLOPE` times more steeply than the steps' did, or when neither side's last
    two values, extended as a line, reach zero within a bracket's width of it (a smooth
    measure's reach it inside, or near: both lines tend to its tangent at the root)."""
    fa, fb = sides[0][-1][1], sides[1][-1][1]
    w = b - a
    if (abs(fa) + abs(fb)) / w > JUMP_SLOPE * steps_slope:
        return True

    def root(side):
        (t1, f1), (t2, f2) = side[-2], side[-1]
        return None if f1 == f2 else t2 - f2 * (t2 - t1) / (f2 - f1)

    if len(sides[0]) < 2 or len(sides[1]) < 2:
        return False

    def near(r):
        return r is not None and a - w <= r <= b + w

    return not near(root(sides[0])) and not near(root(sides[1]))


def rates_of(point):
    """A steady state's :class:`..relaxation.Rates`, or None (no point, no spectrum, an energy's)."""
    spec = None if point is None else point.spectrum
    return None if spec is None else spec.rates


def leading_growth(point) -> float:
    """The largest real part among a steady state's computed growth rates (NaN without, and
    where the mechanical matrix is indefinite: the relaxation's rates assume a mechanical
    minimum, and such a state is left on the fast time scale, :class:`MechanicalLoss`).
    Rates cut short (``Rates.converged`` false) are those that converged, the nearest zero:
    a crossing farther out than the farthest of them is not seen, as beyond ``radius``."""
    rates = rates_of(point)
    if rates is None or not len(rates.rates) or rates.mechanical_negative:
        return math.nan
    return float(np.max(np.real(rates.rates)))


def _located(crossing, obs: Observation, path):
    """``(record, below, above, common)`` once ``crossing`` has located its point at ``obs``
    (``common``: the record's fields every point a crossing locates carries), else None."""
    out = crossing.observe(obs, path)
    if out is None:
        return None
    c = out.record
    below, above = crossing.ends
    common = dict(time=c.time, step=c.step, bracket_time=c.bracket_time, tolerance=c.tolerance,
                  evaluations=c.evaluations, wall_time=c.wall_time)
    return c, below, above, common


#: Newton iterations of an evaluation locating a mechanical loss.
LOCATE_ITERATIONS = 8


def mechanical_smallest(point) -> float:
    """The smallest eigenvalue of a steady state's mechanical matrix (NaN when unknown)."""
    rates = rates_of(point)
    if rates is None or rates.mechanical is None or not len(rates.mechanical):
        return math.nan
    return float(rates.mechanical[0])


class MechanicalLoss:
    """A steady state's mechanical matrix ``B`` (the shell's Hessian at the photo-curvature
    held) loses positive definiteness: located as a :class:`Crossing` of
    :func:`mechanical_smallest` down through 0 (each evaluation a steady state solved and
    settled) and recorded as a :class:`..records.LossOfStability` of ``cause``
    ``"mechanical"``. Past it the state is a saddle of the held energy, which
    :class:`Saddle`'s action leaves (:meth:`.steady.SteadyCorrector.leave`); the step it
    leaves at is the record's first split state (``stability.stop = "bifurcation"`` stops
    after it)."""

    def __init__(self, tolerance: float):
        # next to the critical point Newton on F converges slowly or not at all (the soft mode):
        # an evaluation that has not converged in a few iterations ends the refinement there;
        # the inertia decides it, so no growth rates
        self.crossing = Crossing("mechanical stability", mechanical_smallest, 0.0, tolerance=tolerance,
                                 direction="down", needs_spectrum=True, observable="smallest mechanical eigenvalue",
                                 budget=LOCATE_ITERATIONS, needs_rates=False)

    def observe(self, obs: Observation, path) -> Outcome | None:
        located = _located(self.crossing, obs, path)
        if located is None:
            return None
        c, below, above, common = located

        def values(p):
            r = rates_of(p)
            return [] if r is None or r.mechanical is None else [float(x) for x in r.mechanical]

        vb, va = values(below), values(above)
        near = above if above is not None else obs.point
        path.state.critical_seen = True
        # the state leaves at this step (Saddle's action): it is the first split one
        return Outcome(LossOfStability(
            cause="mechanical", **common, critical_eigenvalues=va[:1] or vb[:1],
            eigenvalues_below=vb, eigenvalues_above=va,
            negative_above=None if near.spectrum is None else near.spectrum.rates.mechanical_negative,
            first_crossing_step_eigenvalue=mechanical_smallest(obs.point),
            first_split_time=obs.point.t, first_split_step=obs.index, located=c.located, jump=c.jump))


class RateCrossing:
    """A steady state's leading growth rate crosses zero (solvers/relaxation.py): located as a
    :class:`Crossing` of :func:`leading_growth` through 0 (each evaluation a steady state
    solved and settled), then told apart at the bracket's end past the crossing:

    * the crossing rate complex: a :class:`..records.Hopf` (its frequency, its mode);
    * real, and the load moves its mode (the left null vector of ``J`` against ``dF/dt``,
      above ``FOLD_ALIGNMENT``): a :class:`..records.Fold` of the steady states;
    * real, and the load does not move it: a branch point, a
      :class:`..records.LossOfStability` (or its gain)."""

    def __init__(self, tolerance: float):
        self.crossing = Crossing("growth rate", leading_growth, 0.0, tolerance=tolerance, needs_spectrum=True,
                                 observable="leading growth rate")

    def observe(self, obs: Observation, path) -> Outcome | None:
        located = _located(self.crossing, obs, path)
        if located is None:
            return None
        c, below, above, common = located
        loss = c.direction == "up"
        near = above if above is not None else obs.point
        rates = near.spectrum.rates
        rate = rates.leading   # the rates come largest real part first

        def lead(p):
            r = rates_of(p)
            x = None if r is None else r.leading
            return [] if x is None else [x.real, x.imag]

        lb, la = lead(below), lead(above)
        if not rx.is_real(rate):
            rec = Hopf(direction="loss" if loss else "gain", frequency=abs(rate.imag), growth_rate=rate.real,
                       rates_below=lb, rates_above=la, located=c.located, **common)
            rec.mode = rates.vectors[:, 0] if rates.vectors is not None else None
            rec.state = near.u
            return Outcome(rec)
        align = _left_alignment(path, near)
        if align > FOLD_ALIGNMENT:
            return Outcome(Fold(smallest_eigenvalue=rate.real, load_alignment=align,
                                energy=float(near.result.energy), **common))
        return Outcome(LossOfStability(cause="growth_rate", critical_eigenvalues=[rate.real], eigenvalues_below=lb[:1],
                                       eigenvalues_above=la[:1],
                                       negative_above=None if near.spectrum is None else near.spectrum.negative,
                                       first_crossing_step_eigenvalue=(la or lb or [math.nan])[0], **common))


#: Inverse iterations on ``J^T`` for the left null vector of a real crossing.
LEFT_ITERATIONS = 3


def _left_alignment(path, point) -> float:
    """``|w . dF/dt| / (|w| |dF/dt|)`` with ``w`` the left vector of ``J`` nearest its null
    space at ``point`` (inverse iteration on ``J^T``, on the factorisation held there): 0 at a
    branch point, away from 0 at a fold. NaN when the factorisation is not held."""
    factor = path.factor
    gt = point.load_derivative
    if gt is None or not factor.holds(("state", point.t)) or not np.any(gt):
        return math.nan
    w = np.random.default_rng(1).standard_normal(len(gt))
    for _ in range(LEFT_ITERATIONS):
        w = factor.solve(w, transpose=True)
        w /= np.linalg.norm(w)
    return abs(float(w @ gt)) / float(np.linalg.norm(gt))


def _secant(t0, f0, t1, f1) -> float:
    """Where the line through ``(t0, f0)`` and ``(t1, f1)`` is zero (the midpoint if flat)."""
    return t0 + (t1 - t0) * f0 / (f0 - f1) if f0 != f1 else 0.5 * (t0 + t1)
