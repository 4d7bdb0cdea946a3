"""The curved built-in meshes: spherical cap and cylindrical shell.

Geometry (on the surface, rim, centre vertex, orientation, symmetry), quality
(the angle guarantee), the model's reference curvature on them, and the
cylinder patch test at every axis angle on the rolled disc.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from photoshell_cli.errors import MeshError
from photoshell_cli.mesh.generate import (
    MIN_ANGLE_DEG,
    cylindrical_shell,
    disc,
    spherical_cap,
)
from photoshell_cli.mesh.quality import (
    boundary_edges,
    boundary_loops,
    check_mesh,
    mesh_quality,
)
from photoshell_cli.shell.model import ShellModel

NODES = 1500


def face_normals(v, t):
    n = np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]])
    return n / np.linalg.norm(n, axis=1)[:, None]


def flat_model(v, t, thickness=0.01, poisson=0.3):
    return ShellModel(v, t, thickness, 1.0, poisson, np.zeros(len(v), bool))


def interior_average(model, values):
    inner = np.all(model.stencil[:, 3:] >= 0, axis=1)
    return np.average(values[inner], axis=0, weights=model.area[inner])


@pytest.fixture(scope="module")
def disc_2000():
    return disc(1.0, 2000)


# -------------------------------------------------------------- spherical cap
@pytest.mark.parametrize("rc", [10.025, -10.025, 2.0, -2.0, 1.05])
def test_cap_lies_on_its_sphere_with_rim_at_radius(rc):
    v, t = spherical_cap(1.0, rc, NODES)
    centre = np.array([0.0, 0.0, -rc])
    assert np.max(np.abs(np.linalg.norm(v - centre, axis=1) - abs(rc))) < 1e-12 * abs(rc)
    rim = np.unique(boundary_edges(t))
    assert np.max(np.abs(np.hypot(v[rim, 0], v[rim, 1]) - 1.0)) < 1e-13
    # the rim is the last ring, and only the rim is on the boundary
    assert np.array_equal(rim, np.arange(len(v) - len(rim), len(v)))
    # vertex 0 is the pole at the origin, the highest point for rc > 0
    assert np.array_equal(v[0], [0.0, 0.0, 0.0])
    assert np.count_nonzero(np.all(v == 0.0, axis=1)) == 1
    assert (v[1:, 2] < 0).all() if rc > 0 else (v[1:, 2] > 0).all()
    depth = 1.0 / (rc * (1.0 + math.sqrt(1.0 - 1.0 / rc**2)))  # sagitta R^2 / (Rc (1 + cos))
    assert v[rim, 2] == pytest.approx(-depth, abs=1e-13)


@pytest.mark.parametrize("rc", [10.025, -10.025, 2.0, 1.05])
@pytest.mark.parametrize("nodes", [20, 300, 2000])
def test_cap_count_angles_topology(rc, nodes):
    v, t = spherical_cap(1.0, rc, nodes)
    assert len(v) == len(disc(1.0, nodes)[0])  # same count rule as the disc
    if nodes >= 300:
        assert abs(len(v) - nodes) <= 0.01 * nodes
    q = mesh_quality(v, t)
    assert q["min_angle_deg"] >= MIN_ANGLE_DEG
    if nodes >= 300:  # what is measured (docs/guide/meshes.md); the guarantee is 30
        assert q["min_angle_deg"] >= 39.0
    assert q["max_angle_deg"] < 120.0
    assert q["euler_characteristic"] == 1 and boundary_loops(t) == 1
    v2, t2 = check_mesh(v, t, "cap")  # passes the import check unchanged
    assert np.array_equal(v2, v) and np.array_equal(t2, t)


@pytest.mark.parametrize("rc", [10.025, -10.025, 2.0, -2.0])
def test_cap_normals_up_and_consistently_outward(rc):
    v, t = spherical_cap(1.0, rc, NODES)
    n = face_normals(v, t)
    assert (n[:, 2] > 0).all()
    c = v[t].mean(axis=1) - np.array([0.0, 0.0, -rc])
    radial = np.sum(n * c, axis=1) / np.linalg.norm(c, axis=1)
    # away from the sphere's centre for a dome, toward it for a bowl; nearly radial
    assert (np.sign(rc) * radial > 0.999).all()


def test_cap_is_axisymmetric_and_mirrored_by_the_sign():
    up, t = spherical_cap(1.0, 2.0, NODES)
    down, t2 = spherical_cap(1.0, -2.0, NODES)
    assert np.array_equal(t, t2) and np.array_equal(up[:, :2], down[:, :2])
    assert np.array_equal(up[:, 2], -down[:, 2] + 0.0)
    h = np.hypot(up[:, 0], up[:, 1])
    z = -h**2 / (2.0 * (1.0 + np.sqrt(1.0 - (h / 2.0) ** 2)))  # height is a function of h only
    assert np.max(np.abs(up[:, 2] - z)) < 1e-14


def test_cap_is_the_disc_mapped_conformally():
    """Same triangles as the disc; angles change by O((h/Rc)^2) only, even at Rc = 2."""
    flat, t = disc(2.0 / (1.0 + math.sqrt(0.75)), NODES)
    v, t2 = spherical_cap(1.0, 2.0, NODES)
    assert np.array_equal(t, t2)

    def angles(x):
        p = x[t]
        out = []
        for i in range(3):
            a, b = p[:, (i + 1) % 3] - p[:, i], p[:, (i + 2) % 3] - p[:, i]
            out.append(np.arctan2(np.linalg.norm(np.cross(a, b), axis=1), np.sum(a * b, axis=1)))
        return np.degrees(np.stack(out, axis=1))

    assert np.max(np.abs(angles(v) - angles(flat))) < 0.5


def test_cap_deterministic():
    a = spherical_cap(1.0, -3.0, 700)
    b = spherical_cap(1.0, -3.0, 700)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])


@pytest.mark.parametrize(
    "args, text",
    [
        ((1.0, 1.0, 300), r"\|curvature_radius\| must be > radius"),
        ((1.0, -0.5, 300), r"\|curvature_radius\| must be > radius .*got curvature_radius = -0.5"),
        ((1.0, 0.0, 300), "curvature_radius must be a nonzero finite number"),
        ((1.0, float("inf"), 300), "curvature_radius must be a nonzero finite number"),
        ((1.0, "2", 300), "curvature_radius must be a nonzero number"),
        ((0.0, 2.0, 300), "radius must be a positive"),
        ((1.0, 2.0, 3), "nodes must be between 7"),
    ],
)
def test_cap_rejects_bad_arguments(args, text):
    with pytest.raises(MeshError, match=r"^spherical_cap: .*" + text):
        spherical_cap(*args)


@pytest.mark.parametrize("rc", [10.025, -10.025, 2.0])
def test_model_reference_curvature_of_the_cap(rc):
    """bbar from the rest mesh: H = -1/Rc Id (a dome, rc > 0, with +z normals has
    negative curvature in the sign convention of docs/report/derivation.md), K = 1/Rc^2; zero energy
    and force at rest."""
    v, t = spherical_cap(1.0, rc, NODES)
    model = flat_model(v, t)
    assert "reference_curvature" in model.terms()
    f = model.fields(np.zeros(model.n_dofs))
    assert interior_average(model, f["mean_curvature"]) * rc == pytest.approx(-1.0, abs=0.01)
    assert interior_average(model, f["gaussian_curvature"]) * rc**2 == pytest.approx(1.0, abs=0.01)
    c = interior_average(model, f["curvature_tensor"])  # (xx, yy, xy), projected on x-y
    assert abs(c[0] - c[1]) * abs(rc) < 0.005 and abs(c[2]) * abs(rc) < 0.005  # umbilic
    ev = model.evaluate(np.zeros(model.n_dofs), order=1)
    assert ev.energy == 0.0 and np.max(np.abs(ev.gradient)) == 0.0


# ---------------------------------------------------------- cylindrical shell
@pytest.mark.parametrize("rc, axis_deg", [(10.025, 0.0), (-10.025, 0.0), (2.0, 37.0), (-0.5, 90.0)])
def test_cylinder_lies_on_its_cylinder(rc, axis_deg):
    v, t = cylindrical_shell(1.0, rc, axis_deg, NODES)
    a = math.radians(axis_deg)
    along = np.array([math.cos(a), math.sin(a), 0.0])
    rel = v - np.array([0.0, 0.0, -rc])
    off_axis = rel - np.outer(rel @ along, along)
    assert np.max(np.abs(np.linalg.norm(off_axis, axis=1) - abs(rc))) < 1e-12 * max(1.0, abs(rc))
    assert np.array_equal(v[0], [0.0, 0.0, 0.0])
    flat, t2 = disc(1.0, NODES)
    assert np.array_equal(t, t2)
    # the roll is an isometry: along-axis coordinate kept, arc length across kept
    np.testing.assert_allclose(v @ along, flat @ along, atol=1e-14)
    across = np.array([-math.sin(a), math.cos(a), 0.0])
    sign = math.copysign(1.0, rc)
    arc = rc * np.arctan2(sign * (v @ across), sign * (rc + v[:, 2]))
    np.testing.assert_allclose(arc, flat @ across, atol=1e-13)


@pytest.mark.parametrize("rc", [10.025, 2.0, -0.35])
def test_cylinder_keeps_the_disc_triangles(rc):
    flat, t = disc(1.0, NODES)
    v, _ = cylindrical_shell(1.0, rc, 20.0, NODES)
    e = np.unique(np.sort(t[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1), axis=0)
    arc = np.linalg.norm(flat[e[:, 1]] - flat[e[:, 0]], axis=1)
    chord = np.linalg.norm(v[e[:, 1]] - v[e[:, 0]], axis=1)
    assert np.all(chord <= arc * (1 + 1e-14))
    assert np.max(1 - chord / arc) <= (np.max(arc) / rc) ** 2 / 24 * 1.01  # chord error only
    q = mesh_quality(v, t)
    assert q["min_angle_deg"] >= MIN_ANGLE_DEG
    assert abs(q["min_angle_deg"] - mesh_quality(flat, t)["min_angle_deg"]) < 0.5
    assert q["euler_characteristic"] == 1 and boundary_loops(t) == 1


@pytest.mark.parametrize("rc", [10.025, -10.025, 0.7])
@pytest.mark.parametrize("axis_deg", [0.0, 45.0, 120.0])
def test_cylinder_normals_up(rc, axis_deg):
    v, t = cylindrical_shell(1.0, rc, axis_deg, 600)
    n = face_normals(v, t)
    assert (n[:, 2] > 0).all()  # |rc| > 2 R / pi
    _, t2 = check_mesh(v, t, "cyl")
    assert np.array_equal(t2, t)


def test_cylinder_axis_wraps():
    base = cylindrical_shell(1.0, 3.0, 10.0, 500)[0]
    for axis in (370.0, -350.0, 190.0):
        other = cylindrical_shell(1.0, 3.0, axis, 500)[0]
        assert np.max(np.abs(other - base)) < 1e-12, axis


def test_cylinder_mirror_and_symmetry():
    """Rc and -Rc are mirror images; with the axis along x the height is a
    function of y alone."""
    up = cylindrical_shell(1.0, 2.0, 0.0, 800)[0]
    down = cylindrical_shell(1.0, -2.0, 0.0, 800)[0]
    assert np.array_equal(up[:, :2], down[:, :2]) and np.array_equal(up[:, 2], -down[:, 2] + 0.0)
    flat = disc(1.0, 800)[0]
    np.testing.assert_allclose(up[:, 2], 2.0 * (np.cos(flat[:, 1] / 2.0) - 1.0), atol=1e-15)
    assert np.array_equal(up[:, 0], flat[:, 0])


@pytest.mark.parametrize(
    "args, text",
    [
        ((1.0, 0.3, 0.0, 300), r"\|curvature_radius\| must be > radius / pi"),
        ((1.0, 0.0, 0.0, 300), "curvature_radius must be a nonzero finite number"),
        ((1.0, 2.0, float("nan"), 300), "axis_deg must be a finite number"),
        ((1.0, 2.0, 0.0, 2.5), "nodes must be an integer"),
    ],
)
def test_cylinder_rejects_bad_arguments(args, text):
    with pytest.raises(MeshError, match=r"^cylindrical_shell: .*" + text):
        cylindrical_shell(*args)


def test_model_reference_curvature_of_the_cylinder():
    rc = 10.025
    v, t = cylindrical_shell(1.0, rc, 0.0, NODES)
    model = flat_model(v, t)
    f = model.fields(np.zeros(model.n_dofs))
    k = interior_average(model, f["principal_curvatures"])
    # across the axis -1/Rc (a ridge with +z normals), along it 0
    assert k[1] * rc == pytest.approx(-1.0, abs=0.01) and abs(k[0] * rc) < 0.01
    assert abs(interior_average(model, f["gaussian_curvature"])) * rc**2 < 0.01
    c = interior_average(model, f["curvature_tensor"])  # (xx, yy, xy): curved along y
    assert c[1] * rc == pytest.approx(-1.0, abs=0.01) and abs(c[0] * rc) < 0.01


# ------------------------------------------------- the cylinder patch test
AXES = [15.0 * k for k in range(12)]  # 0, 15, ..., 165 (180 is 0 again)


def _roll_analytic(flat, rho, axis_deg):
    """The disc rolled with photoshell_cli.analytic.cylinder_shape (axis along x)
    in the frame turned by axis_deg."""
    from photoshell_cli.shell.analytic import cylinder_shape

    a = math.radians(axis_deg)
    rot = np.array([[math.cos(a), -math.sin(a), 0.0], [math.sin(a), math.cos(a), 0.0], [0, 0, 1.0]])
    local = flat @ rot  # coordinates along and across the axis
    return cylinder_shape(local[:, :2], 1.0 / rho) @ rot.T


@pytest.mark.parametrize("axis_deg", AXES)
def test_cylinder_patch_energy_at_every_axis_angle(disc_2000, axis_deg):
    """The disc rolled onto the analytic cylinder (rho = 2) has bending energy
    D A / (2 rho^2) within 2 % at every axis angle; the cylindrical_shell
    generator produces exactly that roll; and unrolling the generated shell
    (reference curvature bbar, flat current state) costs the same energy."""
    X, T = disc_2000
    t, nu, rho = 0.01, 0.3, 2.0
    D = t**3 / (12 * (1 - nu**2))
    rolled = _roll_analytic(X, rho, axis_deg)
    shell, _ = cylindrical_shell(1.0, -rho, axis_deg, len(X))  # edges up, like the ansatz
    assert np.max(np.abs(shell - rolled)) < 1e-13

    model = flat_model(X, T, t, nu)
    ev = model.evaluate((rolled - X).ravel(), order=0)
    expected = D * model.area.sum() / (2 * rho**2)
    assert abs(ev.parts["bending"] / expected - 1) < 0.02
    assert ev.parts["stretching"] < 1e-3 * ev.parts["bending"]

    curved = flat_model(shell, T, t, nu)
    ev2 = curved.evaluate((X - shell).ravel(), order=0)
    expected2 = D * curved.area.sum() / (2 * rho**2)
    assert abs(ev2.parts["bending"] / expected2 - 1) < 0.02


def test_patch_errors_agree_across_angles(disc_2000):
    """The mesh is isotropic: the energy error hardly depends on the axis angle."""
    X, T = disc_2000
    model = flat_model(X, T)
    errors = []
    for a in AXES:
        r = _roll_analytic(X, 2.0, a)
        errors.append(model.evaluate((r - X).ravel(), order=0).parts["bending"])
    errors = np.array(errors) / np.mean(errors) - 1
    assert np.ptp(errors) < 0.005
