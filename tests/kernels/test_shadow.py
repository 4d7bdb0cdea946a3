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
