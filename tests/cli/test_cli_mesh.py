"""``photoshell mesh``: quality report, writing the mesh, errors and exit codes."""

from __future__ import annotations

import re
import subprocess
import sys

import numpy as np
import pytest
from typer.testing import CliRunner

from photoshell_cli.cli.main import app

runner = CliRunner()
from helpers import INVALID  # noqa: E402

CASE = """
[geometry]
shape = "spherical_cap"
radius = 1.0
curvature_radius = 10.025
[mesh]
nodes = 400
[light]
keyframes = [{ time = 0.0, intensity = 0.0, psi = 0.0, theta = 0.0 }]
"""


@pytest.fixture()
def case_file(tmp_path):
    path = tmp_path / "cap.toml"
    path.write_text(CASE)
    return path


def _run(*args):
    return runner.invoke(app, ["mesh", *[str(a) for a in args]])


def _report(output: str) -> dict[str, str]:
    """The 'label  value' lines as a dict."""
    rows = {}
    for line in output.splitlines():
        m = re.match(r"^(\S.*?)\s{2,}(\S.*)$", line)
        assert m, f"not a report line: {line!r}"
        rows[m.group(1)] = m.group(2)
    return rows


def test_mesh_prints_quality_of_the_cap(case_file):
    from photoshell_cli.mesh.generate import spherical_cap
    from photoshell_cli.mesh.quality import mesh_quality

    res = _run(case_file)
    assert res.exit_code == 0, res.output
    rows = _report(res.output)
    v, t = spherical_cap(1.0, 10.025, 400)
    q = mesh_quality(v, t)
    assert rows["mesh"].startswith("spherical_cap, radius 1, curvature radius 10.025")
    assert rows["vertices"] == str(len(v)) and rows["triangles"] == str(len(t))
    assert float(rows["min angle"].split()[0]) == pytest.approx(q["min_angle_deg"], abs=0.005)
    assert float(rows["max angle"].split()[0]) == pytest.approx(q["max_angle_deg"], abs=0.005)
    assert float(rows["boundary length"]) == pytest.approx(q["boundary_length"], rel=1e-5)
    assert rows["Euler characteristic"] == "1" and rows["boundary loops"] == "1"
    assert float(rows["max |z|"]) == pytest.approx(np.abs(v[:, 2]).max(), rel=1e-5)
    assert "written" not in rows


def test_flat_mesh_has_no_z_line_and_set_overrides(case_file):
    res = _run(case_file, "--set", "geometry.shape=rectangle", "--set", "mesh.nodes=150")
    assert res.exit_code == 0, res.output
    rows = _report(res.output)
    assert rows["mesh"].startswith("rectangle 2 x 1.3")
    assert "max |z|" not in rows
    assert abs(int(rows["vertices"]) - 150) <= 3


def test_cylinder_report(case_file):
    res = _run(case_file, "--set", "geometry.shape=cylindrical_shell", "--set", "geometry.axis=30",
               "--set", "geometry.curvature_radius=-2")
    assert res.exit_code == 0, res.output
    rows = _report(res.output)
    assert rows["mesh"].startswith("cylindrical_shell, radius 1, curvature radius -2, axis 30 deg")
    assert float(rows["max |z|"]) == pytest.approx(2 * (1 - np.cos(0.5)), rel=1e-3)


@pytest.mark.parametrize("ext", ["vtu", "msh", "obj", "stl", "xdmf"])
def test_mesh_written_and_read_back(case_file, tmp_path, ext):
    from photoshell_cli.case import load_case
    from photoshell_cli.mesh.io import read_mesh
    from photoshell_cli.mesh.build import build_mesh

    out = tmp_path / f"cap.{ext}"
    res = _run(case_file, "-o", out)
    assert res.exit_code == 0, res.output
    assert _report(res.output)["written"] == str(out)
    v, t = read_mesh(out)
    v0, t0 = build_mesh(load_case(case_file))
    assert len(v) == len(v0) and len(t) == len(t0)
    if ext != "stl":  # STL renumbers vertices and stores float32
        assert np.array_equal(t, t0) and np.allclose(v, v0, rtol=0, atol=1e-12)
    # a case reading the written mesh reports the same figures
    res2 = _run(case_file, "--set", f"mesh.file={out}")
    assert res2.exit_code == 0, res2.output
    a, b = _report(res.output), _report(res2.output)
    assert b["mesh"] == f"file {out}"
    assert all(a[k] == b[k] for k in ("vertices", "triangles", "boundary loops", "Euler characteristic"))


def test_bad_suffix_is_one_line_before_building(case_file, tmp_path):
    out = tmp_path / "cap.xyz"
    res = _run(case_file, "-o", out, "--set", "mesh.nodes=5000000")  # would take minutes
    assert res.exit_code == 5
    lines = res.output.strip().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith(f"photoshell: error: --output: {out}: unknown mesh file extension '.xyz'")
    assert not out.exists()


def test_unwritable_output(case_file, tmp_path):
    res = _run(case_file, "-o", tmp_path / "no" / "such" / "cap.vtu")
    assert res.exit_code == 5
    assert "cannot write mesh" in res.output and len(res.output.strip().splitlines()) == 1


@pytest.mark.parametrize(
    "override, code, text",
    [
        ("geometry.curvature_radius=0.5", 2,
         "--set: geometry.curvature_radius: must satisfy |curvature_radius| > geometry.radius"),
        ("geometry.shape=sphere", 2, "geometry.shape: must be one of"),
        ("mesh.nodes=3", 2, "mesh.nodes: must be between 20 and 5000000"),
        ("mesh.file=nowhere.vtu", 3, "mesh.file: "),
    ],
)
def test_case_errors(case_file, override, code, text):
    res = _run(case_file, "--set", override)
    assert res.exit_code == code, res.output
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and text in lines[0], res.output


# what `photoshell mesh` must say about some invalid meshes of tests/data/invalid,
# beyond the expectation on each case's first line
MESH_DEFECTS = {
    "mesh_duplicate_triangles": "triangles 0 and 2 are duplicates",
    "mesh_file_missing": "mesh file not found",
    "mesh_non_manifold": "not edge-manifold: edge (0, 2) is shared by 4 triangles (0, 1, 2, 3)",
    "mesh_non_manifold_vertex": "not vertex-manifold: 2 fans of triangles touch only at vertex 2 "
                                "(triangles 0, 1; triangles 2, 3)",
    "mesh_non_orientable": "the mesh is not orientable",
    "mesh_quads": "has quad cells",
    "mesh_two_pieces": "the mesh is in 2 separate pieces",
    "mesh_unreadable": "cannot read mesh",
    "mesh_zero_area": "triangle 2 is degenerate (zero area)",
}
MESH_CASES = sorted(INVALID.glob("mesh_*.toml"))
EXPECT = re.compile(r"# expect: exit (\d+), message contains '(.+)'")


def test_the_invalid_meshes_are_there():
    required = set(MESH_DEFECTS) - {"mesh_non_orientable"}  # (that one comes with another change)
    assert required <= {p.stem for p in MESH_CASES}


@pytest.mark.parametrize("case", MESH_CASES, ids=[p.stem for p in MESH_CASES])
def test_invalid_meshes(case):
    """Every invalid mesh case fails `photoshell mesh` as it fails `photoshell run`."""
    code, needle = EXPECT.match(case.read_text().splitlines()[0]).groups()
    res = runner.invoke(app, ["mesh", str(case)])
    assert res.exit_code == int(code), res.output
    lines = res.output.strip().splitlines()
    assert len(lines) == 1, res.output
    assert lines[0].startswith(f"photoshell: error: {case}: mesh"), lines[0]
    assert needle in lines[0], lines[0]
    assert MESH_DEFECTS.get(case.stem, "") in lines[0], lines[0]
    assert "Traceback" not in res.output


def test_mesh_help_is_light():
    code = ("import sys; from photoshell_cli.cli.main import app; "
            "from typer.testing import CliRunner; r = CliRunner().invoke(app, ['mesh', '--help']); "
            "assert r.exit_code == 0, r.output; assert '--output' in r.output; "
            "assert not {'numba', 'scipy', 'meshio'} & set(sys.modules); print('ok')")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert out.returncode == 0 and "ok" in out.stdout, out.stderr


def test_a_units_case_writes_and_reads_its_mesh_in_metres(tmp_path):
    """With [units] length = 0.01 the written mesh is in metres (a 1 cm disc: radius 0.01),
    and the case reads it back to the same model vertices as its built-in mesh."""
    from photoshell_cli.case import load_case
    from photoshell_cli.case.load import Case
    from photoshell_cli.case.units import model_data
    from photoshell_cli.mesh.build import build_mesh
    from photoshell_cli.mesh.io import read_mesh

    case = tmp_path / "si.toml"
    case.write_text("[units]\nlength = 0.01\n[geometry]\nradius = 0.01\n[mesh]\nnodes = 150\n"
                    "[material]\nthickness = 3e-5\n[light]\n"
                    "keyframes = [{ time = 0.0, intensity = 0.0, psi = 0.0, theta = 0.0 }]\n")
    out = tmp_path / "disc.vtu"
    assert _run(case, "-o", out).exit_code == 0
    X, _ = read_mesh(out)
    assert np.hypot(X[:, 0], X[:, 1]).max() == pytest.approx(0.01, rel=1e-12)
    built = build_mesh(Case(model_data(load_case(case).data), str(case)))[0]
    again = build_mesh(Case(model_data(load_case(case, [f"mesh.file={out}"]).data), str(case)))[0]
    assert np.hypot(built[:, 0], built[:, 1]).max() == pytest.approx(1.0, rel=1e-12)
    np.testing.assert_allclose(again, built, rtol=0, atol=1e-12)
