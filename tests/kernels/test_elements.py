"""The element kernels alone, against the formulas of docs/report/derivation.md written out in numpy:
one triangle's stretching (9 unknowns) and one bending stencil (18 unknowns), their
values, and their gradients and Hessians against central differences."""

from __future__ import annotations

import numpy as np
import pytest

from helpers import observed_order

STEPS = np.array([1e-3, 5e-4, 2.5e-4, 1.25e-4])
NU = 0.3
MU, LAME, C2 = 1 / (4 * (1 + NU)), NU / (2 * (1 - NU**2)), 1 / (2 * (1 + NU))


def _stretch_formula(R, r):
    """W = mu (tr g - 2 - ln det g) + lame (sqrt(det g) - 1)^2, g = abar^-1 a (docs/report/derivation.md)."""
    E = np.stack([R[1] - R[0], R[2] - R[0]])
    e = np.stack([r[1] - r[0], r[2] - r[0]])
    g = np.linalg.solve(E @ E.T, e @ e.T)
    return MU * (np.trace(g) - 2 - np.log(np.linalg.det(g))) + LAME * (np.sqrt(np.linalg.det(g)) - 1) ** 2


def _stretch_kernel(R, r, order):
    from photoshell_cli.kernels.stretching import stretch_element

    E1, E2 = R[1] - R[0], R[2] - R[0]
    abar = np.array([[E1 @ E1, E1 @ E2], [E1 @ E2, E2 @ E2]])
    P = np.linalg.inv(abar)
    U = r - R
    g, H = np.zeros(9), np.zeros((9, 9))
    W = stretch_element(E1, E2, U[1] - U[0], U[2] - U[0], P, np.linalg.det(abar), MU, LAME, order, g, H)
    return W, g, H


def _unit(v):
    return v / np.linalg.norm(v)


def _bend_formula(x, interior, P, bbar, K0, Im):
    """The mid-edge bending density (docs/report/derivation.md) of the stencil ``x`` = [a, b, c, o_a, o_b, o_c]."""
    a, b, c = x[:3]
    nf = _unit(np.cross(b - a, c - a))
    nt = []
    for k in range(3):                       # edge k is opposite vertex k
        p, q = x[(k + 1) % 3], x[(k + 2) % 3]
        if interior[k]:
            ng = _unit(np.cross(p - q, x[3 + k] - q))   # the neighbour (q, p, o_k), same orientation
            nt.append(_unit(nf + ng))
        else:
            nt.append(nf)
    e1, e2 = b - a, c - a
    B = np.array([[2 * e1 @ (nt[1] - nt[0]), 2 * e1 @ (nt[2] - nt[0])],
                  [2 * e2 @ (nt[1] - nt[0]), 2 * e2 @ (nt[2] - nt[0])]])
    Ht = P @ (B - (0 if bbar is None else bbar)) + (0.0 if Im is None else Im @ nf) * K0
    return LAME * np.trace(Ht) ** 2 + C2 * np.trace(Ht @ Ht)


def _bend_kernel(x, interior, P, bbar, K0, Im, order):
    from photoshell_cli.kernels.bending import bending_element, bending_work

    g, H = np.zeros(18), np.zeros((18, 18))
    W = bending_element(np.ascontiguousarray(x), np.asarray(interior, np.uint8), P, bbar, K0, LAME, C2, Im,
                        order, g, H, bending_work())
    return W, g, H


def _stencil(rng, interior=(1, 1, 1), lift=0.15):
    """A flat reference stencil (triangle and its three neighbours across the edges) and a
    curved, tilted current position of it."""
    R = np.array([[0.0, 0.0, 0.0], [1.0, 0.1, 0.0], [0.3, 0.9, 0.0]])
    # each neighbour across edge k: reflect vertex k through the edge's midpoint, nudged
    O = [R[(k + 1) % 3] + R[(k + 2) % 3] - R[k] + 0.1 * rng.normal(size=3) * [1, 1, 0] for k in range(3)]
    X = np.vstack([R, O])
    r = X + lift * np.column_stack([np.zeros(6), np.zeros(6), (X[:, 0] ** 2 + 0.5 * X[:, 1] ** 2)])
    r = r + 0.02 * rng.normal(size=r.shape)
    E1, E2 = R[1] - R[0], R[2] - R[0]
    P = np.linalg.inv(np.array([[E1 @ E1, E1 @ E2], [E1 @ E2, E2 @ E2]]))
    return X, r, np.array(interior), P


def _fd_check(f, grad, hess, x, rng, rtol=1e-5):
    """Central differences of ``f`` along random directions against ``grad``; of ``grad``
    against ``hess``: the error falls like h^2 (where it is above round-off)."""
    floor = 100 * np.finfo(float).eps * (abs(f(x)) + np.linalg.norm(grad(x))) / STEPS[-1]  # round-off of a difference
    for _ in range(3):
        v = rng.normal(size=x.size)
        v /= np.linalg.norm(v)
        exact = grad(x) @ v
        err = np.array([abs((f(x + h * v) - f(x - h * v)) / (2 * h) - exact) for h in STEPS])
        assert err[-1] <= rtol * abs(exact) + floor, err
        if err[0] > 1e3 * floor:
            assert 1.8 < observed_order(STEPS, err) < 2.3, err
        Hv = hess(x) @ v
        errH = np.array([np.linalg.norm((grad(x + h * v) - grad(x - h * v)) / (2 * h) - Hv) for h in STEPS])
        assert errH[-1] <= rtol * np.linalg.norm(Hv) + floor, errH
        if errH[0] > 1e3 * floor:
            assert 1.8 < observed_order(STEPS, errH) < 2.3, errH


def test_stretching_element_is_the_formula_and_its_derivatives():
    rng = np.random.default_rng(0)
    R = np.array([[0.0, 0.0, 0.0], [1.0, 0.2, 0.0], [0.1, 0.8, 0.3]])
    r = R + 0.1 * rng.normal(size=(3, 3))
    W, g, H = _stretch_kernel(R, r, 2)
    assert W == pytest.approx(_stretch_formula(R, r), rel=1e-12)
    assert np.allclose(H, H.T, atol=1e-14 * np.abs(H).max())

    def f(x):
        return _stretch_kernel(R, x.reshape(3, 3), 0)[0]

    _fd_check(f, lambda x: _stretch_kernel(R, x.reshape(3, 3), 1)[1], lambda x: _stretch_kernel(R, x.reshape(3, 3), 2)[2],
              r.ravel(), rng)
    # the rest state and any rigid motion of it: no energy, no force
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    Q *= np.sign(np.linalg.det(Q))
    W0, g0, _ = _stretch_kernel(R, R @ Q.T + 0.3, 1)
    assert abs(W0) < 1e-15 and np.max(np.abs(g0)) < 1e-14


@pytest.mark.parametrize("interior", [(1, 1, 1), (1, 0, 1), (0, 0, 0)])
@pytest.mark.parametrize("with_light", [True, False])
def test_bending_element_is_the_formula_and_its_derivatives(interior, with_light):
    rng = np.random.default_rng(1)
    X, r, inter, P = _stencil(rng, interior)
    K0 = np.array([[0.8, 0.1], [0.2, -0.3]])     # a director's spontaneous curvature (not symmetric)
    bbar = np.array([[0.05, 0.01], [0.01, -0.02]])
    Im = 1.5 * np.array([0.3, -0.2, -0.93]) if with_light else None
    W, g, H = _bend_kernel(r, inter, P, bbar, K0, Im, 2)
    assert W == pytest.approx(_bend_formula(r, inter, P, bbar, K0, Im), rel=1e-12)
    assert np.allclose(H, H.T, atol=1e-12 * np.abs(H).max())
    missing = [3 + k for k in range(3) if not inter[k]]
    for s in missing:  # a missing neighbour's unknowns carry nothing
        assert not np.any(g[3 * s:3 * s + 3]) and not np.any(H[3 * s:3 * s + 3])

    def kern(x, order):
        return _bend_kernel(x.reshape(6, 3), inter, P, bbar, K0, Im, order)

    _fd_check(lambda x: kern(x, 0)[0], lambda x: kern(x, 1)[1], lambda x: kern(x, 2)[2], r.ravel(), rng)


def test_bending_element_is_zero_at_rest_and_invariant_under_rigid_motions():
    rng = np.random.default_rng(2)
    X, r, inter, P = _stencil(rng)
    K0 = np.eye(2)
    W0, g0, _ = _bend_kernel(X, inter, P, None, K0, None, 1)
    assert W0 == 0.0 and np.max(np.abs(g0)) == 0.0
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    Q *= np.sign(np.linalg.det(Q))
    m = np.array([0.2, 0.1, -0.97])
    W1 = _bend_kernel(r, inter, P, None, K0, 0.7 * m, 0)[0]
    W2 = _bend_kernel(r @ Q.T + 1.0, inter, P, None, K0, 0.7 * (Q @ m), 0)[0]
    assert W2 == pytest.approx(W1, rel=1e-12)


def test_bending_of_a_sphere_patch_is_its_curvature():
    """On a stencil sampled from a sphere of radius rho (normals pointing out of the bowl,
    +z at the bottom), the element's curvature is close to Id / rho, and the density
    of a bowl H = (1/rho) Id under no light is (4 lame + 2 c2) / rho^2."""
    from photoshell_cli.kernels.bending import bending_work, element_curvatures

    rho, h = 5.0, 0.05
    R = h * np.array([[0.0, 0.0], [1.0, 0.0], [0.5, 0.866], [1.5, 0.866], [-0.5, 0.866], [0.5, -0.866]])
    z = rho - np.sqrt(rho**2 - (R**2).sum(axis=1))
    x = np.column_stack([R, z])
    X = np.column_stack([R, np.zeros(6)])
    F1, F2 = X[1] - X[0], X[2] - X[0]
    P = np.linalg.inv(np.array([[F1 @ F1, F1 @ F2], [F1 @ F2, F2 @ F2]]))
    wk = bending_work()
    element_curvatures(x, np.ones(3, np.uint8), P, None, np.eye(2), None, wk)
    Hc = P @ wk.B
    assert np.allclose(Hc, np.eye(2) / rho, atol=0.02 / rho)
