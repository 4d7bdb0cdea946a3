"""The paper's analytic cylinder (section 3.2.1), and the discrete model on it."""

from __future__ import annotations

import numpy as np
import pytest

from photoshell_cli.shell.analytic import cylinder_ansatz, cylinder_energy, cylinder_shape


def test_small_disc_limit():
    """For R / rho -> 0 the optimal curvature tends to I (1 + nu)."""
    for nu in (0.0, 0.3, 0.5):
        k = cylinder_ansatz(1e-3, thickness=0.003, poisson=nu)["curvature"]
        assert k == pytest.approx(1e-3 * (1 + nu), rel=1e-5)


def test_minimum_is_a_minimum():
    a = cylinder_ansatz(0.5, thickness=0.003, poisson=0.3)
    for dk in (-1e-3, 1e-3):
        assert cylinder_energy(a["curvature"] + dk, 0.5, thickness=0.003, poisson=0.3) > a["energy"]


def test_discrete_energy_of_the_ansatz():
    """The disc rolled onto the ansatz cylinder. The bending energy is
    ``E0 + L I + Q I^2`` in the intensity; each coefficient of the discrete
    model matches the analytic integral: E0 (curvature only) and L (the coupling
    of curvature and light) within 2 %, Q (light only) within 0.5 %."""
    from photoshell_cli.mesh.generate import disc
    from photoshell_cli.shell.light import Light
    from photoshell_cli.shell.model import ShellModel

    X, T = disc(1.0, 3000)
    model = ShellModel(X, T, 0.003, 1.0, 0.3, np.zeros(len(X), bool))
    k = 0.8
    u = (cylinder_shape(X[:, :2], k) - X).ravel()

    def discrete(i):
        return model.evaluate(u, Light.of(i), order=0).parts["bending"]

    def exact(i):
        return cylinder_energy(k, i, thickness=0.003, poisson=0.3)

    def coefficients(f, i=0.5):
        e0, ep, em = f(0.0), f(i), f(-i)
        return e0, (ep - em) / (2 * i), (ep + em - 2 * e0) / (2 * i * i)

    d0, dL, dQ = coefficients(discrete)
    a0, aL, aQ = coefficients(exact)
    assert d0 == pytest.approx(a0, rel=0.02)
    assert dL == pytest.approx(aL, rel=0.02)
    assert dQ == pytest.approx(aQ, rel=0.005)
    assert model.evaluate(u, order=0).parts["stretching"] < 1e-3 * d0
