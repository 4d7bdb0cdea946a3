"""Step control: the one rule that sizes a step, for the load path and the time integrator.

A step starts at ``step``; it grows by ``grow`` after an easy step (at most
``easy_iterations`` Newton iterations, no cut) up to ``max_step``, is halved
when its corrector fails (down to ``min_step``, at most ``max_cuts`` times),
and lands on every landing point (the schedule's keyframes and its end).

Two variants, chosen at construction:

* **the load path** (``grid = True``): while the step is not larger than
  ``step`` it also lands on the grid ``t0 + k step`` (the paper's schedule).
  Up to the first critical point it is at most ``step`` whenever an
  eigenvalue is falling toward zero; afterwards (and while no eigenvalue
  falls) it may grow to ``max_step``. A step is held to half the load in
  which the smallest eigenvalues, extrapolated, would reach zero (never below
  ``step``): a step must not jump over a critical point or a fold. Past the
  first critical point, a point where no eigenvalue is within reach may go
  without its eigenpairs (:meth:`StepControl.quiet`: the inertia of the
  factorisation made anyway watches it);
* **the time integrator** (``stretch = 0.25``): a step that would end within a
  quarter of itself before a landing point ends on it, instead of leaving a
  sliver of a step behind; there is no grid and no spectral limit (in time
  the state moves on by itself).

The arclength variant (:func:`arclength_growth`) sizes the steps along a
fold's curve by the corrector's iterations.
"""

from __future__ import annotations

import math

import numpy as np

#: Times closer than this (relative to the span of the path) are the same time.
TIME_EPS = 1e-12
#: A step ending this close (relative to the span) before a landing point ends on it.
LANDING_EPS = 1e-9
#: A time this close (in schedule steps) to a grid point of ``light.step`` is on it.
GRID_EPS = 1e-9
#: A fold is "near" when a mode the load moves is expected to reach zero within this many steps.
FOLD_HORIZON = 4.0
#: A point may go without eigenpairs (:meth:`StepControl.quiet`) when the spectra's trend
#: puts no crossing within this many ``max_step`` beyond it...
QUIET_HORIZON = 4.0
#: ...and the last spectrum computed is at most this many ``max_step`` behind it (so a path
#: at ``max_step`` computes them every third point, and the trend stays current).
QUIET_SPAN = 2.0
#: Growth of the arclength step by the corrector's iterations (more: ``ARCLENGTH_SHRINK``).
ARCLENGTH_GROWTH = {0: 2.0, 1: 2.0, 2: 2.0, 3: 1.5, 4: 1.0}
ARCLENGTH_SHRINK = 0.7


def arclength_growth(iterations: int) -> float:
    """The factor on the next arclength step after a corrector of ``iterations``."""
    return ARCLENGTH_GROWTH.get(iterations, ARCLENGTH_SHRINK)


class StepControl:
    """Sizes the steps from ``start`` to ``end`` (module doc). ``options`` has ``step``,
    ``min_step``, ``max_step``, ``grow``, ``easy_iterations`` and ``max_cuts``."""

    def __init__(self, options, *, start: float, end: float, landings=(), grid: bool = True,
                 stretch: float = 0.0, span_floor: float = 1.0):
        self.options = options
        self.start, self.end = float(start), float(end)
        self.span = max(abs(self.end - self.start), span_floor)
        self.landings = np.unique(np.asarray(list(landings) + [self.end], dtype=float))
        self.grid, self.stretch = grid, stretch

    # -- where a step ends -----------------------------------------------------------
    def done(self, t: float) -> bool:
        """Is ``t`` the end of the path?"""
        return t >= self.end - TIME_EPS * self.span

    def on_landing(self, t: float) -> bool:
        """Is ``t`` a landing point (the schedule's rate may jump there)?"""
        return bool(np.any(np.abs(self.landings - t) <= TIME_EPS * self.span))

    def landing_between(self, t0: float, t1: float) -> float | None:
        """The first landing point in ``(t0, t1]`` (``t1 > t0``), or None."""
        hits = self.landings[(self.landings > t0 + TIME_EPS * self.span) & (self.landings <= t1)]
        return float(hits[0]) if len(hits) else None

    def land(self, t: float, dt: float) -> float:
        """The end of a step of ``dt`` from ``t``: on the next landing point when the step
        reaches it or ends just short of it (by ``LANDING_EPS`` of the span, or by
        ``stretch`` of the step), and on the grid while ``dt <= step`` (``grid``)."""
        o = self.options
        t_next = t + dt
        ahead = self.landings[self.landings > t + TIME_EPS * self.span]
        if len(ahead):
            kf = float(ahead[0])
            if kf <= t_next + LANDING_EPS * self.span + self.stretch * dt:
                t_next = kf
        if self.grid and dt <= o.step * (1 + GRID_EPS):
            k = math.floor((t - self.start) / o.step + GRID_EPS) + 1
            t_next = min(t_next, self.start + k * o.step)
        return min(t_next, self.end)

    # -- how long a step is -------------------------------------------------------------
    def limit(self, trend, mass, critical_seen: bool, t: float | None = None) -> float:
        """The longest next step of the load path from ``t`` (module doc) from the spectra's
        ``trend``."""
        o = self.options
        reach = trend.reach(mass, t)
        if critical_seen or (trend.items and not math.isfinite(reach)):
            limit = o.max_step
        else:
            limit = o.step
        if math.isfinite(reach):
            limit = min(limit, max(0.5 * reach, o.step))
        return limit

    def quiet(self, trend, mass, t: float) -> bool:
        """May the point at ``t`` go without its eigenpairs (the inertia of its
        factorisation alone, :meth:`.point.Corrector.settle`)? When the last two spectra
        computed put no eigenvalue's zero within ``QUIET_HORIZON`` largest steps beyond
        ``t``, and the later of them is at most ``QUIET_SPAN`` largest steps behind it."""
        if len(trend.items) < 2:
            return False
        span = self.options.max_step
        if abs(t - trend.items[-1][0]) > QUIET_SPAN * span * (1 + GRID_EPS):
            return False
        return trend.reach(mass, t) > QUIET_HORIZON * span

    def fold_like(self, trend, here, mass, dt: float) -> bool:
        """Is a fold near: a mode the load moves falling to zero within a few steps?"""
        return trend.fold_reach(here, mass) <= FOLD_HORIZON * max(dt, self.options.step)

    def fold_ahead(self, trend, here, mass, dt: float, current: float) -> bool:
        """Is a fold expected within the next step of ``dt`` (``current`` the step size held)?"""
        return self.fold_like(trend, here, mass, current) and trend.fold_reach(here, mass) <= dt

    def exhausted(self, cuts: int, dt: float) -> bool:
        """May a failed step be cut no more?"""
        return cuts > self.options.max_cuts or dt < self.options.min_step

    def after(self, taken: float, dt: float, iterations: int, cuts: int) -> float:
        """The next step after one of ``taken`` (tried as ``dt``) that took ``iterations``
        Newton iterations and ``cuts`` cuts: grown after an easy step, else what was taken."""
        o = self.options
        if iterations <= o.easy_iterations and cuts == 0:
            return min(max(taken, dt) * o.grow, o.max_step)
        return max(min(taken, dt), o.min_step)
