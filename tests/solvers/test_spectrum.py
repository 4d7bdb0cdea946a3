"""Stability: the smallest eigenpairs of H v = lambda M v against dense linear algebra
(both eigensolvers, cold and warm), the inertia, the lumped mass, and the null modes
of a pinned sheet."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as la

from helpers import make_model
from shell_fixtures import curled, factor, options, problem


def _dense(p, hessian):
    from photoshell_cli.solvers.problem import hessian_matrix

    H = hessian_matrix(p, hessian).toarray()
    return H, la.eigh(H, np.diag(p.mass), eigvals_only=True)


@pytest.mark.parametrize("method", ["lobpcg", "lanczos"])
def test_smallest_eigenpairs_match_the_dense_generalised_problem(small_disc, method, monkeypatch):
    import photoshell_cli.solvers.spectrum as sp

    monkeypatch.setattr(sp, "DENSE_SIZE", 0)  # the sparse eigensolvers, not the toys' dense path
    model, p, u, f = curled(small_disc, 0.3)
    ev = p.evaluate(u, 1.0, 2)
    spec = sp.analyse(p, u, 1.0, ev.hessian, f, 5, method=method)
    H, dense = _dense(p, ev.hessian)
    assert spec.info["method"] == method
    np.testing.assert_allclose(spec.eigenvalues, dense[:5], rtol=1e-7, atol=1e-12 * abs(dense).max())
    assert spec.negative == int(np.sum(dense < 0))
    V = spec.vectors  # M-orthonormal eigenvectors that satisfy H v = lam M v
    np.testing.assert_allclose(V.T @ (p.mass[:, None] * V), np.eye(5), atol=1e-8)
    resid = H @ V - (p.mass[:, None] * V) * spec.eigenvalues
    # each eigenvalue certainly within EIGEN_TOLERANCE of the largest wanted one's size
    bound = np.sqrt(np.sum(resid**2 / p.mass[:, None], axis=0))
    assert np.all(bound <= 1.01 * sp.EIGEN_TOLERANCE * np.max(np.abs(spec.eigenvalues)))


def test_warm_start_needs_fewer_iterations(small_disc, monkeypatch):
    import photoshell_cli.solvers.spectrum as sp

    monkeypatch.setattr(sp, "DENSE_SIZE", 0)
    model, p, u, f = curled(small_disc, 0.3)
    cold = sp.analyse(p, u, 1.0, p.evaluate(u, 1.0, 2).hessian, f, 4)
    from photoshell_cli.solvers.newton import minimize

    near = minimize(p, u, 0.98, f, options())  # the next state along the ramp
    hess = p.evaluate(near.u, 0.98, 2).hessian
    warm = sp.analyse(p, near.u, 0.98, hess, f, 4, start=cold.vectors)
    again = sp.analyse(p, near.u, 0.98, hess, f, 4)
    assert warm.info["method"] == "lobpcg" and warm.info["iterations"] < again.info["iterations"]
    np.testing.assert_allclose(warm.eigenvalues, again.eigenvalues, rtol=1e-7)


def test_lumped_mass_is_the_area():
    from photoshell_cli.mesh.generate import disc

    X, T = disc(1.0, 400)
    model = make_model((X, T), clamp=1)
    p = problem(model)
    clamped_area = sum(model.area[f] / 3.0 * np.sum(model.clamped[T[f]]) for f in range(len(T)))
    assert abs(p.mass.sum() / 3.0 + clamped_area - model.area.sum()) < 1e-12


def test_pinned_sheet_null_modes_without_light(small_disc):
    import photoshell_cli.solvers.spectrum as sp
    from photoshell_cli.solvers.problem import hessian_matrix

    model = make_model(small_disc, thickness=0.01, clamp=1)
    p = problem(model)
    u = np.zeros(model.n_dofs)
    ev = p.evaluate(u, 0.0, 2)
    H = hessian_matrix(p, ev.hessian)
    null = sp.null_modes(p, u, 0.0, H)
    assert null is not None and null.shape[1] == 3  # every rotation about the pin is free
    assert np.max(np.abs(H @ null)) < 1e-8 * np.max(np.abs(H.diagonal()))
    spec = sp.analyse(p, u, 0.0, ev.hessian, factor(p), 3)
    dense = la.eigh(H.toarray(), np.diag(p.mass), eigvals_only=True)
    near_zero = np.argsort(np.abs(dense))[:3]
    assert np.max(np.abs(dense[near_zero])) < 1e-9 * dense.max()  # three rigid rotations
    physical = np.sort(np.delete(dense, near_zero))
    assert spec.null_modes == 3 and spec.negative == 0
    # the dense solver's absolute accuracy is ~1e-16 of the largest eigenvalue
    np.testing.assert_allclose(spec.eigenvalues, physical[:3], rtol=1e-6, atol=1e-14 * dense.max())


def test_pinned_sheet_turns_edge_on_and_keeps_two_null_modes(small_disc):
    """Under light the pinned sheet turns edge-on (m.n = 0); then only rotations
    about the light's direction and about the sheet's normal are free."""
    import photoshell_cli.solvers.spectrum as sp
    from photoshell_cli.solvers.newton import minimize
    from photoshell_cli.solvers.problem import hessian_matrix

    model = make_model(small_disc, thickness=0.01, clamp=1)
    p = problem(model, 0.05, 30.0, 40.0, end=1.0)
    f = factor(p)
    u = np.zeros(model.n_dofs)
    for t in np.linspace(0.1, 1.0, 10):
        r = minimize(p, p.improve(u, t), t, f, options())  # the rigid turn first, as the path asks for it
        assert r.converged
        u = r.u
    light = p.light(1.0)
    ev = p.evaluate(u, 1.0, 2)
    H = hessian_matrix(p, ev.hessian)
    null = sp.null_modes(p, u, 1.0, H)
    assert null is not None and null.shape[1] == 2
    assert np.max(np.abs(model.fields(u, light)["m_dot_n"])) < 1e-6
    R = p.null_space(u, 1.0)
    X = model.positions(u)
    tri = model.triangles[0]
    normal = np.cross(X[tri[1]] - X[tri[0]], X[tri[2]] - X[tri[0]])
    normal /= np.linalg.norm(normal)
    mass = p.mass
    for axis in (light.direction, normal, np.cross(light.direction, normal)):
        rot = R @ axis
        inside = null @ (null.T @ (mass * rot))
        share = np.sqrt((inside @ (mass * inside)) / (rot @ (mass * rot)))
        expected = 0.0 if abs(axis @ light.direction) < 1e-9 and abs(axis @ normal) < 1e-9 else 1.0
        assert abs(share - expected) < 1e-4  # the sheet is flat to ~1e-6 (one face's normal is used)
    spec = sp.analyse(p, u, 1.0, ev.hessian, f, 2)
    assert spec.null_modes == 2 and spec.negative == 0 and spec.eigenvalues[0] > 0


def test_no_null_modes_with_a_clamp_of_several_vertices(small_disc):
    import photoshell_cli.solvers.spectrum as sp
    from photoshell_cli.solvers.problem import hessian_matrix

    model = make_model(small_disc, clamp=5)
    p = problem(model)
    u = np.zeros(model.n_dofs)
    assert p.null_space(u, 0.0) is None
    assert sp.null_modes(p, u, 0.0, hessian_matrix(p, p.evaluate(u, 0.0, 2).hessian)) is None


def test_zero_reach_extrapolates_the_falling_eigenvalues():
    from photoshell_cli.solvers.spectrum import zero_reach

    assert zero_reach(0.0, np.array([2.0, 3.0]), 1.0, np.array([1.0, 3.5])) == pytest.approx(1.0)
    assert zero_reach(0.0, np.array([2.0, 3.0]), 1.0, np.array([2.5, 3.5])) == np.inf
    assert zero_reach(1.0, np.array([2.0]), 0.5, np.array([1.0])) == pytest.approx(0.5)  # going down in t


def test_rigid_shares_are_one_for_a_rotation_about_the_pin_and_zero_off_it(small_disc):
    import photoshell_cli.solvers.spectrum as sp

    model = make_model(small_disc, thickness=0.01, clamp=1)
    p = problem(model, 0.05, 30.0, 0.0)
    u = np.zeros(model.n_dofs)
    R = p.null_space(u, 0.0)
    rng = np.random.default_rng(4)
    w = rng.standard_normal(model.n_dofs)
    G = R.T @ (p.mass[:, None] * R)
    off = w - R @ np.linalg.solve(G, R.T @ (p.mass * w))      # M-orthogonal to every rotation
    mixed = R[:, 0] / np.sqrt(R[:, 0] @ (p.mass * R[:, 0])) + off / np.sqrt(off @ (p.mass * off))
    shares = sp.rigid_shares(p, u, 0.0, np.column_stack([R, off, mixed]))
    np.testing.assert_allclose(shares, [1.0, 1.0, 1.0, 0.0, 0.5], atol=1e-10)
    clamped = make_model(small_disc, thickness=0.01, clamp=5)
    assert sp.rigid_shares(problem(clamped), np.zeros(clamped.n_dofs), 0.0, np.eye(clamped.n_dofs)[:, :2]) is None
