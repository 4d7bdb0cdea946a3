"""The state coupling's force and Jacobian (MODEL.md "The coupling"): the force at fixed
photo-curvature, and its exact Jacobian with the photo-curvature following the state."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import make_model, observed_order

from photoshell_cli.mesh.generate import disc
from photoshell_cli.shell.light import Light

STEPS = np.array([4e-3, 2e-3, 1e-3, 5e-4])


@pytest.fixture(scope="module", params=["isotropic", "director"])
def model(request):
    X, T = mesh = disc(1.0, 150)
    director = None
    if request.param == "director":  # a nematic director turning across the disc
        c = X[T].mean(axis=1)
        a = 0.8 * c[:, 0] + 0.3
        director = np.stack([np.cos(a), np.sin(a), np.zeros(len(a))], 1)
    return make_model(mesh, thickness=0.02, clamp=3, director=director)


def _state(model, seed=1):
    """A smooth curled state, far from flat (the light's m . n varies over the faces)."""
    X = model.vertices[model.free_vertices]
    rng = np.random.default_rng(seed)
    r2 = (X[:, :2] ** 2).sum(axis=1)
    U = np.stack([-0.05 * X[:, 0] * r2, -0.03 * X[:, 1] * r2, 0.3 * r2 + 0.1 * X[:, 0] * X[:, 1]], 1)
    return U.ravel() + 1e-3 * rng.normal(size=U.size)


LIGHT = Light.of(0.7, 35.0, 20.0)


def test_the_force_is_the_energys_gradient_at_the_photo_curvature_held_fixed(model):
    u = _state(model)
    F = model.evaluate(u, LIGHT, 1, frozen=True).gradient
    c = model.photo_factor(u, LIGHT)                       # kappa = c K0 per face, at this state
    held = Light(LIGHT.intensity, LIGHT.direction, weight=np.zeros(len(c)), offset=c)
    g = model.evaluate(u, held, 1).gradient                # the energy at that kappa, kappa fixed
    np.testing.assert_allclose(F, g, rtol=0, atol=1e-12 * np.abs(g).max())
    # and it is not the energy coupling's gradient: that one has the torque toward the lamp
    ge = model.evaluate(u, LIGHT, 1).gradient
    assert np.abs(ge - F).max() > 1e-5 * np.abs(g).max()


def test_the_jacobian_is_the_forces_derivative_to_second_order(model):
    u = _state(model)
    J = model.hessian_matrix(model.evaluate(u, LIGHT, 2, frozen=True).hessian)
    rng = np.random.default_rng(3)
    v = rng.normal(size=u.size)
    v /= np.linalg.norm(v)
    exact = J @ v

    def force(x):
        return model.evaluate(x, LIGHT, 1, frozen=True).gradient

    errors = np.array([np.linalg.norm((force(u + h * v) - force(u - h * v)) / (2 * h) - exact) for h in STEPS])
    assert observed_order(STEPS, errors) == pytest.approx(2.0, abs=0.25)
    assert errors[-1] < 1e-5 * np.linalg.norm(exact)
    # not symmetric: the light's curvature follows the normals in one factor only
    assert abs(J - J.T).max() > 1e-6 * abs(J).max()


def test_without_light_the_coupling_changes_nothing(model):
    u = _state(model)
    a = model.evaluate(u, Light.of(0.0), 2, frozen=True)
    b = model.evaluate(u, Light.of(0.0), 2)
    np.testing.assert_array_equal(a.gradient, b.gradient)
    np.testing.assert_allclose(a.hessian, b.hessian, rtol=0, atol=1e-14 * np.abs(b.hessian).max())


def test_newton_on_the_jacobian_follows_the_state_coupled_equilibria():
    """The light ramped from 0 to 1 in ten steps (psi = 30): Newton on the exact Jacobian with
    a non-symmetric factorisation converges at every step, quadratically at the end. The
    energy coupling's equilibrium at I = 1 is not one of them: the force at fixed
    photo-curvature there is the torque's (MODEL.md measures 8.3e-4 on the 1000-vertex disc
    at I = 0.5; this disc is thicker, its torque larger)."""
    from photoshell_cli.shell.light import Schedule
    from photoshell_cli.shell.problem import ShellProblem, StateShellProblem
    from photoshell_cli.solvers.linear import Factor, make_solver
    from photoshell_cli.solvers.newton import NewtonOptions, minimize, solve
    from photoshell_cli.solvers.unsymmetric import make_unsymmetric_solver

    model = make_model(disc(1.0, 150), thickness=0.02, clamp=3)
    sched = Schedule.from_keyframes([{"time": 0.0, "intensity": 0.0, "psi": 30.0, "theta": 0.0},
                                     {"time": 1.0, "intensity": 1.0, "psi": 30.0, "theta": 0.0}])
    opts = NewtonOptions(tolerance=1e-10, max_iterations=30, line_search=True, reuse="exact", valley_walks=0)
    state = StateShellProblem(model, sched)
    assert not state.potential and ShellProblem.potential
    factor = Factor(make_unsymmetric_solver("superlu", state.pattern), state.pattern)
    u = np.zeros(state.n)
    negative = {}
    for t in np.linspace(0.1, 1.0, 10):
        r = solve(state, u, float(t), factor, opts)
        assert r.converged and r.residual <= 1e-10, (t, r.reason)
        assert r.iterations <= 12
        u = r.u
        H = model.hessian_matrix(state.mechanical_hessian(u, float(t))).toarray()
        negative[round(float(t), 1)] = int(np.sum(np.linalg.eigvalsh(H) < 0.0))
    # the symmetric bowl is stable at fixed photo-curvature at first; past its buckling (a
    # double eigenvalue of the isotropic disc) two modes are unstable, which Newton on F does
    # not see (it follows the symmetric branch): the stability analysis must
    assert negative[0.1] == negative[0.2] == 0 and negative[1.0] == 2
    res = [h[2] for h in r.history]
    # quadratic at the end: the residual about squares (its constant is the curvature's
    # over the Jacobian's scale), and each step's ratio falls
    assert res[-1] <= 1e4 * res[-2] ** 2 and res[-1] / res[-2] < res[-2] / res[-3]
    energy = ShellProblem(model, sched)
    e = minimize(energy, u, 1.0, Factor(make_solver("superlu", energy.pattern), energy.pattern),
                 NewtonOptions(tolerance=1e-10, max_iterations=60, line_search=True, reuse="exact", valley_walks=0))
    assert e.converged and state.evaluate(e.u, 1.0, 1).residual > 1e-4
    # the mechanical Hessian is the derivative of the force with the photo-curvature held
    held = state.held_light(u, 1.0)
    H = model.hessian_matrix(state.mechanical_hessian(u, 1.0))
    assert abs(H - H.T).max() <= 1e-12 * abs(H).max()
    v = np.random.default_rng(5).normal(size=u.size)
    exact = H @ v

    def error(h):
        fd = (model.evaluate(u + h * v, held, 1).gradient - model.evaluate(u - h * v, held, 1).gradient) / (2 * h)
        return float(np.linalg.norm(fd - exact))

    errors = np.array([error(h) for h in STEPS * 0.1])
    assert observed_order(STEPS, errors) == pytest.approx(2.0, abs=0.25)
    assert errors[-1] < 1e-6 * np.linalg.norm(exact)
