"""Shared fixtures: small meshes and models, seeded random states."""

from __future__ import annotations

import numpy as np
import pytest


@pytest.fixture(scope="session")
def small_disc():
    from photoshell_cli.mesh.generate import disc

    return disc(1.0, 300)


def make_model(mesh, *, thickness=0.01, poisson=0.3, clamp=3, director=None, springs=0, stiffness=0.0):
    from photoshell_cli.boundary import nearest
    from photoshell_cli.model import ShellModel

    X, T = mesh
    clamped = np.zeros(len(X), bool)
    if clamp:
        clamped[nearest(X, [0.0, 0.0], clamp)] = True
    sv = nearest(X, [0.3, 0.2], springs, exclude=clamped) if springs else np.empty(0, np.int64)
    return ShellModel(X, T, thickness, 1.0, poisson, clamped, director=director,
                      spring_vertices=sv, spring_stiffness=stiffness)


def directional_errors(f, g, u, v, steps):
    """|central difference of f along v - g(u).v| for each step h."""
    exact = float(g(u) @ v)
    return np.array([abs((f(u + h * v) - f(u - h * v)) / (2 * h) - exact) for h in steps]), exact


def observed_order(steps, errors):
    """Slope of log(error) against log(h) (least squares)."""
    return float(np.polyfit(np.log(steps), np.log(errors), 1)[0])
