"""The per-step observables of summary.json on shapes whose answers are known:
a perfect cylinder at a chosen axis angle, rigid rotations of a flat sheet,
a paraboloidal bowl; and the keys of a real run's steps."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from photoshell_cli.shell.light import Light
from photoshell_cli.shell.observables import axis_offset_deg, step_observables

from helpers import make_model


@pytest.fixture(scope="module")
def disc_mesh():
    from photoshell_cli.mesh.generate import disc

    return disc(1.0, 2000)


def rotation_z(deg):
    a = math.radians(deg)
    return np.array([[math.cos(a), -math.sin(a), 0.0], [math.sin(a), math.cos(a), 0.0], [0.0, 0.0, 1.0]])


def rotation(axis, deg):
    """Rodrigues' rotation by ``deg`` about the unit vector ``axis``."""
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    a = math.radians(deg)
    return np.eye(3) + math.sin(a) * K + (1 - math.cos(a)) * K @ K


def line_diff(a, b):
    """a - b for two line directions in degrees, mod 180 into [-90, 90)."""
    return (a - b + 90.0) % 180.0 - 90.0


def observe(model, positions, psi=0.0, theta=0.0, intensity=0.1):
    """step_observables of the model placed at ``positions`` (N, 3) under the light."""
    light = Light.of(intensity, psi, theta)
    u = (positions - model.vertices)[model.free_vertices].ravel()
    return step_observables(model, u, model.fields(u, light), light)


def cylinder(model, axis_deg, curvature):
    """The reference disc rolled isometrically onto a cylinder with its axis at
    ``axis_deg`` through the centre (analytic.cylinder_shape, turned about z)."""
    from photoshell_cli.shell.analytic import cylinder_shape

    R = rotation_z(axis_deg)
    local = model.vertices @ R  # reference points in the cylinder's frame (axis = local x)
    return cylinder_shape(local[:, :2], curvature) @ R.T


# --------------------------------------------------------------- the axis


@pytest.mark.parametrize("axis", [0.0, 20.0, 45.0, 90.0, 137.0, 170.0])
def test_cylinder_axis_and_anisotropy(disc_mesh, axis):
    model = make_model(disc_mesh, clamp=1)  # vertex 0, the centre, stays where it is
    curvature = 0.8
    obs = observe(model, cylinder(model, axis, curvature))
    k1, k2 = obs["mean_principal_curvatures"]
    assert k1 == pytest.approx(curvature, rel=0.02)
    assert abs(k2) < 0.01 * curvature
    assert obs["anisotropy"] > 0.98
    assert abs(line_diff(obs["axis_direction_deg"], axis)) < 0.5, obs["axis_direction_deg"]
    assert abs(line_diff(obs["curvature_direction_deg"], axis + 90.0)) < 0.5
    assert 0.0 <= obs["axis_direction_deg"] < 180.0


@pytest.mark.parametrize("theta, expected", [(0.0, 30.0), (30.0, 0.0), (60.0, -30.0), (210.0, 0.0),
                                             (-150.0, 0.0), (390.0, 0.0), (100.0, -70.0)])
def test_tracking_error(disc_mesh, theta, expected):
    model = make_model(disc_mesh, clamp=1)
    obs = observe(model, cylinder(model, 30.0, 0.5), psi=30.0, theta=theta)
    assert obs["tracking_error_deg"] == pytest.approx(expected, abs=0.5)


def test_tracking_error_is_null_without_a_direction(disc_mesh):
    model = make_model(disc_mesh, clamp=1)
    shape = cylinder(model, 30.0, 0.5)
    obs = observe(model, shape, psi=0.0, theta=45.0)  # vertical light: no in-plane direction
    assert obs["tracking_error_deg"] is None and obs["normal_tilt_toward_light_deg"] is None
    assert abs(line_diff(obs["axis_direction_deg"], 30.0)) < 0.5
    bowl = model.vertices + np.outer(0.25 * np.sum(model.vertices[:, :2] ** 2, axis=1), [0, 0, 1])
    obs = observe(model, bowl, psi=30.0, theta=0.0)  # isotropic: no axis to track
    assert obs["anisotropy"] < 0.05 and obs["tracking_error_deg"] is None
    assert json.loads(json.dumps(obs)) == obs  # plain JSON (null, floats, lists)


@pytest.mark.parametrize("axis, theta, expected", [
    (10.0, 0.0, 10.0), (170.0, 0.0, -10.0), (10.0, 180.0, 10.0), (90.0, 0.0, 90.0),
    (0.0, 90.0, 90.0), (0.0, 270.0, 90.0), (45.0, 44.0, 1.0), (0.0, 350.0, 10.0), (0.0, 360.0, 0.0),
])
def test_axis_offset_range(axis, theta, expected):
    value = axis_offset_deg(axis, theta)
    assert value == pytest.approx(expected, abs=1e-12)
    assert -90.0 < value <= 90.0


# ------------------------------------------------------------- the tilts


@pytest.mark.parametrize("theta", [0.0, 30.0, 135.0, 270.0])
@pytest.mark.parametrize("alpha", [5.0, 25.0, 60.0])
def test_rigid_rotation_toward_the_light(disc_mesh, theta, alpha):
    """A flat sheet turned rigidly by ``alpha`` so that its normal leans toward the
    lamp (light propagates along m, so the lamp is at -m: horizontally toward
    -(cos theta, sin theta))."""
    model = make_model(disc_mesh, clamp=1)
    t = math.radians(theta)
    lamp = -np.array([math.cos(t), math.sin(t), 0.0])
    hinge = np.cross([0.0, 0.0, 1.0], lamp)  # turning about it tips +z toward the lamp
    R = rotation(hinge, alpha)
    assert np.allclose(R @ [0, 0, 1], [*(math.sin(math.radians(alpha)) * lamp[:2]), math.cos(math.radians(alpha))])
    obs = observe(model, model.vertices @ R.T, psi=40.0, theta=theta)
    assert obs["normal_tilt_deg"] == pytest.approx(alpha, abs=1e-9)
    assert obs["normal_tilt_toward_light_deg"] == pytest.approx(alpha, abs=1e-9)
    assert obs["rim_height"] == pytest.approx(0.0, abs=1e-3)  # the disc's rim about its centre
    reach = np.max(np.abs(model.vertices @ lamp))  # the farthest vertex from the hinge
    assert obs["max_displacement"] == pytest.approx(2 * math.sin(math.radians(alpha) / 2) * reach, rel=1e-9)
    # turned the other way: away from the lamp
    away = observe(model, model.vertices @ rotation(hinge, -alpha).T, psi=40.0, theta=theta)
    assert away["normal_tilt_deg"] == pytest.approx(alpha, abs=1e-9)
    assert away["normal_tilt_toward_light_deg"] == pytest.approx(-alpha, abs=1e-9)
    # turned sideways (about the horizontal direction of the lamp): tilted, but not toward it
    side = observe(model, model.vertices @ rotation(lamp, alpha).T, psi=40.0, theta=theta)
    assert side["normal_tilt_deg"] == pytest.approx(alpha, abs=1e-9)
    assert side["normal_tilt_toward_light_deg"] == pytest.approx(0.0, abs=1e-9)


def test_edge_on_sheet(disc_mesh):
    """The pinned sheet's equilibrium: turned edge-on to light at psi, its normal
    tips away from the lamp by 90 - psi and m.n = 0 everywhere."""
    model = make_model(disc_mesh, clamp=1)
    psi = 30.0
    R = rotation([0.0, 1.0, 0.0], 90.0 - psi)  # about y: +z tips toward +x, away from a lamp at -x
    obs = observe(model, model.vertices @ R.T, psi=psi, theta=0.0)
    assert obs["mean_m_dot_n"] == pytest.approx(0.0, abs=1e-12)
    assert obs["normal_tilt_deg"] == pytest.approx(90.0 - psi, abs=1e-9)
    assert obs["normal_tilt_toward_light_deg"] == pytest.approx(-(90.0 - psi), abs=1e-9)


def test_flat_sheet_at_rest(disc_mesh):
    model = make_model(disc_mesh, clamp=5)
    obs = observe(model, model.vertices, psi=20.0, theta=10.0)
    assert obs["normal_tilt_deg"] == 0.0 and obs["normal_tilt_toward_light_deg"] == 0.0
    assert obs["rim_height"] == 0.0 and obs["anisotropy"] == 0.0 and obs["tracking_error_deg"] is None
    assert obs["mean_m_dot_n"] == pytest.approx(-math.cos(math.radians(20.0)))


# --------------------------------------------------------------- rim height


@pytest.mark.parametrize("curvature", [0.1, 0.6, -0.4])
def test_bowl_rim_height(disc_mesh, curvature):
    """A paraboloid z = k r^2 / 2 over the disc of radius 1: the rim (on r = 1)
    stands k / 2 above the centre, which the clamp holds at z = 0."""
    model = make_model(disc_mesh, clamp=5)
    X = model.vertices
    z = 0.5 * curvature * np.sum(X[:, :2] ** 2, axis=1)
    z[model.clamped] = 0.0
    obs = observe(model, X + np.outer(z, [0, 0, 1]))
    assert obs["rim_height"] == pytest.approx(0.5 * curvature, rel=1e-9)
    assert obs["anisotropy"] < 0.02
    assert obs["normal_tilt_deg"] == pytest.approx(0.0, abs=0.05)  # symmetric: the mean normal is +z


def test_rim_height_of_a_cylinder(disc_mesh):
    """Rolled across y: the rim rises by rho (1 - cos(y / rho)), mean over the rim."""
    model = make_model(disc_mesh, clamp=1)
    k = 0.5
    shape = cylinder(model, 0.0, k)
    from photoshell_cli.mesh.quality import boundary_edges

    rim = np.unique(boundary_edges(model.triangles))
    y = model.vertices[rim, 1]
    expected = np.mean((1 - np.cos(k * y)) / k)
    assert observe(model, shape)["rim_height"] == pytest.approx(expected, rel=1e-9)


# ---------------------------------------------------------------- in a run


def test_keys_of_a_run(small_case, tmp_path):
    from typer.testing import CliRunner

    from photoshell_cli.cli.main import app

    case = small_case("c.toml", psi=30.0, theta=45.0)
    res = CliRunner().invoke(app, ["run", str(case), "-o", str(tmp_path / "out"), "-q"])
    assert res.exit_code == 0, res.output
    steps = json.loads((tmp_path / "out" / "summary.json").read_text())["steps"]
    for s in steps:
        for key in ("mean_principal_curvatures", "anisotropy", "curvature_direction_deg",
                    "axis_direction_deg", "tracking_error_deg", "normal_tilt_deg",
                    "normal_tilt_toward_light_deg", "rim_height", "max_displacement", "mean_m_dot_n"):
            assert key in s, key
        assert s["axis_direction_deg"] == pytest.approx((s["curvature_direction_deg"] + 90.0) % 180.0)
    last = steps[-1]
    assert last["rim_height"] > 0.0  # the edges curl up toward the lamp
    assert isinstance(last["normal_tilt_toward_light_deg"], float)


def test_the_watchable_names_are_exactly_the_numbers_a_step_records(disc_mesh):
    """STEP_SCALARS and STEP_LISTS (what a user's event may watch) are the keys
    step_observables gives, so the one list cannot drift from the other."""
    from photoshell_cli.shell.observables import STEP_LISTS, STEP_SCALARS

    model = make_model(disc_mesh, clamp=5)
    obs = observe(model, cylinder(model, 30.0, 0.5), psi=20.0, theta=10.0)
    assert set(STEP_SCALARS) | set(STEP_LISTS) == set(obs)
    for name, n in STEP_LISTS.items():
        assert len(obs[name]) == n
    assert all(isinstance(obs[k], float) for k in STEP_SCALARS)


def test_the_raised_centroid_sits_under_a_bump_and_follows_it():
    """A Gaussian bump on a flat rectangle: the raised centroid is the bump's centre (its
    weight is symmetric about it), and moves with it; flat, it is the area centroid."""
    from photoshell_cli.mesh.generate import rectangle
    from photoshell_cli.shell.model import ShellModel
    from photoshell_cli.shell.observables import raised_centroid

    X, T = rectangle(2.0, 0.5, 800)
    X = np.c_[X, np.zeros(len(X))] if X.shape[1] == 2 else X.copy()
    model = ShellModel(X, T, 0.01, 1.0, 0.3, np.zeros(len(X), bool))
    A = model.area
    flat = raised_centroid(model, X)
    np.testing.assert_allclose(flat, (A @ X[T].mean(axis=1)) / A.sum(), atol=1e-12)
    for x0 in (-0.3, 0.2):
        Y = X.copy()
        Y[:, 2] = np.exp(-((X[:, 0] - x0) ** 2 + X[:, 1] ** 2) / 0.01)
        c = raised_centroid(model, Y)
        assert abs(c[0] - x0) < 0.01 and abs(c[1]) < 0.01
