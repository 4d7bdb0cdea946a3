"""The actions that respond to what the events observe (:mod:`.events`).

Each action takes the follower (``path``: its problem, options, corrector,
step control and :class:`~.state.PathState`) and changes the path;
:func:`respond` carries out the action an event asked for:

* :func:`switch_branch` leaves a located critical point along its mode
  (:meth:`..bifurcation.SymmetricBranch.switch`), :func:`back_to_primary`
  returns to the symmetric branch watched for the next one;
* :func:`escape_saddle` leaves an unstable state along its unstable mode;
* :func:`through_fold` follows the equilibrium curve past a fold by
  pseudo-arclength (:mod:`.arclength`), :func:`locate_fold` refines the fold
  where the tangent's ``t``-component changes sign (secant on it, to the
  critical tolerance; :class:`..records.Fold`). Then:

  * ``path = "load"`` (a lamp controls the load): the curve is followed on
    past the fold until it is stable again and back at the fold's load, where
    the structure lands (:func:`land_after_snap`, a :class:`..records.Snap`
    with both ends and the energy released); steps are only written on the
    stable path;
  * ``path = "arclength"``: every point of the curve is a step, marked
    ``stable`` or not, and load stepping resumes where the curve is stable
    and runs forward again.

  The curve is followed until it is stable again, leaves the schedule, turns
  forward at a second limit point more unstable than it was past the first (it
  leads away from the stable states), or after ``MAX_ARCLENGTH_STEPS``; then,
  unless it came back stable, the structure snaps by minimisation from the
  fold's state at the fold's load (:func:`snap_by_minimisation`).
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import fields

import numpy as np

from ...errors import ConvergenceError
from ..newton import NewtonOptions, minimize
from ..records import Fold, Snap, code
from . import arclength
from .arclength import ARCLENGTH_CUTS, arc_tangent
from .events import BackToPrimary, EscapeSaddle, SwitchBranch, fold_mode
from .point import escape_start, jump
from .state import Point
from .steps import FOLD_HORIZON, TIME_EPS, arclength_growth

#: Attempts to leave a saddle before accepting it as it is.
ESCAPE_ATTEMPTS = 3
#: Arclength steps of the curve past a fold: written (``path = "arclength"``), and looked along
#: for a stable state back at the fold's load (``"load"``); then the structure snaps by minimisation.
MAX_ARCLENGTH_STEPS = 400
MAX_SNAP_STEPS = 20
#: A snap by minimisation may take this many times ``solver.max_iterations``.
SNAP_ITERATIONS = 20


def snap_budget(newton: NewtonOptions) -> NewtonOptions:
    """``newton`` with the iterations of a snap: a minimisation from an unstable state down to
    the stable one below may take ``SNAP_ITERATIONS`` times ``solver.max_iterations``."""
    longer = SNAP_ITERATIONS * newton.max_iterations
    return NewtonOptions(**{**{f.name: getattr(newton, f.name) for f in fields(newton)},
                            "max_iterations": longer, "max_curvature_steps": longer})


#: Push off a fold's state along the curve's way, relative to the problem's size, before a snap.
SNAP_PUSH = 1e-4
#: Secant evaluations of a fold's position.
MAX_FOLD_EVALUATIONS = 30


def respond(path, action, point: Point) -> Point:
    """Carry out an event's ``action`` on ``point``; returns the point the path goes on from."""
    if isinstance(action, SwitchBranch):
        return switch_branch(path, point, action.record, action.critical)
    if isinstance(action, EscapeSaddle):
        return escape_saddle(path, point)
    if isinstance(action, BackToPrimary):
        return back_to_primary(path, point)
    raise TypeError(f"no response to {action!r}")


def switch_branch(path, point: Point, record, critical) -> Point:
    """Leave the primary branch at a located critical point: with ``switch = "mode"``
    along the critical mode (``critical``: what :meth:`..bifurcation.SymmetricBranch.locate`
    left for it), else on the imperfect path's own choice."""
    st = path.state
    st.branch = "secondary"
    st.critical_seen = True
    sym = path.symmetric
    if critical is None or sym.options.switch != "mode":
        return point
    t0 = _time.perf_counter()
    minimize_at = path.corrector.minimize_at
    switched = sym.switch(record, critical, minimize_at, point.t, point.u)
    if switched is not None:
        t_sw, res = switched
        res = res if t_sw == point.t else minimize_at(point.t, res.u)
        if res is not None:
            point = path.corrector.settle(res.u, point.t, res, st.here)
            st.trend.remember(point.t, point.spectrum)
    path.accounts.add("stability", _time.perf_counter() - t0)
    return point


def back_to_primary(path, point: Point) -> Point:
    """The state is symmetric again: watch the primary branch for its next critical point."""
    path.state.branch = "primary"
    path.state.anchors.clear()
    return point


def escape_saddle(path, state: Point) -> Point:
    """Leave an unstable state along its unstable mode (:meth:`.point.Corrector.leave`)."""
    st = path.state
    for _ in range(ESCAPE_ATTEMPTS):
        trial = path.corrector.leave(state)
        if trial is None or not trial.converged:
            return state
        st.branch = "secondary"
        state = path.corrector.settle(trial.u, state.t, trial, st.here)
        st.trend.remember(state.t, state.spectrum)
    return state


def through_fold(path, index, on_step, wall0, failed=None):
    """Follow the curve with pseudo-arclength from the last equilibrium past a fold
    (module doc). Returns the new step index, or None when nothing could be done."""
    st = path.state
    o = path.options
    here = st.here
    if here is None or here.tangent is None:
        return None
    clock = _time.perf_counter()
    mass = path.problem.mass
    # is there a sign of a fold at the last equilibrium (an eigenvalue about to reach zero)?
    evidence = min(st.trend.reach(mass), st.trend.fold_reach(st.here, mass)) <= FOLD_HORIZON * o.step
    st.previous = None
    z = here.tangent
    w = math.sqrt(float(z @ (mass * z))) or 1.0      # the load and the shape weigh alike at the start
    tau = arc_tangent(z, w, mass)
    ds = math.sqrt(2.0) * w * min(st.dt, o.step) * 0.5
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
            u1, t1, r1, ok = arclength.correct(path.corrector, u0, t0, tau0, w, ds, back=back)
            if ok:
                break
            ds *= 0.5
        if not ok:
            break
        landing = path.steps.landing_between(t0, t1) if tau0[1] > 0.0 and emit else None
        if landing is None and emit and t1 < path.steps.start < t0:
            landing = path.steps.start  # the curve runs back out of the schedule: it ends on its start
        if landing is not None:
            # the curve crosses a landing point (a keyframe, the end; the start): land on it
            frac = (landing - t0) / (t1 - t0)
            r_l = path.corrector.correct(st.here, u0 + frac * (u1 - u0), landing, minimise=False)
            if r_l.converged:
                u1, t1, r1 = r_l.u, landing, r_l
        state = path.corrector.settle(u1, t1, r1, st.here)
        if state.tangent is None:
            break
        tau1 = arc_tangent(state.tangent, w, mass, previous=tau0)
        st.here = state
        st.trend.remember(t1, state.spectrum)
        if fold is None and tau1[1] < 0.0 <= tau0[1]:
            fold = locate_fold(path, (u0, t0, tau0), w, ds, emitted)
            st.critical_seen = True
        negative = None if state.spectrum is None else state.spectrum.negative
        stable = negative == 0
        if fold is not None and turned is None and tau1[1] > 0.0 >= tau0[1]:
            turned = t1
        if fold is not None and negative is not None and unstable_index is None and not stable:
            unstable_index = negative
        # no fold after all (the load step failed for another reason), or back on a stable
        # curve that runs forward: load steps resume
        no_fold = fold is None and tau1[1] > 0.0 and stable and len(st.trend.items) > 0 \
            and not path.steps.fold_like(st.trend, st.here, mass, st.dt)
        back = fold is not None and turned is not None and stable
        if emit:
            if no_fold or back:
                st.dt = o.step  # the step load stepping resumes with, before the state is handed on
            emitted += 1
            wall0 = path.emit(emitted, state, on_step, wall0, how="arclength")
        if turned is not None and negative is not None and unstable_index is not None \
                and negative > unstable_index:
            # turned forward again at a second limit point, and more unstable than past the
            # first: the curve leads away from the stable states; the structure snaps
            break
        if no_fold:
            if emit or failed is None:
                st.dt = o.step
                return emitted if emitted > index else resume_from(path, state, index, on_step, wall0)
            break
        if back:
            if emit:
                return emitted  # the curve runs forward and is stable again: load steps resume
            if t1 >= fold.time - TIME_EPS * path.steps.span:
                return land_after_snap(path, (u0, t0), (u1, t1), fold, turned, index, on_step, wall0, clock)
        if path.steps.done(t1) or t1 <= path.steps.start:
            break  # the curve leaves the schedule
        h = math.sqrt(float((u1 - u0) @ (mass * (u1 - u0))) + (w * (t1 - t0)) ** 2)
        back = None if landing is not None or h == 0.0 else (u0, t0, tau0, h)
        prev = (u1, t1, tau1)
        ds *= arclength_growth(r1.iterations)
    if fold is None:
        if failed is not None and o.path == "load" and evidence:
            # an eigenvalue was about to reach zero (a fold the curve could not be
            # followed round): the structure snaps; without that, the failure is Newton's
            return snap_by_minimisation(path, index, on_step, wall0, clock, failed)
        return emitted if emitted > index else None
    return snap_by_minimisation(path, emitted, on_step, wall0, clock, failed, fold=fold)


def resume_from(path, state, index, on_step, wall0):
    """An arclength point that is a plain stable equilibrium: make it the next step."""
    st = path.state
    state = path.observe(state, state.t, index + 1)
    st.here = state
    path.emit(index + 1, state, on_step, wall0)
    return index + 1


def locate_fold(path, before, w, ds_total, index) -> Fold:
    """Refine the fold between ``before`` and the arclength point ``ds_total`` from it
    (held in ``_here``) by regula falsi on the tangent's ``t``-component as a
    function of the arclength, until the load bracket is below the tolerance."""
    st = path.state
    mass = path.problem.mass
    clock = _time.perf_counter()
    u0, t0, tau_b = before
    hi_pt = st.here
    lo, f_lo, t_lo = 0.0, tau_b[1], t0
    hi, f_hi, t_hi = ds_total, arc_tangent(hi_pt.tangent, w, mass, previous=tau_b)[1], hi_pt.t
    best = hi_pt
    n = 0
    while n < MAX_FOLD_EVALUATIONS and abs(t_hi - t_lo) > path.options.bifurcation.tolerance:
        s = lo + f_lo / (f_lo - f_hi) * (hi - lo) if f_lo != f_hi else 0.5 * (lo + hi)
        s = min(max(s, lo + 0.05 * (hi - lo)), hi - 0.05 * (hi - lo))
        u1, t1, r1, ok = arclength.correct(path.corrector, u0, t0, tau_b, w, s)
        n += 1
        if not ok:
            break
        pt = path.corrector.settle(u1, t1, r1, st.here)
        if pt.tangent is None:
            break
        f = arc_tangent(pt.tangent, w, mass, previous=tau_b)[1]
        if f > 0.0:
            lo, f_lo, t_lo = s, f, t1
        else:
            hi, f_hi, t_hi = s, f, t1
        if abs(f) <= abs(arc_tangent(best.tangent, w, mass, previous=tau_b)[1]):
            best = pt
    # the load is largest at the fold: the higher end of the bracket is nearest to it
    spec = best.spectrum
    eigenvalue, alignment = (math.nan, math.nan) if spec is None else \
        fold_mode(spec, best.load_derivative, mass)
    fold = Fold(time=float(max(t_lo, t_hi)), step=index, bracket_time=(float(min(t_lo, t_hi)), float(max(t_lo, t_hi))),
                tolerance=float(abs(t_hi - t_lo)),
                smallest_eigenvalue=eigenvalue,
                load_alignment=alignment,
                energy=float(path.problem.evaluate(best.u, best.t, 0).energy), evaluations=n,
                wall_time=_time.perf_counter() - clock)
    # the best point in the bracket, kept (not written): a fold curve starts from it
    fold.state = best.u
    st.events.append(fold)
    st.fold_point = best
    st.here = hi_pt  # the arclength point after the fold goes on from where it was
    return fold


def land_after_snap(path, a, b, fold, turned, index, on_step, wall0, clock):
    """The curve is stable again at or past the fold's load: land on the fold's load."""
    st = path.state
    (ua, ta), (ub, tb) = a, b
    target = fold.time
    frac = (target - ta) / (tb - ta) if tb != ta else 1.0
    frac = min(max(frac, 0.0), 1.0)
    r = path.corrector.correct(st.here, ua + frac * (ub - ua), target)
    if not r.converged:
        return snap_by_minimisation(path, index, on_step, wall0, clock, None, fold=fold)
    fs = st.fold_point
    snap = Snap(time=float(target), step=index + 1, from_time=float(fs.t),
                energy_before=float(path.problem.evaluate(fs.u, target, 0).energy),
                energy_after=float(r.energy), jump=jump(r.u, fs.u), how="arclength",
                path_steps=0, turned_at_time=float(turned), newton_iterations=int(r.iterations),
                smallest_eigenvalue_before=fold.smallest_eigenvalue, wall_time=_time.perf_counter() - clock,
                code=code("curve_restabilised"))
    snap.energy_released = snap.energy_before - snap.energy_after
    return after_snap(path, snap, r, target, index, on_step, wall0)


def after_snap(path, snap, r, target, index, on_step, wall0):
    """A snap's state is the next step, on a branch of its own."""
    st = path.state
    st.events.append(snap)
    st.critical_seen = True
    st.branch = "secondary"  # the snap left the branch the path was on
    st.trend.clear()
    state = path.corrector.settle(r.u, target, r, st.here)
    state = path.observe(state, target, index + 1)
    st.here = state
    st.previous = None
    st.dt = path.options.step  # before the emit: the state it hands on holds it
    path.emit(index + 1, state, on_step, wall0)
    return index + 1


def snap_by_minimisation(path, index, on_step, wall0, clock, failed, fold=None):
    """Minimise from the last state on the branch (at a fold: the fold's state, pushed
    along the way the curve leaves it, just past the fold's load; else one schedule
    step beyond the last equilibrium): the energy only falls, so what it reaches is
    a stable state the structure snaps to. A problem without an energy
    (``corrector.can_snap`` False) has nothing to go down: its path ends here, with
    the reason."""
    st = path.state
    o = path.options
    if not path.corrector.can_snap:
        where = f"the fold at load {fold.time:.6g}" if fold is not None else f"load {st.here.t:.6g}"
        raise ConvergenceError(
            f"the steady states end at {where}: the curve of steady states does not come back to a stable "
            "one near it, and a non-potential problem has no energy to snap down by", step=index + 1, time=fold.time if fold is not None else st.here.t)
    if fold is not None:
        fs = st.fold_point
        u_from, t_from = fs.u, fs.t
        t_target = min(fold.time + max(fold.tolerance, TIME_EPS * path.steps.span), path.steps.end)
        start = fs.u
        if fs.tangent is not None:  # a small push the way the unstable branch goes
            mass = path.problem.mass
            v = fs.tangent / math.sqrt(float(fs.tangent @ (mass * fs.tangent)))
            if float(v @ fs.load_derivative) > 0.0:  # toward lower energy as the load grows
                v = -v
            start = fs.u + SNAP_PUSH * path.problem.size * v / max(float(np.max(np.abs(v))), 1e-300)
    else:
        here = st.here
        u_from, t_from = here.u, here.t
        t_target = min(here.t + o.step, path.steps.end)
        start = here.u
    r = minimize(path.problem, start, t_target, path.factor, snap_budget(o.newton),
                 eigensolver=path.corrector.eigensolver)
    path.accounts.absorb(r)
    if not r.converged:
        return None
    e_before = float(path.problem.evaluate(u_from, t_target, 0).energy)
    snap = Snap(time=float(t_target), step=index + 1, from_time=float(t_from), energy_before=e_before,
                energy_after=float(r.energy), energy_released=e_before - float(r.energy),
                jump=jump(r.u, u_from), how="minimisation", newton_iterations=int(r.iterations),
                smallest_eigenvalue_before=None if fold is None else fold.smallest_eigenvalue,
                wall_time=_time.perf_counter() - clock,
                code=code("curve_not_restabilised") if fold is not None else code("no_equilibrium"))
    return after_snap(path, snap, r, t_target, index, on_step, wall0)
