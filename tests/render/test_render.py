"""``photoshell render`` on a small run made once per session: pictures read back, errors in one line."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest
from helpers import check_png, one_error_line, small_case_text, written_path
from typer.testing import CliRunner

from photoshell_cli.cli.main import app

pytest.importorskip("matplotlib")

runner = CliRunner()

# A coarse disc under oblique light with a director; output.every = 2 leaves
# step 1 out of the series (steps 0 and 2, the last, are written).
CASE = small_case_text(psi=30.0, theta=45.0, extra="""\
max_step = 0.02
[director]
pattern = "uniform"
angle = 30.0
[output]
every = 2
""")


def _run(*args):
    return runner.invoke(app, [str(a) for a in args])


@pytest.fixture(scope="session")
def run_dir(tmp_path_factory):
    base = tmp_path_factory.mktemp("render")
    case = base / "coarse.toml"
    case.write_text(CASE)
    out = base / "out"
    res = _run("run", case, "-o", out, "-q")
    assert res.exit_code == 0, res.output
    summary = json.loads((out / "summary.json").read_text())
    assert [s["written"] for s in summary["steps"]] == [True, False, True], summary["steps"]
    return out


@pytest.fixture()
def run_copy(run_dir, tmp_path):
    """A private copy of the run (tests that render into OUTDIR or edit summary.json)."""
    dst = tmp_path / "copy"
    shutil.copytree(run_dir, dst)
    shutil.rmtree(dst / "render", ignore_errors=True)
    return dst


def test_help_imports_neither_matplotlib_nor_h5py():
    code = ("import sys; from photoshell_cli.cli.main import app; "
            "from typer.testing import CliRunner; r = CliRunner().invoke(app, ['render', '--help']); "
            "assert r.exit_code == 0, r.output; assert 'matplotlib' not in sys.modules; "
            "assert 'h5py' not in sys.modules; print('ok')")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert out.returncode == 0 and "ok" in out.stdout, out.stderr


def test_png_of_the_last_written_step_by_default(run_copy):
    path = written_path(_run("render", run_copy))
    assert path == run_copy / "render" / "step_0002_mean_curvature.png"
    check_png(path)
    assert not list((run_copy / "render").glob(".*"))  # no temporary left behind


@pytest.mark.parametrize("field", ["gaussian_curvature", "principal_curvatures_1", "director",
                                   "displacement.z", "curvature_tensor.xy"])
def test_png_of_each_kind_of_field(run_dir, tmp_path, field):
    out = tmp_path / f"{field}.png"
    path = written_path(_run("render", run_dir, "--field", field, "-o", out))
    assert path == out
    check_png(out)


def test_step_and_time_pick_written_steps(run_copy):
    # written: t = 0 (step 0) and t = 0.04 (step 2); step 1 (t = 0.02) is not
    path = written_path(_run("render", run_copy, "--step", 0, "--field", "m_dot_n"))
    assert path.name == "step_0000_m_dot_n.png"
    check_png(path)
    assert written_path(_run("render", run_copy, "--time", 0.025)).name == "step_0002_mean_curvature.png"


def test_time_picks_the_nearest_written_step(run_dir):
    from photoshell_cli.output.reader import Run

    run = Run(run_dir)
    assert [run.select(time=t).index for t in (-1.0, 0.015, 0.025, 9.0)] == [0, 0, 2, 2]
    assert run.select().index == 2 and run.select(0).index == 0


def test_a_step_not_written_lists_the_nearest_written_ones(run_dir):
    line = one_error_line(_run("render", run_dir, "--step", 1), code=5)
    assert "step 1 was not written" in line and "0 (t=0)" in line and "2 (t=0.04)" in line
    line = one_error_line(_run("render", run_dir, "--step", 7), code=5)
    assert "no step 7" in line and "steps 0..2" in line


def test_unknown_field_lists_the_available_ones(run_dir):
    line = one_error_line(_run("render", run_dir, "--field", "curvatur"), code=5)
    assert "'curvatur'" in line
    for name in ("mean_curvature", "m_dot_n", "principal_curvatures_2", "director", "curvature_tensor.xx"):
        assert name in line
    line = one_error_line(_run("render", run_dir, "--field", "curvature_tensor"), code=5)
    assert "name one" in line


def test_bad_folders_are_one_line_errors(run_dir, tmp_path):
    assert "no such run folder" in one_error_line(_run("render", tmp_path / "nope"), code=5)
    empty = tmp_path / "empty"
    empty.mkdir()
    assert "no summary.json" in one_error_line(_run("render", empty), code=5)
    summary_only = tmp_path / "summary_only"
    summary_only.mkdir()
    shutil.copy(run_dir / "summary.json", summary_only)
    assert "no shell.xdmf" in one_error_line(_run("render", summary_only), code=5)
    # ... but the path plot needs summary.json alone
    check_png(written_path(_run("render", summary_only, "--path")), min_colours=5)
    (summary_only / "summary.json").write_text("{not json")
    assert "cannot read" in one_error_line(_run("render", summary_only, "--path"), code=5)


def test_bad_options_are_one_line_errors(run_dir, tmp_path):
    line = one_error_line(_run("render", run_dir, "-o", tmp_path / "x.jpg"), code=5)
    assert ".png" in line and ".gif" in line and "'.jpg'" in line
    assert not (tmp_path / "x.jpg").exists()
    one_error_line(_run("render", run_dir, "--step", 0, "--time", 0.0), code=2)
    one_error_line(_run("render", run_dir, "--path", "-o", tmp_path / "p.gif"), code=2)
    one_error_line(_run("render", run_dir, "--path", "--field", "m_dot_n"), code=2)
    one_error_line(_run("render", run_dir, "-o", tmp_path / "m.gif", "--step", 0), code=2)


def test_missing_matplotlib_is_one_line(run_dir, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # `import matplotlib` now fails
    for args in (["-o", tmp_path / "x.png"], ["--path", "-o", tmp_path / "p.png"],
                 ["-o", tmp_path / "m.gif"]):
        line = one_error_line(_run("render", run_dir, *args), code=5)
        assert "render needs matplotlib: pip install 'photoshell[render]'" in line
    assert not list(tmp_path.iterdir())


def test_series_step_not_yet_in_the_summary_is_skipped(run_copy):
    """A running run writes the series before the summary: the renderer uses what both hold."""
    from photoshell_cli.output.reader import Run

    summary = json.loads((run_copy / "summary.json").read_text())
    summary["steps"] = summary["steps"][:2]
    (run_copy / "summary.json").write_text(json.dumps(summary))
    assert [w.index for w in Run(run_copy).written] == [0]
    assert written_path(_run("render", run_copy)).name == "step_0000_mean_curvature.png"


# --------------------------------------------------------------------------- movies
def test_gif_has_one_frame_per_written_step(run_copy):
    from PIL import Image

    path = written_path(_run("render", run_copy, "--movie", "--fps", 4, "--field", "m_dot_n"))
    assert path == run_copy / "render" / "movie.gif"
    with Image.open(path) as im:
        assert im.n_frames == 2 and im.size[0] > 400
        im.seek(1)
        assert len(im.convert("RGB").getcolors(1 << 16) or ()) > 10
    assert not list((run_copy / "render").glob(".*"))


def test_every_thins_the_frames_but_keeps_the_last(run_dir, tmp_path):
    from PIL import Image

    path = written_path(_run("render", run_dir, "-o", tmp_path / "m.gif", "--every", 5, "--dpi", 40))
    with Image.open(path) as im:
        assert im.n_frames == 2  # step 0, then the last


def test_mp4_without_ffmpeg_says_so(run_dir, tmp_path, monkeypatch):
    monkeypatch.setenv("PATH", str(tmp_path))  # no ffmpeg here
    line = one_error_line(_run("render", run_dir, "-o", tmp_path / "m.mp4"), code=5)
    assert "ffmpeg" in line and ".gif" in line
    assert not (tmp_path / "m.mp4").exists()


@pytest.mark.skipif(shutil.which("ffmpeg") is None, reason="ffmpeg is not on PATH")
def test_mp4_with_ffmpeg(run_dir, tmp_path):
    path = written_path(_run("render", run_dir, "-o", tmp_path / "m.mp4", "--dpi", 40))
    assert path.stat().st_size > 1000


# --------------------------------------------------------------------------- path plot
def test_path_plot_with_the_keys_that_exist_now(run_copy):
    path = written_path(_run("render", run_copy, "--path"))
    assert path == run_copy / "render" / "path.png"
    check_png(path, min_colours=5)


def test_path_plot_reads_new_keys_defensively(run_copy, tmp_path):
    summary = json.loads((run_copy / "summary.json").read_text())
    for i, s in enumerate(summary["steps"]):
        s["rim_height"] = 0.1 * i
        s["smallest_eigenvalues"] = None if i == 1 else [0.5 - 0.4 * i, 1.0]
        s["stable"] = i != 2
        s["branch"] = "secondary" if i == 2 else "primary"
    summary["steps"][0]["mean_principal_curvatures"] = None  # malformed: a gap
    summary["bifurcations"] = [{"intensity": 0.03, "time": 0.03, "kind": "symmetry-breaking"},
                               {"kind": "no position"}, "not a dict"]
    (run_copy / "summary.json").write_text(json.dumps(summary))
    out = tmp_path / "path.png"
    path = written_path(_run("render", run_copy, "--path", "--versus", "time", "-o", out))
    check_png(path, min_colours=5)


def test_choose_versus():
    from photoshell_cli.render.path import choose_versus

    ramp = [{"intensity": 0.0, "time": 0.0}, {"intensity": 0.5, "time": 1.0}]
    assert choose_versus(ramp, "auto") == "intensity"
    back = ramp + [{"intensity": 0.2, "time": 2.0}]  # intensity goes down again: label by time
    assert choose_versus(back, "auto") == "time"
    assert choose_versus([{"time": 0.0}, {"time": 1.0}], "auto") == "time"
    assert choose_versus(ramp, "time") == "time"
    kinetic = [dict(r, path="time") for r in ramp]  # a kinetic run: the state moves at constant light
    assert choose_versus(kinetic, "auto") == "time"


# --------------------------------------------------------------------------- pieces
def test_atomic_output_leaves_nothing_when_interrupted(tmp_path):
    from photoshell_cli.render.files import atomic_output

    target = tmp_path / "a" / "pic.png"
    with pytest.raises(KeyboardInterrupt), atomic_output(target) as tmp:
        tmp.write_bytes(b"half a picture")
        raise KeyboardInterrupt
    assert not target.exists() and list(target.parent.iterdir()) == []
    with atomic_output(target) as tmp:
        assert tmp.suffix == ".png" and tmp.parent == target.parent
        tmp.write_bytes(b"complete")
    assert target.read_bytes() == b"complete" and [p.name for p in target.parent.iterdir()] == ["pic.png"]


def test_light_arrow_points_from_the_lamp_toward_the_sheet():
    from photoshell_cli.render.surface import Light, light_arrow

    pts = np.array([[-1.0, -1.0, 0.0], [1.0, 1.0, 0.2], [1.0, -1.0, 0.0]])
    down = light_arrow(pts, Light(1.0, 0.0, 0.0), 2.0)
    assert np.allclose((down.tip - down.tail)[:2], 0) and down.tip[2] < down.tail[2]
    assert down.tip[2] > pts[:, 2].max() and down.top_tail is None
    oblique = light_arrow(pts, Light(1.0, 30.0, 90.0), 2.0)  # travelling toward +y, downward
    d = oblique.tip - oblique.tail
    assert d[1] > 0 and d[2] < 0 and abs(d[0]) < 1e-12
    assert np.allclose(d / np.linalg.norm(d), Light(1.0, 30.0, 90.0).direction)
    assert oblique.top_tip[1] > oblique.top_tail[1]
