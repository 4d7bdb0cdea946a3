"""The path of a non-potential problem (``potential`` False): Newton on ``F``, the growth
rates of its relaxation, and the crossings they locate, on toys with exact answers."""

from __future__ import annotations

import math

import numpy as np
import pytest
from toys import HeldPitchfork, HopfToy, SteadyFold, follow

from photoshell_cli.solvers import relaxation as rx


def test_hopf_point_located_with_its_frequency():
    toy = HopfToy(t_h=0.33, omega=2.0)
    f, steps, states = follow(toy, [0.0, 0.0], 0.0, 0.6, step=0.05, max_step=0.05)
    # every steady state is the exact one, with the exact rates
    for rec, u in zip(steps, states):
        assert np.allclose(u, [rec.time, 0.0], atol=1e-9)
        re, im = rec.growth_rates[0]
        assert re == pytest.approx(rec.time - 0.33, abs=1e-9)
        assert abs(im) == pytest.approx(2.0, rel=1e-9)
        assert rec.stable == (rec.time < 0.33)
    hopf = [e for e in f.events if e.kind == "hopf"]
    assert len(hopf) == 1
    h = hopf[0]
    assert h.direction == "loss"
    assert abs(h.time - 0.33) <= f.options.bifurcation.tolerance
    assert h.tolerance <= f.options.bifurcation.tolerance
    assert h.frequency == pytest.approx(2.0, rel=1e-6)
    assert abs(h.growth_rate) <= 2 * f.options.bifurcation.tolerance
    # the critical mode: an eigenvector of J for the rate (J v = -lambda v, B = I)
    lam = complex(h.growth_rate, 2.0 if np.imag(h.mode[1] / h.mode[0]) < 0 else -2.0)
    J = toy.jacobian(np.array([h.time, 0.0]), h.time)
    v = h.mode
    assert np.linalg.norm(J @ v + lam * v) <= 1e-5 * np.linalg.norm(v)


def test_hopf_point_of_returning_stability_is_a_gain():
    toy = HopfToy(t_h=0.3, omega=0.5)
    # a run downward in a: t from 0.6 to 0 would need a decreasing schedule; the same toy
    # mirrored: F(u; t) of the Hopf toy at 0.6 - t
    class Mirrored(HopfToy):
        def residual(self, u, t):
            return super().residual(u + np.array([0.6 - 2 * t, 0.0]), 0.6 - t)

        def jacobian(self, u, t):
            return super().jacobian(u + np.array([0.6 - 2 * t, 0.0]), 0.6 - t)

        def load_residual(self, u, t):
            h = 1e-6
            return (self.residual(u, t + h) - self.residual(u, t - h)) / (2 * h)

    m = Mirrored(t_h=0.27, omega=0.5)
    f, steps, _ = follow(m, [0.6, 0.0], 0.0, 0.6, step=0.05, max_step=0.05)
    hopf = [e for e in f.events if e.kind == "hopf"]
    assert len(hopf) == 1 and hopf[0].direction == "gain"
    assert abs(hopf[0].time - 0.33) <= f.options.bifurcation.tolerance
    assert hopf[0].frequency == pytest.approx(0.5, rel=1e-6)
    assert steps[0].stable is False and steps[-1].stable is True


def test_steady_fold_rates_and_left_alignment():
    toy = SteadyFold(beta=0.5)
    f, steps, states = follow(toy, [-1.0 + math.sqrt(0.93), 0.0], 0.0, 0.9, step=0.1, max_step=0.1)
    for rec, u in zip(steps, states):
        u1 = -1.0 + math.sqrt(0.93 - rec.time)
        assert np.allclose(u, [u1, 0.0], atol=1e-9)
        rates = sorted(r[0] for r in rec.growth_rates)
        assert rates == pytest.approx(sorted([-2 * math.sqrt(0.93 - rec.time), -1.0]), abs=1e-8)
        assert rec.stable
    assert not f.events


def test_steady_fold_followed_round_and_recorded():
    """Past the fold no steady state is left (the two branches merge there): the curve is
    followed round it and back on the unstable branch, the fold is recorded, and the run ends
    with an error that says so (there is no energy to snap down)."""
    from photoshell_cli.errors import ConvergenceError
    from photoshell_cli.solvers.continuation.follower import Follower

    toy = SteadyFold(beta=0.5)
    steps, states = [], []
    made = {}
    real = Follower.__init__

    def keep(self, *a, **k):
        real(self, *a, **k)
        made["f"] = self

    Follower.__init__ = keep
    try:
        with pytest.raises(ConvergenceError, match="the steady states end at the fold at load 0.93"):
            follow(toy, [-1.0 + math.sqrt(0.93), 0.0], 0.0, 1.2, step=0.1, max_step=0.1, path="arclength",
                   on_step=lambda rec, u: (steps.append(rec), states.append(np.array(u))))
    finally:
        Follower.__init__ = real
    f = made["f"]
    folds = [e for e in f.events if e.kind == "fold"]
    assert len(folds) == 1
    assert abs(folds[0].time - 0.93) <= f.options.bifurcation.tolerance
    assert folds[0].tolerance <= f.options.bifurcation.tolerance
    # past the fold the curve runs back on the unstable branch u1 = -1 - sqrt(t_f - t)
    back = [(rec, u) for rec, u in zip(steps, states) if u[0] < -1.0 - 1e-3]
    assert len(back) > 3 and all(rec.stable is False for rec, _ in back)
    for rec, u in back:
        assert u[0] == pytest.approx(-1.0 - math.sqrt(0.93 - rec.time), abs=1e-8)
        assert rec.growth_rates[0][0] == pytest.approx(2 * math.sqrt(0.93 - rec.time), abs=1e-7)


def _dense_problem(J):
    """A problem of ``J``'s size with a full pattern, and SuperLU's factorisation of ``J``."""
    import scipy.sparse as sps

    from photoshell_cli.solvers.unsymmetric import make_unsymmetric_solver

    class P:
        pass

    n = len(J)
    p = P()
    p.n = n
    p.pattern = sps.csr_matrix(np.ones((n, n)))
    solver = make_unsymmetric_solver("superlu", p.pattern)
    solver.factorize(J.ravel())
    return p, solver


def test_growth_rates_cut_short_keep_the_converged_ones_and_say_so(monkeypatch):
    """Two rates near zero and a crowd at -1 (as a sheet's relaxation has: the modes the
    light does not couple relax at 1/tau), six rates asked for, one restart allowed: the two
    near zero converge and are kept (exact), the set is marked unconverged, and the leading
    rate is still judged on what converged."""
    from photoshell_cli.solvers.continuation.events import leading_growth
    from photoshell_cli.solvers.continuation.state import Point
    from photoshell_cli.solvers.continuation.steady import decay_spectrum

    n = 150
    rng = np.random.default_rng(5)
    mu = np.concatenate([[0.1, 0.25], 1.0 + 1e-3 * rng.standard_normal(n - 2)])   # J's, with B = I
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    J = Q @ np.diag(mu) @ Q.T
    Bd = np.eye(n)
    p, solver = _dense_problem(J)
    monkeypatch.setattr(rx, "ARNOLDI_RESTARTS", 1)
    cut = rx.growth_rates(p, J.ravel(), Bd.ravel(), solver, 6)
    assert not cut.converged
    np.testing.assert_allclose(np.sort(np.real(cut.rates))[-2:], [-0.25, -0.1], rtol=1e-6)
    point = Point(np.zeros(n), 0.0, None, decay_spectrum(cut, np.ones(n)), None)
    assert leading_growth(point) == pytest.approx(-0.1, rel=1e-6)


def test_growth_rates_sparse_agree_with_dense():
    """Shift-invert Arnoldi on a factorised J against the dense pencil, above the dense size."""
    import scipy.linalg as la
    import scipy.sparse as sps

    rng = np.random.default_rng(3)
    n = 120
    A = sps.random(n, n, density=0.05, random_state=4).toarray()
    J = np.eye(n) * 3.0 + A - 0.3 * A.T
    Bd = np.diag(1.0 + rng.random(n))
    p, solver = _dense_problem(J)
    got = rx.growth_rates(p, J.ravel(), Bd.ravel(), solver, 6)
    mu = la.eigvals(J, Bd)
    want = -mu[np.argsort(np.abs(mu))[:6]]
    # each rate to the Arnoldi tolerance (relative), matched to the dense one nearest it
    tol = 10 * rx.ARNOLDI_TOLERANCE
    for z in got.rates:
        assert np.min(np.abs(want - z)) <= tol * abs(z)
    assert len({int(np.argmin(np.abs(want - z))) for z in got.rates}) == 6
    assert got.radius == pytest.approx(np.sort(np.abs(mu))[5], rel=tol)


def test_mechanical_loss_located_and_left_to_the_stable_steady_state():
    """HeldPitchfork (toys.py): the steady state x = 0 loses its mechanical stability at
    t = a exactly; the crossing is located to the tolerance and recorded (cause
    "mechanical"), the state is left down the held energy and relaxed to the stable branch
    x^2 = (t - a)/(1 + t b), which the path then follows with its exact mechanical
    eigenvalue and growth rates. (Newton on F alone returns to x = 0.)"""
    toy = HeldPitchfork(a=1.0, b=0.5)
    f, steps, states = follow(toy, [0.0, 0.0], 0.0, 2.0, step=0.1, max_step=0.1)
    tol = f.options.bifurcation.tolerance
    losses = [e for e in f.events if e.kind == "loss_of_stability"]
    assert len(losses) == 1 and losses[0].cause == "mechanical"
    assert abs(losses[0].time - 1.0) <= tol and losses[0].tolerance <= tol
    assert losses[0].negative_above == 1
    for rec, u in zip(steps, states):
        t = rec.time
        assert rec.mechanical_negative == 0 and rec.stable
        if t < 1.0:
            np.testing.assert_allclose(u, 0.0, atol=1e-12)
            assert rec.mechanical_eigenvalues[0] == pytest.approx(1.0 - t, abs=1e-9)
            continue
        assert rec.branch == "secondary"
        np.testing.assert_allclose(np.abs(u), toy.branch(t), rtol=1e-8, atol=1e-12)
        beta = 2 * (t - 1.0) / (1 + 0.5 * t)
        assert min(rec.mechanical_eigenvalues) == pytest.approx(min(beta, 1.0), rel=1e-6)  # the state to 1e-9
        rates = sorted(g[0] for g in rec.growth_rates)
        assert rates == pytest.approx(sorted([-(1 + 0.5 * t), -1.0]), rel=1e-8)
    assert steps[-1].time == pytest.approx(2.0)
    # Newton on F from the escape's start comes back to the unstable x = 0
    from photoshell_cli.solvers.linear import Factor
    from photoshell_cli.solvers.newton import solve
    from photoshell_cli.solvers.unsymmetric import make_unsymmetric_solver

    factor = Factor(make_unsymmetric_solver("superlu", toy.pattern), toy.pattern)
    r = solve(toy, np.array([1e-3, 0.0]), 1.5, factor, f.options.newton)
    assert r.converged and abs(r.u[0]) < 1e-9
