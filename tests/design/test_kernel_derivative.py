"""The bending kernel's derivative of its gradient by the unit spontaneous curvature
(kernels/bending.py, ``spontaneous_curvature_derivative``), on single elements with a seeded
generator: against central differences of the element's own gradient.

The gradient is quadratic in ``K0`` (energy coupling: ``w_3 J_3`` is a product of two terms
affine in it) or affine (state coupling), so the central difference is exact for any step:
the two agree to round-off.
"""

from __future__ import annotations

import numpy as np
import pytest

from photoshell_cli.kernels.bending import bending_element, bending_work, spontaneous_curvature_derivative

C1, C2 = 0.4 / (2 * (1 - 0.16)), 1.0 / (2 * 1.4)


def _element(rng):
    """A curved 6-vertex stencil, its rest data and a light."""
    R = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.3, 0.9, 0.0],
                  [1.1, 0.9, 0.0], [-0.5, 0.6, 0.0], [0.6, -0.7, 0.0]])
    x = R + 0.05 * rng.normal(size=R.shape)
    E1, E2 = R[1] - R[0], R[2] - R[0]
    abar = np.array([[E1 @ E1, E1 @ E2], [E1 @ E2, E2 @ E2]])
    P = np.linalg.inv(abar)
    K0 = P @ rng.normal(size=(2, 2))
    Im = 0.7 * np.array([0.3, -0.2, -0.93])
    return x, np.ones(3, np.uint8), P, K0, Im


def _gradient(x, interior, P, K0, Im, frozen):
    g, H = np.zeros(18), np.zeros((18, 18))
    bending_element(x, interior, P, None, K0, C1, C2, Im, 1, g, H, bending_work(), frozen)
    return g


@pytest.mark.parametrize("frozen", [False, True], ids=["energy", "state"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_derivative_by_k0_is_the_central_difference_of_the_gradient(frozen, seed):
    rng = np.random.default_rng(seed)
    x, interior, P, K0, Im = _element(rng)
    wk = bending_work()
    g, H = np.zeros(18), np.zeros((18, 18))
    bending_element(x, interior, P, None, K0, C1, C2, Im, 1, g, H, wk, frozen)
    dK = rng.normal(size=(2, 2))
    s = float(Im @ wk.nf)
    dg = np.zeros(18)
    spontaneous_curvature_derivative(wk.Ht, wk.T, wk.trT, wk.J, s, dK, C1, C2, 18, frozen, dg)
    for h in (1.0, 1e-2):
        plus = _gradient(x, interior, P, K0 + h * dK, Im, frozen)
        minus = _gradient(x, interior, P, K0 - h * dK, Im, frozen)
        fd = (plus - minus) / (2 * h)
        np.testing.assert_allclose(dg, fd, rtol=0, atol=1e-12 * np.abs(fd).max() / min(h, 1.0))
    assert np.abs(dg).max() > 0.0


def test_the_state_couplings_derivative_has_no_torque():
    """The energy coupling's derivative carries ``dw_3 J_3`` (the torque toward the lamp); the
    state coupling's does not, and both agree on ``b``'s part."""
    rng = np.random.default_rng(9)
    x, interior, P, K0, Im = _element(rng)
    wk = bending_work()
    bending_element(x, interior, P, None, K0, C1, C2, Im, 1, np.zeros(18), np.zeros((18, 18)), wk, False)
    dK = rng.normal(size=(2, 2))
    s = float(Im @ wk.nf)
    energy, state = np.zeros(18), np.zeros(18)
    spontaneous_curvature_derivative(wk.Ht, wk.T, wk.trT, wk.J, s, dK, C1, C2, 18, False, energy)
    spontaneous_curvature_derivative(wk.Ht, wk.T, wk.trT, wk.J, s, dK, C1, C2, 18, True, state)
    torque = energy - state
    # the torque lies along ds/dx = J_3: it moves the face's three vertices only
    assert np.abs(torque[9:]).max() == 0.0 and np.abs(torque[:9]).max() > 0.0
    J3 = wk.J[3, :9]
    along = (torque[:9] @ J3) / (J3 @ J3) * J3
    np.testing.assert_allclose(torque[:9], along, rtol=0, atol=1e-12 * np.abs(torque).max())
