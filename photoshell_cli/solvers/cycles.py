"""Limit cycles of a time run: has the motion under a constant load settled onto a periodic one?

:class:`CycleDetector` is an observer of a kinetic run (:mod:`.kinetic`): it is handed the
accepted steps one at a time as ``(time, {observable: value})`` (and, optionally, the load
there), and after each one it judges the latest cycles of the motion. It never sees the
problem, and the integrator does not know it is watched.

**The cycles of one observable** ``x(t)``, sampled at the steps and read as the piecewise
linear function through them: its level is its mean over the last cycle, the running mean

    ``m(t) = 1/P int_{t-P}^{t} x dt``   (``m = 1/P int_{t_0}^{t_0+P} x dt`` before ``t_0 + P``),

``P`` the last cycle's period (found from the crossings of the mean over the whole window
first, then ``CROSSING_PASSES`` times from those of ``m``). Under a settled cycle ``m`` is
the cycle's mean; under a geometric decay it shrinks with the oscillation, so the crossings
keep their phase and the periods and the decay rate come out right, where a fixed level
would drift through the shrinking cycles. Every upward crossing of ``m`` is interpolated
linearly between the two steps around it: where a smooth oscillation crosses its mean it
has an inflection, so the interpolated time is third-order accurate in the step. A
**cycle** is the stretch between two successive crossings, its **period** ``P_j = c_{j+1} -
c_j``; the **amplitude** of any observable over a cycle is its ``max - min`` there, each
extremum refined by the parabola through the sample and its two neighbours.

**The verdict** (:class:`Verdict`) is taken on the **lead** observable: the one given, or
else, among those with two cycles or more whose last amplitude is above the floor (and among
them those whose last ``settle`` periods agree within the tolerance, where any do), the one
with the longest recent period (a harmonic of the motion, such as the height of a
symmetric shape that rises twice per turn, crosses its mean more often, never less) and,
among those within ``tolerance`` of it, the largest amplitude relative to its size. With
``A_j`` the lead's amplitudes and ``rho_j = A_{j+1} / A_j``:

``"cycle"``        (settled) over the last ``settle + 1`` cycles, successive periods agree
                   within ``tolerance``, relatively (``|P_{j+1} - P_j| <= tolerance P_{j+1}``),
                   and so do the amplitudes and the means (relative to the amplitude) of every
                   observable that oscillates (two cycles of its own above its floor); every
                   other observable is constant over the last cycle within ``tolerance`` of
                   its largest ``|x|`` (one that drifts is not settled);
``"decaying"``     each of the last ``settle`` ratios is below ``1 - tolerance``, and toward
                   rest: Aitken's extrapolation of the last three amplitudes, ``A_inf = A_3 -
                   (A_3 - A_2)^2 / (A_3 - 2 A_2 + A_1)``, is below ``REST_FRACTION A_3`` (a
                   motion that shrinks onto a cycle from outside has ``A_inf`` near its own
                   amplitude, and is ``"oscillating"``); its ``growth_rate`` ``ln(rho) / P``
                   is the leading rate's real part;
``"growing"``      each ratio above ``1 + tolerance``;
``"oscillating"``  any other motion with two cycles or more (not settled yet), and any with
                   fewer than ``settle + 1`` (too few to judge);
``"steady"``       no oscillation: fewer than two cycles above the floor (a steady
                   approach, an oscillation that died out below it, or one not begun yet),
                   or none for the last :data:`STALE` periods of the lead (a transient's
                   ringing, at rest since).

The **floor** of an observable is ``floor`` times its **scale**, the largest ``|x|`` since the
detector started: below it a wobble is round-off of a constant. The components of one vector
(``name[i]``) share a scale, their vector's largest component: a component that is zero by
symmetry (the raised centroid's y on a strip symmetric about y = 0) is round-off, not an
oscillation, though its own values wobble by 100 %.

A ``load`` that changes between two steps (the schedule ramps) starts the observation
again: a cycle is a property of one constant load. The first ``"cycle"`` verdict of a
stretch of constant load makes a :class:`~.records.LimitCycle` (``records``), its ``time``
that step's; it is kept up to date with the later cycles of the stretch (``settled`` False
again if they stop agreeing).

Costs: a cycle can only end where an observable rises through its running mean, which each
step checks for each observable in a few operations (the running integral is kept); only
then, and every ``JUDGE_EVERY`` steps, are the samples analysed: at most ``keep + 1`` cycles
of the lead (``MAX_SAMPLES`` steps while none is found), for every observable. On the
tests' signals that is about 0.1 ms a step and an observable, against 1 ms analysing every step.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field

import numpy as np

from .records import LimitCycle

#: The verdicts (module doc).
STEADY, DECAYING, GROWING, OSCILLATING, CYCLE = "steady", "decaying", "growing", "oscillating", "cycle"
#: Relative agreement of successive periods and amplitudes that makes a cycle settled.
TOLERANCE = 1e-2
#: Successive comparisons (of ``settle + 1`` cycles) that must agree.
SETTLE = 2
#: An observable's amplitude below this fraction of its largest ``|x|`` is no oscillation.
AMPLITUDE_FLOOR = 1e-6
#: Cycles of the lead kept for the analysis (the older samples are dropped).
KEEP_CYCLES = 6
#: Samples kept while no observable oscillates.
MAX_SAMPLES = 4096
#: A decaying oscillation's extrapolated limit amplitude (Aitken) below this fraction of its
#: last amplitude goes to rest; above it, the motion is shrinking onto a cycle.
REST_FRACTION = 0.5
#: Passes of the crossings through the running mean over the last period (module doc).
CROSSING_PASSES = 2
#: Steps between two analyses at most (module doc: a cycle can only end where an observable
#: rises through its mean, and each step checks that at once).
JUDGE_EVERY = 16
#: A lead whose last crossing is this many of its periods before the last step oscillates no
#: more: the verdict is steady (a transient's cycles, the motion at rest since).
STALE = 3.0
#: Two loads within this relative difference are the same (the load held constant).
LOAD_RTOL = 1e-12


@dataclass
class Verdict:
    """What the detector makes of the latest cycles (module doc). ``periods`` are the lead's
    (oldest first); ``amplitudes`` every observable's over the last cycle; ``change`` the
    largest relative disagreement of the compared periods and amplitudes; ``ratio`` the last
    amplitude ratio ``A_{j+1} / A_j`` of the lead and ``growth_rate`` its ``ln(ratio) / P``;
    ``limit_amplitude`` Aitken's extrapolation of the lead's amplitudes (NaN below three
    cycles)."""

    kind: str = STEADY
    observable: str | None = None
    period: float = math.nan
    periods: tuple = ()
    amplitudes: dict = field(default_factory=dict)
    cycles: int = 0
    change: float = math.nan
    ratio: float = math.nan
    growth_rate: float = math.nan
    limit_amplitude: float = math.nan

    @property
    def settled(self) -> bool:
        return self.kind == CYCLE


def _mean(t, x, a, b) -> float:
    """The mean over ``[a, b]`` of the piecewise linear function through ``(t, x)``."""
    inside = (t > a) & (t < b)
    tt = np.concatenate([[a], t[inside], [b]])
    xx = np.concatenate([[np.interp(a, t, x)], x[inside], [np.interp(b, t, x)]])
    return float(np.sum(0.5 * (xx[1:] + xx[:-1]) * np.diff(tt)) / (b - a))


def _integral(t, x, s):
    """``int_{t_0}^{s} x`` of the piecewise linear function through ``(t, x)`` (``s`` an array
    within ``[t_0, t_-1]``): exact."""
    cumulative = np.concatenate([[0.0], np.cumsum(0.5 * (x[1:] + x[:-1]) * np.diff(t))])
    k = np.clip(np.searchsorted(t, s, side="right") - 1, 0, len(t) - 2)
    h = s - t[k]
    slope = (x[k + 1] - x[k]) / (t[k + 1] - t[k])
    return cumulative[k] + h * x[k] + 0.5 * h * h * slope


def running_mean(t, x, period) -> np.ndarray:
    """The mean of ``x`` over the cycle before each sample, ``[t_i - period, t_i]`` (over the
    first, ``[t_0, t_0 + period]``, before ``t_0 + period``)."""
    s = np.clip(t, t[0] + period, t[-1])
    return (_integral(t, x, s) - _integral(t, x, s - period)) / period


def _up_crossings(t, d) -> np.ndarray:
    """The times at which ``d`` rises through 0, interpolated between the samples."""
    i = np.flatnonzero((d[:-1] < 0.0) & (d[1:] >= 0.0))
    return t[i] - d[i] / (d[i + 1] - d[i]) * (t[i + 1] - t[i])


def crossings(t, x) -> np.ndarray:
    """The upward crossings of ``x`` through its mean over the last cycle (module doc)."""
    if len(t) < 3 or t[-1] <= t[0]:
        return np.empty(0)
    times = _up_crossings(t, x - _mean(t, x, t[0], t[-1]))
    for _ in range(CROSSING_PASSES):
        if len(times) < 2 or times[-1] - times[-2] > t[-1] - t[0]:
            break
        times = _up_crossings(t, x - running_mean(t, x, times[-1] - times[-2]))
    return times


def _vertex(t, x, j, sign) -> float:
    """The extremum of the parabola through the samples ``j - 1, j, j + 1`` (``sign`` +1 a
    maximum, -1 a minimum), or ``x[j]`` when it has no such vertex next to ``j``."""
    if j <= 0 or j >= len(t) - 1:
        return float(x[j])
    t0, t1, t2 = t[j - 1:j + 2]
    x0, x1, x2 = x[j - 1:j + 2]
    f01, f12 = (x1 - x0) / (t1 - t0), (x2 - x1) / (t2 - t1)
    a = (f12 - f01) / (t2 - t0)
    if not sign * a < 0.0:
        return float(x[j])
    ts = 0.5 * (t0 + t1) - f01 / (2.0 * a)
    if not t0 <= ts <= t2:
        return float(x[j])
    value = x0 + f01 * (ts - t0) + a * (ts - t0) * (ts - t1)
    return float(max(value, x1) if sign > 0 else min(value, x1))


def extent(t, x, a, b) -> float:
    """``max - min`` of ``x`` over ``[a, b]``, each extremum at a sample refined by a parabola
    (module doc)."""
    inside = np.flatnonzero((t > a) & (t < b))
    ends = [float(np.interp(a, t, x)), float(np.interp(b, t, x))]
    hi, lo = max(ends), min(ends)
    if len(inside):
        j = inside[np.argmax(x[inside])]
        hi = max(hi, _vertex(t, x, j, 1))
        j = inside[np.argmin(x[inside])]
        lo = min(lo, _vertex(t, x, j, -1))
    return hi - lo


class CycleDetector:
    """Watches a run's steps for a limit cycle (module doc).

    ``observable``: the name whose crossings time the cycles (None: the lead is chosen);
    ``tolerance``: the relative agreement that makes a cycle settled; ``settle``: the
    successive comparisons that must agree; ``floor``: the relative amplitude below which an
    observable does not oscillate; ``keep``: the cycles kept."""

    def __init__(self, observable: str | None = None, *, tolerance: float = TOLERANCE, settle: int = SETTLE,
                 floor: float = AMPLITUDE_FLOOR, keep: int = KEEP_CYCLES):
        if not 0.0 < tolerance < 1.0:
            raise ValueError(f"tolerance must be in (0, 1), got {tolerance!r}")
        if settle < 1 or keep < settle + 1:
            raise ValueError(f"need settle >= 1 and keep >= settle + 1, got settle {settle!r}, keep {keep!r}")
        if not 0.0 <= floor < 1.0:
            raise ValueError(f"floor must be in [0, 1), got {floor!r}")
        self.observable, self.tolerance, self.settle, self.floor, self.keep = \
            observable, float(tolerance), int(settle), float(floor), int(keep)
        #: the limit cycles found, one per stretch of constant load (:class:`~.records.LimitCycle`)
        self.records: list[LimitCycle] = []
        self._load = None
        self._restart()

    def _restart(self):
        self._t: list[float] = []
        self._x: dict[str, list[float]] = {}
        self._cum: dict[str, list[float]] = {}    # each observable's integral from the first sample
        self._period: dict[str, float] = {}       # its last cycle's period at the last analysis
        self._below: dict[str, bool] = {}         # below its running mean at the last sample?
        self._since, self._pending = 0, False
        self._scale: dict[str, float] = {}
        self._record = None
        self._dropped = 0   # the lead's cycles trimmed away (counted in ``cycles``)
        self.verdict = Verdict()

    @property
    def settled(self) -> bool:
        """Is the motion on a settled cycle now?"""
        return self.verdict.settled

    def observe(self, time: float, values: dict, load=None) -> Verdict:
        """Take the step at ``time`` with its observables ``values`` (a value None or not
        finite is missing there), under ``load`` (anything ``np.asarray`` reads; None: the
        same as before); returns the verdict after it."""
        if load is not None:
            load = np.asarray(load, float).ravel()
            if self._load is not None and (load.shape != self._load.shape or not np.allclose(
                    load, self._load, rtol=LOAD_RTOL, atol=0.0)):
                self._restart()
            self._load = load
        time = float(time)
        if self._t and not time > self._t[-1]:
            raise ValueError(f"steps must come in increasing time: {time!r} after {self._t[-1]!r}")
        n = len(self._t)
        self._t.append(time)
        for name, value in values.items():
            v = math.nan if value is None else float(value)
            column = self._x.setdefault(name, [math.nan] * n)
            self._cum.setdefault(name, [0.0] * n)
            column.append(v)
            if math.isfinite(v):
                self._scale[name] = max(self._scale.get(name, 0.0), abs(v))
        for name, column in self._x.items():
            if len(column) == n:  # missing at this step
                column.append(math.nan)
            cum = self._cum[name]
            if n == 0:
                cum.append(0.0)
            else:
                piece = 0.5 * (column[-1] + column[-2]) * (time - self._t[-2])
                cum.append(cum[-1] + (piece if math.isfinite(piece) else 0.0))  # a gap adds nothing
        crossed = [self._rose(name) for name in self._x]  # every one: each keeps its side
        self._since += 1
        if any(crossed) or self._pending or self._since >= JUDGE_EVERY:
            self.verdict = self._judge()
            self._since, self._pending = 0, any(crossed)
        self._keep_record(time)
        return self.verdict

    def _rose(self, name) -> bool:
        """Has ``name`` just risen through its mean over the last cycle (the period of the last
        analysis; the mean since the first sample before there is one)? Then a cycle may have
        ended, and the samples are analysed again (``JUDGE_EVERY`` steps at the latest)."""
        t, x, cum = self._t, self._x[name], self._cum[name]
        if not (math.isfinite(x[-1]) and len(t) > 1):
            return False  # (a gap in the samples: the analysis every JUDGE_EVERY steps sees it)
        period = self._period.get(name)
        if period is None or t[-1] - t[0] < period:
            mean = cum[-1] / (t[-1] - t[0])
        else:
            s = t[-1] - period
            k = min(max(bisect.bisect_right(t, s) - 1, 0), len(t) - 2)
            h = s - t[k]
            at = cum[k] + h * x[k] + 0.5 * h * h * (x[k + 1] - x[k]) / (t[k + 1] - t[k])
            mean = (cum[-1] - at) / period
        below = x[-1] < mean
        rose = self._below.get(name, False) and not below
        self._below[name] = below
        return rose

    # -- the analysis ----------------------------------------------------------------
    def _scale_of(self, name) -> float:
        """``name``'s scale (module doc): its own largest ``|x|``, or its vector's (``name[i]``)."""
        stem = name.partition("[")[0] if name.endswith("]") else None
        if stem is None:
            return self._scale.get(name, 0.0)
        return max((v for k, v in self._scale.items() if k.partition("[")[0] == stem and k.endswith("]")),
                   default=0.0)

    def _series(self, name):
        t, x = np.asarray(self._t), np.asarray(self._x[name])
        ok = np.isfinite(x)
        return t[ok], x[ok]

    def _cycles(self):
        """``{name: crossing times}`` of every observable with two cycles whose last amplitude
        is above its floor."""
        out = {}
        for name in self._x:
            t, x = self._series(name)
            times = crossings(t, x)
            if len(times) >= 2:
                self._period[name] = float(times[-1] - times[-2])
            if len(times) >= 3 and extent(t, x, times[-2], times[-1]) > self.floor * self._scale_of(name):
                out[name] = times
        return out

    def _lead(self, found):
        if self.observable is not None:
            return self.observable if self.observable in found else None
        if not found:
            return None

        def recent(name):
            return float(np.mean(np.diff(found[name])[-self.settle:]))

        def regular(name):
            p = np.diff(found[name])[-self.settle:]
            return len(p) == self.settle and float(np.max(np.abs(np.diff(p)) / p[1:], initial=0.0)) <= self.tolerance
        # the fundamental among the observables whose last periods agree (an observable that
        # crosses its mean once or twice a cycle, by turns, has irregular periods), else among all
        pool = [name for name in found if regular(name)] or list(found)
        longest = max(recent(name) for name in pool)
        near = [name for name in pool if recent(name) >= (1.0 - self.tolerance) * longest]

        def relative(name):
            t, x = self._series(name)
            times = found[name]
            return extent(t, x, times[-2], times[-1]) / max(self._scale_of(name), 1e-300)
        return max(near, key=relative)

    def _judge(self) -> Verdict:
        found = self._cycles()
        lead = self._lead(found)
        if lead is None:
            self._trim(None)
            return Verdict(observable=self.observable)
        times = found[lead]
        periods = np.diff(times)
        if self._t[-1] - times[-1] > STALE * periods[-1]:
            # the lead has not crossed its mean for STALE of its periods: the oscillation seen is
            # over (a snap's ringing, long since at rest), not going on
            self._trim(None)
            return Verdict(observable=self.observable)
        amplitudes = {}  # each observable's amplitude over each cycle of the lead
        for name in self._x:
            t, x = self._series(name)
            if len(t) < 2:
                continue
            amplitudes[name] = np.array([extent(t, x, a, b) if t[0] <= a and b <= t[-1] else math.nan
                                         for a, b in zip(times[:-1], times[1:])])
        A = amplitudes[lead]
        n = len(periods)
        compared = min(self.settle, n - 1)
        span = slice(n - compared - 1, n)
        change = float(np.max(np.abs(np.diff(periods[span])) / periods[span][1:]))
        for name, a in amplitudes.items():
            a = a[span]
            if not np.all(np.isfinite(a)):
                change = math.inf  # missing over a compared cycle: nothing is known there
            elif name in found:  # it oscillates: its amplitude and its mean agree
                t, x = self._series(name)
                means = np.array([_mean(t, x, times[j], times[j + 1]) for j in range(span.start, n)])
                change = max(change, float(np.max(np.abs(np.diff(a)) / a[1:])),
                             float(np.max(np.abs(np.diff(means)) / a[1:])))
            else:  # it does not: constant within the tolerance over the last cycle
                change = max(change, float(a[-1]) / max(self._scale_of(name), 1e-300))
        ratios = A[span][1:] / A[span][:-1]
        limit = math.nan
        if n >= 3:
            a1, a2, a3 = A[-3:]
            second = a3 - 2.0 * a2 + a1
            limit = float(a3 - (a3 - a2) ** 2 / second) if second != 0.0 else float(a3)
        tol = self.tolerance
        if compared < self.settle:
            kind = OSCILLATING  # too few cycles to judge
        elif change <= tol:
            kind = CYCLE
        elif np.all(ratios < 1.0 - tol) and not limit > REST_FRACTION * A[-1]:
            kind = DECAYING
        elif np.all(ratios > 1.0 + tol):
            kind = GROWING
        else:
            kind = OSCILLATING
        dropped = self._dropped
        self._trim(times)
        ratio = float(ratios[-1])
        return Verdict(kind=kind, observable=lead, period=float(periods[-1]),
                       periods=tuple(float(p) for p in periods),
                       amplitudes={k: float(v[-1]) for k, v in amplitudes.items() if math.isfinite(v[-1])},
                       cycles=n + dropped, change=change, ratio=ratio,
                       growth_rate=math.log(ratio) / float(periods[-1]) if ratio > 0.0 else -math.inf,
                       limit_amplitude=limit)

    def _trim(self, times):
        """Drop the samples before the lead's last ``keep + 1`` cycles (one sample of margin),
        or beyond ``MAX_SAMPLES`` without a lead."""
        t = self._t
        if times is not None and len(times) > self.keep + 1:
            start = max(int(np.searchsorted(t, times[-(self.keep + 1)])) - 2, 0)
            self._dropped += len(times) - (self.keep + 1)
        else:
            start = max(len(t) - MAX_SAMPLES, 0)
        if start:
            del t[:start]
            for name, column in self._x.items():
                del column[:start]
                x = np.asarray(column)
                pieces = 0.5 * (x[1:] + x[:-1]) * np.diff(t)
                self._cum[name] = [0.0, *np.cumsum(np.where(np.isfinite(pieces), pieces, 0.0))]

    def _keep_record(self, time):
        v = self.verdict
        if self._record is None:
            if not v.settled:
                return
            self._record = LimitCycle(time=time)
            self.records.append(self._record)
        elif v.kind == STEADY:
            self._record.settled = False
            return
        r = self._record
        r.period, r.amplitudes, r.cycles, r.settled = v.period, dict(v.amplitudes), v.cycles, v.settled
        r.observable, r.change, r.last_time = v.observable, v.change, time
