"""The command line end to end, on coarse cases in a temporary folder."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from helpers import DiskUsage, FillingDisk, SigtermAtStep, small_case_text
from typer.testing import CliRunner

from photoshell_cli.cli.main import app

runner = CliRunner()

CASE = small_case_text(psi=20.0)


@pytest.fixture()
def case_file(tmp_path):
    path = tmp_path / "coarse.toml"
    path.write_text(CASE)
    return path


def _run(*args):
    return runner.invoke(app, [str(a) for a in args])


def test_help_does_not_import_numba():
    code = ("import sys; from photoshell_cli.cli.main import app; "
            "from typer.testing import CliRunner; r = CliRunner().invoke(app, ['run', '--help']); "
            "assert r.exit_code == 0, r.output; assert 'numba' not in sys.modules; "
            "assert 'scipy' not in sys.modules; print('ok')")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0 and "ok" in out.stdout, out.stderr


def test_run_writes_series_and_summary(case_file, tmp_path, monkeypatch):
    import meshio

    monkeypatch.setenv("MKL_NUM_THREADS", "1")
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)

    out = tmp_path / "out"
    res = _run("run", case_file, "-o", out, "-q")
    assert res.exit_code == 0, res.output
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "complete"
    steps = summary["steps"]
    assert [s["index"] for s in steps] == list(range(len(steps)))
    assert steps[-1]["time"] == pytest.approx(0.04) and steps[-1]["psi"] == pytest.approx(20.0)
    tol = summary["case"]["solver"]["tolerance"]
    assert all(s["residual"] <= tol for s in steps)  # every written state is an equilibrium
    assert summary["model"]["thickness"] == 0.01 and summary["mesh"]["vertices"] == 200
    assert summary["bifurcations"] == []
    assert "numpy" in summary["environment"]["dependencies"]
    # the thread settings that change the rounding are recorded (those set, and only those)
    assert summary["environment"]["thread_env"]["MKL_NUM_THREADS"] == "1"
    assert "OMP_NUM_THREADS" not in summary["environment"]["thread_env"]
    assert (out / "case.toml").exists() and not (out / ".lock").exists()
    # the XDMF series, read back with meshio from another working directory
    reader = meshio.xdmf.TimeSeriesReader(str(out / "shell.xdmf"))
    points, cells = reader.read_points_cells()
    assert reader.num_steps == len(steps)
    last = None
    for k in range(reader.num_steps):
        t, point_data, cell_data = reader.read_data(k)
        last = (t, point_data, cell_data)
    t, point_data, cell_data = last
    assert t == pytest.approx(0.04)
    for name in ("mean_curvature", "gaussian_curvature", "m_dot_n", "stretch_energy_density",
                 "bending_energy_density", "principal_curvatures_1", "principal_curvatures_2"):
        assert name in cell_data, name
    assert "director" not in cell_data  # only when the case has one
    U = point_data["displacement"]
    assert U.shape == (200, 3) and np.all(np.isfinite(U)) and np.max(np.abs(U[:, 2])) > 0
    assert point_data["fixed"].sum() == 5
    # vertex curvature: the reference-area-weighted mean of the cells around each vertex
    tri = cells[0].data
    area = 0.5 * np.linalg.norm(np.cross(points[tri[:, 1]] - points[tri[:, 0]],
                                         points[tri[:, 2]] - points[tri[:, 0]]), axis=1)
    H = cell_data["mean_curvature"][0]
    v = 17
    around = np.flatnonzero((tri == v).any(axis=1))
    assert point_data["mean_curvature"].shape == (200,)
    assert point_data["mean_curvature"][v] == pytest.approx(np.average(H[around], weights=area[around]), rel=1e-12)


def test_set_override_and_director_field(case_file, tmp_path):
    from photoshell_cli.output.xdmf import read_series

    out = tmp_path / "d"
    res = _run("run", case_file, "-o", out, "-q", "--set", "mesh.nodes=150",
               "--set", 'director={pattern="uniform", angle=30.0}')
    assert res.exit_code == 0, res.output
    series = read_series(out)
    d = series[-1]["cell_data"]["director"]
    assert np.allclose(d[:, :2], [np.cos(np.pi / 6), np.sin(np.pi / 6)])
    assert len(series[-1]["points"]) == 150


def test_existing_result_is_refused(case_file, tmp_path):
    out = tmp_path / "out"
    assert _run("run", case_file, "-o", out, "-q").exit_code == 0
    res = _run("run", case_file, "-o", out, "-q")
    assert res.exit_code == 5
    assert "--overwrite" in res.output and "Traceback" not in res.output
    assert _run("run", case_file, "-o", out, "-q", "--overwrite").exit_code == 0


def test_bad_key_is_one_readable_line(case_file, tmp_path):
    case_file.write_text(CASE.replace("thickness = 0.01", "thicknes = 0.01"))
    res = _run("run", case_file, "-o", tmp_path / "x", "-q")
    assert res.exit_code == 2
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and "material.thicknes" in lines[0] and "material.thickness" in lines[0]
    assert str(case_file) in lines[0]
    assert not (tmp_path / "x" / "summary.json").exists()


def test_clamp_selecting_nothing(case_file, tmp_path):
    res = _run("run", case_file, "-o", tmp_path / "x", "-q",
               "--set", "boundary.clamp={radius=0.001, center=[0.5, 0.5]}")
    assert res.exit_code == 2
    assert "boundary.clamp" in res.output and "selects no vertex" in res.output


def test_failure_keeps_what_was_written(case_file, tmp_path):
    """A schedule Newton cannot follow stops with a message naming the step; the
    completed steps stay readable and the summary says failed."""
    out = tmp_path / "f"
    res = _run("run", case_file, "-o", out, "-q", "--set", "solver.max_iterations=1",
               "--set", "solver.max_cuts=1", "--set", "light.step=0.04")
    assert res.exit_code == 4
    assert "step 1" in res.output and "try" in res.output
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed" and "step 1" in summary["reason"]
    assert len(summary["steps"]) == 1  # the initial state


@pytest.mark.parametrize("bending", ["midedge_average", "midedge_angle"])
def test_interrupt_and_resume_match_an_uninterrupted_run(case_file, tmp_path, bending):
    """SIGTERM after step 2 stops the run cleanly (files valid, status
    interrupted); --resume continues from the last completed step and ends
    where an uninterrupted run ends (with mid-edge angles too: the state holds
    the edge angles)."""
    from photoshell_cli.case import load_case
    from photoshell_cli.output.xdmf import read_series
    from photoshell_cli.run import run_case

    case_file.write_text(CASE.replace("step = 0.02", "step = 0.005"))
    case = load_case(case_file, [f"model.bending={bending}"])


    full = run_case(case, tmp_path / "full")
    part = run_case(case, tmp_path / "part", reporter=SigtermAtStep(2))
    assert part["status"] == "interrupted" and "SIGTERM" in part["reason"]
    assert [s["index"] for s in part["steps"]] == [0, 1, 2]
    assert len(read_series(tmp_path / "part")) == 3
    assert not (tmp_path / "part" / ".lock").exists()
    done = run_case(case, tmp_path / "part", resume=True)
    assert done["status"] == "complete"
    assert [s["index"] for s in done["steps"]] == [s["index"] for s in full["steps"]]
    # the resumed run takes the same steps to the same numbers: the state file holds
    # everything the next step needs (tangents, the previous equilibrium, the spectra)
    a, b = read_series(tmp_path / "full"), read_series(tmp_path / "part")
    assert [g["time"] for g in a] == [g["time"] for g in b]
    for ga, gb in zip(a, b):
        np.testing.assert_array_equal(ga["points"], gb["points"])
    keys = ("time", "energy", "newton_iterations", "residual", "smallest_eigenvalues")
    assert [{k: s[k] for k in keys} for s in done["steps"]] == [{k: s[k] for k in keys} for s in full["steps"]]


def test_a_run_resumed_twice_counts_every_segment_of_its_wall_time(case_file, tmp_path):
    """Stopped at step 1, resumed and stopped at step 3, resumed to the end: the summary's
    time before the last resume is both earlier segments (it used to be the last one only),
    and the sweep's run wall time adds the last segment."""
    from photoshell_cli.case import load_case
    from photoshell_cli.run import run_case
    from photoshell_cli.sweep.member import run_wall_time

    case_file.write_text(CASE.replace("step = 0.02", "step = 0.005"))
    case = load_case(case_file)
    out = tmp_path / "r"
    first = run_case(case, out, reporter=SigtermAtStep(1))
    second = run_case(case, out, resume=True, reporter=SigtermAtStep(3))
    assert first["status"] == second["status"] == "interrupted"
    assert second["wall_time_before_resume"] == first["wall_time"]
    done = run_case(case, out, resume=True)
    assert done["status"] == "complete"
    assert done["wall_time_before_resume"] == pytest.approx(first["wall_time"] + second["wall_time"], rel=1e-12)
    # the CPU time likewise, each segment's its own (a run does work: more than nothing)
    assert all(s["cpu_time"] > 0.0 for s in (first, second, done))
    assert done["cpu_time_before_resume"] == pytest.approx(first["cpu_time"] + second["cpu_time"], rel=1e-12)
    assert run_wall_time(done) == pytest.approx(first["wall_time"] + second["wall_time"] + done["wall_time"],
                                                rel=1e-12)


def test_a_filling_disk_stops_the_run_cleanly_and_resume_finishes_it(case_file, tmp_path, monkeypatch):
    """On a disk that can hold only part of the run, the run stops between steps (status
    interrupted, every written file valid), says in one line what is short and how to go on,
    exits 5, and --resume on a disk with room ends where an uninterrupted run ends."""
    from photoshell_cli.output import run_folder as rf
    from photoshell_cli.output.xdmf import read_series

    case_file.write_text(CASE.replace("step = 0.02", "step = 0.005"))
    full = tmp_path / "full"
    assert _run("run", case_file, "-o", full, "-q").exit_code == 0
    held = sum(f.stat().st_size for f in full.rglob("*") if f.is_file())
    steps = len(json.loads((full / "summary.json").read_text())["steps"])
    out = tmp_path / "part"
    out.mkdir()
    # room for the floor, and for about half the run's files beyond it
    monkeypatch.setattr(rf.shutil, "disk_usage", FillingDisk(out, rf.DISK_FLOOR + held // 2))
    res = _run("run", case_file, "-o", out, "-q")
    assert res.exit_code == 5
    line = res.output.strip()
    assert len(line.splitlines()) == 1 and "left on its disk" in line and "--resume" in line, line
    part = json.loads((out / "summary.json").read_text())
    assert part["status"] == "interrupted" and "left on its disk" in part["reason"]
    assert 1 < len(part["steps"]) < steps
    assert len(read_series(out)) == len(part["steps"])
    assert not (out / ".lock").exists()
    monkeypatch.undo()
    assert _run("run", case_file, "-o", out, "-q", "--resume").exit_code == 0
    done = json.loads((out / "summary.json").read_text())
    ref = json.loads((full / "summary.json").read_text())
    assert done["status"] == "complete"
    keys = ("time", "energy", "newton_iterations", "mean_principal_curvatures")
    assert [{k: s[k] for k in keys} for s in done["steps"]] == [{k: s[k] for k in keys} for s in ref["steps"]]


def test_a_run_does_not_start_on_a_full_disk(case_file, tmp_path, monkeypatch):
    """Less than the floor free: one line naming the folder and the space, exit 5, and no
    summary or series that could pass for a result."""
    from photoshell_cli.output import run_folder as rf

    monkeypatch.setattr(rf.shutil, "disk_usage", lambda p: DiskUsage(10**12, 10**12 - 2**20, 2**20))
    out = tmp_path / "full_disk"
    res = _run("run", case_file, "-o", out, "-q")
    assert res.exit_code == 5
    assert str(out) in res.output and "1 MB free" in res.output and len(res.output.strip().splitlines()) == 1
    assert not (out / "summary.json").exists() and not (out / "shell.xdmf").exists()


def test_a_second_run_on_a_locked_folder_is_refused(case_file, tmp_path):
    """The folder's flock: refused while another process holds it; a killed holder
    leaves nothing stale behind (the kernel drops the lock with the process)."""
    import subprocess
    import sys

    out = tmp_path / "locked"
    out.mkdir()
    holder = subprocess.Popen(
        [sys.executable, "-c", "import fcntl, os, sys, time; fd = os.open(sys.argv[1], os.O_RDWR | os.O_CREAT); "
         "fcntl.flock(fd, fcntl.LOCK_EX); print('held', flush=True); time.sleep(600)", str(out / ".lock")],
        stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        res = _run("run", case_file, "-o", out, "-q")
        assert res.exit_code == 5 and "another run is writing this folder" in res.output
        assert not (out / "summary.json").exists()
    finally:
        holder.kill()
        holder.wait()
        holder.stdout.close()
    assert _run("run", case_file, "-o", out, "-q").exit_code == 0
    assert not (out / ".lock").exists()


def test_folder_lock_in_one_process(tmp_path):
    """Two lock objects of one process exclude each other too (flock is per open file)."""
    from photoshell_cli.errors import OutputError
    from photoshell_cli.output.run_folder import FolderLock

    with FolderLock(tmp_path, "busy") as a:
        assert a.held
        with pytest.raises(OutputError, match="busy"):
            FolderLock(tmp_path, "busy").acquire()
    with FolderLock(tmp_path, "busy") as b:
        assert b.held


def test_run_on_a_mesh_file(case_file, tmp_path):
    """A case may name a mesh file (here .vtu, written by photoshell's own writer)."""
    from photoshell_cli.mesh.generate import disc
    from photoshell_cli.mesh.io import write_mesh

    X, T = disc(1.0, 150)
    write_mesh(tmp_path / "disc.vtu", X, T)
    case_file.write_text(CASE.replace("nodes = 200", 'file = "disc.vtu"'))
    out = tmp_path / "m"
    res = _run("run", case_file, "-o", out, "-q")
    assert res.exit_code == 0, res.output
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "complete" and summary["mesh"]["vertices"] == 150
    assert summary["case"]["mesh"]["file"] == str(tmp_path / "disc.vtu")
