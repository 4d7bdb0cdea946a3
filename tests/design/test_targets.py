"""The analytic target surfaces of a shape objective (design/objective.surface_target) against
their definitions: the sphere and the cylinder are isometric images of the flat sheet on
surfaces of the given radius, tangent at the clamp point; the saddle and the paraboloid lift
each vertex by their height function, and the saddle is the paraboloid of curvatures 2a, -2a."""

from __future__ import annotations

import numpy as np
import pytest

from photoshell_cli.design.objective import surface_target


@pytest.fixture
def sheet():
    """A flat grid over [-1, 1]^2 at z = 0.3, the clamp at its middle vertex (not the origin)."""
    g = np.linspace(-1.0, 1.0, 21)
    x, y = np.meshgrid(g + 0.2, g - 0.1)
    X = np.column_stack([x.ravel(), y.ravel(), np.full(x.size, 0.3)])
    clamped = np.zeros(len(X), bool)
    clamped[len(X) // 2] = True
    return X, clamped


def test_the_sphere_keeps_each_vertex_distance_from_the_clamp_as_arc_length(sheet):
    X, clamped = sheet
    x0 = X[clamped][0]
    for R in (2.5, -2.5):
        T = surface_target(X, clamped, {"surface": "sphere", "radius": R})
        centre = x0 + np.array([0.0, 0.0, R])
        assert np.allclose(np.linalg.norm(T - centre, axis=1), abs(R), atol=1e-12)
        chord = np.linalg.norm(T - x0, axis=1)
        s = np.linalg.norm(X - x0, axis=1)
        assert np.allclose(chord, 2 * abs(R) * np.sin(s / (2 * abs(R))), atol=1e-12)  # arc s on the circle
        rise = T[:, 2] - 0.3
        assert (rise * np.sign(R) >= 0).all() and abs(rise).max() > 0.1             # bowl up, dome down


def test_the_cylinder_is_the_sheet_rolled_across_its_axis(sheet):
    X, clamped = sheet
    x0 = X[clamped][0]
    R, axis = 1.5, 30.0
    T = surface_target(X, clamped, {"surface": "cylinder", "radius": R, "axis": axis})
    ea = np.array([np.cos(np.radians(axis)), np.sin(np.radians(axis)), 0.0])
    rel = T - (x0 + np.array([0.0, 0.0, R]))
    off_axis = rel - np.outer(rel @ ea, ea)
    assert np.allclose(np.linalg.norm(off_axis, axis=1), R, atol=1e-12)
    assert np.allclose((T - x0) @ ea, (X - x0) @ ea, atol=1e-12)                       # along the axis: unmoved
    # rolled without stretching: neighbours along a grid line keep their distance to O(h^3 / R^2)
    i, j = np.arange(20), np.arange(1, 21)
    d0, d1 = np.linalg.norm(X[j] - X[i], axis=1), np.linalg.norm(T[j] - T[i], axis=1)
    assert np.max(np.abs(d1 - d0)) < 1e-3 * 0.1


def test_the_saddle_and_the_paraboloid_lift_by_their_height_and_agree(sheet):
    X, clamped = sheet
    x0 = X[clamped][0]
    a, angle = 0.04, 25.0
    c, s = np.cos(np.radians(angle)), np.sin(np.radians(angle))
    xp, yp = (X[:, 0] - x0[0]) * c + (X[:, 1] - x0[1]) * s, -(X[:, 0] - x0[0]) * s + (X[:, 1] - x0[1]) * c
    saddle = surface_target(X, clamped, {"surface": "saddle", "a": a, "angle": angle})
    assert np.allclose(saddle[:, :2], X[:, :2]) and np.allclose(saddle[:, 2], 0.3 + a * (xp**2 - yp**2), atol=1e-14)
    bowl = surface_target(X, clamped, {"surface": "paraboloid", "k1": 0.3, "k2": 0.1, "angle": angle})
    assert np.allclose(bowl[:, 2], 0.3 + 0.5 * (0.3 * xp**2 + 0.1 * yp**2), atol=1e-14)
    same = surface_target(X, clamped, {"surface": "paraboloid", "k1": 2 * a, "k2": -2 * a, "angle": angle})
    assert np.allclose(same, saddle, atol=1e-14)
    # in metres: a length of 0.01 m makes curvatures per metre 100 times smaller per case length
    scaled = surface_target(X, clamped, {"surface": "paraboloid", "k1": 30.0, "k2": 10.0, "angle": angle}, 0.01)
    assert np.allclose(scaled, bowl, atol=1e-14)
