"""Shooting (solvers/shooting.py) on the Hopf normal form of toys.HopfKinetic, whose
backward-Euler orbit of N steps a period is a closed form: ``T_N = N sin(2 pi / N) / omega``,
``|q|^2 = mu - omega tan(pi / N)``, the nontrivial multipliers ``(1 + 2 dt |q|^2 cos(2 pi /
N))^-N`` (the radial one) and ``(1 + lambda_j dt)^-N`` (the decaying states); the flow's are
``2 pi / omega``, ``sqrt(mu)``, ``exp(-2 mu T)`` and ``exp(-lambda_j T)``."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import observed_order
from toys import HopfKinetic, options

from photoshell_cli.errors import ConvergenceError
from photoshell_cli.solvers.shooting import PeriodMap, floquet, shoot

OMEGA = 1.0
NEWTON = options(newton_tolerance=1e-13).newton


def template(problem, y):
    """The step problem of ``problem`` from the differential state ``y`` at t = 0."""
    return problem.step(np.asarray(y, float), np.zeros(problem.n), 0.0)


def start(problem, radius=0.7, transverse=0.1):
    y = np.full(problem.m, transverse)
    y[:2] = (radius, 0.05)
    return y


def test_the_monodromy_product_is_the_derivative_of_the_period_map():
    """``M v + P_T dT`` against central differences of the period map in ``y0`` and in ``T``
    off the orbit: their gap falls like h^2, to below 1e-8 of the product; and a product
    factorises nothing (N solves on the kept factorisations)."""
    p = HopfKinetic(0.5, omega=OMEGA, decay=(0.3, 1.0))
    y0, T, N = np.array([0.6, 0.2, 0.1, -0.1]), 6.0, 30
    pm = PeriodMap(template(p, y0), N, NEWTON)
    u0 = np.zeros(p.n)
    pm(y0, T, u0)
    v = np.random.default_rng(1).standard_normal(p.m)
    before = pm.counts["factorizations"]
    Mv, PT = pm.apply(v), pm.apply(np.zeros(p.m), 1.0)
    both = pm.apply(v, 0.3)
    assert pm.counts["factorizations"] == before and pm.counts["product_solves"] == 3 * N
    np.testing.assert_allclose(both, Mv + 0.3 * PT, rtol=1e-12, atol=1e-14)
    hs, gaps_y, gaps_T = np.array([1e-2, 1e-3, 1e-4]), [], []
    for h in hs:
        def at(y, period):
            return PeriodMap(template(p, y0), N, NEWTON)(y, period, u0)
        gaps_y.append(np.max(np.abs((at(y0 + h * v, T) - at(y0 - h * v, T)) / (2 * h) - Mv)) / np.max(np.abs(Mv)))
        gaps_T.append(np.max(np.abs((at(y0, T + h) - at(y0, T - h)) / (2 * h) - PT)) / np.max(np.abs(PT)))
    assert observed_order(hs, gaps_y) == pytest.approx(2.0, abs=0.05) and gaps_y[-1] < 1e-8
    assert observed_order(hs, gaps_T) == pytest.approx(2.0, abs=0.05) and gaps_T[-1] < 1e-8


def test_shooting_finds_backward_eulers_orbit_and_its_multipliers():
    """N = 40, mu = 0.5, three decaying states: the period, the radius at every step, the
    radial and decaying multipliers (closed forms), the trivial multiplier 1 along the orbit's
    tangent, a stable orbit; from a start 15 % off the orbit and 2 % off its period in a few
    quadratically converging iterations, its costs as accounted."""
    N, mu, decay = 40, 0.5, (0.3, 1.0, 2.0)
    p = HopfKinetic(mu, omega=OMEGA, decay=decay)
    orbit = shoot(template(p, start(p)), 1.02 * 2 * math.pi / OMEGA, NEWTON, steps=N, tolerance=1e-11)
    T, r, radial = p.orbit(N)
    dt = T / N
    assert orbit.converged and orbit.iterations <= 6 and orbit.residual < 1e-11
    assert orbit.history[-1] < orbit.history[-2] ** 1.5  # quadratic at the end
    assert orbit.period == pytest.approx(T, rel=1e-10)
    np.testing.assert_allclose(np.hypot(orbit.y[:, 0], orbit.y[:, 1]), r, rtol=1e-9)
    np.testing.assert_allclose(orbit.y[:, 2:], 0.0, atol=1e-9)
    np.testing.assert_allclose(orbit.y[-1], orbit.y[0], atol=1e-9)
    expected = sorted([radial] + [(1 + lam * dt) ** -N for lam in decay], reverse=True)
    np.testing.assert_allclose(orbit.multipliers.real, expected, rtol=1e-7)
    np.testing.assert_allclose(orbit.multipliers.imag, 0.0, atol=1e-9)
    assert orbit.trivial == pytest.approx(1.0, abs=1e-7) and orbit.trivial_alignment == pytest.approx(1.0, abs=1e-9)
    assert orbit.stable is True
    c = orbit.counts
    assert c["maps"] == orbit.iterations + 1  # every correction taken in full
    assert c["factorizations"] == c["newton_iterations"] + N * c["maps"]  # Newton's and the one kept a step
    assert c["product_solves"] == N * c["products"]
    # GMRES's iterations (and perhaps its first residual each time), then the m columns of M
    assert c["krylov_iterations"] <= c["products"] - p.m <= c["krylov_iterations"] + orbit.iterations


def test_backward_eulers_error_falls_like_dt():
    """Toward the flow's orbit as N = 32, 64, 128 (dt = T / N): the radius against sqrt(mu) and
    the radial multiplier's exponent ``ln(multiplier) / T`` against the flow's -2 mu
    (``exp(-2 mu T)``) at observed order 1, the period at order 2 (the rotation's error
    cancels to first order)."""
    mu = 0.5
    p = HopfKinetic(mu, omega=OMEGA)
    dts, radius, multiplier, period = [], [], [], []
    for N in (32, 64, 128):
        orbit = shoot(template(p, start(p)), 2 * math.pi / OMEGA, NEWTON, steps=N)
        assert orbit.converged
        dts.append(orbit.period / N)
        radius.append(abs(float(np.hypot(*orbit.y[0, :2])) - math.sqrt(mu)))
        multiplier.append(abs(math.log(orbit.multipliers[0].real) / orbit.period + 2 * mu))  # its exponent
        period.append(abs(orbit.period - 2 * math.pi / OMEGA))
    assert observed_order(dts, radius) == pytest.approx(1.0, abs=0.05)
    assert observed_order(dts, multiplier) == pytest.approx(1.0, abs=0.05)
    assert observed_order(dts, period) == pytest.approx(2.0, abs=0.05)
    # the leading terms: |q|^2 = mu - omega pi / N, and the exponent's (2 pi / N) (omega + 2 mu^2 / omega)
    assert radius[-1] == pytest.approx(OMEGA * math.pi / (2 * 128 * math.sqrt(mu)), rel=0.02)
    assert multiplier[-1] == pytest.approx(2 * math.pi / 128 * (OMEGA + 2 * mu**2 / OMEGA), rel=0.05)


def test_the_amplitude_grows_like_the_square_root_of_mu():
    """By shooting at N = 64 for mu = 0.2, 0.4, 0.8: log r against log(mu - omega tan(pi / N))
    (backward Euler's onset) has the slope 1/2, and the first-order extrapolation 2 r_2N^2 -
    r_N^2 is the flow's mu to 1e-3."""
    N, mus = 64, np.array([0.2, 0.4, 0.8])
    radius, extrapolated = [], []
    for mu in mus:
        p = HopfKinetic(mu, omega=OMEGA)
        r2 = []
        for steps in (N, 2 * N):
            orbit = shoot(template(p, start(p, 1.1 * math.sqrt(mu))), 2 * math.pi / OMEGA, NEWTON, steps=steps,
                          multipliers=0)
            assert orbit.converged
            r2.append(float(np.sum(orbit.y[0, :2] ** 2)))
        radius.append(math.sqrt(r2[0]))
        extrapolated.append(2 * r2[1] - r2[0])
    assert observed_order(mus - OMEGA * math.tan(math.pi / N), radius) == pytest.approx(0.5, abs=1e-6)
    np.testing.assert_allclose(extrapolated, mus, atol=1e-3)


def test_arnoldi_gives_the_largest_multipliers_and_an_unstable_orbit_is_seen():
    """Ten decaying states (m = 12), the multipliers by Arnoldi on the monodromy operator
    (dense up to 4 only): the six largest nontrivial ones are the closed forms, as densely;
    one state growing at 0.05 makes the orbit unstable by (1 - 0.05 dt)^-N."""
    N, mu = 32, 0.5
    decay = (0.05, 0.1, 0.2, 0.3, 0.5, 0.7, 1.0, 1.5, 2.0, 3.0)
    p = HopfKinetic(mu, omega=OMEGA, decay=decay)
    arnoldi = shoot(template(p, start(p)), 2 * math.pi, NEWTON, steps=N, dense_size=4)
    T, _, radial = p.orbit(N)
    dt = T / N
    expected = sorted([radial] + [(1 + lam * dt) ** -N for lam in decay], reverse=True)[:6]
    assert arnoldi.converged and len(arnoldi.multipliers) == 6
    np.testing.assert_allclose(arnoldi.multipliers.real, expected, rtol=1e-7)
    assert arnoldi.trivial == pytest.approx(1.0, abs=1e-7) and arnoldi.stable is True
    dense = floquet(_period_map_at(p, arnoldi, N), 6)
    np.testing.assert_allclose(dense.values.real, expected, rtol=1e-7)
    growing = HopfKinetic(mu, omega=OMEGA, decay=(-0.05, 1.0))
    orbit = shoot(template(growing, start(growing)), 2 * math.pi, NEWTON, steps=N)
    assert orbit.converged and orbit.stable is False and (1 - 0.05 * dt) ** -N > 1.0
    assert orbit.multipliers[0].real == pytest.approx((1 - 0.05 * dt) ** -N, rel=1e-7)


def _period_map_at(problem, orbit, steps):
    pm = PeriodMap(template(problem, orbit.y0), steps, NEWTON)
    pm(orbit.y0, orbit.period, orbit.u[0])
    return pm


def test_shooting_from_a_time_runs_cycle():
    """A backward-Euler run (dt = 0.1) settles (the detector); shooting from its last step's
    state and the detector's period, at N = 63 (dt near the run's), lands on the closed form."""
    from test_cycles import run

    p = HopfKinetic(0.5, omega=OMEGA)
    detector, integrator, states = run(p, 0.1, 100.0)
    (record,) = detector.records
    t, u = states[-1]
    step = p.step(integrator.history, u, t)
    orbit = shoot(step, record.period, NEWTON, u=u, t=t, steps=63, tolerance=1e-11)
    T, r, radial = p.orbit(63)
    assert orbit.converged and orbit.period == pytest.approx(T, rel=1e-10)
    assert float(np.hypot(*orbit.y0[:2])) == pytest.approx(r, rel=1e-9)
    assert orbit.multipliers[0].real == pytest.approx(radial, rel=1e-7)
    filled = record.with_orbit(orbit)
    assert filled.orbit_period == orbit.period and filled.orbit_steps == 63 and filled.stable is True
    assert filled.multipliers[0] == [pytest.approx(radial, rel=1e-7), pytest.approx(0.0, abs=1e-9)]


def test_shooting_checks_what_it_is_given():
    p = HopfKinetic(0.5, omega=OMEGA)
    step = template(p, start(p))
    with pytest.raises(ValueError):
        PeriodMap(step, 2, NEWTON)

    class Bare:
        pattern = step.pattern
    with pytest.raises(TypeError, match="sensitivity"):
        PeriodMap(Bare(), 10, NEWTON)
    with pytest.raises(ConvergenceError, match="does not move"):
        shoot(template(p, np.zeros(p.m)), 6.0, NEWTON, steps=10)
    with pytest.raises(ConvergenceError, match="period"):
        PeriodMap(step, 10, NEWTON)(start(p), -1.0, np.zeros(p.n))
