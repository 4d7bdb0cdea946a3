"""``photoshell render DESIGN_FOLDER`` on two tiny designs made once per module: the target the
folder records, the picture, and the errors in one line.

* A director pattern and a uniform light weight aimed at a known run's shape (``{ run = ... }``:
  a uniform director at 45 degrees, the design starting from 15): the folder records that run's
  last state as its target.
* A uniform light weight aimed at a rim height (an observable only): no target.
"""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from helpers import DESIGN_BASE, check_png, one_error_line, write_file, written_path
from typer.testing import CliRunner

from photoshell_cli import api
from photoshell_cli.cli.main import app
from photoshell_cli.output.design_reader import Design
from photoshell_cli.output.layout import TARGETS, target_key
from photoshell_cli.output.reader import read_series

pytest.importorskip("matplotlib")

runner = CliRunner()

#: The base case's disc (a uniform director at 45 degrees under light straight down).
NODES = 120
TO_A_RUN = """\
[design]
base = "base.toml"
[[variables]]
kind = "director_angle"
initial = 15.0
[[variables]]
kind = "light_weight"
basis = "polynomial"
degree = 0
initial = 0.8
[[objective]]
kind = "shape"
target = { run = "known" }
weight = 1e4
[optimizer]
max_iterations = 2
"""
TO_A_RIM_HEIGHT = """\
[design]
base = "base.toml"
[[variables]]
kind = "light_weight"
basis = "polynomial"
degree = 0
initial = 0.5
[[objective]]
kind = "observable"
name = "rim_height"
value = 0.01
weight = 1e4
[optimizer]
max_iterations = 2
"""
#: The picture's size at the default 120 dpi (render/design.py's FIGSIZE, 13 x 8 inches).
DEFAULT_SIZE = (1560, 960)


def _run(*args):
    return runner.invoke(app, [str(a) for a in args])


@pytest.fixture(scope="module")
def designs(tmp_path_factory):
    """``(folder, known run, shape design, observable design)``: the two designs, complete."""
    folder = tmp_path_factory.mktemp("designs")
    write_file(folder, "base.toml", DESIGN_BASE.format(nodes=NODES, step=0.05, end=0.1, psi=0.0)
               + '[director]\npattern = "uniform"\nangle = 45.0\n')
    api.run(folder / "base.toml", folder / "known")
    for name, text in (("shape", TO_A_RUN), ("observable", TO_A_RIM_HEIGHT)):
        record = api.design(write_file(folder, f"{name}.toml", text), folder / name)
        assert record["status"] == "complete" and len(record["iterations"]) >= 2, record["stop_reason"]
    return folder, folder / "known", folder / "shape", folder / "observable"


@pytest.fixture()
def shape_copy(designs, tmp_path):
    """A private copy of the shape design (tests that render into it or edit design.json)."""
    dst = tmp_path / "shape"
    shutil.copytree(designs[2], dst)
    return dst


def _edit_record(folder, **changes):
    path = folder / "design.json"
    record = json.loads(path.read_text()) | changes
    path.write_text(json.dumps(record))


# --------------------------------------------------------------------------- the target
def test_the_folder_records_the_target_runs_last_state(designs):
    _, known, shape, observable = designs
    with np.load(shape / TARGETS) as z:
        assert z.files == [target_key(0)]
        recorded = z[target_key(0)]
    np.testing.assert_array_equal(recorded, api.read(known).positions())
    assert set(Design(shape).targets()) == {0}
    assert not (observable / TARGETS).exists()   # no shape term, no target
    assert Design(observable).targets() == {}


def test_the_reader_gives_an_iteration_of_the_series_on_its_reference_sheet(designs):
    shape = designs[2]
    design = Design(shape)
    best = design.select()
    assert best == json.loads((shape / "design.json").read_text())["best"]["iteration"]
    it = design.iterate(1)
    step = read_series(shape, name="iterates")[1]
    np.testing.assert_array_equal(it.points, step["points"])
    np.testing.assert_array_equal(it.fields["light_weight"], step["cell_data"]["light_weight"])
    assert np.max(np.abs(it.reference[:, 2])) < 1e-14          # the flat disc
    assert np.max(np.abs(it.points[:, 2])) > 1e-4              # it deformed
    assert it.objective == design.iterations[1]["objective"]


# --------------------------------------------------------------------------- the picture
def test_png_of_the_best_iteration_by_default(shape_copy):
    best = Design(shape_copy).best
    path = written_path(_run("render", shape_copy))
    assert path == shape_copy / "render" / f"iteration_{best:04d}.png"
    check_png(path, min_colours=100, size=DEFAULT_SIZE)
    assert not list((shape_copy / "render").glob(".*"))   # no temporary left behind


def test_iteration_and_dpi_pick_the_picture(designs, tmp_path):
    shape = designs[2]
    first = written_path(_run("render", shape, "--iteration", 0, "--dpi", 60, "-o", tmp_path / "first.png"))
    best = written_path(_run("render", shape, "--dpi", 60, "-o", tmp_path / "best.png"))
    for path in (first, best):
        check_png(path, min_colours=100, size=(780, 480))
    assert first.read_bytes() != best.read_bytes()


def test_png_of_an_observable_design(designs, tmp_path):
    path = written_path(_run("render", designs[3], "-o", tmp_path / "rim.png"))
    check_png(path, min_colours=100, size=DEFAULT_SIZE)


# --------------------------------------------------------------------------- errors
def test_an_iteration_the_design_does_not_have_is_one_line(designs):
    shape = designs[2]
    n = len(Design(shape).iterations)
    for k in (n, -1):
        line = one_error_line(_run("render", shape, "--iteration", k), code=5)
        assert str(shape) in line and f"no iteration {k} in design.json (iterations 0..{n - 1})" in line


def test_a_running_design_is_not_drawn(shape_copy):
    _edit_record(shape_copy, status="running")
    line = one_error_line(_run("render", shape_copy), code=5)
    assert str(shape_copy) in line and "still running" in line and "'running'" in line


def test_a_design_without_iterations_is_not_drawn(shape_copy):
    _edit_record(shape_copy, status="failed", iterations=[], best=None)
    line = one_error_line(_run("render", shape_copy), code=5)
    assert str(shape_copy) in line and "no iteration" in line and "'failed'" in line


def test_options_of_a_runs_pictures_are_usage_errors_on_a_design(designs, tmp_path):
    _, known, shape, _ = designs
    line = one_error_line(_run("render", shape, "--step", 0, "--field", "director"), code=2)
    assert "design folder" in line and "--step, --field" in line
    assert "--movie" in one_error_line(_run("render", shape, "--movie"), code=2)
    assert ".gif" in one_error_line(_run("render", shape, "-o", tmp_path / "d.gif"), code=2)
    line = one_error_line(_run("render", known, "--iteration", 0), code=2)
    assert str(known) in line and "not a design folder" in line
