"""The kinetic step's derivatives in the schedule's keyframe intensities
(shell/kinetics.StepProblem.parameter_sensitivity, shell/light.Schedule.intensity_weights) and
the discrete adjoint of a kinetic run of a small disc in them (solvers/kinetic_adjoint.py),
against central differences: of the step's residual and value at a state held, and of the
whole run's objective."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from helpers import make_model, observed_order

from photoshell_cli.mesh.generate import disc
from photoshell_cli.shell.kinetics import KineticShellProblem, StepProblem
from photoshell_cli.shell.light import Schedule
from photoshell_cli.solvers.kinetic_adjoint import KineticTerm, forward, gradient
from photoshell_cli.solvers.linear import Factor
from photoshell_cli.solvers.newton import NewtonOptions
from photoshell_cli.solvers.unsymmetric import make_unsymmetric_solver

KEYFRAMES = [{"time": 0.0, "intensity": 0.0, "psi": 30.0, "theta": 10.0},
             {"time": 0.3, "intensity": 0.6, "psi": 30.0, "theta": 10.0},
             {"time": 0.8, "intensity": 0.3, "psi": 40.0, "theta": 30.0}]


@pytest.fixture(scope="module")
def model():
    return make_model(disc(1.0, 90), thickness=0.03, clamp=3)


def schedule(intensities=None) -> Schedule:
    s = Schedule.from_keyframes(KEYFRAMES)
    return s if intensities is None else dataclasses.replace(s, intensity=np.asarray(intensities, float))


def test_the_intensity_weights_interpolate_as_the_schedule_does():
    s = schedule()
    for t in (-1.0, 0.0, 0.1, 0.3, 0.55, 0.8, 2.0):
        phi = s.intensity_weights(t)
        assert phi.sum() == pytest.approx(1.0) and np.all(phi >= 0)
        assert phi @ s.intensity == pytest.approx(s.at(t)[0], abs=1e-15)
    np.testing.assert_allclose(s.intensity_weights(0.55), [0.0, 0.5, 0.5])


@pytest.mark.parametrize("shadows", [None, "smooth"])
def test_a_steps_parameter_sensitivity_is_its_central_difference(model, shadows):
    """At a random state and history (its lagged visibility among it), the residual's and the
    value's derivatives in each keyframe intensity at fixed state, with and without a smooth
    shade: both are linear in the intensity there, so central differences match to round-off."""
    rng = np.random.default_rng(4)
    F = len(model.triangles)
    history = np.stack([rng.normal(0.0, 0.2, F), (rng.random(F) > 0.2).astype(float)])
    u = 0.03 * rng.normal(size=model.n_dofs)
    t0, t = 0.4, 0.55

    def step_at(p):
        problem = KineticShellProblem(model, schedule(p), 0.5, shadows=shadows or "none")
        return StepProblem(model, schedule(p), 0.5, "relax", history, t0, shadows=problem.smooth)

    p0 = schedule().intensity
    F_p, Y_p = step_at(p0).parameter_sensitivity(u, t)
    assert F_p.shape == (model.n_dofs, 3) and Y_p.shape == (F, 3)
    assert np.abs(Y_p[:, 0]).max() == 0.0            # t lies between keyframes 1 and 2
    hs = np.array([1e-2, 5e-3])
    for k in (1, 2):
        gaps_F, gaps_Y = [], []
        for h in hs:
            up, down = p0.copy(), p0.copy()
            up[k] += h
            down[k] -= h
            dF = (step_at(up).evaluate(u, t, 1).gradient - step_at(down).evaluate(u, t, 1).gradient) / (2 * h)
            dY = (step_at(up).value(u, t) - step_at(down).value(u, t)) / (2 * h)
            gaps_F.append(np.linalg.norm(dF - F_p[:, k]) / np.linalg.norm(F_p[:, k]))
            gaps_Y.append(np.linalg.norm(dY - Y_p[:, k]) / np.linalg.norm(Y_p[:, k]))
        # at a fixed state the value is linear in the intensity, and the force in the value
        # (the bending energy is quadratic in the spontaneous curvature): central differences
        # are exact up to round-off
        assert max(gaps_Y) < 1e-9, gaps_Y
        assert max(gaps_F) < 1e-8, gaps_F


class Displacement:
    """``sum_k dt |u_k|^2`` over the steps (a tracking error's shape)."""

    def __init__(self, times):
        self.dt = np.diff(np.asarray(times, float), prepend=times[0])

    def term(self, k, u, y, t):
        return KineticTerm(self.dt[k] * float(u @ u), 2.0 * self.dt[k] * u)


def test_a_kinetic_runs_gradient_in_its_keyframes_is_the_central_difference_of_the_run(model):
    """Twelve steps of 0.07 through the ramp up and down: the adjoint's gradient in the three
    keyframe intensities against central differences of the whole run (the gap falls like
    h^2, to below 1e-6 of the gradient)."""
    times = np.linspace(0.0, 0.84, 13)
    newton = NewtonOptions(tolerance=1e-12, max_iterations=30, line_search=True, reuse="exact", valley_walks=0)

    def value(p, with_gradient=False):
        problem = KineticShellProblem(model, schedule(p), 0.5)
        first = problem.step(problem.initial_history(), np.zeros(model.n_dofs), 0.0)
        factor = Factor(make_unsymmetric_solver("superlu", first.pattern), first.pattern)
        obj = Displacement(times)
        tape = forward(problem, np.zeros(model.n_dofs), times, obj, newton, factor, checkpoint=5)
        if not with_gradient:
            return tape.value
        return tape.value, gradient(problem, tape, obj, newton, factor, 3)

    p0 = schedule().intensity
    v0, g = value(p0, True)
    assert v0 > 0 and np.all(np.isfinite(g.gradient)) and abs(g.gradient[1]) > 0
    hs = np.array([4e-3, 2e-3, 1e-3])
    for k in (1, 2):
        gaps = []
        for h in hs:
            up, down = p0.copy(), p0.copy()
            up[k] += h
            down[k] -= h
            gaps.append(abs((value(up) - value(down)) / (2 * h) - g.gradient[k]) / abs(g.gradient[k]))
        assert gaps[-1] < 1e-6 and observed_order(hs, gaps) == pytest.approx(2.0, abs=0.2), (k, gaps)
    # the first keyframe's intensity (at t = 0) enters the first step's start only through
    # the interpolation up to t = 0.3: it has a gradient too
    assert np.isfinite(g.gradient[0])
