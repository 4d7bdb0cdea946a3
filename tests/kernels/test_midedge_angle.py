"""The mid-edge angle element (21 unknowns) against its definition written out in
numpy: value, gradient and Hessian against central differences (error falling like
h^2), symmetry, rigid invariance, and its relation to the paper's element."""

from __future__ import annotations

import numpy as np
import pytest

from test_elements import C2, LAME, _bend_formula, _fd_check, _stencil, _unit


def _angle_formula(x, theta, sigma, interior, P, bbar, K0, Im):
    """docs/report/derivation.md "Mid-edge angles": v = cos(th) nb + sin(th) (t x nb), nt = v / (v . n_f)."""
    a, b, c = x[:3]
    nf = _unit(np.cross(b - a, c - a))
    nt = []
    for k in range(3):
        p, q = x[(k + 1) % 3], x[(k + 2) % 3]
        nb = _unit(nf + _unit(np.cross(p - q, x[3 + k] - q))) if interior[k] else nf
        t = _unit(sigma[k] * (q - p))
        v = np.cos(theta[k]) * nb + np.sin(theta[k]) * np.cross(t, nb)
        nt.append(v / (v @ nf))
    e1, e2 = b - a, c - a
    B = np.array([[2 * e1 @ (nt[1] - nt[0]), 2 * e1 @ (nt[2] - nt[0])],
                  [2 * e2 @ (nt[1] - nt[0]), 2 * e2 @ (nt[2] - nt[0])]])
    Ht = P @ (B - (0 if bbar is None else bbar)) + (0.0 if Im is None else Im @ nf) * K0
    return LAME * np.trace(Ht) ** 2 + C2 * np.trace(Ht @ Ht), B


def _kernel(u, sigma, interior, P, bbar, K0, Im, order):
    from photoshell_cli.kernels.midedge_angle import angle_element, angle_work

    x = np.ascontiguousarray(u[:18].reshape(6, 3))
    g, H = np.zeros(21), np.zeros((21, 21))
    W = angle_element(x, np.ascontiguousarray(u[18:]), np.asarray(sigma, np.float64),
                      np.asarray(interior, np.uint8), P, bbar, K0, LAME, C2, Im, order, g, H, angle_work())
    return W, g, H


@pytest.mark.parametrize("interior", [(1, 1, 1), (1, 0, 1), (0, 0, 0)])
@pytest.mark.parametrize("with_light", [True, False])
def test_angle_element_is_the_formula_and_its_derivatives(interior, with_light):
    rng = np.random.default_rng(2)
    X, r, inter, P = _stencil(rng, interior)
    theta = np.array([0.12, -0.07, 0.2])
    sigma = np.array([1.0, -1.0, 1.0])
    K0 = np.array([[0.8, 0.1], [0.2, -0.3]])
    bbar = np.array([[0.05, 0.01], [0.01, -0.02]])
    Im = 1.5 * np.array([0.3, -0.2, -0.93]) if with_light else None
    u = np.concatenate([r.ravel(), theta])
    W, g, H = _kernel(u, sigma, inter, P, bbar, K0, Im, 2)
    assert W == pytest.approx(_angle_formula(r, theta, sigma, inter, P, bbar, K0, Im)[0], rel=1e-12)
    assert np.allclose(H, H.T, atol=1e-12 * np.abs(H).max())
    for s in [3 + k for k in range(3) if not inter[k]]:  # a missing neighbour carries nothing
        assert not np.any(g[3 * s:3 * s + 3]) and not np.any(H[3 * s:3 * s + 3])
    assert np.all(g[18:] != 0.0)  # every edge angle moves the energy

    def kern(v, order):
        return _kernel(v, sigma, inter, P, bbar, K0, Im, order)

    _fd_check(lambda v: kern(v, 0)[0], lambda v: kern(v, 1)[1], lambda v: kern(v, 2)[2], u, rng)


def test_angle_element_is_invariant_under_rigid_motions():
    rng = np.random.default_rng(3)
    X, r, inter, P = _stencil(rng)
    theta, sigma = np.array([0.1, 0.05, -0.15]), np.array([-1.0, 1.0, 1.0])
    K0, bbar = np.eye(2), None
    W, g, _ = _kernel(np.concatenate([r.ravel(), theta]), sigma, inter, P, bbar, K0, None, 1)
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    Q *= np.sign(np.linalg.det(Q))
    moved = r @ Q.T + np.array([0.3, -1.0, 2.0])
    W2, g2, _ = _kernel(np.concatenate([moved.ravel(), theta]), sigma, inter, P, bbar, K0, None, 1)
    assert W2 == pytest.approx(W, rel=1e-12)
    assert np.allclose(g2[:18].reshape(6, 3), g[:18].reshape(6, 3) @ Q.T, atol=1e-12 * np.abs(g).max())
    assert np.allclose(g2[18:], g[18:], atol=1e-12 * np.abs(g).max())


def test_zero_angles_are_the_papers_bisectors_in_the_tan_form():
    """At theta = 0 the edge normal is the paper's bisector nb, scaled by 1/(nb . n_f):
    b is the paper's b with each nt_k divided by cos(half its dihedral angle)."""
    rng = np.random.default_rng(4)
    X, r, inter, P = _stencil(rng)
    sigma = np.ones(3)
    _, B = _angle_formula(r, np.zeros(3), sigma, inter, P, None, np.eye(2), None)
    from photoshell_cli.kernels.midedge_angle import angle_curvatures, angle_work

    wk = angle_work()
    angle_curvatures(np.ascontiguousarray(r), np.zeros(3), sigma, inter.astype(np.uint8), P, None,
                     np.eye(2), None, wk)
    assert np.allclose(wk.B, B, rtol=1e-12, atol=1e-14)
    # against the paper's element: the same to second order in the dihedral angles
    flat = X.copy()
    small = flat + 1e-2 * (r - X)
    _, Bs = _angle_formula(small, np.zeros(3), sigma, inter, P, None, np.eye(2), None)
    paper = _bend_formula(small, inter, P, None, np.eye(2), None)
    Ht = P @ Bs
    assert LAME * np.trace(Ht) ** 2 + C2 * np.trace(Ht @ Ht) == pytest.approx(paper, rel=1e-3)
