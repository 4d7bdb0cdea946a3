"""Output files: XDMF/HDF5 time series and atomic JSON."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
import xml.etree.ElementTree as ET
from pathlib import Path

import h5py
import meshio
import numpy as np
import pytest

from photoshell_cli.errors import OutputError
from photoshell_cli.output.summary import find_nonfinite, write_json_atomic
from photoshell_cli.output.xdmf import XdmfTimeSeries, read_series

from helpers import REPO  # noqa: E402


def grid_mesh(m: int = 7):
    """m x m vertices (49 by default) on the unit square, 2 (m-1)^2 triangles."""
    x, y = np.meshgrid(np.linspace(0, 1, m), np.linspace(0, 1, m), indexing="xy")
    pts = np.column_stack([x.ravel(), y.ravel(), np.zeros(m * m)])
    tri = []
    for j in range(m - 1):
        for i in range(m - 1):
            a = j * m + i
            tri += [[a, a + 1, a + m + 1], [a, a + m + 1, a + m]]
    return pts, np.array(tri, dtype=np.int32)


def step_data(ref: np.ndarray, tri: np.ndarray, k: int):
    """Distinct, step-dependent geometry and fields for step k."""
    n, f = len(ref), len(tri)
    disp = np.zeros_like(ref)
    disp[:, 2] = 0.1 * (k + 1) * (ref[:, 0] ** 2 + 0.5 * ref[:, 1])
    disp[:, 0] = -0.01 * k * ref[:, 0]
    rng = np.random.default_rng(k)
    point_data = {"displacement": disp, "fixed": (ref[:, 0] == 0).astype(np.uint8)}
    cell_data = {
        "mean_curvature": rng.normal(size=f),
        "principal_curvatures": rng.normal(size=(f, 2)),
        "spontaneous_curvature": rng.normal(size=(f, 3)),
        "director": np.tile([1.0, 0.0, 0.0], (f, 1)) * (k + 1),
    }
    assert n == 49
    return 0.25 * (k + 1), ref + disp, point_data, cell_data


def write_steps(directory, ref, tri, ks, mode="w", **kw):
    written = []
    with XdmfTimeSeries(directory, tri, mode=mode, fsync=False, **kw) as series:
        for k in ks:
            t, pts, pd, cd = step_data(ref, tri, k)
            series.write_step(t, pts, pd, cd)
            written.append((t, pts, pd, cd))
    return written


def meshio_steps(xdmf: Path):
    """Every step via meshio's TimeSeriesReader, with each step's own geometry.

    meshio's read_points_cells() only returns the geometry of `mesh_grid`
    (the first grid); pointing it at grid k gives step k's points.
    """
    out = []
    with meshio.xdmf.TimeSeriesReader(xdmf) as reader:
        for k in range(reader.num_steps):
            reader.mesh_grid = reader.collection[k]
            points, cells = reader.read_points_cells()
            t, pd, cd = reader.read_data(k)
            out.append((t, points, cells, pd, cd))
    return out


def check_meshio_step(got, expected, tri):
    t, points, cells, pd, cd = got
    et, epts, epd, ecd = expected
    assert t == et
    np.testing.assert_array_equal(points, epts)
    assert len(cells) == 1 and cells[0].type == "triangle"
    np.testing.assert_array_equal(cells[0].data, tri)
    np.testing.assert_array_equal(pd["displacement"], epd["displacement"])
    np.testing.assert_array_equal(pd["fixed"], epd["fixed"])
    (mc,) = cd["mean_curvature"]
    np.testing.assert_array_equal(mc, ecd["mean_curvature"])
    np.testing.assert_array_equal(cd["principal_curvatures_1"][0], ecd["principal_curvatures"][:, 0])
    np.testing.assert_array_equal(cd["principal_curvatures_2"][0], ecd["principal_curvatures"][:, 1])
    np.testing.assert_array_equal(cd["spontaneous_curvature"][0], ecd["spontaneous_curvature"])
    np.testing.assert_array_equal(cd["director"][0], ecd["director"])
    assert "principal_curvatures" not in cd


def check_read_series(steps, expected):
    assert len(steps) == len(expected)
    for i, (s, (t, pts, pd, cd)) in enumerate(zip(steps, expected)):
        assert s["step"] == i and s["time"] == t
        np.testing.assert_array_equal(s["points"], pts)
        assert set(s["point_data"]) == set(pd) and set(s["cell_data"]) == set(cd)
        for name in pd:
            np.testing.assert_array_equal(s["point_data"][name], pd[name])
        for name in cd:
            assert s["cell_data"][name].shape == cd[name].shape
            np.testing.assert_array_equal(s["cell_data"][name], cd[name])


@pytest.fixture
def mesh():
    return grid_mesh()


def test_meshio_reads_every_step_from_another_cwd(tmp_path, mesh, monkeypatch):
    ref, tri = mesh
    out = tmp_path / "run"
    expected = write_steps(out, ref, tri, range(3))
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    got = meshio_steps(out / "shell.xdmf")
    assert len(got) == 3
    for g, e in zip(got, expected):
        check_meshio_step(g, e, tri)
    # the geometry really is per step
    assert not np.array_equal(got[0][1], got[1][1])
    assert not np.array_equal(got[1][1], got[2][1])
    assert os.listdir(elsewhere) == []  # nothing written into the cwd


def test_xml_layout(tmp_path, mesh):
    ref, tri = mesh
    write_steps(tmp_path, ref, tri, range(3))
    root = ET.parse(tmp_path / "shell.xdmf").getroot()
    assert root.tag == "Xdmf" and root.get("Version") == "3.0"
    (domain,) = root
    (collection,) = domain
    assert collection.get("GridType") == "Collection"
    assert collection.get("CollectionType") == "Temporal"
    grids = list(collection)
    assert [float(g.find("Time").get("Value")) for g in grids] == [0.25, 0.5, 0.75]
    with h5py.File(tmp_path / "shell.h5", "r") as f:
        for k, g in enumerate(grids):
            assert g.get("GridType") == "Uniform"
            topo = g.find("Topology/DataItem").text
            assert topo == "shell.h5:/topology"
            assert g.find("Geometry/DataItem").text == f"shell.h5:/step_{k:06d}/points"
            for item in g.iter("DataItem"):
                fname, h5path = item.text.split(":")
                assert fname == "shell.h5"  # relative: works from any cwd
                dims = tuple(int(d) for d in item.get("Dimensions").split())
                assert f[h5path].shape == dims
            for att in g.findall("Attribute"):
                dims = att.find("DataItem").get("Dimensions").split()
                # only what every reader understands: 1 or 3 components
                expected_type = "Scalar" if len(dims) == 1 else "Vector"
                assert att.get("AttributeType") == expected_type
                assert len(dims) == 1 or dims[1] == "3"


def test_h5_layout_and_read_series(tmp_path, mesh):
    ref, tri = mesh
    expected = write_steps(tmp_path, ref, tri, range(3))
    with h5py.File(tmp_path / "shell.h5", "r") as f:
        assert f.attrs["n_steps"] == 3
        assert f["topology"].dtype == np.int64
        np.testing.assert_array_equal(f["topology"][()], tri)
        assert sorted(k for k in f if k.startswith("step_")) == [
            "step_000000", "step_000001", "step_000002"]
        g = f["step_000001"]
        assert g.attrs["time"] == 0.5
        np.testing.assert_array_equal(g["points"][()], expected[1][1])
        assert g["point_data/fixed"].dtype == np.int32
        assert g["cell_data/principal_curvatures_2"].attrs["component"] == 1
    check_read_series(read_series(tmp_path), expected)


def test_append_resume_and_truncate(tmp_path, mesh):
    ref, tri = mesh
    expected = write_steps(tmp_path, ref, tri, range(3))
    with XdmfTimeSeries(tmp_path, tri, mode="a", fsync=False) as s:
        assert s.n_steps == 3
        assert s.times == [0.25, 0.5, 0.75]
        t, pts, pd, cd = step_data(ref, tri, 3)
        assert s.write_step(t, pts, pd, cd) == 3
        expected.append((t, pts, pd, cd))
    check_read_series(read_series(tmp_path), expected)
    assert len(meshio_steps(tmp_path / "shell.xdmf")) == 4

    with XdmfTimeSeries(tmp_path, tri, mode="a", fsync=False) as s:
        assert s.n_steps == 4
        s.truncate(2)
        assert s.n_steps == 2 and s.times == [0.25, 0.5]
        with h5py.File(tmp_path / "shell.h5", "r") as f:
            assert "step_000002" not in f and "step_000003" not in f
            assert f.attrs["n_steps"] == 2
        assert len(meshio_steps(tmp_path / "shell.xdmf")) == 2
        # rewrite from step 2 with a different time and geometry
        t, pts, pd, cd = step_data(ref, tri, 7)
        s.write_step(0.6, pts, pd, cd)
    final = expected[:2] + [(0.6, pts, pd, cd)]
    check_read_series(read_series(tmp_path), final)
    for g, e in zip(meshio_steps(tmp_path / "shell.xdmf"), final):
        check_meshio_step(g, e, tri)

    # "w" truncates an existing series
    with XdmfTimeSeries(tmp_path, tri, fsync=False) as s:
        assert s.n_steps == 0
    assert read_series(tmp_path) == []


def test_append_refuses_missing_or_different_mesh(tmp_path, mesh):
    ref, tri = mesh
    with pytest.raises(OutputError, match="does not exist"):
        XdmfTimeSeries(tmp_path / "nothing", tri, mode="a")
    write_steps(tmp_path, ref, tri, range(1))
    with pytest.raises(OutputError, match="triangles"):
        XdmfTimeSeries(tmp_path, tri[:-1], mode="a")


def test_resume_drops_uncommitted_step(tmp_path, mesh):
    """A step group without a commit record (an interrupted write) is dropped on resume."""
    ref, tri = mesh
    expected = write_steps(tmp_path, ref, tri, range(2))
    with h5py.File(tmp_path / "shell.h5", "a") as f:
        f.create_group("step_000002").create_dataset("points", data=np.zeros((3, 3)))
    with XdmfTimeSeries(tmp_path, tri, mode="a", fsync=False) as s:
        assert s.n_steps == 2
    with h5py.File(tmp_path / "shell.h5", "r") as f:
        assert "step_000002" not in f
    check_read_series(read_series(tmp_path), expected)


@pytest.mark.parametrize(
    "where, name, bad",
    [("cell", "mean_curvature", np.nan), ("point", "displacement", np.inf), ("points", "points", -np.inf)],
)
def test_nonfinite_rejected_and_series_intact(tmp_path, mesh, where, name, bad):
    ref, tri = mesh
    expected = write_steps(tmp_path, ref, tri, range(2))
    with XdmfTimeSeries(tmp_path, tri, mode="a", fsync=False) as s:
        t, pts, pd, cd = step_data(ref, tri, 2)
        target = {"cell": cd, "point": pd, "points": None}[where]
        if target is None:
            pts = pts.copy()
            pts[5, 1] = bad
        else:
            target[name] = target[name].copy()
            target[name][3] = bad
        with pytest.raises(OutputError) as err:
            s.write_step(t, pts, pd, cd)
        msg = str(err.value)
        assert repr(name) in msg and "step 2" in msg and "shell.h5" in msg
        assert s.n_steps == 2
    with h5py.File(tmp_path / "shell.h5", "r") as f:
        assert "step_000002" not in f and f.attrs["n_steps"] == 2
    check_read_series(read_series(tmp_path), expected)
    got = meshio_steps(tmp_path / "shell.xdmf")
    assert len(got) == 2
    for g, e in zip(got, expected):
        check_meshio_step(g, e, tri)


def test_invalid_steps_rejected(tmp_path, mesh):
    ref, tri = mesh
    f = len(tri)
    with XdmfTimeSeries(tmp_path, tri, fsync=False) as s:
        s.write_step(0.0, ref)
        with pytest.raises(OutputError, match="must increase"):
            s.write_step(0.0, ref)
        with pytest.raises(OutputError, match=r"'kappa'.*allowed shapes"):
            s.write_step(1.0, ref, cell_data={"kappa": np.zeros((f, 4))})  # 2x2 tensor as 4 comps
        with pytest.raises(OutputError, match="allowed shapes"):
            s.write_step(1.0, ref, cell_data={"mean_curvature": np.zeros(f - 1)})
        with pytest.raises(OutputError, match="not allowed"):
            s.write_step(1.0, ref, point_data={"a/b": np.zeros(len(ref))})
        with pytest.raises(OutputError, match="used twice"):
            s.write_step(1.0, ref, cell_data={"k": np.zeros((f, 2)), "k_1": np.zeros(f)})
        with pytest.raises(OutputError, match="rows"):
            s.write_step(1.0, ref[:-1])
        assert s.n_steps == 1


SIGKILL_CHILD = textwrap.dedent(
    """
    import importlib.util, os, signal, sys, time
    sys.path.insert(0, sys.argv[1])
    sys.path.insert(0, os.path.join(sys.argv[1], "tests"))
    spec = importlib.util.spec_from_file_location("_t", os.path.join(sys.argv[1], "tests", "output", "test_output.py"))
    t = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(t)
    grid_mesh, step_data = t.grid_mesh, t.step_data
    from photoshell_cli.output.xdmf import XdmfTimeSeries
    ref, tri = grid_mesh()
    series = XdmfTimeSeries(sys.argv[2], tri)   # never closed
    for k in range(3):
        series.write_step(*step_data(ref, tri, k))
    if sys.argv[3] == "wait":
        print("ready", flush=True)
        sys.stdin.readline()
        series.write_step(*step_data(ref, tri, 3))
        print("wrote 4", flush=True)
        time.sleep(60)
    os.kill(os.getpid(), signal.SIGKILL)
    """
)


def run_child(out: Path, how: str):
    return subprocess.Popen(
        [sys.executable, "-c", SIGKILL_CHILD, str(REPO), str(out), how],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, cwd=out.parent,
    )


def test_sigkill_after_step_3_leaves_3_readable_steps(tmp_path, mesh):
    ref, tri = mesh
    out = tmp_path / "run"
    proc = run_child(out, "kill")
    proc.communicate(timeout=120)
    assert proc.returncode == -9
    expected = [step_data(ref, tri, k) for k in range(3)]
    got = meshio_steps(out / "shell.xdmf")
    assert len(got) == 3
    for g, e in zip(got, expected):
        check_meshio_step(g, e, tri)
    check_read_series(read_series(out), expected)
    with XdmfTimeSeries(out, tri, mode="a", fsync=False) as s:  # and the run can resume
        assert s.n_steps == 3


def test_running_series_and_readers_do_not_block_each_other(tmp_path, mesh):
    """Readers in another process can open a running series, and a reader that
    keeps shell.h5 open does not make the writer's next step fail."""
    ref, tri = mesh
    out = tmp_path / "run"
    proc = run_child(out, "wait")
    try:
        assert proc.stdout.readline().strip() == "ready"
        assert len(read_series(out)) == 3  # h5py, while the writer is alive
        assert len(meshio_steps(out / "shell.xdmf")) == 3
        # a second writer on the same folder is refused
        with pytest.raises(OutputError, match="another process"):
            XdmfTimeSeries(out, tri, mode="a")
        with h5py.File(out / "shell.h5", "r") as held:  # default HDF5 file locking
            proc.stdin.write("go\n")
            proc.stdin.flush()
            assert proc.stdout.readline().strip() == "wrote 4"
            assert held["step_000002/points"].shape == (49, 3)
        steps = read_series(out)
        assert len(steps) == 4
        np.testing.assert_array_equal(steps[3]["points"], step_data(ref, tri, 3)[1])
        assert len(meshio_steps(out / "shell.xdmf")) == 4
    finally:
        proc.kill()
        proc.communicate(timeout=60)


def test_one_writer_per_folder(tmp_path, mesh):
    ref, tri = mesh
    first = XdmfTimeSeries(tmp_path, tri, fsync=False)
    with pytest.raises(OutputError, match="another process"):
        XdmfTimeSeries(tmp_path, tri, fsync=False)
    first.close()
    XdmfTimeSeries(tmp_path, tri, mode="a", fsync=False).close()


def test_vtk_legacy_xdmf_reader(tmp_path, mesh):
    """ParaView's "XDMF Reader" (vtkXdmfReader): per-step geometry, 1- and 3-component arrays."""
    xdmf2 = pytest.importorskip("vtkmodules.vtkIOXdmf2", reason="needs the vtk package")
    from vtkmodules.util.numpy_support import vtk_to_numpy
    from vtkmodules.vtkCommonExecutionModel import vtkStreamingDemandDrivenPipeline

    ref, tri = mesh
    expected = write_steps(tmp_path, ref, tri, range(3))
    reader = xdmf2.vtkXdmfReader()
    reader.SetFileName(str(tmp_path / "shell.xdmf"))
    reader.UpdateInformation()
    times = reader.GetOutputInformation(0).Get(vtkStreamingDemandDrivenPipeline.TIME_STEPS())
    assert list(times) == [e[0] for e in expected]
    for t, pts, pd, cd in expected:
        reader.UpdateTimeStep(t)
        out = reader.GetOutputDataObject(0)
        np.testing.assert_array_equal(vtk_to_numpy(out.GetPoints().GetData()), pts)
        cells = out.GetCellData()
        kappa2 = vtk_to_numpy(cells.GetArray("principal_curvatures_2"))
        np.testing.assert_array_equal(kappa2, cd["principal_curvatures"][:, 1])
        np.testing.assert_array_equal(vtk_to_numpy(cells.GetArray("director")), cd["director"])
        disp = vtk_to_numpy(out.GetPointData().GetArray("displacement"))
        np.testing.assert_array_equal(disp, pd["displacement"])


# ---------------------------------------------------------------- JSON


def test_write_json_atomic_roundtrip(tmp_path):
    path = tmp_path / "summary.json"
    obj = {
        "n": np.int64(3),
        "energy": np.float32(0.5),
        "ok": np.bool_(True),
        "vec": np.arange(3.0),
        "pair": (1, 2),
        "nested": {"list": [np.float64(1.25), None, "x"], 7: "int key"},
        "where": tmp_path / "case.toml",
    }
    write_json_atomic(path, obj)
    back = json.loads(path.read_text())
    assert back == {
        "n": 3,
        "energy": 0.5,
        "ok": True,
        "vec": [0.0, 1.0, 2.0],
        "pair": [1, 2],
        "nested": {"list": [1.25, None, "x"], "7": "int key"},
        "where": str(tmp_path / "case.toml"),
    }
    assert path.read_text().startswith('{\n  "n": 3')  # indent=2
    assert [p.name for p in tmp_path.iterdir()] == ["summary.json"]  # no temporaries left


def test_write_json_atomic_rejects_nan_and_keeps_old_file(tmp_path):
    path = tmp_path / "summary.json"
    write_json_atomic(path, {"a": 1})
    bad = {"results": {"steps": [{"energy": 1.0}, {"energy": np.float64("nan")}]}, "x": [np.inf]}
    assert find_nonfinite(bad) == ["results.steps[1].energy", "x[0]"]
    with pytest.raises(OutputError) as err:
        write_json_atomic(path, bad)
    msg = str(err.value)
    assert str(path) in msg and "results.steps[1].energy" in msg and "x[0]" in msg
    assert json.loads(path.read_text()) == {"a": 1}
    assert [p.name for p in tmp_path.iterdir()] == ["summary.json"]
    assert find_nonfinite({"ok": [1.0, 2]}) == []
    assert find_nonfinite(np.array([1.0, np.nan])) == ["[1]"]
    assert find_nonfinite(float("nan")) == [""]


def test_write_json_atomic_errors(tmp_path):
    with pytest.raises(OutputError, match="does not exist"):
        write_json_atomic(tmp_path / "missing" / "s.json", {})
    with pytest.raises(OutputError, match=r"a\.b: value of type object"):
        write_json_atomic(tmp_path / "s.json", {"a": {"b": object()}})
    assert not (tmp_path / "s.json").exists()
