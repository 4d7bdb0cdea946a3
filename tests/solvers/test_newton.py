"""Newton at a fixed load on the shell: the bowl, quadratic convergence, the
equilibrium corrector, and the factorisation's bookkeeping."""

from __future__ import annotations

import numpy as np

from helpers import make_model
from shell_fixtures import factor, options, problem


def test_small_intensity_gives_a_bowl(small_disc):
    """Below the critical intensity the minimiser is the bowl H = I Id (docs/report/derivation.md)."""
    from photoshell_cli.solvers.newton import minimize

    model = make_model(small_disc, thickness=0.03, clamp=5)
    intensity = 0.01
    p = problem(model, intensity)
    f = factor(p)
    res = minimize(p, np.zeros(model.n_dofs), 0.0, f, options())
    assert res.converged and res.residual <= 1e-10
    fields = model.fields(res.u, p.light(0.0))
    interior = np.all(model.stencil[:, 3:] >= 0, axis=1)
    k = fields["principal_curvatures"][interior]
    w = model.area[interior]
    H = np.average(fields["mean_curvature"][interior], weights=w)
    assert abs(H / intensity - 1) < 0.02
    # per-triangle principal curvatures of the mid-edge scheme scatter by ~6 %
    # on this 300-vertex mesh; their means bracket I closely
    assert 0.92 < np.average(k[:, 1], weights=w) / intensity <= 1.0
    assert 1.0 <= np.average(k[:, 0], weights=w) / intensity < 1.08
    # edges rise toward the light source (+z): a bowl curving toward the light
    U = model.displacement(res.u)
    rim = np.hypot(model.vertices[:, 0], model.vertices[:, 1]) > 0.99
    assert np.all(U[rim, 2] > 0)
    # the minimiser is stable: the exact Hessian there is positive definite
    assert f.exact(p.evaluate(res.u, 0.0, 2).hessian) == 0


def _quadratic(history):
    r = [h[2] for h in history]
    # in the asymptotic range (above the round-off floor ~1e-13) each residual is
    # at most a constant times the previous one squared
    pairs = [(a, b) for a, b in zip(r, r[1:]) if a < 1e-3 and b > 1e-13]
    return r, pairs, all(b <= 1000 * a**2 for a, b in pairs)


def test_minimize_converges_quadratically(small_disc):
    from photoshell_cli.solvers.newton import minimize

    model = make_model(small_disc, thickness=0.01, clamp=5)
    p = problem(model, 0.1)
    res = minimize(p, np.zeros(model.n_dofs), 0.0, factor(p), options(tolerance=1e-12))
    assert res.converged
    r, pairs, quadratic = _quadratic(res.history)
    assert r[-1] <= 1e-12 and pairs and quadratic, r


def test_equilibrium_newton_from_a_nearby_state_is_quadratic_and_agrees(small_disc):
    """The corrector (Newton on g = 0, the exact Hessian at every iterate) from a state
    near the minimiser reaches the minimiser's state, quadratically."""
    from photoshell_cli.solvers.newton import minimize, solve

    model = make_model(small_disc, thickness=0.01, clamp=5)
    p = problem(model, 0.1)
    f = factor(p)
    ref = minimize(p, np.zeros(model.n_dofs), 0.0, f, options(tolerance=1e-12))
    start = ref.u * 0.97 + 1e-4 * np.random.default_rng(0).standard_normal(model.n_dofs)
    res = solve(p, start, 0.0, f, options(tolerance=1e-12))
    assert res.converged and res.hessian_fresh
    r, pairs, quadratic = _quadratic(res.history)
    assert pairs and quadratic, r
    assert np.max(np.abs(res.u - ref.u)) < 1e-8 * np.max(np.abs(ref.u))
    # it factorised once per iteration (no shifts, no eigensolver)
    assert res.factorizations == res.iterations


def test_chord_iterations_reach_the_same_equilibrium(small_disc):
    """Reusing factorisations changes the path of the iteration, not its limit."""
    from photoshell_cli.solvers.newton import minimize

    model = make_model(small_disc, thickness=0.01, clamp=5)
    p = problem(model, 0.05, 20.0)
    full = minimize(p, np.zeros(model.n_dofs), 0.0, factor(p), options(tolerance=1e-11, max_iterations=80))
    chord = minimize(p, np.zeros(model.n_dofs), 0.0, factor(p), options(tolerance=1e-11, max_iterations=80,
                                                                           reuse="chord"))
    assert full.converged and chord.converged
    assert chord.factorizations < full.factorizations
    assert np.max(np.abs(chord.u - full.u)) < 1e-8 * np.max(np.abs(full.u))


def test_shifted_factorisation_of_an_indefinite_hessian():
    """``Factor.definite`` shifts an indefinite matrix until it is positive definite and
    reports the unshifted inertia; ``exact`` factorises it as it is."""
    import scipy.sparse as sp

    from photoshell_cli.solvers.linear import make_solver
    from photoshell_cli.solvers.linear import Factor

    A = sp.csr_matrix(np.diag([4.0, -1.0, 2.0, 3.0]) + 0.1 * np.eye(4, k=1) + 0.1 * np.eye(4, k=-1))
    f = Factor(make_solver("superlu", A), A)
    assert f.exact(A.data) == 1 and f.shift == 0.0
    f.definite(A.data)
    assert f.negative == 1 and f.shift > 1.0   # the shift beat the negative eigenvalue
    x = f.solve(np.ones(4))
    B = A + f.shift * sp.eye(4)
    np.testing.assert_allclose(B @ x, np.ones(4), atol=1e-12)


def test_smallest_pairs_are_the_hessians_on_a_shifted_factorisation():
    """E = -a x^2/2 + x^4/4 + (y - t)^2/2 at x = 0: the Hessian is diag(-a, 1), so the smallest
    eigenpairs are -a along x and 1 along y, found on a factorisation shifted to be definite."""
    from toys import ShallowWell

    from photoshell_cli.solvers.linear import Factor, make_solver
    from photoshell_cli.solvers.newton import smallest_pairs
    from photoshell_cli.solvers.spectrum import eigensolver_for

    p = ShallowWell(0.1)
    ev = p.evaluate(np.array([0.0, 0.5]), 0.5, 2)
    f = Factor(make_solver("superlu", p.pattern), p.pattern)
    vals, vecs = smallest_pairs(ev, f, eigensolver_for(p))
    np.testing.assert_allclose(vals, [-0.1, 1.0], atol=1e-12)
    np.testing.assert_allclose(np.abs(vecs), np.eye(2), atol=1e-12)
    assert f.shift > 0.1   # the factorisation was made definite first


def test_neutral_residual_removes_only_neutral_components():
    """A force eps along x at x = 0 of E = -a x^2/2 + x^4/4 + eps x + (y - t)^2/2 + y eps: with
    a = 1e-9 (against 1 along y) x is a neutral mode and only the y force remains; with a = 0.1
    nothing is neutral and the residual is the whole force."""
    from toys import ShallowWell

    from photoshell_cli.solvers.linear import make_solver
    from photoshell_cli.solvers.linear import Factor
    from photoshell_cli.solvers.newton import neutral_residual
    from photoshell_cli.solvers.spectrum import eigensolver_for

    class Forced(ShallowWell):
        def gradient(self, u, t):
            return super().gradient(u, t) + np.array([1e-6, 1e-8])

    for a, expect_modes in ((1e-9, 1), (0.1, 0)):
        p = Forced(a)
        ev = p.evaluate(np.array([0.0, 0.5]), 0.5, 2)
        f = Factor(make_solver("superlu", p.pattern), p.pattern)
        rest, modes = neutral_residual(p, ev, f, eigensolver_for(p))
        assert modes == expect_modes
        scale = np.linalg.norm(ev.force_scale)
        expected = 1e-8 / scale if modes else np.linalg.norm([1e-6, 1e-8]) / scale
        assert abs(rest - expected) <= 1e-6 * expected
