"""Generated meshes (disc, rectangle), the mesh check and mesh file I/O."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from photoshell_cli.errors import MeshError
from photoshell_cli.mesh.generate import MIN_ANGLE_DEG, disc, rectangle
from photoshell_cli.mesh.io import read_mesh, write_mesh
from photoshell_cli.mesh.quality import boundary_edges, check_mesh, mesh_quality


# ------------------------------------------------------------------ helpers
def signed_areas(v, t):
    p = v[t]
    return 0.5 * (
        (p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1])
        - (p[:, 1, 1] - p[:, 0, 1]) * (p[:, 2, 0] - p[:, 0, 0])
    )


def edge_second_moment(v, t):
    e = np.unique(np.sort(t[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1), axis=0)
    d = v[e[:, 1], :2] - v[e[:, 0], :2]
    d /= np.linalg.norm(d, axis=1)[:, None]
    return d.T @ d / len(d)


@pytest.fixture(scope="module")
def disc_1000():
    return disc(1.0, 1000)


@pytest.fixture(scope="module")
def square_1000():
    return rectangle(1.0, 1.0, 1000)


# --------------------------------------------------------------------- disc
def test_disc_interior_is_an_equilateral_lattice():
    """No seam: every triangle further than 4 spacings from the rim is
    equilateral with the same edge length (the lattice), a third of the
    mesh's triangles or more at 3000 nodes."""
    v, t = disc(1.0, 3000)
    p = v[t]
    lengths = np.linalg.norm(p - np.roll(p, 1, axis=1), axis=2)
    h = np.median(lengths)
    deep = np.hypot(*p.mean(axis=1)[:, :2].T) < 1.0 - 4.0 * h
    assert deep.sum() > len(t) / 3
    assert np.abs(lengths[deep] / h - 1.0).max() < 1e-12


@pytest.mark.parametrize("nodes", [7, 8, 13, 20, 100, 300, 1000, 3000, 12417])
def test_disc_vertex_count_exact(nodes):
    v, t = disc(1.0, nodes)
    assert len(v) == nodes
    assert v.shape == (len(v), 3) and v.dtype == np.float64
    assert t.shape == (len(t), 3) and t.dtype == np.int64


@pytest.mark.parametrize("nodes", [7, 50, 300, 2000, 12417])
def test_disc_min_angle_normals_euler(nodes):
    v, t = disc(2.5, nodes)
    q = mesh_quality(v, t)
    assert q["min_angle_deg"] >= MIN_ANGLE_DEG
    assert q["max_angle_deg"] < 120.0
    assert np.all(signed_areas(v, t) > 0.0)  # every normal to +z
    assert np.all(v[:, 2] == 0.0)
    assert q["euler_characteristic"] == 1
    assert len(np.unique(v, axis=0)) == len(v)  # no duplicate points
    v2, t2 = check_mesh(v, t, "disc")  # passes the check unchanged
    assert np.array_equal(v2, v) and np.array_equal(t2, t)


def test_disc_boundary_on_circle(disc_1000):
    v, t = disc_1000
    b = boundary_edges(t)
    bv = np.unique(b)
    r = np.hypot(v[bv, 0], v[bv, 1])
    assert np.max(np.abs(r - 1.0)) < 1e-12
    # every vertex on the circle is a boundary vertex, and vice versa
    on_circle = np.flatnonzero(np.abs(np.hypot(v[:, 0], v[:, 1]) - 1.0) < 1e-9)
    assert np.array_equal(on_circle, bv)
    q = mesh_quality(v, t)
    assert q["boundary_length"] < 2 * np.pi
    assert q["boundary_length"] == pytest.approx(2 * np.pi, rel=1e-3)
    assert q["area"] == pytest.approx(np.pi, rel=1e-3)
    # boundary edges run counter-clockwise: positive enclosed area
    p0, p1 = v[b[:, 0]], v[b[:, 1]]
    assert 0.5 * np.sum(p0[:, 0] * p1[:, 1] - p1[:, 0] * p0[:, 1]) == pytest.approx(q["area"])


def test_disc_centre_vertex(disc_1000):
    v, _ = disc_1000
    assert np.array_equal(v[0], [0.0, 0.0, 0.0])
    assert np.count_nonzero(np.all(v == 0.0, axis=1)) == 1


def test_disc_deterministic():
    a = disc(0.7, 800)
    b = disc(0.7, 800)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])


def test_disc_isotropic_edges(disc_1000):
    m = edge_second_moment(*disc_1000)
    assert np.max(np.abs(m - 0.5 * np.eye(2))) < 0.01  # within 2 % of I/2


def test_structured_grid_fails_isotropy_check():
    # the check above is sharp: a right-triangle grid is far from I/2
    x, y = np.meshgrid(np.arange(11.0), np.arange(11.0))
    v = np.column_stack((x.ravel(), y.ravel(), np.zeros(121)))
    i = (np.arange(10)[:, None] * 11 + np.arange(10)[None, :]).ravel()
    t = np.vstack((np.column_stack((i, i + 1, i + 12)), np.column_stack((i, i + 12, i + 11))))
    assert np.max(np.abs(edge_second_moment(v, t) - 0.5 * np.eye(2))) > 0.1


@pytest.mark.parametrize("q", [0.25, 0.4, 0.7])
def test_graded_disc_spacing_at_the_rim_and_centre(q):
    """The rim grading moves the uniform disc's vertices radially and nothing else: the same
    triangles, the centre and the rim's vertices where they were (on the circle), every
    triangle still counter-clockwise. Against the uniform disc, the radial spacing is
    stretched by 1 + a at the centre and by q (1 + a) at the rim, a = (1 - q) / (4 + q)
    (F'(0) and F'(1) of r = (1 + a) rho - a rho^5): their ratio is q."""
    v0, t0 = disc(1.0, 3000)
    v, t = disc(1.0, 3000, q)
    assert np.array_equal(t, t0)
    rho, r = np.hypot(v0[:, 0], v0[:, 1]), np.hypot(v[:, 0], v[:, 1])
    rim = np.unique(boundary_edges(t))
    assert np.array_equal(v[rim], v0[rim]) and np.array_equal(v[0], v0[0])
    assert np.all(signed_areas(v, t) > 0.0)
    a = (1.0 - q) / (4.0 + q)
    inner = np.ones(len(v), bool)
    inner[rim] = False
    np.testing.assert_allclose(r[inner], (1.0 + a) * rho[inner] - a * rho[inner] ** 5, rtol=0, atol=1e-14)
    assert np.all(np.diff(r[np.argsort(rho)]) >= -1e-15)  # the map keeps the radial order


def test_rim_grading_one_is_the_uniform_disc_and_the_shells_follow():
    from photoshell_cli.mesh.generate import cylindrical_shell, spherical_cap

    a, b = disc(1.0, 1000), disc(1.0, 1000, 1.0)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    for flat, graded in ((spherical_cap(1.0, -10.0, 1000), spherical_cap(1.0, -10.0, 1000, 0.4)),
                         (cylindrical_shell(1.0, 1.5, 30.0, 1000), cylindrical_shell(1.0, 1.5, 30.0, 1000, 0.4))):
        assert np.array_equal(flat[1], graded[1])
        rim = np.unique(boundary_edges(flat[1]))
        np.testing.assert_allclose(graded[0][rim], flat[0][rim], atol=1e-14)
        assert not np.allclose(graded[0], flat[0])


# ---------------------------------------------------------------- rectangle
@pytest.mark.parametrize("w,h,nodes", [(1.0, 1.0, 300), (2.0, 1.0, 1000), (1.0, 3.0, 2000)])
def test_rectangle_count_angles_boundary(w, h, nodes):
    v, t = rectangle(w, h, nodes)
    assert abs(len(v) - nodes) <= 0.01 * nodes
    q = mesh_quality(v, t)
    assert q["min_angle_deg"] >= MIN_ANGLE_DEG
    assert q["euler_characteristic"] == 1
    assert np.all(signed_areas(v, t) > 0.0)
    assert q["area"] == pytest.approx(w * h, rel=1e-12)
    assert q["boundary_length"] == pytest.approx(2 * (w + h), rel=1e-12)
    bv = np.unique(boundary_edges(t))
    on_side = (np.abs(v[bv, 0]) == w / 2) | (np.abs(v[bv, 1]) == h / 2)
    assert on_side.all()
    for corner in ([-w / 2, -h / 2], [w / 2, -h / 2], [w / 2, h / 2], [-w / 2, h / 2]):
        assert np.any(np.all(v[:, :2] == corner, axis=1)), corner
    assert np.array_equal(v[0], [0.0, 0.0, 0.0])
    assert len(np.unique(v, axis=0)) == len(v)


def test_rectangle_deterministic_and_isotropic(square_1000):
    v, t = square_1000
    v2, t2 = rectangle(1.0, 1.0, 1000)
    assert np.array_equal(v, v2) and np.array_equal(t, t2)
    m = edge_second_moment(v, t)
    assert np.max(np.abs(m - 0.5 * np.eye(2))) < 0.01


@pytest.mark.parametrize(
    "call,word",
    [
        (lambda: disc(-1.0, 100), "radius"),
        (lambda: disc(float("nan"), 100), "radius"),
        (lambda: disc(1.0, 3), "nodes"),
        (lambda: disc(1.0, 10.5), "nodes"),
        (lambda: rectangle(1.0, 0.0, 100), "height"),
        (lambda: rectangle(100.0, 1.0, 50), "too few"),
        (lambda: disc(1.0, 100, 0.2), "rim_grading"),
        (lambda: disc(1.0, 100, 1.5), "rim_grading"),
        (lambda: disc(1.0, 100, float("nan")), "rim_grading"),
    ],
)
def test_generator_rejects_bad_arguments(call, word):
    with pytest.raises(MeshError, match=word):
        call()


# -------------------------------------------------------------- mesh_quality
def test_mesh_quality_plain_types(square_1000):
    q = mesh_quality(*square_1000)
    assert set(q) == {
        "vertices", "triangles", "min_angle_deg", "max_angle_deg", "boundary_length",
        "euler_characteristic", "area", "edge_length_min", "edge_length_max",
        "edge_length_mean",
    }
    assert type(q["vertices"]) is int and type(q["euler_characteristic"]) is int
    assert type(q["area"]) is float
    json.dumps(q)
    assert q["edge_length_min"] <= q["edge_length_mean"] <= q["edge_length_max"]


def test_mesh_quality_one_triangle():
    v = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
    q = mesh_quality(v, np.array([[0, 1, 2]]))
    assert q["min_angle_deg"] == pytest.approx(45.0)
    assert q["max_angle_deg"] == pytest.approx(90.0)
    assert q["area"] == pytest.approx(0.5)
    assert q["boundary_length"] == pytest.approx(2 + np.sqrt(2))
    assert q["euler_characteristic"] == 1


# ----------------------------------------------------------------- check_mesh
SQUARE_V = np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0, 0], [2, 1, 0]])
SQUARE_T = np.array([[0, 1, 2], [0, 2, 3], [1, 4, 5], [1, 5, 2]])


def test_check_mesh_accepts_and_returns_copy():
    v, t = check_mesh(SQUARE_V, SQUARE_T, "ok.msh")
    assert np.array_equal(v, SQUARE_V) and np.array_equal(t, SQUARE_T)
    assert t.dtype == np.int64 and v.dtype == np.float64


def test_check_mesh_duplicate():
    t = np.vstack((SQUARE_T, [[2, 0, 1]]))
    with pytest.raises(MeshError, match=r"dup\.msh: triangles 0 and 4 are duplicates"):
        check_mesh(SQUARE_V, t, "dup.msh")


def test_check_mesh_degenerate():
    v = np.vstack((SQUARE_V, [[3.0, 0, 0]]))
    with pytest.raises(MeshError, match=r"deg\.msh: triangle 4 is degenerate \(zero area\)"):
        check_mesh(v, np.vstack((SQUARE_T, [[1, 4, 6]])), "deg.msh")
    with pytest.raises(MeshError, match=r"deg\.msh: .*degenerate \(a vertex repeated"):
        check_mesh(SQUARE_V, np.vstack((SQUARE_T, [[1, 1, 2]])), "deg.msh")


def test_check_mesh_non_manifold():
    v = np.vstack((SQUARE_V, [[0.5, 0.5, 1.0]]))
    t = np.vstack((SQUARE_T, [[0, 2, 6]]))  # edge (0, 2) now in three triangles
    with pytest.raises(MeshError, match=r"nm\.msh: not edge-manifold: edge \(0, 2\) is shared by 3"):
        check_mesh(v, t, "nm.msh")


def test_check_mesh_two_pieces():
    v = np.vstack((SQUARE_V, [[5.0, 0, 0], [6, 0, 0], [5, 1, 0]]))
    t = np.vstack((SQUARE_T, [[6, 7, 8]]))
    with pytest.raises(MeshError, match=r"two\.msh: the mesh is in 2 separate pieces"):
        check_mesh(v, t, "two.msh")


def test_check_mesh_index_out_of_range_and_shape():
    with pytest.raises(MeshError, match=r"idx\.msh: triangle 1 refers to vertex 9"):
        check_mesh(SQUARE_V, np.array([[0, 1, 2], [0, 2, 9]]), "idx.msh")
    with pytest.raises(MeshError, match=r"quad\.msh: cells must be triangles"):
        check_mesh(SQUARE_V, np.array([[0, 1, 2, 3]]), "quad.msh")
    with pytest.raises(MeshError, match=r"none\.msh: the mesh has no triangles"):
        check_mesh(SQUARE_V, np.zeros((0, 3), dtype=int), "none.msh")


def test_check_mesh_fixes_flipped_triangle(disc_1000):
    v, t = disc_1000
    bad = t.copy()
    bad[[5, 77]] = bad[[5, 77]][:, [0, 2, 1]]
    v2, t2 = check_mesh(v, bad, "flip.msh")
    assert np.array_equal(t2, t)
    # all flipped: a flat mesh is turned to face +z
    _, t3 = check_mesh(v, t[:, ::-1], "flip.msh")
    assert np.all(signed_areas(v, t3) > 0.0)


def test_check_mesh_non_orientable():
    n = 12
    u = 2 * np.pi * np.arange(n) / n

    def point(u, s):
        return [(1 + 0.3 * s * np.cos(u / 2)) * np.cos(u), (1 + 0.3 * s * np.cos(u / 2)) * np.sin(u),
                0.3 * s * np.sin(u / 2)]

    v = np.array([point(x, 1) for x in u] + [point(x, -1) for x in u])
    top = list(range(n)) + [n]  # after one turn the top edge continues as the bottom one
    bot = list(range(n, 2 * n)) + [0]
    t = []
    for i in range(n):
        t += [[top[i], bot[i], top[i + 1]], [bot[i], bot[i + 1], top[i + 1]]]
    with pytest.raises(MeshError, match=r"mob\.obj: the mesh is not orientable"):
        check_mesh(v, np.array(t), "mob.obj")


def test_check_mesh_drops_unreferenced_vertices():
    v = np.vstack(([[9.0, 9, 9]], SQUARE_V))
    v2, t2 = check_mesh(v[:, :2], SQUARE_T + 1, "extra.msh")  # 2D input too
    assert np.array_equal(v2, SQUARE_V) and np.array_equal(t2, SQUARE_T)


def test_check_mesh_non_manifold_vertex():
    # two squares touching only at vertex 2 (a bow tie): every edge is fine
    v = np.vstack((SQUARE_V[:4], [[2.0, 1, 0], [2, 2, 0], [1, 2, 0]]))
    t = np.array([[0, 1, 2], [0, 2, 3], [2, 4, 5], [2, 5, 6]])
    with pytest.raises(
        MeshError,
        match=r"^bow\.obj: not vertex-manifold: 2 fans of triangles touch only at vertex 2 "
              r"\(triangles 0, 1; triangles 2, 3\)$",
    ):
        check_mesh(v, t, "bow.obj")
    # a fan closing around a vertex (interior vertex) is fine
    ring = np.array([[np.cos(a), np.sin(a), 0.0] for a in np.linspace(0, 2 * np.pi, 7)[:-1]])
    fan = np.array([[0, 1 + i, 1 + (i + 1) % 6] for i in range(6)])
    check_mesh(np.vstack(([[0.0, 0, 0]], ring)), fan, "fan.obj")


def test_check_mesh_two_cones_tip_to_tip():
    ring = np.array([[np.cos(a), np.sin(a)] for a in np.linspace(0, 2 * np.pi, 7)[:-1]])
    v = np.vstack(([[0.0, 0, 0]], np.c_[ring, np.ones(6)], np.c_[ring, -np.ones(6)]))
    t = [[0, 1 + i, 1 + (i + 1) % 6] for i in range(6)] + [[0, 7 + (i + 1) % 6, 7 + i] for i in range(6)]
    with pytest.raises(MeshError, match=r"cones\.stl: not vertex-manifold: 2 fans .* vertex 0"):
        check_mesh(v, np.array(t), "cones.stl")


def test_check_mesh_non_finite_and_non_integer():
    v = SQUARE_V.copy()
    v[3, 1] = np.nan
    with pytest.raises(MeshError, match=r"nan\.vtu: vertex 3 is not finite"):
        check_mesh(v, SQUARE_T, "nan.vtu")
    with pytest.raises(MeshError, match=r"frac\.vtu: triangle vertex indices must be integers"):
        check_mesh(SQUARE_V, SQUARE_T + 0.5, "frac.vtu")


@pytest.mark.parametrize("shape", ["cap", "cylinder"])
def test_check_mesh_orients_curved_shells_to_plus_z(shape):
    from photoshell_cli.mesh.generate import cylindrical_shell, spherical_cap

    v, t = spherical_cap(1.0, 2.0, 400) if shape == "cap" else cylindrical_shell(1.0, -2.0, 30.0, 400)
    _, t2 = check_mesh(v, t[:, ::-1], "flipped")  # all flipped: turned back to +z
    assert np.array_equal(t2, t[:, ::-1][:, [0, 2, 1]])
    normals = np.cross(v[t2[:, 1]] - v[t2[:, 0]], v[t2[:, 2]] - v[t2[:, 0]])
    assert (normals[:, 2] > 0).all()
    bad = t.copy()
    bad[::7] = bad[::7][:, [0, 2, 1]]  # some flipped: made consistent again
    assert np.array_equal(check_mesh(v, bad, "some")[1], t)


def test_check_mesh_closed_surface_keeps_triangle_0():
    """An octahedron (closed: no net vector area) keeps triangle 0's orientation."""
    v = np.array([[1.0, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]])
    t = np.array([[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4],
                  [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]])
    assert np.array_equal(check_mesh(v, t, "octa")[1], t)
    assert np.array_equal(check_mesh(v, t[:, ::-1], "octa")[1], t[:, ::-1])
    q = mesh_quality(v, t)
    assert q["euler_characteristic"] == 2
    from photoshell_cli.mesh.quality import boundary_loops

    assert boundary_loops(t) == 0


def test_boundary_loops_of_an_annulus():
    from photoshell_cli.mesh.quality import boundary_loops

    n = 12
    a = 2 * np.pi * np.arange(n) / n
    v = np.vstack((np.c_[np.cos(a), np.sin(a), np.zeros(n)], np.c_[2 * np.cos(a), 2 * np.sin(a), np.zeros(n)]))
    i = np.arange(n)
    j = (i + 1) % n
    t = np.vstack((np.c_[i, n + i, n + j], np.c_[i, n + j, j]))
    assert boundary_loops(t) == 2
    assert mesh_quality(v, t)["euler_characteristic"] == 0
    assert boundary_loops(disc(1.0, 100)[1]) == 1


# ------------------------------------------------------------------------ I/O
FORMATS = ["msh", "vtu", "obj", "stl", "xdmf"]


def _meshes():
    from photoshell_cli.mesh.generate import cylindrical_shell, spherical_cap

    return {
        "disc": disc(1.0, 300),
        "rectangle": rectangle(2.0, 1.0, 300),
        "cap": spherical_cap(1.0, -2.0, 300),
        "cylinder": cylindrical_shell(1.0, 10.025, 30.0, 300),
    }


MESHES = _meshes()


def _triangle_set(v, t, decimals):
    """The triangles as sets of rounded corner coordinates, in a canonical order
    (a reader may renumber vertices: STL stores every triangle's corners)."""
    p = np.round(v[t], decimals)
    rolled = [np.roll(p, -k, axis=1) for k in range(3)]  # keep the orientation, pick a start
    keys = np.stack([r.reshape(len(t), -1) for r in rolled], axis=0)
    first = np.array([np.lexsort(keys[:, f].T[::-1])[0] for f in range(len(t))])
    canon = keys[first, np.arange(len(t))]
    return canon[np.lexsort(canon.T[::-1])]


@pytest.mark.parametrize("ext", FORMATS)
@pytest.mark.parametrize("name", list(MESHES))
def test_round_trip(tmp_path, ext, name):
    v, t = MESHES[name]
    path = tmp_path / f"{name}.{ext}"
    write_mesh(path, v, t, cell_data={"index": np.arange(len(t), dtype=float)})
    v2, t2 = read_mesh(path)
    assert v2.dtype == np.float64 and t2.dtype == np.int64
    assert len(v2) == len(v) and len(t2) == len(t)
    if ext == "stl":  # float32 coordinates, vertices renumbered
        assert np.array_equal(_triangle_set(v2, t2, 5), _triangle_set(v, t, 5))
    else:
        assert np.array_equal(t2, t)
        assert np.allclose(v2, v, rtol=0, atol=1e-12)
    normals = np.cross(v2[t2[:, 1]] - v2[t2[:, 0]], v2[t2[:, 2]] - v2[t2[:, 0]])
    assert (normals[:, 2] > 0).all()


def _write_raw(path, v, t):
    """Write arrays as they are (no checks) with meshio."""
    import meshio

    fmt = "gmsh" if path.suffix == ".msh" else None
    meshio.Mesh(np.asarray(v, float), [("triangle", np.asarray(t))]).write(path, file_format=fmt)


DEFECTS = {
    "duplicate": (SQUARE_V, np.vstack((SQUARE_T, [[2, 0, 1]])), "triangles 0 and 4 are duplicates"),
    "non_manifold_edge": (
        np.vstack((SQUARE_V, [[0.5, 0.5, 1.0]])), np.vstack((SQUARE_T, [[0, 2, 6]])),
        "edge (0, 2) is shared by 3 triangles (0, 1, 4)"),
    "non_manifold_vertex": (
        np.vstack((SQUARE_V[:4], [[2.0, 1, 0], [2, 2, 0], [1, 2, 0]])),
        np.array([[0, 1, 2], [0, 2, 3], [2, 4, 5], [2, 5, 6]]),
        "2 fans of triangles touch only at vertex 2"),
    "two_pieces": (
        np.vstack((SQUARE_V, [[5.0, 0, 0], [6, 0, 0], [5, 1, 0]])), np.vstack((SQUARE_T, [[6, 7, 8]])),
        "the mesh is in 2 separate pieces"),
    "zero_area": (
        np.vstack((SQUARE_V, [[3.0, 0, 0]])), np.vstack((SQUARE_T, [[1, 4, 6]])),
        "triangle 4 is degenerate (zero area)"),
}


@pytest.mark.parametrize("ext", ["msh", "vtu", "obj", "xdmf"])
@pytest.mark.parametrize("defect", list(DEFECTS))
def test_defective_files_one_precise_line(tmp_path, ext, defect):
    v, t, text = DEFECTS[defect]
    path = tmp_path / f"{defect}.{ext}"
    _write_raw(path, v, t)
    with pytest.raises(MeshError) as info:
        read_mesh(path)
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(f"{path}: ") and text in message, message


@pytest.mark.parametrize("ext", ["vtu", "msh", "xdmf"])
def test_unreferenced_points_in_a_file_are_dropped(tmp_path, ext):
    v = np.vstack((SQUARE_V, [[7.0, 7, 7]]))
    path = tmp_path / f"extra.{ext}"
    _write_raw(path, v, SQUARE_T)
    v2, t2 = read_mesh(path)
    assert np.array_equal(v2, SQUARE_V) and np.array_equal(t2, SQUARE_T)


def test_inconsistent_orientation_in_a_file_is_fixed(tmp_path):
    v, t = MESHES["cap"]
    bad = t.copy()
    bad[::5] = bad[::5][:, [0, 2, 1]]
    _write_raw(tmp_path / "cap.vtu", v, bad)
    assert np.array_equal(read_mesh(tmp_path / "cap.vtu")[1], t)


def test_non_orientable_file(tmp_path):
    n = 12
    u = 2 * np.pi * np.arange(n) / n

    def point(x, s):
        w = 1 + 0.3 * s * np.cos(x / 2)
        return [w * np.cos(x), w * np.sin(x), 0.3 * s * np.sin(x / 2)]

    v = np.array([point(x, 1) for x in u] + [point(x, -1) for x in u])
    top, bot = list(range(n)) + [n], list(range(n, 2 * n)) + [0]
    t = [[top[i], bot[i], top[i + 1]] for i in range(n)] + [[bot[i], bot[i + 1], top[i + 1]] for i in range(n)]
    _write_raw(tmp_path / "moebius.msh", v, t)
    with pytest.raises(MeshError, match=r"moebius\.msh: the mesh is not orientable"):
        read_mesh(tmp_path / "moebius.msh")


def test_quads_are_refused(tmp_path):
    import meshio

    meshio.Mesh(SQUARE_V, [("quad", np.array([[0, 1, 2, 3]]))]).write(tmp_path / "q.vtu")
    with pytest.raises(MeshError, match=r"q\.vtu: has quad cells; photoshell needs a surface mesh"):
        read_mesh(tmp_path / "q.vtu")


def test_output_format():
    from photoshell_cli.mesh.io import output_format

    assert output_format("a.msh") == "gmsh" and output_format("b.VTU") == "vtu"
    assert output_format("c.xdmf") == "xdmf" and output_format("d.stl") == "stl"
    with pytest.raises(MeshError, match=r"e\.txt: unknown mesh file extension '\.txt'"):
        output_format("e.txt")
    with pytest.raises(MeshError, match=r"noext: unknown mesh file extension '\(none\)'"):
        output_format("noext")


def test_vtu_keeps_cell_data(tmp_path):
    import meshio

    v, t = rectangle(1.0, 1.0, 100)
    write_mesh(tmp_path / "r.vtu", v, t, cell_data={"a": np.arange(len(t))})
    assert np.array_equal(meshio.read(tmp_path / "r.vtu").cell_data["a"][0], np.arange(len(t)))
    with pytest.raises(MeshError, match="cell_data"):
        write_mesh(tmp_path / "r.vtu", v, t, cell_data={"a": np.arange(3)})


def test_io_errors(tmp_path):
    v, t = rectangle(1.0, 1.0, 100)
    with pytest.raises(MeshError, match="missing.vtu: mesh file not found"):
        read_mesh(tmp_path / "missing.vtu")
    with pytest.raises(MeshError, match=r"m\.xyz: unknown mesh file extension"):
        write_mesh(tmp_path / "m.xyz", v, t)
    (tmp_path / "junk.vtu").write_text("not a mesh")
    with pytest.raises(MeshError, match=r"junk\.vtu: cannot read mesh"):  # not SystemExit
        read_mesh(tmp_path / "junk.vtu")
    (tmp_path / "lines.obj").write_text("v 0 0 0\nv 1 0 0\nl 1 2\n")
    with pytest.raises(MeshError, match=r"lines\.obj: contains no triangle cells"):
        read_mesh(tmp_path / "lines.obj")


def test_io_module_does_not_import_meshio():
    code = "import sys, photoshell_cli.mesh.io; print('meshio' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
