"""Analytic patch tests: the cylinder isometry and a uniform in-plane stretch."""

from __future__ import annotations

import math

import numpy as np
import pytest

from photoshell_cli.shell.light import DARK
from photoshell_cli.mesh.quality import neighbour_departure
from photoshell_cli.shell.model import ShellModel


@pytest.fixture(scope="module")
def disc_2000():
    from photoshell_cli.mesh.generate import disc

    return disc(1.0, 2000)


def _cylinder(X, rho, axis_deg):
    """Roll the flat reference onto a cylinder of radius rho, axis at axis_deg in-plane."""
    a = math.radians(axis_deg)
    t = np.array([math.cos(a), math.sin(a), 0.0])
    p = np.array([-math.sin(a), math.cos(a), 0.0])
    along = X @ t
    across = X @ p
    r = (along[:, None] * t + (rho * np.sin(across / rho))[:, None] * p
         + (rho * (1 - np.cos(across / rho)))[:, None] * np.array([0, 0, 1.0]))
    return r


@pytest.mark.parametrize("axis_deg", [0, 15, 30, 45, 60, 75, 90])
def test_cylinder_isometry_bending_energy(disc_2000, axis_deg):
    """Bending energy of the rolled disc is D A / (2 rho^2) within 2 % at every axis angle."""
    X, T = disc_2000
    t, nu, rho = 0.01, 0.3, 2.0
    model = ShellModel(X, T, t, 1.0, nu, np.zeros(len(X), bool))
    r = _cylinder(X, rho, axis_deg)
    ev = model.evaluate((r - X).ravel(), order=0)
    D = t**3 / (12 * (1 - nu**2))
    expected = D * model.area.sum() / (2 * rho**2)
    assert abs(ev.parts["bending"] / expected - 1) < 0.02
    # the map is an isometry up to the chord error: stretching is negligible
    assert ev.parts["stretching"] < 1e-3 * ev.parts["bending"]


def test_cylinder_curvature_field(disc_2000):
    """Interior triangles of the cylinder: principal curvatures 1/rho and 0, Gaussian ~ 0."""
    X, T = disc_2000
    model = ShellModel(X, T, 0.01, 1.0, 0.3, np.zeros(len(X), bool))
    rho = 2.0
    u = (_cylinder(X, rho, 30.0) - X).ravel()
    f = model.fields(u)
    interior = np.all(model.stencil[:, 3:] >= 0, axis=1)
    k = f["principal_curvatures"][interior]
    w = model.area[interior]
    assert abs(np.average(k[:, 0], weights=w) * rho - 1) < 0.02
    assert abs(np.average(k[:, 1], weights=w) * rho) < 0.02
    assert abs(np.average(f["gaussian_curvature"][interior], weights=w)) * rho**2 < 0.02


@pytest.mark.parametrize("stretch", [(1.1, 1.0), (1.05, 0.97), (0.9, 0.9)])
def test_uniform_stretch(disc_2000, stretch):
    """u = (diag(l1, l2) - I) X: every triangle has g = diag(l1^2, l2^2), the
    energy is the analytic density times the area, interior forces vanish, and
    the flat sheet has no bending energy."""
    X, T = disc_2000
    l1, l2 = stretch
    t, nu = 0.01, 0.3
    model = ShellModel(X, T, t, 1.0, nu, np.zeros(len(X), bool))
    U = X * np.array([l1 - 1, l2 - 1, 0.0])
    ev = model.evaluate(U.ravel(), order=1)
    mu = 1 / (4 * (1 + nu))
    lam = nu / (2 * (1 - nu**2))
    Ws = mu * (l1**2 + l2**2 - 2 - math.log(l1**2 * l2**2)) + lam * (l1 * l2 - 1) ** 2
    expected = t / 4 * Ws * model.area.sum()
    assert abs(ev.parts["stretching"] / expected - 1) < 1e-12
    assert ev.parts["bending"] < 1e-25
    from photoshell_cli.mesh.quality import boundary_edges

    on_boundary = np.zeros(len(X), bool)
    on_boundary[boundary_edges(T).ravel()] = True
    g = ev.gradient.reshape(-1, 3)
    f = ev.force_scale.reshape(-1, 3)
    inner = ~on_boundary
    assert np.max(np.abs(g[inner])) <= 1e-12 * np.max(f)
    assert np.max(np.abs(g[on_boundary])) > 1e-3 * np.max(f)  # the boundary carries the load


@pytest.mark.parametrize("axis_deg", [0.0, 35.0, 90.0, 140.0])
def test_mean_curvature_tensor_finds_the_axis(disc_2000, axis_deg):
    """The area-averaged curvature tensor of a rolled disc has principal values
    1/rho and 0, the larger across the axis (what summary.json reports)."""
    from photoshell_cli.shell.observables import step_observables

    X, T = disc_2000
    model = ShellModel(X, T, 0.01, 1.0, 0.3, np.zeros(len(X), bool))
    rho = 2.0
    u = (_cylinder(X, rho, axis_deg) - X).ravel()
    obs = step_observables(model, u, model.fields(u), DARK)
    k1, k2 = obs["mean_principal_curvatures"]
    assert abs(k1 * rho - 1) < 0.02 and abs(k2 * rho) < 0.01
    diff = (obs["curvature_direction_deg"] - (axis_deg + 90.0)) % 180.0
    assert min(diff, 180.0 - diff) < 1.0


def test_mean_curvature_tensor_of_a_bowl(disc_2000):
    X, T = disc_2000
    model = ShellModel(X, T, 0.01, 1.0, 0.3, np.zeros(len(X), bool))
    R = 4.0
    Z = R - np.sqrt(R**2 - X[:, 0] ** 2 - X[:, 1] ** 2)
    U = np.zeros_like(X)
    U[:, 2] = Z
    from photoshell_cli.shell.observables import step_observables

    obs = step_observables(model, U.ravel(), model.fields(U.ravel()), DARK)
    k1, k2 = obs["mean_principal_curvatures"]
    assert abs(k1 - k2) < 0.01 * k1
    assert abs(0.5 * (k1 + k2) * R - 1) < 0.03


def test_cylinder_energy_at_the_papers_resolution():
    """At 12417 nodes the built-in disc keeps the mid-edge scheme's cylinder
    energy within 0.5 % at every axis angle (docs/guide/meshes.md: without the ODT
    sweeps of the disc it was 2.2 %, and grew with refinement)."""
    from photoshell_cli.mesh.generate import disc

    X, T = disc(1.0, 12417)
    t, nu, rho = 0.01, 0.3, 2.0
    model = ShellModel(X, T, t, 1.0, nu, np.zeros(len(X), bool))
    expected = t**3 / (12 * (1 - nu**2)) * model.area.sum() / (2 * rho**2)
    for axis_deg in (0.0, 30.0, 60.0, 90.0):
        ev = model.evaluate((_cylinder(X, rho, axis_deg) - X).ravel(), order=0)
        assert abs(ev.parts["bending"] / expected - 1) < 0.005, axis_deg


@pytest.mark.parametrize("axis_deg", [0, 20, 45, 90])
def test_cylinder_curvature_field_has_no_seams(disc_2000, axis_deg):
    """On the built-in disc, the paper's scheme gives a rolled disc the same
    mean curvature on every triangle away from the rim, 1/(2 rho) to the chord
    error: the field has no seam (the ring meshes gave 18 % rms scatter)."""
    X, T = disc_2000
    rho = 2.0
    model = ShellModel(X, T, 0.01, 1.0, 0.4, np.zeros(len(X), bool))
    H = model.fields((_cylinder(X, rho, axis_deg) - X).ravel())["mean_curvature"]
    c = X[T].mean(axis=1)
    deep = np.hypot(c[:, 0], c[:, 1]) < 0.8
    assert np.abs(H[deep] * 2 * rho - 1.0).max() < 1e-3
    d, inner = neighbour_departure(T, H)
    assert np.abs(d[deep[inner]]).max() < 1e-9 / rho


def test_vertex_curvature_of_a_rolled_disc(disc_2000):
    """The vertex mean curvature (area-weighted cell average) of the rolled disc
    is 1/(2 rho) at every vertex away from the rim, to the chord error."""
    X, T = disc_2000
    rho = 2.0
    model = ShellModel(X, T, 0.01, 1.0, 0.4, np.zeros(len(X), bool))
    fields = model.fields((_cylinder(X, rho, 30.0) - X).ravel())
    Hv = model.vertex_fields(fields)["mean_curvature"]
    deep = np.hypot(X[:, 0], X[:, 1]) < 0.8
    assert Hv.shape == (len(X),)
    assert np.abs(Hv[deep] * 2 * rho - 1.0).max() < 1e-3
