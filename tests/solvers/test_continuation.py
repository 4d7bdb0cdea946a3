"""The continuation toolkit's pieces on problems with exact answers: the step control, the
predictor's order, the events (each kind) and the state's round trip."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from photoshell_cli.solvers.continuation.events import Crossing
from photoshell_cli.solvers.continuation.point import hermite
from photoshell_cli.solvers.continuation.steps import StepControl
from toys import Monitor, Pitchfork, follow

TOL = 1e-6


def _steps(**kw):
    o = dict(step=0.1, min_step=1e-3, max_step=0.4, grow=2.0, easy_iterations=3, max_cuts=2)
    o.update(kw)
    return SimpleNamespace(**o)


# -- step control ------------------------------------------------------------------------
def test_a_step_lands_on_the_grid_and_on_a_keyframe():
    s = StepControl(_steps(), start=0.0, end=1.0, landings=[0.35])
    assert s.land(0.0, 0.1) == pytest.approx(0.1)
    assert s.land(0.05, 0.1) == pytest.approx(0.1)         # the grid t0 + k step while dt <= step
    assert s.land(0.3, 0.1) == 0.35                          # a keyframe on the way
    assert s.land(0.35, 0.3) == pytest.approx(0.65)         # larger steps leave the grid
    assert s.land(0.9, 0.3) == 1.0                           # and end on the end
    assert s.land(0.35 - 0.3 - 5e-10, 0.3) == 0.35           # a step ending just short lands


def test_a_time_step_stretches_to_a_keyframe_within_a_quarter_of_itself():
    s = StepControl(_steps(), start=0.0, end=10.0, landings=[1.0], grid=False, stretch=0.25, span_floor=1e-300)
    assert s.land(0.0, 0.85) == 1.0
    assert s.land(0.0, 0.75) == pytest.approx(0.75)
    assert s.land(0.0, 0.15) == pytest.approx(0.15)          # no grid


def test_a_step_grows_after_an_easy_step_and_is_what_was_taken_after_a_hard_one():
    s = StepControl(_steps(), start=0.0, end=1.0)
    assert s.after(0.1, 0.1, 2, 0) == pytest.approx(0.2)     # easy: grown by `grow`
    assert s.after(0.3, 0.3, 3, 0) == pytest.approx(0.4)     # never beyond max_step
    assert s.after(0.05, 0.1, 5, 0) == pytest.approx(0.05)   # hard: what was taken
    assert s.after(0.05, 0.05, 1, 1) == pytest.approx(0.05)  # a cut step does not grow
    assert s.after(1e-4, 1e-4, 9, 0) == pytest.approx(1e-3)  # never below min_step
    assert not s.exhausted(2, 0.01) and s.exhausted(3, 0.01) and s.exhausted(0, 1e-4)


def test_a_step_is_held_to_half_the_load_in_which_an_eigenvalue_reaches_zero():
    from photoshell_cli.solvers.continuation.state import Trend
    from photoshell_cli.solvers.spectrum import Spectrum

    s = StepControl(_steps(step=0.01, max_step=1.0), start=0.0, end=10.0)
    trend, mass = Trend(), np.ones(2)
    spec = lambda lam: Spectrum(np.array(lam, float), None, 0)  # noqa: E731
    assert s.limit(trend, mass, critical_seen=False) == 0.01   # nothing known: the schedule's step
    trend.remember(0.0, spec([1.0, 2.0]))
    trend.remember(0.1, spec([0.9, 2.0]))                     # falls by 1 per unit: zero in 0.9
    assert s.limit(trend, mass, critical_seen=True) == pytest.approx(0.45)
    assert s.limit(trend, mass, critical_seen=False) == 0.01   # falling before the first critical point
    trend.remember(0.2, spec([0.9, 2.0]))                     # nothing falls
    assert s.limit(trend, mass, critical_seen=False) == 1.0
    trend.remember(0.3, spec([0.9 * (1 - 1e-3), 2.0]))        # a drift below FALL_NOISE is no fall
    assert s.limit(trend, mass, critical_seen=False) == 1.0


def test_a_rigid_mode_falling_to_zero_does_not_hold_the_steps_back():
    """A pinned sheet's rotation about the pin stiffens with the light and is free without it:
    on the way down its eigenvalue falls to zero, which is no critical point."""
    from photoshell_cli.solvers.continuation.state import Trend
    from photoshell_cli.solvers.spectrum import Spectrum

    s = StepControl(_steps(step=0.01, max_step=1.0), start=0.0, end=10.0)
    trend, mass = Trend(), np.ones(2)
    for t, lam in ((0.0, [1.0, 2.0]), (0.1, [0.8, 2.0])):
        trend.remember(t, Spectrum(np.array(lam), None, 0, rigid=np.array([0.99, 0.0])))
    assert s.limit(trend, mass, critical_seen=False) == 1.0
    for t, lam in ((0.0, [1.0, 2.0]), (0.1, [0.8, 2.0])):
        trend.remember(t, Spectrum(np.array(lam), None, 0, rigid=np.array([0.5, 0.0])))
    assert s.limit(trend, mass, critical_seen=False) == 0.01  # half rigid: a mode like any other


def test_a_point_goes_without_eigenpairs_only_where_no_crossing_is_within_reach():
    from photoshell_cli.solvers.continuation.state import Trend
    from photoshell_cli.solvers.continuation.steps import QUIET_HORIZON, QUIET_SPAN
    from photoshell_cli.solvers.spectrum import Spectrum

    s = StepControl(_steps(step=0.01, max_step=0.1), start=0.0, end=10.0)
    trend, mass = Trend(), np.ones(2)
    spec = lambda lam: Spectrum(np.array(lam, float), None, 0)  # noqa: E731
    trend.remember(0.0, spec([1.0, 2.0]))
    assert not s.quiet(trend, mass, 0.1)                       # one spectrum: no trend yet
    trend.remember(0.1, spec([1.1, 2.0]))                     # rising: no zero ahead
    assert s.quiet(trend, mass, 0.2)
    assert s.quiet(trend, mass, 0.1 + QUIET_SPAN * 0.1)       # the last computed is 2 max_step behind
    assert not s.quiet(trend, mass, 0.1 + QUIET_SPAN * 0.1 + 1e-6)  # more: compute them again
    # an inertia-only spectrum leaves the trend as it was
    trend.remember(0.2, Spectrum(np.empty(0), None, 0, inertia_only=True))
    assert [t for t, *_ in trend.items] == [0.0, 0.1]
    # falling by 0.1 per unit from 0.1 at t = 0.2: the zero is 1.0 past t = 0.2
    trend.remember(0.2, spec([0.1, 2.0]))
    trend.remember(0.3, spec([0.09, 2.0]))                    # zero at 1.2, i.e. 0.9 past 0.3
    assert trend.reach(mass) == pytest.approx(0.9)
    assert trend.reach(mass, 0.4) == pytest.approx(0.8)        # from a later point
    assert 0.8 > QUIET_HORIZON * 0.1 and s.quiet(trend, mass, 0.4)   # the zero beyond the horizon
    trend.remember(0.4, spec([0.02, 2.0]))                     # zero at 0.4 + 0.02 / 0.7 = 0.4286
    assert not s.quiet(trend, mass, 0.41)                      # within it
    assert s.limit(trend, mass, critical_seen=True, t=0.41) == 0.01  # and the step is held back


@pytest.mark.parametrize("previous, order", [(True, 3), (False, 1)])
def test_the_predictor_is_third_order_with_two_points_and_first_with_one(previous, order):
    """Predicting u = exp(t) one step of h past two equilibria (and their tangents): the
    Hermite cubic's error falls like h^4, the tangent line's like h^2."""
    from photoshell_cli.solvers.continuation.point import Corrector
    from photoshell_cli.solvers.continuation.state import Point

    c = Corrector.__new__(Corrector)
    c.options = SimpleNamespace(predictor="tangent")
    hs = np.array([0.04, 0.02, 0.01, 0.005])
    errors = []
    for h in hs:
        here = Point(np.array([math.exp(h)]), h, None, None, np.array([math.exp(h)]))
        prev = Point(np.array([1.0]), 0.0, None, None, np.array([1.0])) if previous else None
        errors.append(abs(c.predict(here, prev, 2 * h)[0] - math.exp(2 * h)))
    rate = np.polyfit(np.log(hs), np.log(errors), 1)[0]
    assert rate == pytest.approx(order + 1, abs=0.1)


def test_the_hermite_cubic_interpolates_a_cubic_exactly():
    f, df = (lambda t: 2 * t**3 - t + 0.5), (lambda t: 6 * t**2 - 1)
    for s in (-0.5, 0.3, 1.0, 1.7):
        assert hermite(s, 0.4, f(1.0), df(1.0), f(1.4), df(1.4)) == pytest.approx(f(1.0 + 0.4 * s), rel=1e-12)


@pytest.mark.parametrize("every_step", [False, True])
def test_past_the_pitchfork_a_stable_branch_computes_its_eigenpairs_every_two_largest_steps(every_step):
    from photoshell_cli.solvers.continuation.steps import QUIET_SPAN

    # the secondary branch x^2 = 2 (t - 1), y = 2 t - 1 has H = [[4 (t - 1), -x], [-x, 1]], whose
    # smallest eigenvalue rises from 0 at t = 1: nothing to watch
    _, steps, _ = follow(Pitchfork(), [0.0, 0.0], 0.0, 2.0, monitor=Monitor([0]), step=0.03, max_step=0.1,
                         bifurcation_tolerance=TOL, every_step=every_step)
    quiet = [r.smallest_eigenvalues is None for r in steps]
    assert all(r.negative_pivots == 0 for r in steps)               # the inertia at every step
    assert not any(q for q, r in zip(quiet, steps) if r.branch == "primary")
    if every_step:
        assert not any(quiet)
        return
    assert sum(quiet) >= 4
    last = None
    for q, r in zip(quiet, steps):      # at most 2 max_step from the last computed spectrum
        if q:
            assert r.time - last <= QUIET_SPAN * 0.1 + 1e-12
        else:
            last = r.time
    for r in steps:                                                   # where computed, exact
        if r.smallest_eigenvalues is not None and r.branch == "secondary" and r.time > 1.05:
            a, x2 = 4 * (r.time - 1), 2 * (r.time - 1)
            exact = 0.5 * (a + 1 - math.sqrt((a - 1) ** 2 + 4 * x2))
            assert r.smallest_eigenvalues[0] == pytest.approx(exact, rel=1e-6)


def test_a_return_is_seen_at_a_step_that_went_without_its_eigenpairs():
    """Up through the pitchfork and down again: the asymmetry |x| / (1 + |x|) passes the
    split 0.4 at |x| = 2/3, x^2 = 2 (mu - 1), on the way up and on the way down."""
    from toys import UpAndDown

    f, steps, _ = follow(UpAndDown(), [0.0, 0.0], 0.0, 2.4, monitor=Monitor([0]), landings=[1.5], step=0.03,
                         max_step=0.1, bifurcation_tolerance=TOL, bifurcation_split=0.4)
    kinds = [e.kind for e in f.events]
    # (the perfect pitchfork's branch ends where it began: on the way down it meets mu = 1 as
    # a fold, and the path snaps back to x = 0)
    assert kinds[0] == "loss_of_stability" and kinds.count("return") == 1
    ret = next(e for e in f.events if e.kind == "return")
    quiet = [r.time for r in steps if r.smallest_eigenvalues is None]
    assert ret.step_time in quiet                                   # seen at a step without eigenpairs
    mu_split = 1.0 + (2 / 3) ** 2 / 2
    before = max(r.time for r in steps if r.time < ret.step_time)
    assert before <= 3.0 - mu_split <= ret.step_time                # the return between its two steps


# -- events --------------------------------------------------------------------------------
# The fold and symmetry-breaking events on their own: tests/solvers/test_toys.py.
def test_the_stop_after_split_event_ends_the_run_at_the_split_step():
    f, steps, _ = follow(Pitchfork(), [0.0, 0.0], 0.0, 2.0, monitor=Monitor([0]), step=0.03, max_step=0.1,
                         bifurcation_tolerance=TOL, stop_after_split=True)
    loss = [e for e in f.events if e.kind == "loss_of_stability"]
    assert len(loss) == 1 and abs(loss[0].time - 1.0) <= TOL
    assert loss[0].first_split_time is not None
    assert "bifurcation" in f.stopped
    assert steps[-1].time == loss[0].first_split_time < 2.0   # the run ended at the split step


def _pitchfork_crossing(measure, value, **kw):
    ev = Crossing("watch", measure, value, tolerance=TOL, **kw)
    f, steps, states = follow(Pitchfork(), [0.0, 0.0], 0.0, 2.0, monitor=Monitor([0]), step=0.03, max_step=0.1,
                              bifurcation_tolerance=TOL, events=[ev])
    return f, steps, [e for e in f.events if e.kind == "crossing"]


def test_a_crossing_on_the_primary_branch_is_located_to_the_tolerance():
    # on the primary branch y = t: y crosses 0.30123 at t = 0.30123 exactly
    f, steps, rec = _pitchfork_crossing(lambda p: p.u[1], 0.30123, direction="up")
    assert len(rec) == 1
    r = rec[0]
    assert r.located and r.direction == "up" and abs(r.time - 0.30123) <= TOL
    assert r.bracket_time[0] - 1e-9 <= 0.30123 <= r.bracket_time[1] + 1e-9 and r.tolerance <= TOL
    assert steps[-1].time == 2.0 and not f.stopped              # no stop asked for


def test_a_crossing_on_the_secondary_branch_stops_the_run():
    # past the pitchfork |x| = sqrt(2 (t - 1)): 0.5 at t = 1.125
    f, steps, rec = _pitchfork_crossing(lambda p: abs(p.u[0]), 0.5, stop=True)
    assert len(rec) == 1 and rec[0].located and abs(rec[0].time - 1.125) <= TOL
    assert rec[0].stop and "watch" in f.stopped
    assert steps[-2].time < 1.125 <= steps[-1].time < 2.0        # ended at the step past it


def test_a_crossing_of_the_smallest_eigenvalue_needs_the_spectrum_and_finds_it():
    # on the primary branch H = diag(1 - t, 1): the smallest eigenvalue 1 - t is 0.4 at t = 0.6
    calls = []

    def smallest(p):
        calls.append(p.spectrum is not None)
        return p.spectrum.eigenvalues[0]

    _, _, rec = _pitchfork_crossing(smallest, 0.4, direction="down", needs_spectrum=True)
    assert len(rec) == 1 and abs(rec[0].time - 0.6) <= TOL and rec[0].direction == "down"
    assert all(calls)


def test_a_measure_that_jumps_inside_the_bracket_is_a_jump_not_a_crossing():
    # y = t on the primary branch; the measure y - 0.25 drops by 0.5 at y = 0.3: it never
    # crosses 0, it jumps over it there (as a smallest eigenvalue does whose bracket's ends
    # converged to different branches)
    def measure(p):
        y = p.u[1]
        return y - 0.25 - (0.5 if y > 0.3 else 0.0)

    _, _, rec = _pitchfork_crossing(measure, 0.0, direction="down")
    assert len(rec) == 1
    r = rec[0]
    assert r.jump and not r.located
    assert r.bracket_time[0] <= 0.3 <= r.bracket_time[1] and r.time == 0.5 * sum(r.bracket_time)
    # stopped once the ends' values failed to shrink with the bracket, well before the cap
    assert r.evaluations < 15 and r.tolerance > TOL


def test_a_measure_levelling_off_on_one_side_of_a_jump_is_a_jump_early():
    # a smallest eigenvalue on two branches: the stable one's levels off at 0.02 as y nears
    # 0.32 (its lines reach zero beyond the bracket), the other's is -0.2 and more there
    # (its lines reach zero before it): neither side points into the bracket
    def measure(p):
        y = p.u[1]
        return 0.02 + 10.0 * (0.32 - y) ** 2 if y < 0.32 else -0.2 - (y - 0.32)

    _, _, rec = _pitchfork_crossing(measure, 0.0, direction="down")
    assert len(rec) == 1
    r = rec[0]
    assert r.jump and not r.located and r.bracket_time[0] <= 0.32 <= r.bracket_time[1]
    assert r.evaluations <= 6


def test_a_steep_smooth_crossing_is_located_not_called_a_jump():
    # y - 0.3 scaled up fourfold past 0.29: continuous, its slope four times the steps'
    def measure(p):
        y = p.u[1] - 0.3
        return y if y < -0.01 else 4.0 * y + 0.03

    _, _, rec = _pitchfork_crossing(measure, 0.0, direction="up")
    assert len(rec) == 1 and rec[0].located and not rec[0].jump
    assert abs(rec[0].time - 0.2925) <= TOL


def test_a_crossing_the_wrong_way_is_not_an_event():
    _, _, rec = _pitchfork_crossing(lambda p: p.u[1], 0.30123, direction="down")
    assert rec == []


# -- the state's round trip ----------------------------------------------------------------
def _record_numbers(rec):
    d = rec.as_dict()
    return {k: v for k, v in d.items() if not k.startswith("time_") and k != "wall_time"}


def _resumed_everywhere(make, u0, start, end, **overrides):
    """Run once, keeping the state arrays each step hands on (through ``state.npz`` as a run
    writes them); then resume from every step's and compare the rest, bitwise."""
    import io

    from toys import options
    from photoshell_cli.solvers.linear import make_solver
    from photoshell_cli.solvers.continuation.follower import Follower

    def follower():
        p = make()
        return p, Follower(p, make_solver("superlu", p.pattern), options(**overrides), start=start, end=end,
                           monitor=Monitor([0]))

    _, f = follower()
    recs, states, saved = [], [], []

    def on_step(rec, u):
        recs.append(_record_numbers(rec))
        states.append(np.array(u))
        buf = io.BytesIO()
        np.savez(buf, **f.state_arrays())
        saved.append(buf.getvalue())

    f.run(f.initial(np.asarray(u0, float), on_step), start, 0, on_step)
    def numbers(events):
        return [{k: v for k, v in e.to_dict(lambda t: {"intensity": t}).items() if k != "wall_time"} for e in events]

    events = numbers(f.events)
    for k in range(len(recs) - 1):
        _, g = follower()
        more_recs, more_states = [], []
        u, t = g.restore(np.load(io.BytesIO(saved[k])))
        g.run(u, t, k, lambda rec, u: (more_recs.append(_record_numbers(rec)), more_states.append(np.array(u))))
        assert more_recs == recs[k + 1:], f"resumed after step {k}"
        for a, b in zip(more_states, states[k + 1:]):
            assert np.array_equal(a, b), f"resumed after step {k}"
        assert numbers(g.events) == events, f"resumed after step {k}"
    return f


def test_a_run_resumed_after_any_step_of_a_bifurcation_is_the_uninterrupted_run():
    f = _resumed_everywhere(Pitchfork, [0.0, 0.0], 0.0, 1.6, step=0.03, max_step=0.1, bifurcation_tolerance=TOL)
    assert [e.kind for e in f.events] == ["loss_of_stability"]


def test_a_run_resumed_after_any_step_of_a_fold_is_the_uninterrupted_run():
    from toys import DoubleWell

    toy = DoubleWell()
    f = _resumed_everywhere(DoubleWell, toy.state(-1.324717957244746), -1.0, 0.6, step=0.05, max_step=0.05,
                            bifurcation_tolerance=TOL)
    assert [e.kind for e in f.events] == ["fold", "snap"]
