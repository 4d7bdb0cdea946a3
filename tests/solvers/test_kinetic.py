"""The time integrator (solvers/kinetic.py) on problems with a history and exact answers.

:class:`Relaxing`: one unknown x and a scalar history c; each step minimises
``E(x) = x^4/4 - (c1(x)) x^2/2 + (y - c1)^2/2`` with backward Euler's
``c1 = (c0 + h)/(1 + h)`` (``tau dc/dt = 1 - c``, independent of the state). So
``c_n = 1 - (1 + h)^-n`` exactly, ``y = c``, and ``x = 0`` is unstable as soon as
c > 0: the integrator must leave it (a snap) for ``x = +-sqrt(c)``.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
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


class Relaxing:
    def __init__(self, tau=1.0):
        self.tau = tau
        self.n = 2
        self.pattern = sp.csr_matrix(np.ones((2, 2)))
        self.mass = np.ones(2)
        self.size = 1.0

    def initial_history(self):
        return np.array([0.0])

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
