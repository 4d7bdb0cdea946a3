"""Exact derivatives of every energy term against central differences.

For each term (stretching, bending with slanted light, a director field,
reference curvature, springs, boundary edges) the directional derivative of
the energy and of the gradient along random directions must match central
differences with an error that falls like h^2.
"""

from __future__ import annotations

import numpy as np
import pytest

from helpers import light, make_model, observed_order

STEPS = np.array([1e-3, 5e-4, 2.5e-4, 1.25e-4])


def _check_model(model, u, rng, lit, *, hess=True, rtol=1e-4):
    ev = model.evaluate(u, lit, order=2)
    H = model.hessian_matrix(ev.hessian)
    for _ in range(2):
        v = rng.normal(size=model.n_dofs)
        v /= np.linalg.norm(v)
        # gradient: E(u + h v) - E(u - h v) / 2h  vs  g . v
        exact = float(ev.gradient @ v)
        err = np.array([abs((model.energy(u + h * v, lit) - model.energy(u - h * v, lit)) / (2 * h) - exact)
                        for h in STEPS])
        assert err[-1] <= rtol * abs(exact) + 1e-300, (err, exact)
        assert 1.8 < observed_order(STEPS, err) < 2.3, err
        if not hess:
            continue
        Hv = H @ v
        errH = np.array([np.linalg.norm((model.evaluate(u + h * v, lit, order=1).gradient
                                         - model.evaluate(u - h * v, lit, order=1).gradient) / (2 * h) - Hv)
                         for h in STEPS])
        assert errH[-1] <= rtol * np.linalg.norm(Hv), (errH, np.linalg.norm(Hv))
        assert 1.8 < observed_order(STEPS, errH) < 2.3, errH


def _random_state(model, rng, scale=0.01):
    """A large smooth deformation (bowl and twist, rotating the normals by up to
    ~30 degrees) plus random noise of ``scale`` (about a tenth of an edge), with
    no folded or collapsed triangle: mid-edge normals are discontinuous where a
    neighbour folds over (n_f + n_g = 0), which is no state of a shell."""
    X = model.vertices[model.free_vertices]
    smooth = np.zeros_like(X)
    smooth[:, 2] = 0.3 * (X[:, 0] ** 2 + X[:, 1] ** 2) + 0.2 * X[:, 0] * X[:, 1]
    u = smooth.ravel() + scale * rng.normal(size=model.n_dofs)
    U = model.displacement(u)
    r = model.vertices + U
    T = model.triangles
    n = np.cross(r[T[:, 1]] - r[T[:, 0]], r[T[:, 2]] - r[T[:, 0]])
    assert np.min(np.linalg.norm(n, axis=1) / (2 * model.area)) > 0.5
    assert np.min(n[:, 2]) > 0  # nothing folded over
    return u


def test_stretching_and_bending_with_slanted_light(small_disc):
    rng = np.random.default_rng(0)
    model = make_model(small_disc)
    _check_model(model, _random_state(model, rng), rng, light(3.0, 35.0, 20.0))


def test_director_field_and_springs(small_disc):
    rng = np.random.default_rng(1)
    X, T = small_disc
    c = X[T].mean(axis=1)
    phi = np.arctan2(c[:, 1], c[:, 0])
    director = np.stack([-np.sin(phi), np.cos(phi), 0 * phi], axis=1)
    model = make_model(small_disc, director=director, springs=4, stiffness=0.3)
    assert "springs" in model.terms() and "director" in model.terms()
    _check_model(model, _random_state(model, rng), rng, light(2.0, 60.0, -45.0))


def test_reference_curvature_of_a_curved_shell(small_disc):
    """A spherical cap as reference: the bbar term is built and differentiated."""
    rng = np.random.default_rng(2)
    X, T = small_disc
    Rs = 2.0
    Xc = X.copy()
    Xc[:, 2] = Rs - np.sqrt(Rs**2 - X[:, 0] ** 2 - X[:, 1] ** 2)
    model = make_model((Xc, T))
    assert model.bbar is not None and "reference_curvature" in model.terms()
    _check_model(model, _random_state(model, rng), rng, light(1.0, 10.0, 0.0))


def test_no_clamp_all_vertices_free_and_boundary_edges(small_disc):
    rng = np.random.default_rng(3)
    model = make_model(small_disc, clamp=0, springs=2, stiffness=1.0)
    _check_model(model, _random_state(model, rng), rng, light(1.0, 120.0, 200.0))  # light from below


def test_hessian_is_symmetric(small_disc):
    rng = np.random.default_rng(4)
    model = make_model(small_disc, springs=3, stiffness=0.1)
    H = model.hessian_matrix(model.evaluate(_random_state(model, rng), light(2.0, 30.0, 0.0), order=2).hessian)
    asym = abs(H - H.T).max()
    assert asym <= 1e-12 * abs(H).max()


def test_zero_energy_and_gradient_at_rest(small_disc):
    model = make_model(small_disc)
    ev = model.evaluate(np.zeros(model.n_dofs), order=1)
    assert ev.energy == 0.0
    assert np.max(np.abs(ev.gradient)) == 0.0


def _rotation(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def test_rigid_motion_invariance(small_disc):
    """Rotating and translating the shell and the light together changes nothing;
    a rigid motion of the rest state has zero energy and zero gradient."""
    from photoshell_cli.shell.light import Light, light_direction

    rng = np.random.default_rng(5)
    model = make_model(small_disc, clamp=0)
    X = model.vertices
    Q = _rotation([0.3, -1.0, 0.5], 0.7)
    c = np.array([0.2, -0.4, 1.1])
    # rigid motion of the rest state: no light, zero energy and gradient
    U = X @ Q.T + c - X
    ev = model.evaluate(U.ravel(), order=1)
    assert abs(ev.energy) < 1e-20
    assert np.max(np.abs(ev.gradient)) < 1e-14 * np.max(ev.force_scale + 1)
    # a deformed state with light, moved rigidly with its light
    u = _random_state(model, rng).reshape(-1, 3)
    m = light_direction(30.0, 40.0)
    e0 = model.energy(u.ravel(), Light(2.0, m))
    r = (X + u) @ Q.T + c
    e1 = model.energy((r - X).ravel(), Light(2.0, Q @ m))
    assert abs(e1 - e0) <= 1e-10 * abs(e0)


def test_relabelling_invariance(small_disc):
    """Permuting the vertices and the corners of each triangle leaves the energy unchanged."""
    from photoshell_cli.shell.model import ShellModel

    rng = np.random.default_rng(6)
    X, T = small_disc
    model = ShellModel(X, T, 0.01, 1.0, 0.3, np.zeros(len(X), bool))
    u = 0.05 * rng.normal(size=X.shape)
    e0 = model.energy(u.ravel(), light(1.5, 20.0, 10.0))
    perm = rng.permutation(len(X))
    inv = np.argsort(perm)
    T2 = inv[T]
    T2 = np.roll(T2, 1, axis=1)  # cyclic shift of the corners keeps orientation
    T2 = T2[rng.permutation(len(T2))]
    m2 = ShellModel(X[perm], T2, 0.01, 1.0, 0.3, np.zeros(len(X), bool))
    e1 = m2.energy(u[perm].ravel(), light(1.5, 20.0, 10.0))
    assert abs(e1 - e0) <= 1e-12 * abs(e0)


def test_thin_shell_gradient_without_cancellation(small_disc):
    """t = 1e-4 and strains ~1e-7: the energy is accurate enough that central
    differences of it still reproduce the gradient to ~1e-6."""
    rng = np.random.default_rng(7)
    model = make_model(small_disc, thickness=1e-4)
    u = 1e-7 * rng.normal(size=model.n_dofs)
    ev = model.evaluate(u, order=1)
    v = rng.normal(size=model.n_dofs)
    v /= np.linalg.norm(v)
    steps = np.array([4e-8, 2e-8, 1e-8])
    exact = float(ev.gradient @ v)
    err = np.array([abs((model.energy(u + h * v) - model.energy(u - h * v)) / (2 * h) - exact) for h in steps])
    assert np.all(err <= 1e-6 * abs(exact)), (err, exact)


@pytest.mark.parametrize("x", [1e-14, 1e-9, 1e-5, 4.9e-2, 5.1e-2, 0.3, -0.3, -0.9])
def test_x_minus_log1p(x):
    from decimal import Decimal, getcontext

    from photoshell_cli.kernels.stretching import x_minus_log1p

    getcontext().prec = 50
    exact = float(Decimal(x) - (Decimal(1) + Decimal(x)).ln())
    assert abs(x_minus_log1p(x) - exact) <= 1e-14 * abs(exact)


def test_load_derivative_against_central_differences(small_disc):
    """dg/dt of the problem (the light moving along the schedule: intensity, psi and
    theta at once) against central differences in t; the error falls like h^2 until
    round-off (the gradient is quadratic in I m, so the model's own difference is exact)."""
    from photoshell_cli.shell.light import Schedule
    from photoshell_cli.shell.problem import ShellProblem

    rng = np.random.default_rng(8)
    model = make_model(small_disc)
    sch = Schedule.from_keyframes([{"time": 0.0, "intensity": 0.5, "psi": 10.0, "theta": 0.0},
                                   {"time": 1.0, "intensity": 2.0, "psi": 50.0, "theta": 90.0}])
    problem = ShellProblem(model, sch)
    u = _random_state(model, rng)
    t = 0.4
    gt = problem.load_derivative(u, t)
    steps = np.array([1e-2, 5e-3, 2.5e-3, 1.25e-3])
    err = np.array([np.linalg.norm((problem.evaluate(u, t + h, 1).gradient - problem.evaluate(u, t - h, 1).gradient)
                                   / (2 * h) - gt) for h in steps])
    assert err[-1] <= 1e-4 * np.linalg.norm(gt)
    assert 1.8 < observed_order(steps, err) < 2.3, err


@pytest.mark.parametrize("threads", [2, 3])
def test_assembly_is_bitwise_the_same_on_any_thread_count(small_disc, threads):
    rng = np.random.default_rng(9)
    one = make_model(small_disc, springs=3, stiffness=0.1, threads=1)
    many = make_model(small_disc, springs=3, stiffness=0.1, threads=threads)
    u = _random_state(one, rng)
    a = one.evaluate(u, light(2.0, 30.0, 10.0), order=2)
    b = many.evaluate(u, light(2.0, 30.0, 10.0), order=2)
    assert a.energy == b.energy
    assert np.array_equal(a.gradient, b.gradient) and np.array_equal(a.hessian, b.hessian)
    assert np.array_equal(a.force_scale, b.force_scale)


def test_no_two_chunks_of_a_colour_share_a_vertex(small_disc):
    model = make_model(small_disc)
    p = model.pattern
    seen_faces = np.zeros(len(model.triangles), int)
    for c in range(len(p.colour_starts) - 1):
        owner = {}
        for k in range(p.colour_starts[c], p.colour_starts[c + 1]):
            faces = p.face_order[p.chunk_starts[k]:p.chunk_starts[k + 1]]
            seen_faces[faces] += 1
            for v in np.unique(model.stencil[faces]):
                if v < 0:
                    continue
                assert owner.setdefault(int(v), k) == k, f"vertex {v} in chunks {owner[int(v)]} and {k}"
    assert np.all(seen_faces == 1)  # every face in exactly one chunk
