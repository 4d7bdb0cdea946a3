"""Self-shadowing on configurations whose shadow is known exactly."""

from __future__ import annotations

import math

import numpy as np
import pytest

from photoshell_cli.kernels.shadow import hidden_faces
from photoshell_cli.mesh.generate import disc


def _grid(nx, ny, width, height):
    """A structured triangulation of [0, width] x [0, height] (points (N, 2), triangles)."""
    x, y = np.meshgrid(np.linspace(0, width, nx + 1), np.linspace(0, height, ny + 1), indexing="ij")
    P = np.stack([x.ravel(), y.ravel()], axis=1)
    idx = np.arange((nx + 1) * (ny + 1)).reshape(nx + 1, ny + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    T = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    return P, T


def _areas(X, T):
    return 0.5 * np.linalg.norm(np.cross(X[T[:, 1]] - X[T[:, 0]], X[T[:, 2]] - X[T[:, 0]]), axis=1)


@pytest.mark.parametrize("psi,theta", [(0.0, 0.0), (30.0, 0.0), (60.0, 45.0), (85.0, 200.0), (120.0, 10.0)])
def test_a_flat_sheet_is_fully_lit(psi, theta):
    X, T = disc(1.0, 2000)
    p, t = math.radians(psi), math.radians(theta)
    m = [math.sin(p) * math.cos(t), math.sin(p) * math.sin(t), -math.cos(p)]
    assert not hidden_faces(X, T, m).any()


def _hairpin(h, nx_per_unit=40, ny=8):
    """A strip folded back on itself: the upper layer x in [0, 1] at z = h, a vertical wall
    at x = 0 from z = h down to 0, the lower layer x in [0, 2] at z = 0 (width 1 in y).
    Returns (X, T, lower): ``lower`` marks the lower layer's faces."""
    length = 1.0 + h + 2.0
    n = int(round(length * nx_per_unit))
    P, T = _grid(n, ny, length, 1.0)
    s, y = P[:, 0], P[:, 1]
    X = np.empty((len(P), 3))
    up, wall = s <= 1.0, (s > 1.0) & (s <= 1.0 + h)
    X[up] = np.stack([1.0 - s[up], y[up], np.full(up.sum(), h)], 1)
    X[wall] = np.stack([np.zeros(wall.sum()), y[wall], h - (s[wall] - 1.0)], 1)
    low = ~(up | wall)
    X[low] = np.stack([s[low] - 1.0 - h, y[low], np.zeros(low.sum())], 1)
    lower = np.all(X[T][:, :, 2] == 0.0, axis=1)
    return X, T, lower


@pytest.mark.parametrize("psi", [0.0, 20.0, 40.0])
def test_a_folded_sheet_shades_the_area_its_upper_layer_and_fold_cover(psi):
    """Light slanted toward +x: on the lower layer, the points whose ray back to the lamp
    meets the upper layer or the fold's wall are x in (0, 1 + h tan psi]; nothing else is
    hidden. Each hidden face is tested by its centroid, so the shaded area is exact up
    to the column of faces the edge of the shadow cuts."""
    h = 0.25
    X, T, lower = _hairpin(h)
    p = math.radians(psi)
    hidden = hidden_faces(X, T, [math.sin(p), 0.0, -math.cos(p)], tolerance=1e-9)
    cx = X[T].mean(axis=1)[:, 0]
    edge = 1.0 + h * math.tan(p)
    expected = lower & (cx <= edge)
    column = 1.0 / 40
    clear = np.abs(cx - edge) > column  # away from the shadow's edge
    # faces touching the fold's foot share vertices with the wall and see past it: the
    # first column of the lower layer is decided by the faces above them
    clear &= ~(lower & (cx < column))
    # (the wall's faces are edge-on at psi = 0, where no light reaches them anyway: not tested)
    assert np.array_equal(hidden[clear & lower], expected[clear & lower])
    assert not hidden[~lower & (X[T].mean(axis=1)[:, 2] >= h - 1e-12)].any()  # the top layer is lit
    area = float(np.sum(_areas(X, T)[hidden & lower]))
    assert abs(area - edge) <= 2 * column


def test_two_parallel_discs_the_lower_is_hidden_under_the_upper():
    X, T = disc(1.0, 3000)
    X2 = 0.5 * X
    X2[:, 2] += 0.5
    hidden = hidden_faces(np.vstack([X, X2]), np.vstack([T, T + len(X)]), [0.0, 0.0, -1.0])
    r = np.hypot(*X[T].mean(axis=1)[:, :2].T)
    assert np.array_equal(hidden[:len(T)], r < 0.5)
    assert not hidden[len(T):].any()


# -- smooth shadows ----------------------------------------------------------------------
from photoshell_cli.kernels.shadow import smooth_visibility  # noqa: E402


def _quintic(s):
    s = min(max(s, 0.0), 1.0)
    return s ** 3 * (10 - 15 * s + 6 * s * s)


def _two_discs(gap, tilt=0.0, n=1500, seed=None):
    """The unit disc at z = 0 and a disc of radius 0.6 above it at height ``gap`` (tilted
    about the y axis by ``tilt`` radians), as one triangulation."""
    X, T = disc(1.0, n)
    X = np.c_[X, np.zeros(len(X))] if X.shape[1] == 2 else X.copy()
    Y, U = disc(0.6, n // 2)
    Y = np.c_[Y, np.zeros(len(Y))] if Y.shape[1] == 2 else Y.copy()
    c, s = math.cos(tilt), math.sin(tilt)
    Y = Y @ np.array([[c, 0, -s], [0, 1, 0], [s, 0, c]]).T
    Y[:, 2] += gap
    return np.vstack([X, Y]), np.vstack([T, U + len(X)]), len(T)


@pytest.mark.parametrize("psi,theta", [(0.0, 0.0), (30.0, 0.0), (60.0, 45.0), (120.0, 10.0)])
def test_a_flat_sheet_is_fully_lit_smoothly(psi, theta):
    X, T = disc(1.0, 2000)
    X = np.c_[X, np.zeros(len(X))] if X.shape[1] == 2 else X
    p, t = math.radians(psi), math.radians(theta)
    V = smooth_visibility(X, T, [math.sin(p) * math.cos(t), math.sin(p) * math.sin(t), -math.cos(p)], 0.05)
    assert np.all(V.v == 1.0) and np.all(V.shade == -1) and not V.gradient.any()


@pytest.mark.parametrize("psi", [0.0, 35.0])
def test_the_smooth_shadow_is_the_lagged_one_where_nothing_is_at_its_edge(psi):
    """A gap of twice the width: every covered face of the lower disc is fully dark and
    the rest fully lit, as the binary shadow has it, away from the shadow's rim."""
    gap, width = 0.1, 0.05
    X, T, lower = _two_discs(gap)
    p = math.radians(psi)
    m = [math.sin(p), 0.0, -math.cos(p)]
    V = smooth_visibility(X, T, m, width)
    hidden = hidden_faces(X, T, m)
    c = X[T].mean(axis=1)
    # the shadow is the upper disc moved by gap tan psi along x: keep clear of its rim
    r = np.hypot(c[:, 0] - gap * math.tan(p), c[:, 1])
    clear = np.abs(r - 0.6) > 0.08
    assert np.array_equal(V.v[clear], 1.0 - hidden[clear].astype(float))
    assert V.v[:lower][clear[:lower]].min() == 0.0 and V.v[lower:].min() == 1.0


@pytest.mark.parametrize("psi", [0.0, 40.0])
def test_inside_the_step_the_visibility_is_the_step_of_the_depth_along_the_beam(psi):
    """A gap of half the width at normal light, and the beam slanted: the depth along
    the beam is gap / cos psi, so a covered face's visibility is 1 - S(gap / (w cos psi))."""
    gap, width = 0.02, 0.05
    X, T, lower = _two_discs(gap)
    p = math.radians(psi)
    V = smooth_visibility(X, T, [math.sin(p), 0.0, -math.cos(p)], width)
    covered = V.covered[:lower]
    assert covered.sum() > 100
    expected = 1.0 - _quintic(gap / (width * math.cos(p)))
    np.testing.assert_allclose(V.v[:lower][covered], expected, rtol=0, atol=1e-12)
    assert np.all(V.shade[covered.nonzero()[0], 0] >= lower)      # shaded by the upper disc


def test_the_visibility_is_invariant_under_a_rigid_motion_of_sheet_and_beam():
    X, T, _ = _two_discs(0.02, tilt=0.2)
    m = np.array([0.3, 0.1, -1.0]) / math.sqrt(1.1)
    a = 0.7
    R = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
    R = R @ np.array([[1, 0, 0], [0, math.cos(0.4), -math.sin(0.4)], [0, math.sin(0.4), math.cos(0.4)]])
    V = smooth_visibility(X, T, m, 0.05)
    W = smooth_visibility(X @ R.T + np.array([0.3, -2.0, 5.0]), T, R @ m, 0.05)
    same = np.all(V.shade == W.shade, axis=1)    # a centroid exactly on a covering edge may pick either face
    assert same.mean() > 0.99
    np.testing.assert_allclose(W.v[same], V.v[same], atol=1e-12)
    np.testing.assert_allclose(W.gradient[same], V.gradient[same] @ R.T, atol=1e-9)


def _directional(X, T, m, width, dX, dm, eps, edge_distance=None):
    Vp = smooth_visibility(X + eps * dX, T, m + eps * dm, width, edge_distance=edge_distance)
    Vm = smooth_visibility(X - eps * dX, T, m - eps * dm, width, edge_distance=edge_distance)
    keep = np.all(Vp.shade == Vm.shade, axis=1)
    return (Vp.v - Vm.v) / (2 * eps), keep


def _motion(X, m, seed):
    """A random motion of every vertex and of the unit beam direction."""
    rng = np.random.default_rng(seed)
    dX = rng.standard_normal(X.shape)
    dm = rng.standard_normal(3)
    return dX, dm - (dm @ m) * m


def _gradient_errors(X, T, m, width, V, faces, dX, dm, steps, edge_distance=None):
    """The largest relative error of ``V``'s directional derivative along ``(dX, dm)`` against
    central differences of step ``steps`` on ``faces`` (where the crossings stay the same)."""
    exact = np.einsum("frq,frq->f", V.gradient, dX[V.vertices]) + V.direction_gradient @ dm
    errs = []
    for eps in steps:
        fd, keep = _directional(X, T, m, width, dX, dm, eps, edge_distance)
        sel = faces & keep
        errs.append(np.max(np.abs(fd[sel] - exact[sel])) / np.max(np.abs(exact[sel])))
    return errs


def test_the_visibility_gradient_is_exact_by_central_differences():
    """On a tilted upper disc half a width above the lower, every covered face's v lies
    inside the step: the directional derivative of v along a random motion of every vertex
    and of the beam matches the gradient, the error falling like h^2."""
    X, T, lower = _two_discs(0.025, tilt=0.15)
    width = 0.05
    m = np.array([0.2, -0.1, -1.0])
    m /= np.linalg.norm(m)
    dX, dm = _motion(X, m, 3)
    V = smooth_visibility(X, T, m, width)
    inside = (V.v > 0.01) & (V.v < 0.99)
    assert inside.sum() > 100
    errs = _gradient_errors(X, T, m, width, V, inside, dX, dm, (1e-4, 5e-5, 2.5e-5))
    assert errs[-1] < 1e-5, errs
    rates = [math.log2(errs[k] / errs[k + 1]) for k in range(2)]
    assert all(1.8 < r < 2.2 for r in rates), (errs, rates)


def _tent(height=0.3, slope=1.0, h=0.05):
    """A flat strip x in [-1.2, 1.8], y in [0, 0.5] with a ridge ``z = height - slope |x|``
    over ``|x| < height / slope``; grid lines at the ridge and its feet keep every face planar."""
    nx, ny = int(round(3.0 / h)), int(round(0.5 / h))
    P, T = _grid(nx, ny, 3.0, 0.5)
    x = P[:, 0] - 1.2
    z = np.maximum(height - slope * np.abs(x), 0.0)
    return np.c_[x, P[:, 1], z], T


def _tent_chord(xc, height, slope, psi):
    """The length along the beam of the ray from the base point ``xc`` through the ridge
    (0 where it passes over the apex): the front face's crossing less the back face's."""
    s, c = math.sin(psi), math.cos(psi)
    if xc / math.tan(psi) >= height:
        return 0.0
    back = (height - slope * xc) / (c - slope * s)
    front = (height + slope * xc) / (c + slope * s)
    return front - back


def test_a_ridge_shades_its_lee_by_the_chord_of_the_ray_through_it():
    """The ridge's shadow on the flat strip behind it: each covered face's visibility is the
    step of the ray's chord through the ridge, which falls to 0 at the grazing ray, so v
    rises to 1 across the shadow's edge with no jump (the depth to the first crossing would
    stay at the ridge's distance there)."""
    height, slope, psi, width = 0.3, 1.0, math.radians(60.0), 0.1
    X, T = _tent(height, slope)
    V = smooth_visibility(X, T, [math.sin(psi), 0.0, -math.cos(psi)], width)
    c = X[T].mean(axis=1)
    base = (c[:, 2] == 0.0) & (c[:, 0] > height / slope + 0.06)
    edge = height * math.tan(psi)
    behind = base & (c[:, 0] < edge)
    assert behind.sum() > 50
    expected = np.array([1.0 - _quintic(_tent_chord(x, height, slope, psi) / width) for x in c[behind, 0]])
    np.testing.assert_allclose(V.v[behind], expected, rtol=0, atol=1e-12)
    assert np.all(V.shade[behind, 1] >= 0)          # two crossings: a chord
    inside = behind & (V.v > 1e-3) & (V.v < 1 - 1e-3)
    assert inside.sum() >= 10                        # a resolved penumbra at the shadow's edge
    assert np.all(V.v[base & (c[:, 0] > edge)] == 1.0)


def test_the_chord_gradient_is_exact_by_central_differences():
    height, slope, psi, width = 0.3, 1.0, math.radians(60.0), 0.1
    X, T = _tent(height, slope)
    m = np.array([math.sin(psi), 0.0, -math.cos(psi)])
    dX, dm = _motion(X, m, 5)
    V = smooth_visibility(X, T, m, width)
    inside = (V.v > 0.01) & (V.v < 0.99) & (V.shade[:, 1] >= 0)
    assert inside.sum() >= 10
    errs = _gradient_errors(X, T, m, width, V, inside, dX, dm, (4e-5, 2e-5, 1e-5))
    assert errs[-1] < 1e-5, errs
    rates = [math.log2(errs[k] / errs[k + 1]) for k in range(2)]
    assert all(1.8 < r < 2.2 for r in rates), (errs, rates)


def test_a_flaps_free_edge_casts_a_fading_shade_with_the_boundary_distance():
    """The upper disc far above the lower (the depth step saturated): without the boundary
    distance its rim's shadow is a jump; with it a covered face's visibility is 1 - S(delta /
    w), delta the hit point's distance to the upper disc's rim (0.6 - r at normal light, to
    the mesh's size), so it rises to 1 at the rim."""
    from photoshell_cli.kernels.shadow import boundary_distance

    gap, width = 0.2, 0.1
    X, T, lower = _two_discs(gap, n=3000)
    m = [0.0, 0.0, -1.0]
    sharp = smooth_visibility(X, T, m, width)
    delta = boundary_distance(X, T)
    V = smooth_visibility(X, T, m, width, edge_distance=delta)
    c = X[T].mean(axis=1)
    r = np.hypot(c[:lower, 0], c[:lower, 1])
    covered = V.covered[:lower]
    assert set(np.unique(sharp.v[:lower][covered])) == {0.0}          # a jump at the rim
    expected = np.array([1.0 - _quintic((0.6 - x) / width) for x in r[covered]])
    assert np.max(np.abs(V.v[:lower][covered] - expected)) < 0.12
    fading = covered & (V.v[:lower] > 0.05) & (V.v[:lower] < 0.95)
    assert fading.sum() > 50 and np.all(r[fading] > 0.6 - width - 0.03)
    assert np.all(V.v[lower:] == 1.0)


def test_the_fading_edges_gradient_is_exact_by_central_differences():
    from photoshell_cli.kernels.shadow import boundary_distance

    X, T, lower = _two_discs(0.03, tilt=0.15)
    width = 0.05
    delta = boundary_distance(X, T)
    m = np.array([0.2, -0.1, -1.0])
    m /= np.linalg.norm(m)
    dX, dm = _motion(X, m, 9)
    V = smooth_visibility(X, T, m, width, edge_distance=delta)
    sharp = smooth_visibility(X, T, m, width)
    edge = (np.abs(V.v - sharp.v) > 1e-3) & (V.v > 0.01) & (V.v < 0.99)
    assert edge.sum() > 20
    errs = _gradient_errors(X, T, m, width, V, edge, dX, dm, (4e-5, 2e-5, 1e-5), edge_distance=delta)
    assert errs[-1] < 1e-5, errs
    rates = [math.log2(errs[k] / errs[k + 1]) for k in range(2)]
    assert all(1.7 < r < 2.3 for r in rates), (errs, rates)
