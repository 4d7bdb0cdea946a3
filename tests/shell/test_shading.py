"""Smooth self-shadowing under the state coupling (photoshell_cli/shell/shading.py): the
force's exact Jacobian and load derivative with the visibility following the state."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import observed_order

from photoshell_cli.mesh.generate import rectangle
from photoshell_cli.shell.light import Light, Schedule
from photoshell_cli.shell.model import ShellModel
from photoshell_cli.shell.problem import StateShellProblem
from photoshell_cli.shell.shading import SmoothShadows
from photoshell_cli.solvers.problem import hessian_matrix

STEPS = np.array([4e-5, 2e-5, 1e-5])


@pytest.fixture(scope="module")
def strip():
    """A strip 4 x 0.5 clamped at its left end, with a hump: ``z = 0.6 sin^2(pi x / 2)`` over
    ``x in [1, 3]`` (reference x from 0 to 4)."""
    X, T = rectangle(4.0, 0.5, 700)
    X = np.c_[X, np.zeros(len(X))] if X.shape[1] == 2 else X.copy()
    X[:, 0] -= X[:, 0].min()
    clamped = X[:, 0] < 0.05
    model = ShellModel(X, T, 0.02, 1.0, 0.3, clamped)
    free = model.vertices[model.free_vertices]
    x = free[:, 0]
    U = np.zeros((len(free), 3))
    hump = (x > 1.0) & (x < 3.0)
    U[hump, 2] = 0.6 * np.sin(math.pi * (x[hump] - 1.0) / 2.0) ** 2
    rng = np.random.default_rng(0)
    u = U.ravel() + 1e-4 * rng.standard_normal(U.size)
    return model, u


def _problem(model, psi=(65.0, 65.0), width=3.0):
    schedule = Schedule.from_keyframes([{"time": 0.0, "intensity": 0.8, "psi": psi[0], "theta": 0.0},
                                        {"time": 1.0, "intensity": 0.8, "psi": psi[1], "theta": 0.0}])
    return StateShellProblem(model, schedule, None, SmoothShadows(model, width))


def test_the_hump_casts_a_shadow_with_a_penumbra(strip):
    model, u = strip
    p = _problem(model)
    vis = p.shadows.visibility(u, p.light(0.5))
    c = model.positions(u)[model.triangles].mean(axis=1)
    lee = (c[:, 0] > 3.1) & (vis.v < 0.5)
    assert lee.sum() > 20                       # the flat strip behind the hump lies in shade
    assert len(vis.penumbra) > 10               # and the shade's edge is a resolved step
    ev = p.evaluate(u, 0.5, 2)
    assert ev.low_rank is not None and ev.low_rank[0].shape[1] == len(vis.penumbra)


def test_the_jacobian_with_the_shade_is_the_forces_derivative_to_second_order(strip):
    model, u = strip
    p = _problem(model)
    ev = p.evaluate(u, 0.5, 2)
    U, V = ev.low_rank
    A = hessian_matrix(p, ev.hessian)
    rng = np.random.default_rng(4)
    d = rng.standard_normal(u.size)
    d /= np.linalg.norm(d)
    exact = A @ d + U @ (V.T @ d)

    def force(x):
        return p.evaluate(x, 0.5, 1).gradient

    fd = [(force(u + h * d) - force(u - h * d)) / (2 * h) for h in STEPS]
    errors = np.array([np.linalg.norm(f - exact) for f in fd])
    assert observed_order(STEPS, errors) == pytest.approx(2.0, abs=0.3), errors
    assert errors[-1] < 1e-6 * np.linalg.norm(exact)
    # the shade's part is not negligible: without it the difference is far off
    assert np.linalg.norm(fd[-1] - A @ d) > 1e3 * errors[-1]


def test_the_photo_force_columns_are_the_forces_derivative_by_each_faces_factor(strip):
    model, u = strip
    light = Light.of(0.8, 65.0, 0.0)
    c = model.photo_factor(u, light)
    faces = np.array([3, 50, 51, 200, 400, len(model.triangles) - 1])
    cols = model.photo_force(u, faces).toarray()
    for j, f in enumerate(faces):
        e = np.zeros_like(c)
        e[f] = 1e-3
        def force(offset):
            return model.evaluate(u, Light(light.intensity, light.direction, weight=np.zeros_like(c),
                                           offset=offset), 1).gradient
        diff = (force(c + e) - force(c - e)) / 2e-3   # affine in c: exact to round-off
        np.testing.assert_allclose(cols[:, j], diff, rtol=0, atol=1e-9 * np.abs(diff).max())
        assert np.count_nonzero(cols[:, j]) > 0


def test_the_load_derivative_sees_the_shade_turn_with_the_lamp(strip):
    """Where no face's crossings change over the differences (v is smooth there; across a
    change of covering face its derivative has a kink, the planes being piecewise)."""
    model, u = strip
    p = _problem(model, psi=(60.0, 70.0))
    steps = np.array([1e-3, 5e-4, 2.5e-4])
    X = model.positions(u)

    def crossings(t, faces):
        return p.shadows.visibility(u, p.light(t)).shade[faces]

    def smooth_at(t):
        faces = p.shadows.visibility(u, p.light(t)).penumbra
        return len(faces) > 5 and all(np.array_equal(crossings(t + s * h, faces), crossings(t, faces))
                                      for h in steps for s in (-1, 1))

    t = next(t for t in np.linspace(0.3, 0.7, 81) if smooth_at(t))
    assert X.shape[0] > 0
    exact = p.load_derivative(u, t)
    plain = StateShellProblem(model, p.schedule)._load_derivative(u, t, frozen=True)
    errors = []
    for h in steps:
        fd = (p.evaluate(u, t + h, 1).gradient - p.evaluate(u, t - h, 1).gradient) / (2 * h)
        errors.append(np.linalg.norm(fd - exact))
    assert errors[-1] < 1e-3 * np.linalg.norm(exact), errors     # and falling like h^2:
    assert observed_order(steps, np.array(errors)) == pytest.approx(2.0, abs=0.3)
    assert np.linalg.norm(exact - plain) > 1e-3 * np.linalg.norm(exact)   # the shade's part counts


def test_a_sheet_that_shades_nothing_is_the_unshaded_problem(strip):
    model, _ = strip
    u = np.zeros(model.n_dofs)
    shaded, plain = _problem(model), StateShellProblem(model, _problem(model).schedule)
    a, b = shaded.evaluate(u, 0.5, 2), plain.evaluate(u, 0.5, 2)
    assert a.low_rank is None
    np.testing.assert_array_equal(a.gradient, b.gradient)
    np.testing.assert_array_equal(a.hessian, b.hessian)


@pytest.mark.parametrize("shade", [False, True])
def test_the_jacobian_is_the_relaxation_plus_the_coupling_through_the_state(strip, shade):
    """``J = B + P Q`` exactly (``B`` the mechanical Hessian at the photo-curvature held,
    ``P = dF/dc``, ``Q = dc/du``): what the growth rates' reduced eigenproblem rests on."""
    model, u = strip
    p = _problem(model) if shade else StateShellProblem(model, _problem(model).schedule)
    ev = p.evaluate(u, 0.5, 2)
    J = hessian_matrix(p, ev.hessian).toarray()
    if ev.low_rank is not None:
        J += ev.low_rank[0] @ ev.low_rank[1].T
    P, Q = p.coupling(u, 0.5)
    B = hessian_matrix(p, p.relaxation(u, 0.5)).toarray()
    rebuilt = B + (P @ Q).toarray()
    assert np.abs(J - B).max() > 1e-3 * np.abs(J).max()       # the coupling is not negligible
    np.testing.assert_allclose(rebuilt, J, rtol=0, atol=1e-10 * np.abs(J).max())


def test_the_reduced_growth_rates_are_the_pencils_leading_ones():
    """The rates from ``Q B^-1 P`` (solvers/relaxation.py, "Through the state") are the
    leading eigenvalues ``lambda = -mu`` of the dense pencil ``J v = mu B v``."""
    import scipy.linalg as la

    from photoshell_cli.solvers import relaxation as rx
    from photoshell_cli.solvers.linear import Factor, make_solver

    X, T = rectangle(4.0, 0.5, 160)
    X = np.c_[X, np.zeros(len(X))] if X.shape[1] == 2 else X.copy()
    X[:, 0] -= X[:, 0].min()
    model = ShellModel(X, T, 0.05, 1.0, 0.3, X[:, 0] < 0.2)
    x = model.vertices[model.free_vertices][:, 0]
    U = np.zeros((len(x), 3))
    U[:, 2] = 0.6 * np.sin(math.pi * np.clip(x - 1.0, 0.0, 2.0) / 2.0) ** 2
    u = U.ravel()
    p = _problem(model, width=1.5)
    ev = p.evaluate(u, 0.5, 2)
    J = hessian_matrix(p, ev.hessian).toarray()
    if ev.low_rank is not None:
        J += ev.low_rank[0] @ ev.low_rank[1].T
    Bd = p.relaxation(u, 0.5)
    mu = la.eig(J, hessian_matrix(p, Bd).toarray(), right=False)
    dense = np.sort_complex(-mu)[::-1]
    dense = dense[np.lexsort((dense.imag, -dense.real))][:4]
    factor = Factor(make_solver("superlu", p.pattern), p.pattern)
    factor.exact(Bd)
    rates = rx.growth_rates(p, ev.hessian, Bd, None, 4, coupling=p.coupling(u, 0.5), relaxation_factor=factor)
    assert rates.converged and abs(dense[0] + 1.0) > 1e-2          # the coupling moves the leading rate
    np.testing.assert_allclose(np.sort(rates.rates.real)[::-1], np.sort(dense.real)[::-1], rtol=0, atol=1e-7)


def test_a_kinetic_stages_sensitivity_is_its_derivatives_by_central_differences(strip):
    """The shooting protocol's ``(F_known, Y_u, Y_known)`` of a smooth-shadowed stage: ``F``'s
    derivative in the known part at fixed ``u`` (exact: ``F`` is affine in it), the value's in
    ``u`` (falling like h^2) and in the known part."""
    from photoshell_cli.shell.kinetics import KineticShellProblem

    model, u = strip
    schedule = _problem(model).schedule
    kp = KineticShellProblem(model, schedule, 1.0, shadows="smooth", shadow_width=3.0)
    F = len(model.triangles)
    rng = np.random.default_rng(7)
    known = 0.3 * rng.random(F)
    stage = kp.step(kp.initial_history(), u, 0.2).stage(known, 0.15)
    Fk, Yu, Yk = stage.sensitivity(u, 0.5)
    dk = rng.standard_normal(F)
    h = 1e-3
    fd = (stage.stage(known + h * dk, 0.15).evaluate(u, 0.5, 1).gradient
          - stage.stage(known - h * dk, 0.15).evaluate(u, 0.5, 1).gradient) / (2 * h)
    np.testing.assert_allclose(Fk @ dk, fd, rtol=0, atol=1e-9 * np.abs(fd).max())
    fdk = (stage.stage(known + h * dk, 0.15).value(u, 0.5) - stage.stage(known - h * dk, 0.15).value(u, 0.5)) / (2 * h)
    np.testing.assert_allclose(Yk @ dk, fdk, rtol=0, atol=1e-12)
    d = rng.standard_normal(u.size)
    d /= np.linalg.norm(d)
    exact = Yu @ d
    errors = np.array([np.linalg.norm((stage.value(u + s * d, 0.5) - stage.value(u - s * d, 0.5)) / (2 * s) - exact)
                       for s in STEPS])
    assert observed_order(STEPS, errors) == pytest.approx(2.0, abs=0.3)
    assert errors[-1] < 1e-6 * np.linalg.norm(exact)
