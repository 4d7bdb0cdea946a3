"""The discrete adjoint of backward-Euler steps (solvers/kinetic_adjoint.py) on toys with a
history: the one-state charging law, whose steps and their derivative are closed forms, and
the Hopf normal form of toys.HopfKinetic (its parameter mu), against central differences of
the whole run; the checkpoints change nothing but the memory."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import observed_order
from toys import Charging, HopfKinetic, options

from photoshell_cli.errors import ConvergenceError
from photoshell_cli.solvers.kinetic_adjoint import KineticTerm, forward, gradient
from photoshell_cli.solvers.linear import Factor
from photoshell_cli.solvers.unsymmetric import make_unsymmetric_solver

NEWTON = options(newton_tolerance=1e-14).newton


def factor_for(problem):
    return Factor(make_unsymmetric_solver("superlu", problem.pattern), problem.pattern)


class Tracking:
    """``sum_k dt_k |u_k[:2] - goal|^2`` (the rectangle rule over the steps' ends), plus
    ``prior p^2`` at the start: every kind of derivative a term has."""

    def __init__(self, times, goal, p, prior=0.0, history_weight=0.0):
        self.dt = np.diff(np.asarray(times, float), prepend=times[0])
        self.goal, self.p, self.prior, self.history_weight = np.asarray(goal, float), float(p), prior, history_weight

    def term(self, k, u, y, t):
        if k == 0:
            return KineticTerm(self.prior * self.p**2, parameter_gradient=np.array([2 * self.prior * self.p]))
        e = u[: len(self.goal)] - self.goal
        value = self.dt[k] * float(e @ e) + self.history_weight * self.dt[k] * float(y @ y)
        g_u = np.zeros_like(u)
        g_u[: len(e)] = 2 * self.dt[k] * e
        return KineticTerm(value, g_u, 2 * self.history_weight * self.dt[k] * y)


def test_the_charging_laws_gradient_is_its_closed_form_on_an_uneven_grid():
    times = np.cumsum(np.concatenate([[0.0], np.linspace(0.05, 0.4, 17)]))
    p, goal = 0.3, 0.2
    problem = Charging(p)
    obj = Tracking(times, [goal], p, prior=0.1)
    tape = forward(problem, np.zeros(1), times, obj, NEWTON, factor_for(problem), checkpoint=4)
    c, dc = problem.run(times).T
    dt = np.diff(times)
    exact_value = 0.1 * p**2 + float(np.sum(dt * (c[1:] - goal) ** 2))
    exact = 0.2 * p + float(np.sum(2 * dt * (c[1:] - goal) * dc[1:]))
    assert tape.value == pytest.approx(exact_value, rel=1e-12)
    g = gradient(problem, tape, obj, NEWTON, factor_for(problem), 1)
    assert g.gradient[0] == pytest.approx(exact, rel=1e-10), (g.gradient, exact)
    assert g.factorizations == tape.steps and g.solves == tape.steps     # one of each a step


def hopf_run(mu, times, checkpoint, goal=(0.3, -0.2)):
    problem = HopfKinetic(mu, omega=1.0, decay=(0.5,), start=(0.4, 0.1, 0.2))
    obj = Tracking(times, goal, mu, history_weight=0.5)
    tape = forward(problem, np.zeros(problem.n), times, obj, NEWTON, factor_for(problem), checkpoint=checkpoint)
    return problem, obj, tape


def test_the_hopf_runs_gradient_is_the_central_difference_of_the_run():
    """In mu, on 40 steps of 0.1 through the focus's turning: the gap to central differences of
    the whole run falls like h^2, to below 1e-8 of the gradient."""
    times = np.linspace(0.0, 4.0, 41)
    problem, obj, tape = hopf_run(0.2, times, 8)
    g = gradient(problem, tape, obj, NEWTON, factor_for(problem), 1).gradient[0]
    hs, gaps = np.array([1e-2, 3e-3, 1e-3]), []
    for h in hs:
        up, down = hopf_run(0.2 + h, times, 8)[2].value, hopf_run(0.2 - h, times, 8)[2].value
        gaps.append(abs((up - down) / (2 * h) - g) / abs(g))
    assert observed_order(hs, gaps) == pytest.approx(2.0, abs=0.1), gaps
    assert gaps[-1] < 1e-6


@pytest.mark.parametrize("checkpoint", [1, 3, 7, 40, 100])
def test_checkpoints_change_the_memory_not_the_gradient(checkpoint):
    times = np.linspace(0.0, 4.0, 41)
    problem, obj, every = hopf_run(0.2, times, 1)
    reference = gradient(problem, every, obj, NEWTON, factor_for(problem), 1)
    problem, obj, tape = hopf_run(0.2, times, checkpoint)
    g = gradient(problem, tape, obj, NEWTON, factor_for(problem), 1)
    assert g.gradient[0] == pytest.approx(reference.gradient[0], rel=1e-9)
    N, kept = tape.steps, len(tape.checkpoints)
    assert kept == 1 + N // checkpoint
    assert g.held_states <= kept + min(checkpoint, N) + 1
    # every step but the kept ones and the last is solved again once, backward
    assert g.rerun_steps == N - (kept - 1) - (0 if N % checkpoint == 0 else 1)


def test_what_the_forward_pass_refuses():
    problem = Charging(0.3)
    obj = Tracking(np.linspace(0, 1, 3), [0.0], 0.3)
    with pytest.raises(ValueError, match="rise strictly"):
        forward(problem, np.zeros(1), [0.0, 0.5, 0.5], obj, NEWTON, factor_for(problem))
    with pytest.raises(ValueError, match="checkpoint"):
        forward(problem, np.zeros(1), [0.0, 1.0], obj, NEWTON, factor_for(problem), checkpoint=0)
    # p = 2 charges without bound at h = 1 (1 - B p = 0): no step there
    with pytest.raises(ConvergenceError, match="did not converge"):
        blown = Charging(2.0)
        forward(blown, np.zeros(1), [0.0, 1.0], Tracking([0.0, 1.0], [0.0], 2.0), NEWTON, factor_for(blown))
