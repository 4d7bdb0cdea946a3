"""``photoshell design`` (photoshell_cli/design/) on answers known exactly.

* **The analytic design.** The clamped flat isotropic disc under light straight down at an
  intensity so small that the bowl is linear in ``I w`` (``h(2 w) / h(w) - 2 = -3e-11``
  measured at these sizes): the uniform weight that gives a rim height ``h*`` is
  ``w* = h* / h(1)``, ``h(1)`` the rim height of the base case (``w = 1``) from one run. The
  design (one coefficient: the polynomial of degree 0) finds it to 1e-6.
* **The designed case reproduces**: ``photoshell run designed_case.toml`` ends at the best
  iterate's shape to 1e-8.
* **The gradient of the whole design objective** (a director angle per face and a light weight
  on a degree-2 polynomial basis, a shape and an observable term, the smoothness penalty)
  against central differences of the design's own forward solves, under both couplings.
* **A bifurcation crossed** between iterates (the uniform weight raised past the disc's
  buckling threshold) is recorded in design.json and on the console, and the design stops at
  the iterate before it.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from helpers import DESIGN_BASE, observed_order, write_file
from typer.testing import CliRunner

from photoshell_cli import api
from photoshell_cli.cli.main import app
from photoshell_cli.output.reader import read_series

#: The analytic design's light: the bowl is linear in I w to 3e-11 here.
SMALL_I = 1e-6
#: The rim height aimed at, as a fraction of the base case's (w = 1).
FRACTION = 0.3


@pytest.fixture(scope="module")
def analytic(tmp_path_factory):
    """The base case's run (w = 1) and the design of the uniform weight for FRACTION of its
    rim height."""
    folder = tmp_path_factory.mktemp("analytic")
    write_file(folder, "base.toml", DESIGN_BASE.format(nodes=200, step=SMALL_I, end=SMALL_I, psi=0.0))
    h1 = api.run(folder / "base.toml", folder / "base").steps[-1]["rim_height"]
    target = FRACTION * h1
    design = write_file(folder, "bowl.toml", f"""\
[design]
base = "base.toml"
[[variables]]
kind = "light_weight"
basis = "polynomial"
degree = 0
initial = 0.9
[[objective]]
kind = "observable"
name = "rim_height"
value = {target!r}
weight = {1.0 / target**2!r}
[optimizer]
tolerance = 1e-14
""")
    lines = []
    record = api.design(design, folder / "out", log=lines.append)
    return folder, h1, target, record, lines


def test_the_uniform_weight_for_a_rim_height_is_the_closed_form(analytic):
    folder, h1, target, record, lines = analytic
    assert record["status"] == "complete" and record["coefficients"] == 1
    w = np.load(folder / "out" / "designed_mask.npy")
    assert np.ptp(w) == 0.0   # uniform
    exact = target / h1       # w* = h* / h(1): the bowl is linear in I w
    assert abs(w[0] - exact) < 1e-6 * exact, (w[0], exact)
    best = record["iterations"][record["best"]["iteration"]]
    assert abs(best["parts"]["rim_height_value"] - target) < 1e-6 * target
    # design.json on disk is the record returned, every iteration with its costs
    on_disk = json.loads((folder / "out" / "design.json").read_text())
    assert on_disk == json.loads(json.dumps(on_disk)) and on_disk["status"] == "complete"
    assert on_disk["stop_reason"].startswith("L-BFGS-B")
    # what produced it, as a run's summary says: the code's digest and the linear solver
    from photoshell_cli.output.run_folder import source_digest

    assert on_disk["environment"]["source_digest"] == source_digest()
    assert on_disk["environment"]["linear_solver"] in ("pardiso", "superlu", "cholmod", "kvxopt")
    for it in on_disk["iterations"]:
        assert set(it["cost"]) >= {"newton_iterations", "factorizations", "adjoint_solves", "wall_time",
                                   "evaluations"}
        assert it["negative_eigenvalues"] == 0 and it["cost"]["adjoint_factorizations"] == 0
    # a progress line per iteration, and the iterates' series holds one state per iteration
    assert sum(line.startswith("iteration ") for line in lines) == len(on_disk["iterations"])
    steps = read_series(folder / "out", name="iterates")
    assert len(steps) == len(on_disk["iterations"])
    np.testing.assert_allclose(steps[record["best"]["iteration"]]["cell_data"]["light_weight"], w, rtol=0, atol=1e-15)


def test_the_designed_case_reproduces_the_designs_final_state(analytic):
    folder, _, _, record, _ = analytic
    out = folder / "out"
    result = CliRunner().invoke(app, ["run", str(out / "designed_case.toml"), "-o", str(folder / "again"), "-q"])
    assert result.exit_code == 0, result.output
    again = api.read(folder / "again")
    best = read_series(out, name="iterates")[record["best"]["iteration"]]["points"]
    difference = float(np.max(np.abs(again.positions() - best)))
    assert difference < 1e-8, difference


def test_a_design_refuses_to_overwrite_and_an_interrupted_one_says_so(analytic, tmp_path):
    folder, *_ = analytic
    result = CliRunner().invoke(app, ["design", str(folder / "bowl.toml"), "-o", str(folder / "out"), "-q"])
    assert result.exit_code != 0 and "--overwrite" in result.output
    record = api.design(folder / "bowl.toml", tmp_path / "stopped", should_stop=lambda: True)
    assert record["status"] == "interrupted" and "stopped by" in record["stop_reason"]
    on_disk = json.loads((tmp_path / "stopped" / "design.json").read_text())
    assert on_disk["status"] == "interrupted" and not (tmp_path / "stopped" / "designed_case.toml").exists()


def test_slsqp_holds_a_polynomial_weight_in_its_bounds_at_every_face(analytic):
    """A rim twice the base case's is out of reach (w <= 1 gives at most h(1)): the weight
    (a polynomial of degree 1: its values at the faces bounded by SLSQP's constraints) rises
    to 1 wherever it acts, and the rim to h(1)."""
    folder, h1, *_ = analytic
    design = write_file(folder, "reach.toml", f"""\
[design]
base = "base.toml"
[[variables]]
kind = "light_weight"
basis = "polynomial"
degree = 1
initial = 0.5
[[objective]]
kind = "observable"
name = "rim_height"
value = {2.0 * h1!r}
weight = {1.0 / h1**2!r}
[optimizer]
method = "SLSQP"
tolerance = 1e-14
""")
    record = api.design(design, folder / "reach")
    assert record["status"] == "complete" and record["coefficients"] == 3
    for step in read_series(folder / "reach", name="iterates"):
        w = step["cell_data"]["light_weight"]
        assert w.min() >= -1e-10 and w.max() <= 1.0 + 1e-10
    best = record["iterations"][record["best"]["iteration"]]
    assert abs(best["parts"]["rim_height_value"] - h1) < 1e-6 * h1


@pytest.mark.parametrize("coupling", ["energy", "state"])
def test_a_designed_director_reproduces_under_either_coupling(tmp_path, coupling):
    """A few iterations of a director pattern (an angle per face) toward a saddle: the designed
    case (its director a file of one vector per face) ends at the best iterate's shape."""
    write_file(tmp_path, "base.toml", DESIGN_BASE.format(nodes=200, step=0.05, end=0.1, psi=30.0))
    design = write_file(tmp_path, "saddle.toml", f"""\
[design]
base = "base.toml"
set = ["director.pattern=uniform", "director.angle=30.0", "model.coupling={coupling}"]
[[variables]]
kind = "director_angle"
[[objective]]
kind = "shape"
target = {{ surface = "saddle", a = 0.02 }}
weight = 100.0
[smoothness]
weight = 1e-4
[optimizer]
max_iterations = 4
""")
    record = api.design(design, tmp_path / "out")
    assert record["status"] == "complete" and len(record["iterations"]) >= 3
    objectives = [it["objective"] for it in record["iterations"]]
    assert objectives[-1] < objectives[0]
    result = CliRunner().invoke(app, ["run", str(tmp_path / "out" / "designed_case.toml"), "-o",
                                      str(tmp_path / "again"), "-q"])
    assert result.exit_code == 0, result.output
    best = read_series(tmp_path / "out", name="iterates")[record["best"]["iteration"]]["points"]
    assert float(np.max(np.abs(api.read(tmp_path / "again").positions() - best))) < 1e-8


def test_a_known_design_is_a_zero_of_the_distance_to_its_run_and_to_its_mesh_file(tmp_path):
    """The target of a shape term read from a run folder and from a mesh file of its final
    state: at the run's own director the distance is zero (to round-off), off it not, and a
    few iterations from 30 degrees off bring the director back toward it."""
    from photoshell_cli.design.loop import DesignLoop
    from photoshell_cli.design.spec import load_design
    from photoshell_cli.mesh.io import write_mesh

    write_file(tmp_path, "base.toml", DESIGN_BASE.format(nodes=200, step=0.05, end=0.1, psi=0.0)
           + "[director]\npattern = \"uniform\"\nangle = 45.0\n")
    known = api.run(tmp_path / "base.toml", tmp_path / "known")
    write_mesh(tmp_path / "known.vtu", known.positions(), known.triangles)
    for target in ('{ run = "known" }', '{ file = "known.vtu" }'):
        text = f"""\
[design]
base = "base.toml"
[[variables]]
kind = "director_angle"
initial = INITIAL
[[objective]]
kind = "shape"
target = {target}
weight = 1e4
[optimizer]
max_iterations = 6
"""
        at_truth = DesignLoop(load_design(write_file(tmp_path, "truth.toml", text.replace("INITIAL", "45.0"))))
        assert at_truth.accept(at_truth.c0).value < 1e-18
        record = api.design(write_file(tmp_path, "recover.toml", text.replace("INITIAL", "15.0")), tmp_path / "out",
                            overwrite=True)
        objectives = [it["objective"] for it in record["iterations"]]
        assert objectives[0] > 1e-3 and objectives[-1] < 1e-2 * objectives[0], objectives


# -- the gradient of the whole objective ----------------------------------------------------
GRADIENT_DESIGN = """\
[design]
base = "base.toml"
set = ["director.pattern=uniform", "director.angle=30.0"{more}]
[[variables]]
kind = "director_angle"
initial = "base"
[[variables]]
kind = "light_weight"
basis = "polynomial"
degree = 2
initial = 0.7
[[objective]]
kind = "shape"
target = {{ surface = "saddle", a = 0.05 }}
weight = 2.0
[[objective]]
kind = "observable"
name = "mean_m_dot_n"
value = -0.99
weight = 3.0
[smoothness]
weight = 0.01
[optimizer]
method = "SLSQP"
"""
STEPS = np.array([1e-3, 5e-4, 2.5e-4])
#: Relative errors below this are the equilibria's round-off over 2 h: the order is fitted above it.
NOISE = 1e-8


@pytest.mark.parametrize("coupling", ["energy", "state"])
def test_the_design_gradient_is_the_central_difference_of_the_design_objective(tmp_path, coupling):
    from photoshell_cli.design.loop import DesignLoop
    from photoshell_cli.design.spec import load_design

    write_file(tmp_path, "base.toml", DESIGN_BASE.format(nodes=200, step=0.05, end=0.1, psi=30.0))
    more = ', "model.coupling=state"' if coupling == "state" else ""
    spec = load_design(write_file(tmp_path, "design.toml", GRADIENT_DESIGN.format(more=more)))
    loop = DesignLoop(spec)
    assert loop.fields.size == loop.design.n_faces + 6   # an angle per face, 6 Legendre products
    c0 = loop.c0 + 0.05 * np.random.default_rng(3).normal(size=loop.fields.size)
    loop.accept(loop.c0)          # the base path, then every solve starts from its end
    ev = loop.evaluate(c0)
    assert ev.cost["adjoint_solves"] == 1 and ev.cost["adjoint_factorizations"] == 0
    assert set(ev.parts) == {"shape:saddle", "mean_m_dot_n", "mean_m_dot_n_value", "smoothness"}
    assert ev.parts["smoothness"] > 0
    rng = np.random.default_rng(8)
    for block in (slice(0, loop.design.n_faces), slice(loop.design.n_faces, None)):
        v = np.zeros(loop.fields.size)
        v[block] = rng.normal(size=v[block].shape)
        v /= np.sqrt(np.mean(v[block] ** 2))
        exact = ev.gradient @ v
        errors = []
        for h in STEPS:
            fd = (loop.evaluate(c0 + h * v).value - loop.evaluate(c0 - h * v).value) / (2 * h)
            errors.append(abs(fd - exact) / abs(exact))
        errors = np.array(errors)
        assert errors[-1] < 1e-6, errors
        above = errors > NOISE
        if above.sum() >= 2:
            assert abs(observed_order(STEPS[above], errors[above]) - 2.0) < 0.2, errors


# -- a bifurcation crossed --------------------------------------------------------------------
def union_jack(path, cells=14):
    """A square [-1, 1]^2 of ``cells`` x ``cells`` squares, each cut along the diagonal that
    alternates from one to the next (a "union jack"), as an .obj file: the mesh has the square's
    full symmetry about its centre vertex, so the bowl under light straight down stays exactly
    symmetric and its buckling is a true bifurcation (no imperfection turns it into a smooth
    turn of the branch, as on the built-in disc's lattice)."""
    xs = np.linspace(-1.0, 1.0, cells + 1)
    with open(path, "w") as f:
        for y in xs:
            for x in xs:
                f.write(f"v {float(x)!r} {float(y)!r} 0.0\n")
        for j in range(cells):
            for i in range(cells):
                a, b, c, d = (j * (cells + 1) + i + 1, j * (cells + 1) + i + 2, (j + 1) * (cells + 1) + i + 2,
                              (j + 1) * (cells + 1) + i + 1)
                faces = [(a, b, c), (a, c, d)] if (i + j) % 2 == 0 else [(a, b, d), (b, c, d)]
                for face in faces:
                    f.write("f %d %d %d\n" % face)


@pytest.mark.parametrize("coupling, action", [("energy", "stop"), ("state", "stop"), ("energy", "continue")])
def test_a_bifurcation_crossed_between_iterates_is_reported(tmp_path, coupling, action):
    """The symmetric square's bowl loses stability between I w = 0.15 and 0.18 (measured: no
    negative eigenvalue at w = 0.5 of I = 0.3, one at 0.6; the mechanical Hessian's under the
    state coupling): the design starts at I w = 0.06 and asks for a rim the bowl cannot reach
    below it. ``on_bifurcation = "stop"`` ends the design at the iterate before the crossing;
    "continue" records it and goes on."""
    union_jack(tmp_path / "square.obj")
    write_file(tmp_path, "base.toml", DESIGN_BASE.format(nodes=200, step=0.05, end=0.3, psi=0.0)
           .replace("[mesh]\nnodes = 200", '[mesh]\nfile = "square.obj"'))
    design = write_file(tmp_path, "buckle.toml", f"""\
[design]
base = "base.toml"
set = ["model.coupling={coupling}"]
[optimizer]
on_bifurcation = "{action}"
max_iterations = 6
[[variables]]
kind = "light_weight"
basis = "polynomial"
degree = 0
initial = 0.2
[[objective]]
kind = "observable"
name = "rim_height"
value = 1.0
""")
    result = CliRunner().invoke(app, ["design", str(design), "-o", str(tmp_path / "out")])
    assert result.exit_code == 0, result.output
    assert "a bifurcation was crossed between iteration" in result.output, result.output
    record = json.loads((tmp_path / "out" / "design.json").read_text())
    assert record["status"] == "complete" and record["coupling"] == coupling
    crossing = record["bifurcations"][0]
    assert crossing["negative_before"] == 0 and crossing["negative_after"] > 0
    assert crossing["action"] == action
    negatives = [it["negative_eigenvalues"] for it in record["iterations"]]
    if action == "stop":
        assert record["stop_reason"].startswith("a bifurcation was crossed")
        assert all(n == 0 for n in negatives)   # the best design is an iterate before it
    else:
        assert not record["stop_reason"].startswith("a bifurcation")
        assert any(n > 0 for n in negatives)    # the design went on, on the new branch
    assert (tmp_path / "out" / "designed_case.toml").exists()
