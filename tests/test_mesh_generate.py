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
@pytest.mark.parametrize("nodes", [20, 100, 300, 1000, 3000])
def test_disc_vertex_count_within_1_percent(nodes):
    v, t = disc(1.0, nodes)
    assert abs(len(v) - nodes) <= 0.01 * nodes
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


# ------------------------------------------------------------------------ I/O
@pytest.mark.parametrize("ext", ["vtu", "obj"])
def test_round_trip(tmp_path, ext):
    v, t = disc(1.0, 300)
    path = tmp_path / f"disc.{ext}"
    write_mesh(path, v, t, cell_data={"index": np.arange(len(t), dtype=float)})
    v2, t2 = read_mesh(path)
    assert np.array_equal(t2, t)
    assert np.allclose(v2, v, rtol=0, atol=1e-12)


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
