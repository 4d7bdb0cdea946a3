"""The time integrator (solvers/kinetic.py) on problems with a history and exact answers.

:class:`Relaxing`: one unknown x and a scalar history c; each step minimises
``E(x) = x^4/4 - (c1(x)) x^2/2 + (y - c1)^2/2`` with backward Euler's
``c1 = (c0 + h)/(1 + h)`` (``tau dc/dt = 1 - c``, independent of the state). So
``c_n = 1 - (1 + h)^-n`` exactly, ``y = c``, and ``x = 0`` is unstable as soon as
c > 0: the integrator must leave it (a snap) for ``x = +-sqrt(c)``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.sparse as sp
from helpers import observed_order
from toys import Toy, options

from photoshell_cli.solvers.linear import make_solver


class Step(Toy):
    """The minimisation of one step from ``c0`` at ``t0`` (load parameter: the end time)."""

    n = 2

    def __init__(self, c0, t0, tau):
        self.c0, self.t0, self.tau = c0, t0, tau
        super().__init__()

    def c1(self, t):
        h = (t - self.t0) / self.tau
        return (self.c0 + h) / (1 + h)

    def energy(self, u, t):
        x, y = u
        c = self.c1(t)
        return x**4 / 4 - c * x**2 / 2 + (y - c) ** 2 / 2

    def gradient(self, u, t):
        x, y = u
        c = self.c1(t)
        return np.array([x**3 - c * x, y - c])

    def hessian(self, u, t):
        x, _ = u
        return np.array([[3 * x**2 - self.c1(t), 0.0], [0.0, 1.0]])


class _History:
    """Two unknowns and a one-number history starting at 0 (the history protocol's rest)."""

    n = 2
    size = 1.0

    def __init__(self, tau=1.0):
        self.tau = tau
        self.pattern = sp.csr_matrix(np.ones((2, 2)))
        self.mass = np.ones(2)

    def initial_history(self):
        return np.array([0.0])


class Relaxing(_History):

    def step(self, history, u0, t0):
        return Step(float(history[0]), t0, self.tau)

    def advance(self, step, u1, t1):
        return np.array([step.c1(t1)])


def integrate(problem, end, step, *, stop_after=None, state=None):
    from photoshell_cli.solvers.kinetic import Integrator

    f = Integrator(problem, make_solver("superlu", problem.pattern), options(step=step, max_step=step),
                   start=0.0, end=end, landings=[0.0, end])
    records, states = [], []

    def on_step(rec, u):
        records.append(rec)
        states.append(np.array(u))

    if state is None:
        u = f.initial(np.array([0.0, 0.0]), on_step)
        t, index = 0.0, 0
    else:
        u, t = f.restore(state)
        index = state["index"]
    count = {"n": 0}

    def should_stop():
        count["n"] += 1
        return stop_after is not None and count["n"] > stop_after

    status = f.run(u, t, index, on_step, should_stop)
    return f, records, states, status


def test_backward_euler_history_and_the_escape_from_the_unstable_state():
    h = 0.1
    f, records, states, status = integrate(Relaxing(), 2.0, h)
    assert status == "complete" and records[-1].time == pytest.approx(2.0)
    for rec, u in zip(records, states):
        n = round(rec.time / h)
        c = 1 - (1 + h) ** (-n)
        assert rec.time == pytest.approx(n * h)
        np.testing.assert_allclose(u[1], c, rtol=1e-9, atol=1e-12)
        if n:
            assert abs(u[0]) == pytest.approx(np.sqrt(c), rel=1e-6)  # left x = 0 for the minimum
            assert rec.stable and rec.path == "time"
    assert f.history[0] == pytest.approx(1 - (1 + h) ** (-20))
    snaps = [e for e in f.events if e.kind == "snap"]
    assert snaps and snaps[0].time == pytest.approx(h) and snaps[0].energy_released > 0


def test_resume_from_the_state_continues_identically():
    full = integrate(Relaxing(), 1.0, 0.1)
    f, records, states, status = integrate(Relaxing(), 1.0, 0.1, stop_after=4)
    assert status == "interrupted"
    state = dict(f.state_arrays())
    state["index"] = records[-1].index
    g, rest, rest_states, status = integrate(Relaxing(), 1.0, 0.1, state=state)
    assert status == "complete"
    assert [r.time for r in records + rest] == [r.time for r in full[1]]
    for a, b in zip(states + rest_states, full[2]):
        np.testing.assert_array_equal(a, b)
    assert [e.kind for e in g.events] == [e.kind for e in full[0].events]


# --------------------------------------------------------------------------- TR-BDF2
class RateStep(Toy):
    """A step (or a stage) of ``tau dy/dt = g(t) - y`` (``g`` the forcing, independent of the
    state): the minimisation of ``(x - y1)^2/2 + z^2/2``, so ``x = y1``. As a step, backward
    Euler from ``y0`` at ``t0``; as a stage (``known``, ``weight``), ``y = known + weight dy/dt``."""

    n = 2

    def __init__(self, y0, t0, tau, forcing, known=None, weight=None):
        self.y0, self.t0, self.tau, self.forcing = y0, t0, tau, forcing
        self.known, self.weight = known, weight
        super().__init__()

    def y1(self, t):
        if self.weight is None:
            h, known = (t - self.t0) / self.tau, self.y0
        else:
            h, known = self.weight / self.tau, self.known[0]
        return (known + h * self.forcing(t)) / (1 + h)

    def energy(self, u, t):
        return (u[0] - self.y1(t)) ** 2 / 2 + u[1] ** 2 / 2

    def gradient(self, u, t):
        return np.array([u[0] - self.y1(t), u[1]])

    def hessian(self, u, t):
        return np.eye(2)

    # the TR-BDF2 protocol (solvers/kinetic.py)
    @property
    def state(self):
        return np.array([self.y0])

    def rate(self, y, u, t):
        return (self.forcing(t) - y) / self.tau

    def stage(self, known, weight):
        return RateStep(self.y0, self.t0, self.tau, self.forcing, known, weight)

    def value(self, u, t):
        return np.array([self.y1(t)])


class Forced(_History):
    """``tau dy/dt = g(t) - y`` from ``y = 0`` (the history is ``[y]``)."""

    state_scale = 1.0

    def __init__(self, forcing=lambda t: 1.0, tau=1.0):
        super().__init__(tau)
        self.forcing = forcing

    def step(self, history, u0, t0):
        return RateStep(float(history[0]), t0, self.tau, self.forcing)

    def advance(self, step, u1, t1):
        return np.array([step.y1(t1)])


def tr_bdf2(problem, end, step, *, tolerance=None, max_step=None, landings=(), stop_after=None, state=None):
    """Integrate ``problem`` with TR-BDF2 (fixed steps of ``step`` without a tolerance)."""
    from photoshell_cli.solvers.kinetic import Integrator

    f = Integrator(problem, make_solver("superlu", problem.pattern),
                   options(step=step, max_step=max_step or step, check_stability=False), start=0.0, end=end,
                   landings=[0.0, *landings, end], scheme="tr_bdf2", tolerance=tolerance)
    records, states = [], []

    def on_step(rec, u):
        records.append(rec)
        states.append(np.array(u))

    if state is None:
        u, t, index = f.initial(np.zeros(2), on_step), 0.0, 0
    else:
        (u, t), index = f.restore(state), state["index"]
    count = {"n": 0}

    def should_stop():
        count["n"] += 1
        return stop_after is not None and count["n"] > stop_after

    return f, records, states, f.run(u, t, index, on_step, should_stop)


def test_tr_bdf2_error_estimate_is_the_local_error_on_y_prime_minus_y():
    """One step of y' = -y from y = 1: the embedded estimate is y(h) - y1 to leading order
    (their ratio -> 1 like h), on the coefficients alone and through the integrator (whose
    record holds |estimate| / scale of the step from y = 0 under tau y' = 1 - y: the same
    error, scale 1)."""
    from photoshell_cli.solvers.kinetic import BDF2_NEW, BDF2_OLD, BDF2_WEIGHT, GAMMA, error_estimate

    hs = np.array([0.2, 0.1, 0.05, 0.025])
    gaps = []
    for h in hs:
        f0 = -1.0
        y_mid = (1.0 + 0.5 * GAMMA * h * f0) / (1 + 0.5 * GAMMA * h)
        y1 = (BDF2_NEW * y_mid - BDF2_OLD) / (1 + BDF2_WEIGHT * h)
        est = error_estimate(f0, -y_mid, -y1, h)
        true = math.exp(-h) - y1
        assert abs(true) > 1e-7
        gaps.append(abs(est / true - 1))
        _, records, states, _ = tr_bdf2(Forced(), h, h)
        assert records[1].error_estimate == pytest.approx(abs(est), rel=1e-9)
        assert abs((1 - math.exp(-h)) - states[1][0]) == pytest.approx(abs(true), rel=1e-9)
    assert gaps[0] < 0.1 and 0.9 < observed_order(hs, np.array(gaps)) < 1.1


def test_tr_bdf2_at_fixed_steps_is_second_order():
    """tau y' = 1 - y to t = tau at dt = 0.2, 0.1, 0.05: the error falls like dt^2, and
    it is below backward Euler's at the same step by far."""
    steps = np.array([0.2, 0.1, 0.05])
    errors = []
    for dt in steps:
        f, records, states, status = tr_bdf2(Forced(), 1.0, dt)
        assert status == "complete" and len(records) == round(1 / dt) + 1
        assert all(r.scheme == "tr_bdf2" and r.rejected_steps == 0 for r in records[1:])
        errors.append(abs(f.history[0] - (1 - math.exp(-1.0))))
    assert 1.9 < observed_order(steps, np.array(errors)) < 2.1
    assert errors[-1] < 1e-2 * abs((1 - 1.05 ** -20) - (1 - math.exp(-1.0)))


def test_the_error_control_rejects_a_step_over_a_jump_and_retries_it_smaller():
    """The forcing jumps from 0 to 1 at t = 1.03 (not a landing point): a try that crosses
    it is rejected and retried smaller, down to steps of a few thousandths across the jump
    (before it the steps grew to the largest); every accepted step's error is within the
    tolerance, and the run ends near the exact 1 - exp(-(2 - 1.03))."""
    tol = 1e-4
    f, records, states, status = tr_bdf2(Forced(lambda t: float(t >= 1.03)), 2.0, 0.05, tolerance=tol,
                                         max_step=1.0)
    assert status == "complete"
    times = np.array([r.time for r in records])
    sizes = np.diff(times)
    rejected = [r for r in records if r.rejected_steps]
    assert rejected and all(r.time < 1.1 for r in rejected)  # only tries that met the jump
    across = int(np.searchsorted(times, 1.03))  # the step that ends past the jump
    assert records[across].rejected_steps > 0 and sizes[across - 1] < 0.01
    assert max(sizes[times[:-1] < 1.0]) >= 0.19  # it had grown (a try of 1.0 over the jump failed)
    assert all(r.error_estimate <= tol for r in records[1:])
    assert f.history[0] == pytest.approx(1 - math.exp(-(2 - 1.03)), abs=2e-3)


def test_the_error_falls_with_the_tolerance_and_a_landing_restarts_small():
    """Adaptive TR-BDF2 on tau y' = 1 - y to t = 3 (a landing point at 1.5): a smaller
    tolerance gives a smaller error; after the landing point the step starts at ``step``."""
    errors = []
    for tol in (1e-3, 1e-5):
        f, records, _, status = tr_bdf2(Forced(), 3.0, 0.05, tolerance=tol, max_step=1.0, landings=[1.5])
        assert status == "complete"
        errors.append(abs(f.history[0] - (1 - math.exp(-3.0))))
        times = [r.time for r in records]
        k = times.index(1.5)
        assert times[k + 1] - 1.5 == pytest.approx(0.05) and max(np.diff(times[:k + 1])) > 0.08
    assert errors[1] < 0.1 * errors[0]


def test_tr_bdf2_resume_from_the_state_continues_identically():
    full = tr_bdf2(Forced(), 3.0, 0.05, tolerance=1e-4, max_step=1.0)
    f, records, states, status = tr_bdf2(Forced(), 3.0, 0.05, tolerance=1e-4, max_step=1.0, stop_after=4)
    assert status == "interrupted"
    state = dict(f.state_arrays())
    state["index"] = records[-1].index
    g, rest, rest_states, status = tr_bdf2(Forced(), 3.0, 0.05, tolerance=1e-4, max_step=1.0, state=state)
    assert status == "complete"
    assert [r.time for r in records + rest] == [r.time for r in full[1]]
    assert [r.error_estimate for r in records + rest] == [r.error_estimate for r in full[1]]
    for a, b in zip(states + rest_states, full[2]):
        np.testing.assert_array_equal(a, b)


def test_the_integrator_checks_its_scheme():
    from photoshell_cli.solvers.kinetic import Integrator

    p = Forced()
    for kw in ({"scheme": "rk4"}, {"scheme": "backward_euler", "tolerance": 1e-4},
               {"scheme": "tr_bdf2", "tolerance": 0.0}):
        with pytest.raises(ValueError):
            Integrator(p, make_solver("superlu", p.pattern), options(), start=0.0, end=1.0, **kw)


# --------------------------------------------------------------------------- a fold
class FoldStep(Step):
    """A non-potential step: ``F = dE/du (u; c1)`` of ``E(x, z; c) = x^4/4 - x^2/2 - c x + z^2/2``
    with :class:`Step`'s backward-Euler ``c1`` (``tau dc/dt = 1 - c``, the state's own rate
    independent of ``u``); ``B`` is ``E``'s Hessian, and ``held`` the energy at ``c1``."""

    potential = False

    def energy(self, u, t):
        x, z = u
        return x**4 / 4 - x**2 / 2 - self.c1(t) * x + z**2 / 2

    def gradient(self, u, t):
        x, z = u
        return np.array([x**3 - x - self.c1(t), z])

    def hessian(self, u, t):
        return np.array([[3 * u[0] ** 2 - 1.0, 0.0], [0.0, 1.0]])

    def relaxation(self, u, t):
        return self.hessian(u, t).ravel()

    def held(self, u, t):
        held = FoldStep(self.c0, self.t0, self.tau)
        held.potential = True
        c = self.c1(t)
        held.c1 = lambda t_: c
        return held


class Folding(_History):
    """The left well's equilibrium, ``x^3 - x = c``, ends at the fold ``c_f = 2 / (3 sqrt 3)``
    (``x = -1/sqrt 3``); past it the sheet's only equilibrium is the right well's."""

    potential = False

    def step(self, history, u0, t0):
        return FoldStep(float(history[0]), t0, self.tau)

    def advance(self, step, u1, t1):
        return np.array([step.c1(t1)])


def test_past_a_fold_of_the_mechanical_equilibrium_the_step_snaps_to_the_next_minimum():
    """No step past the fold has a zero near the left well: the held energy's descent lands in
    the right well at the first step with ``c_n > c_f`` (a snap, not a creep of ever smaller
    steps toward the fold), on the right root of ``x^3 - x = c_n``; before it every step sits
    on the left root."""
    from photoshell_cli.solvers.kinetic import Integrator

    h = 0.05
    problem = Folding()
    f = Integrator(problem, make_solver("superlu", problem.pattern), options(step=h, max_step=h),
                   start=0.0, end=1.0, landings=[0.0, 1.0], mechanical_solver=make_solver("superlu", problem.pattern))
    records, states = [], []
    u = f.initial(np.array([-1.0, 0.0]), lambda rec, x: (records.append(rec), states.append(np.array(x))))
    assert f.run(u, 0.0, 0, lambda rec, x: (records.append(rec), states.append(np.array(x)))) == "complete"
    c_f = 2.0 / (3.0 * math.sqrt(3.0))
    n_f = next(n for n in range(1, 40) if 1 - (1 + h) ** (-n) > c_f)
    snaps = [e for e in f.events if e.kind == "snap"]
    assert len(snaps) == 1 and snaps[0].time == pytest.approx(n_f * h) and snaps[0].how == "held minimisation"
    for rec, x in zip(records, states):
        c = 1 - (1 + h) ** (-round(rec.time / h))
        roots = np.sort(np.roots([1.0, 0.0, -1.0, -c]).real[np.abs(np.roots([1.0, 0.0, -1.0, -c]).imag) < 1e-9])
        expected = roots[0] if rec.time < n_f * h - 1e-12 else roots[-1]
        assert x[0] == pytest.approx(expected, abs=1e-8)
    assert len(records) == round(1.0 / h) + 1        # no creep: every step at the fixed size
