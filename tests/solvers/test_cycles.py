"""The limit-cycle detector (solvers/cycles.py) on signals and on time runs with exact answers.

Signals: a sine sampled at uneven steps (its period and amplitudes, and the cycle count at
which it settles), a decaying one (its rate), a steady approach, a shrinking approach onto
a cycle (not a decay), a harmonic (not the period), a change of load (two cycles).

Runs: the Hopf normal form of toys.HopfKinetic through the time integrator. Backward Euler
at a fixed step keeps its rotational symmetry, so its answers are closed forms
(toys.HopfKinetic): below its onset ``mu_dt = (1 - sqrt(1 - omega^2 dt^2)) / dt`` a focus
decaying at ``-ln|1 - dt (mu + i omega)| / dt`` (no cycle), above it the circle ``r^2 = mu -
mu_dt`` turned by ``arcsin(omega dt)`` a step; TR-BDF2 at a small step is near the flow's
``r = sqrt(mu)``, ``T = 2 pi / omega``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import observed_order
from toys import HopfKinetic, options

from photoshell_cli.solvers import records as rec_
from photoshell_cli.solvers.cycles import CYCLE, DECAYING, GROWING, STEADY, CycleDetector


def feed(detector, times, signals, load=None):
    """Feed ``{name: f(t)}`` at ``times``; returns the verdicts."""
    return [detector.observe(t, {k: f(t) for k, f in signals.items()}, load=load) for t in times]


def _uneven(end, low, high, rng):
    steps = rng.uniform(low, high, size=int(end / low) + 10)
    t = np.concatenate([[0.0], np.cumsum(steps)])
    return t[t <= end]


# --------------------------------------------------------------------------- signals
def test_a_sine_sampled_unevenly_settles_at_its_period_and_amplitudes():
    """x = 0.3 + 2 cos(phi), y = 0.5 sin(phi), phi = 2 pi t / 1.7 + 0.4, at random steps of
    0.01 to 0.03: the period 1.7 and the amplitudes 4 and 1 (to well below the error of the
    samples' own max - min, ~(omega h)^2 / 8 = 1.5e-3), timed by y (the larger amplitude
    relative to its size: 1 / 0.5 against 4 / 2.3), settled at the first step past its fourth
    upward crossing of its mean (three cycles, two comparisons), and not before."""
    P, phase = 1.7, 0.4
    signals = {"x": lambda t: 0.3 + 2.0 * math.cos(2 * math.pi * t / P + phase),
               "y": lambda t: 0.5 * math.sin(2 * math.pi * t / P + phase)}
    times = _uneven(12.0, 0.01, 0.03, np.random.default_rng(3))
    d = CycleDetector(tolerance=1e-3)
    verdicts = feed(d, times, signals)
    crossing = [(2 * math.pi * k - phase) * P / (2 * math.pi) for k in range(1, 5)]  # y's: phi = 2 pi k
    first = next(i for i, v in enumerate(verdicts) if v.settled)
    assert times[first - 1] < crossing[3] <= times[first]
    assert all(v.kind != CYCLE for v in verdicts[:first])
    v = verdicts[-1]
    assert v.kind == CYCLE and v.observable == "y"
    assert v.period == pytest.approx(P, rel=2e-5)
    assert all(p == pytest.approx(P, rel=2e-5) for p in v.periods)
    assert v.amplitudes["x"] == pytest.approx(4.0, rel=1e-4) and v.amplitudes["y"] == pytest.approx(1.0, rel=1e-4)
    assert v.cycles == sum(1 for k in range(1, 20) if (2 * math.pi * k - phase) * P / (2 * math.pi) <= times[-1]) - 1
    (r,) = d.records
    assert r.settled and r.time == times[first] and r.last_time == times[-1]
    assert r.period == pytest.approx(P, rel=2e-5) and r.cycles == v.cycles


def test_a_decaying_oscillation_is_no_cycle_and_gives_its_rate():
    """x = exp(-0.2 t) cos(2 pi t): "decaying" once three cycles are in, period 1, rate -0.2;
    never a cycle, no record."""
    d = CycleDetector()
    verdicts = feed(d, np.arange(0.0, 8.0, 0.01), {"x": lambda t: math.exp(-0.2 * t) * math.cos(2 * math.pi * t)})
    v = verdicts[-1]
    assert v.kind == DECAYING and not v.settled and not d.records
    assert v.period == pytest.approx(1.0, rel=1e-4)
    assert v.growth_rate == pytest.approx(-0.2, rel=1e-3)
    assert CYCLE not in [u.kind for u in verdicts] and verdicts[450].kind == DECAYING  # 4 cycles in


def test_a_steady_approach_and_a_round_off_wobble_are_steady():
    """1 - exp(-t) crosses its mean once: no cycle; 1 + 1e-12 sin(37 t) wobbles below the floor."""
    for f in (lambda t: 1.0 - math.exp(-t), lambda t: 1.0 + 1e-12 * math.sin(37.0 * t)):
        d = CycleDetector()
        verdicts = feed(d, np.arange(0.0, 10.0, 0.01), {"x": f})
        assert all(v.kind == STEADY for v in verdicts) and not d.records


def test_growing_and_shrinking_onto_a_cycle_settle_without_decaying():
    """Amplitudes 1 -+ 0.5 exp(-t/2) of cos(2 pi t): from inside "growing" before it settles;
    from outside the amplitude falls, but onto 1 (Aitken's limit), so never "decaying"; both
    settle at amplitude 2 and period 1."""
    for sign in (-1.0, 1.0):
        d = CycleDetector(tolerance=1e-3)
        verdicts = feed(d, np.arange(0.0, 25.0, 0.01),
                        {"x": lambda t: (1.0 + sign * 0.5 * math.exp(-0.5 * t)) * math.cos(2 * math.pi * t)})
        kinds = [v.kind for v in verdicts]
        assert kinds[-1] == CYCLE and DECAYING not in kinds
        assert (GROWING in kinds[:kinds.index(CYCLE)]) == (sign < 0)
        assert verdicts[-1].amplitudes["x"] == pytest.approx(2.0, rel=1e-3)
        assert verdicts[-1].period == pytest.approx(1.0, rel=1e-5)


def test_the_lead_is_the_fundamental_not_a_harmonic():
    """cos(4 pi t) crosses its mean twice a period of cos(2 pi t + 1) (its period 0.5): the
    motion's period is 1, timed by x; an observable that does not move is constant within
    the tolerance and does not keep the cycle from settling."""
    d = CycleDetector()
    v = feed(d, np.arange(0.0, 6.0, 0.005), {"h": lambda t: math.cos(4 * math.pi * t),
                                             "x": lambda t: 0.2 * math.cos(2 * math.pi * t + 1.0),
                                             "flat": lambda t: 3.0})[-1]
    assert v.kind == CYCLE and v.observable == "x" and v.period == pytest.approx(1.0, rel=1e-5)
    assert v.amplitudes["h"] == pytest.approx(2.0, rel=1e-4) and v.amplitudes["flat"] == 0.0
    fixed = CycleDetector(observable="h")
    assert feed(fixed, np.arange(0.0, 6.0, 0.005), {"h": lambda t: math.cos(4 * math.pi * t)})[-1].period == \
        pytest.approx(0.5, rel=1e-5)


def test_a_vector_component_zero_by_symmetry_is_round_off_not_a_cycle():
    """A vector ``c[i]`` whose y component is rounding noise about 0 (1e-17, as the raised
    centroid's on a strip symmetric about y = 0): by its own scale the noise is 100 %, by its
    vector's it is nothing. The motion settles on x's period, the noise constant."""
    rng = np.random.default_rng(2)
    d = CycleDetector()
    v = feed(d, np.arange(0.0, 8.0, 0.01), {"c[0]": lambda t: 0.1 * math.sin(2 * math.pi * t / 1.5),
                                            "c[1]": lambda t: 1e-17 * rng.standard_normal(),
                                            "c[2]": lambda t: 0.2})[-1]
    assert v.kind == CYCLE and v.observable == "c[0]" and v.period == pytest.approx(1.5, rel=1e-4)


def test_an_observable_whose_crossings_alternate_does_not_lead():
    """``a`` crosses its mean once in one period of the motion and twice in the next (its
    periods 2, 1, 1 by turns: irregular, and its recent mean the longest); ``z`` crosses once a
    period 1.3 (regular). The regular one leads, and the cycle settles on its period."""
    def a(t):
        k = int(t // 2.6)
        s = t - 2.6 * k
        return math.sin(2 * math.pi * s / 2.6) if k % 2 else math.sin(2 * math.pi * s / 1.3)
    d = CycleDetector(tolerance=0.05)
    v = feed(d, np.arange(0.0, 30.0, 0.005), {"a": a, "z": lambda t: math.cos(2 * math.pi * t / 1.3)})[-1]
    assert v.observable == "z" and v.period == pytest.approx(1.3, rel=1e-4)


def test_ringing_long_over_is_steady():
    """Four cycles of ringing (period 1) and then rest for 20 periods: steady at the end, though
    judged while it rang it was a cycle."""
    def ring(t):
        return math.sin(2 * math.pi * t) * (t < 4.5) + 0.1
    d = CycleDetector()
    v = feed(d, np.arange(0.0, 25.0, 0.01), {"x": ring})
    assert v[-1].kind == STEADY
    assert any(w.kind == CYCLE for w in v[:460])


def test_a_change_of_load_starts_again_and_each_stretch_has_its_cycle():
    """Period 1 under the load 1 up to t = 10, then 0.7 under the load 2: two records."""
    d = CycleDetector()
    for t in np.arange(0.0, 20.0, 0.01):
        load, P = (1.0, 1.0) if t < 10.0 else (2.0, 0.7)
        d.observe(t, {"x": math.cos(2 * math.pi * t / P)}, load=(load, 0.0))
    assert [r.period for r in d.records] == [pytest.approx(1.0, rel=1e-5), pytest.approx(0.7, rel=1e-5)]
    assert 0.0 < d.records[0].time < 10.0 < d.records[1].time and d.records[0].last_time < 10.0


def test_the_record_serialises_and_comes_back():
    r = rec_.LimitCycle(time=2.5, period=1.25, amplitudes={"x": 0.5}, cycles=4, settled=True, observable="x",
                        change=1e-4, last_time=3.0, multipliers=[[0.5, 0.0]], stable=True)
    d = r.to_dict(lambda t: {"intensity": 2 * t, "psi": 0.0, "theta": 0.0})
    assert d["kind"] == "limit_cycle" and d["intensity"] == 5.0 and d["last_intensity"] == 6.0
    assert d["amplitudes"] == {"x": 0.5} and d["orbit_period"] is None
    (back,) = rec_.load_events(rec_.dump_events([r]))
    assert back == r and rec_.KINDS["limit_cycle"] is rec_.LimitCycle


def test_the_detector_checks_its_input():
    with pytest.raises(ValueError):
        CycleDetector(tolerance=0.0)
    with pytest.raises(ValueError):
        CycleDetector(settle=3, keep=3)
    d = CycleDetector()
    d.observe(1.0, {"x": 0.0})
    with pytest.raises(ValueError, match="increasing time"):
        d.observe(1.0, {"x": 1.0})


# --------------------------------------------------------------------------- time runs
def run(problem, dt, end, *, scheme="backward_euler", tolerance=1e-4, stop=True):
    """Integrate ``problem`` at the fixed step ``dt`` to ``end`` (or until the cycle settles),
    its detector watching ``c1``, ``c2`` and ``z``; returns (detector, integrator, states)."""
    from photoshell_cli.solvers.kinetic import Integrator
    from photoshell_cli.solvers.linear import make_solver
    from photoshell_cli.solvers.unsymmetric import make_unsymmetric_solver

    f = Integrator(problem, make_unsymmetric_solver("superlu", problem.pattern),
                   options(step=dt, max_step=dt, check_stability=False, newton_tolerance=1e-12), start=0.0,
                   end=end, landings=[0.0, end], mechanical_solver=make_solver("superlu", problem.pattern),
                   scheme=scheme)
    d = CycleDetector(tolerance=tolerance)
    states = []

    def on_step(rec, u):
        d.observe(rec.time, {"c1": u[0], "c2": u[1], "z": u[2]})
        states.append((rec.time, np.array(u)))

    u = f.initial(np.zeros(problem.n), on_step)
    f.run(u, 0.0, 0, on_step, should_stop=lambda: stop and d.settled)
    return d, f, states


DT = 0.1
OMEGA = 1.0


def test_backward_euler_below_its_onset_decays_at_the_focus_rate_and_the_onset_is_its():
    """Small oscillations (|q| = 1e-3) of the discrete focus for mu = -0.1, 0, 0.03 (the
    flow's onset is 0, backward Euler's mu_dt = 0.0501 at dt = 0.1): "decaying" at the rate
    -ln|1 - dt (mu + i omega)| / dt (to 1 %) with the discrete focus' period 2 pi dt /
    arg(1 / (1 - dt (mu + i omega))), and no record; the rates' line through zero is mu_dt."""
    mus, rates = [-0.1, 0.0, 0.03], []
    for mu in mus:
        p = HopfKinetic(mu, omega=OMEGA, start=(1e-3, 0.0))
        d, _, _ = run(p, DT, 45.0, stop=False)
        v = d.verdict
        lam = 1.0 / (1.0 - DT * complex(mu, OMEGA))
        assert v.kind == DECAYING and not d.records
        assert v.growth_rate == pytest.approx(p.run_rate(DT), rel=1e-2, abs=1e-4)
        assert v.period == pytest.approx(2 * math.pi * DT / math.atan2(lam.imag, lam.real), rel=1e-4)
        rates.append(v.growth_rate)
    slope, intercept = np.polyfit(mus, rates, 1)
    onset = HopfKinetic(0.0, omega=OMEGA).run_onset(DT)
    assert -intercept / slope == pytest.approx(onset, abs=2e-3) and onset > 0.05


@pytest.fixture(scope="module")
def euler_cycles():
    """Backward Euler's settled cycles for three mu above its onset (started 5 % outside)."""
    out = {}
    for mu in (0.15, 0.3, 0.6):
        p = HopfKinetic(mu, omega=OMEGA)
        p.start[:2] = (1.05 * p.run_radius(DT), 0.0)
        out[mu] = (p, *run(p, DT, 120.0))
    return out


def test_backward_euler_settles_on_its_circle_with_its_period(euler_cycles):
    """The record's period is 2 pi dt / arcsin(omega dt), its amplitudes 2 r (r^2 = mu -
    mu_dt) for c1 and c2, and z = |c|^2 does not move; the run stopped once settled."""
    for mu, (p, d, f, states) in euler_cycles.items():
        (r,) = d.records
        assert r.settled and r.cycles >= 3 and states[-1][0] == r.time < 120.0
        assert r.period == pytest.approx(p.run_period(DT), rel=1e-5)
        for name in ("c1", "c2"):
            assert r.amplitudes[name] / 2 == pytest.approx(p.run_radius(DT), rel=3e-4)
        assert r.amplitudes["z"] < 1e-4 * p.run_radius(DT) ** 2


def test_backward_euler_amplitude_grows_like_the_square_root_past_its_onset(euler_cycles):
    """log r against log(mu - mu_dt): the slope is 1/2."""
    mus = np.array(sorted(euler_cycles))
    radius = np.array([euler_cycles[mu][1].records[0].amplitudes["c1"] / 2 for mu in mus])
    onset = HopfKinetic(0.0, omega=OMEGA).run_onset(DT)
    assert observed_order(mus - onset, radius) == pytest.approx(0.5, abs=2e-3)


def test_tr_bdf2_cycles_are_the_flows_radius_and_frequency():
    """TR-BDF2 at dt = 0.05 (omega dt = 0.05): r = sqrt(mu) and T = 2 pi / omega to 1e-3 for
    mu = 0.2 and 0.8 (backward Euler's radius is off by 6 % and 2 % there), so the
    amplitude's exponent is 1/2."""
    radius = []
    for mu in (0.2, 0.8):
        p = HopfKinetic(mu, omega=OMEGA, start=(1.05 * math.sqrt(mu), 0.0))
        d, _, _ = run(p, 0.05, 80.0, scheme="tr_bdf2")
        (r,) = d.records
        assert r.period == pytest.approx(2 * math.pi / OMEGA, rel=1e-3)
        assert r.amplitudes["c1"] / 2 == pytest.approx(math.sqrt(mu), rel=1e-3)
        radius.append(r.amplitudes["c1"] / 2)
    assert observed_order([0.2, 0.8], radius) == pytest.approx(0.5, abs=2e-3)


def test_missing_values_and_a_late_observable_do_not_keep_a_cycle_from_settling():
    """x misses every 7th step (None) and y appears only at t = 3: both are cosines of period 1,
    and the cycle settles at it, y's amplitude 2 measured once it has its cycles."""
    d = CycleDetector()
    for i, t in enumerate(np.arange(0.0, 10.0, 0.01)):
        values = {"x": None if i % 7 == 3 else math.cos(2 * math.pi * t)}
        if t >= 3.0:
            values["y"] = math.cos(2 * math.pi * t + 1.0)
        d.observe(t, values)
    v = d.verdict
    assert v.kind == CYCLE and v.period == pytest.approx(1.0, rel=1e-5)
    assert v.amplitudes["x"] == pytest.approx(2.0, rel=1e-3) and v.amplitudes["y"] == pytest.approx(2.0, rel=1e-4)
