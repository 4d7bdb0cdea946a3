"""``photoshell design`` of a kinetic run's keyframe intensities (photoshell_cli/design/kinetic.py)
on answers known exactly.

* **The gradient** of an objective with every kind of term a kinetic design has (the axis's
  tracking error and a tracked observable, each over a window, and a shape and an observable
  at the end) in three keyframe intensities, against central differences of the design's own
  forward runs: the gap falls like h^2, to below 1e-6 of the gradient. The run snaps once
  (the cone forms) before the designed keyframes act: the snapped step's state is kept, and
  the gradient is right through it.
* **The analytic design.** Under light straight down at an intensity so small that the bowl
  is linear in it, backward Euler's photo-curvature at the end is ``I (1 - (1 + dt/tau)^-N)``
  times the unit one: the rim height at the end is linear in the held intensity, and the
  intensity for a rim height ``h*`` is ``FRACTION`` of the base's. The design finds it to 1e-6.
* **The designed case reproduces**: ``photoshell run designed_case.toml`` takes the design's
  steps and ends at its best state to 1e-8.
* **A snap that moves** between iterates is recorded and stops the design.
* **The axis's misalignment** (shell/design.AxisAlignment) is 0, 1/2 and 1 on quadrics whose
  axis lies along, at 45 degrees to and across the lamp, and its state gradient is exact.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from helpers import check_png, make_model, observed_order, write_file
from typer.testing import CliRunner

from photoshell_cli import api
from photoshell_cli.cli.main import app
from photoshell_cli.design import kinetic
from photoshell_cli.design.kinetic import KineticDesignLoop
from photoshell_cli.design.spec import load_design
from photoshell_cli.mesh.generate import disc
from photoshell_cli.output.reader import read_series

BASE = """\
[geometry]
shape = "disc"
[mesh]
nodes = {nodes}
[material]
thickness = 0.03
[boundary]
clamp = {{ nearest = 5, point = [0.0, 0.0] }}
[solver]
tolerance = 1e-12
[light]
step = 0.2
keyframes = [
  {{ time = 0.0, intensity = 0.0, psi = {psi}, theta = 0.0 }},
  {{ time = 1.0, intensity = {I}, psi = {psi}, theta = 0.0 }},
  {{ time = 2.0, intensity = {I}, psi = {psi}, theta = 0.0 }},
  {{ time = 3.0, intensity = {I}, psi = {psi}, theta = 30.0 }},
]
[light.kinetics]
tau = 1.0
scheme = "backward_euler"
"""


@pytest.fixture(scope="module")
def turning(tmp_path_factory):
    """A 300-vertex sunflower: the cone forms (one snap, at t = 1), then the lamp turns 30 degrees."""
    folder = tmp_path_factory.mktemp("turning")
    write_file(folder, "base.toml", BASE.format(nodes=300, psi=30.0, I=1.0))
    return folder


def test_the_gradient_in_the_keyframes_is_the_central_difference_of_the_runs(turning, monkeypatch):
    """With checkpoints (no state kept but every sqrt(N)-th and the snapped one's)."""
    monkeypatch.setattr(kinetic, "KEEP_BYTES", 0)
    path = write_file(turning, "all_terms.toml", """\
[design]
base = "base.toml"
[[variables]]
kind = "intensity"
keyframes = [1, 2, 3]
[[objective]]
kind = "tracking"
name = "axis"
window = [2.0, 3.0]
[[objective]]
kind = "tracking"
name = "mean_m_dot_n"
value = -1.0
weight = 0.5
window = [1.5, 3.0]
[[objective]]
kind = "observable"
name = "rim_height"
value = 0.2
[[objective]]
kind = "shape"
target = { surface = "cylinder", radius = 2.0, axis = 30.0 }
""")
    loop = KineticDesignLoop(load_design(path))
    c0 = loop.c0 * np.array([1.0, 1.1, 1.05])
    ev = loop.evaluate(c0)
    assert ev.snaps == [1.0]     # the cone forms where keyframe 1 acts: kept, and differentiated through
    assert set(ev.parts) >= {"tracking:axis", "tracking:mean_m_dot_n", "rim_height", "shape:cylinder"}
    assert ev.cost["rerun_steps"] > 0 and ev.cost["adjoint_solves"] >= ev.cost["steps"]
    hs = np.array([2e-3, 1e-3, 5e-4])
    for j in range(3):
        gaps = []
        for h in hs:
            up, down = c0.copy(), c0.copy()
            up[j] += h
            down[j] -= h
            fd = (loop.evaluate(up).value - loop.evaluate(down).value) / (2 * h)
            gaps.append(abs(fd - ev.gradient[j]) / np.linalg.norm(ev.gradient))
        assert gaps[-1] < 1e-6, (j, gaps)
        if gaps[0] > 1e-6:   # above the runs' Newton noise (about 1e-7 of the gradient here): h^2
            assert observed_order(hs, gaps) == pytest.approx(2.0, abs=0.3), (j, gaps)
    # every perturbed run snapped at the same step: none was a jump of the map
    assert all(e.snaps == [1.0] for e in loop.evaluations), [e.snaps for e in loop.evaluations]
    # the checkpoints change nothing but the memory and the re-run steps
    monkeypatch.setattr(kinetic, "KEEP_BYTES", 2**40)
    every = KineticDesignLoop(load_design(path)).evaluate(c0)
    assert every.cost["rerun_steps"] == 0 and every.cost["held_states"] > ev.cost["held_states"]
    np.testing.assert_allclose(every.gradient, ev.gradient, rtol=1e-9, atol=1e-12 * np.linalg.norm(ev.gradient))


@pytest.mark.parametrize("basis", ["face", "polynomial"])
def test_the_gradient_in_a_turning_mask_is_the_central_difference_of_the_runs(turning, basis):
    """A mask that turns with the lamp (``light.mask_turns``), per face or on a degree-3
    polynomial, with the keyframes' intensities: the directional derivative along a random
    direction of the coefficients against central differences of the runs."""
    extra = 'basis = "polynomial"\ndegree = 3\n' if basis == "polynomial" else ""
    path = write_file(turning, f"mask_{basis}.toml", f"""\
[design]
base = "base.toml"
set = ["light.mask_turns=true"]
[[variables]]
kind = "light_weight"
{extra}initial = 0.8
[[variables]]
kind = "intensity"
keyframes = [2, 3]
[[objective]]
kind = "tracking"
name = "axis"
window = [2.0, 3.0]
[[objective]]
kind = "observable"
name = "rim_height"
value = 0.2
[optimizer]
method = "SLSQP"
""")
    loop = KineticDesignLoop(load_design(path))
    rng = np.random.default_rng(5)
    n_mask = loop.fields.fields[0].size
    c0 = loop.c0.copy()
    c0[:n_mask] += (0.1 if basis == "face" else 0.02) * rng.uniform(-1.0, 1.0, n_mask)
    ev = loop.evaluate(c0)
    assert ev.gradient.shape == (loop.fields.size,) and np.all(np.isfinite(ev.gradient))
    assert "light_weight" in ev.cells
    v = rng.normal(size=loop.fields.size)
    v /= np.linalg.norm(v)
    hs = np.array([2e-3, 1e-3, 5e-4]) / (1.0 if basis == "face" else 4.0)
    gaps = []
    for h in hs:
        fd = (loop.evaluate(c0 + h * v).value - loop.evaluate(c0 - h * v).value) / (2 * h)
        gaps.append(abs(fd - ev.gradient @ v) / np.linalg.norm(ev.gradient))
    assert gaps[-1] < 1e-6, gaps
    if gaps[0] > 1e-6:
        assert observed_order(hs, gaps) == pytest.approx(2.0, abs=0.3), gaps
    assert all(e.snaps == ev.snaps for e in loop.evaluations), [e.snaps for e in loop.evaluations]


#: The analytic design's light: the bowl is linear in I to ~1e-10 here.
SMALL_I = 1e-6
#: The rim height aimed at, as a fraction of the base case's.
FRACTION = 0.3
#: A ramp of light straight down from 0 to SMALL_I over the run, 15 steps of 0.2 tau.
RAMP = BASE.split("[light]")[0].format(nodes=200) + f"""\
[light]
step = 0.2
keyframes = [
  {{ time = 0.0, intensity = 0.0, psi = 0.0, theta = 0.0 }},
  {{ time = 3.0, intensity = {SMALL_I!r}, psi = 0.0, theta = 0.0 }},
]
[light.kinetics]
tau = 1.0
scheme = "backward_euler"
"""


@pytest.fixture(scope="module")
def analytic(tmp_path_factory):
    """The base case's run and the design of its last keyframe's intensity for FRACTION of
    its rim height at the end."""
    folder = tmp_path_factory.mktemp("analytic")
    write_file(folder, "base.toml", RAMP)
    h1 = api.run(folder / "base.toml", folder / "base").steps[-1]["rim_height"]
    target = FRACTION * h1
    design = write_file(folder, "ramp.toml", f"""\
[design]
base = "base.toml"
[[variables]]
kind = "intensity"
keyframes = [1]
initial = {0.8 * SMALL_I!r}
[[objective]]
kind = "observable"
name = "rim_height"
value = {target!r}
weight = {1.0 / target**2!r}
[optimizer]
tolerance = 1e-16
""")
    out = folder / "out"
    result = CliRunner().invoke(app, ["design", str(design), "-o", str(out), "-q"])
    assert result.exit_code == 0, result.output
    return folder, out, json.loads((out / "design.json").read_text()), target


def test_the_design_finds_the_intensity_of_a_rim_height(analytic):
    """Linear in the intensity, and backward Euler's photo-curvature is linear in it too: the
    designed intensity is FRACTION of the base's."""
    _, out, record, target = analytic
    assert record["status"] == "complete" and record["coupling"] == "kinetic"
    assert record["variables"][0]["keyframes"] == [1] and record["variables"][0]["times"] == [3.0]
    best = record["iterations"][record["best"]["iteration"]]
    assert best["parts"]["rim_height_value"] == pytest.approx(target, rel=1e-6)
    case = api.load_case(out / "designed_case.toml")
    designed = case.data["light"]["keyframes"][1]["intensity"]
    assert designed == pytest.approx(FRACTION * SMALL_I, rel=1e-6)


@pytest.fixture(scope="module")
def tracked(turning):
    """Two iterations of the sunflower's tracking design."""
    design = write_file(turning, "track.toml", """\
[design]
base = "base.toml"
[[variables]]
kind = "intensity"
keyframes = [2, 3]
[[objective]]
kind = "tracking"
name = "axis"
window = [2.0, 3.0]
[optimizer]
max_iterations = 2
""")
    out = turning / "track"
    result = CliRunner().invoke(app, ["design", str(design), "-o", str(out), "-q"])
    assert result.exit_code == 0, result.output
    return out, json.loads((out / "design.json").read_text())


def test_the_designed_case_reproduces_the_designs_last_state(turning, tracked):
    """Its designed case, run, takes the design's steps (its snap among them) and ends at the
    best iterate's shape to 1e-8."""
    out, record = tracked
    k = record["best"]["iteration"]
    assert k > 0 and record["iterations"][k]["objective"] < record["iterations"][0]["objective"]
    result = CliRunner().invoke(app, ["run", str(out / "designed_case.toml"), "-o", str(turning / "again"), "-q"])
    assert result.exit_code == 0, result.output
    again = api.read(turning / "again")
    assert len(again.steps) == record["iterations"][k]["cost"]["steps"] + 1 or k == 0
    best = read_series(out, name="iterates")[k]["points"]
    difference = float(np.max(np.abs(again.positions() - best)))
    assert difference < 1e-8, difference


def test_a_designed_turning_mask_reproduces(turning):
    """Two iterations of a mask per face turning with the lamp: the designed case (the mask as
    designed_mask.npy, ``light.mask_turns`` kept) ends at the best iterate's shape to 1e-8."""
    design = write_file(turning, "mask_track.toml", """\
[design]
base = "base.toml"
set = ["light.mask_turns=true"]
[[variables]]
kind = "light_weight"
initial = 0.9
[[objective]]
kind = "tracking"
name = "axis"
window = [2.0, 3.0]
[optimizer]
max_iterations = 2
on_bifurcation = "continue"
""")
    out = turning / "mask_track"
    result = CliRunner().invoke(app, ["design", str(design), "-o", str(out), "-q"])
    assert result.exit_code == 0, result.output
    record = json.loads((out / "design.json").read_text())
    k = record["best"]["iteration"]
    assert k > 0 and (out / "designed_mask.npy").exists()
    result = CliRunner().invoke(app, ["run", str(out / "designed_case.toml"), "-o", str(turning / "mask_again"), "-q"])
    assert result.exit_code == 0, result.output
    best = read_series(out, name="iterates")[k]
    np.testing.assert_allclose(best["cell_data"]["light_weight"], np.load(out / "designed_mask.npy"), atol=1e-15)
    difference = float(np.max(np.abs(api.read(turning / "mask_again").positions() - best["points"])))
    assert difference < 1e-8, difference


def test_a_kinetic_design_is_drawn_with_its_photo_curvature(tracked, tmp_path):
    """``photoshell render`` of the folder: the run's last photo-curvature per face, the shape,
    the objective (the axis's rms angle is a measure, not a term, and is not drawn as one)."""
    out, record = tracked
    picture = tmp_path / "track.png"
    result = CliRunner().invoke(app, ["render", str(out), "-o", str(picture)])
    assert result.exit_code == 0, result.output
    check_png(picture)
    from photoshell_cli.output.design_reader import Design, is_term

    parts = Design(out).parts()
    assert "tracking:axis_rms_deg" in parts and not is_term("tracking:axis_rms_deg") and is_term("tracking:axis")
    assert "photo_curvature" in Design(out).iterate().fields


def test_a_snap_that_moves_between_iterates_stops_the_design(tmp_path):
    """Below the cone's threshold the base run does not snap; the design raises the light
    (a rim height only the cone reaches), the cone forms in an evaluation: recorded, and the
    design ends at the iterate before it."""
    write_file(tmp_path, "base.toml", BASE.format(nodes=200, psi=30.0, I=0.3))
    design = write_file(tmp_path, "raise.toml", """\
[design]
base = "base.toml"
[[variables]]
kind = "intensity"
keyframes = [1, 2, 3]
[[objective]]
kind = "observable"
name = "rim_height"
value = 1.0
""")
    out = tmp_path / "out"
    result = CliRunner().invoke(app, ["design", str(design), "-o", str(out)])
    assert result.exit_code == 0, result.output
    record = json.loads((out / "design.json").read_text())
    assert record["bifurcations"], record["stop_reason"]
    b = record["bifurcations"][0]
    assert b["snaps_before"] == [] and b["snaps_after"] and b["action"] == "stop"
    assert "snaps changed" in record["stop_reason"] and "snaps changed" in result.output


# -- the axis's misalignment ------------------------------------------------------------
class _View:
    """The static problem's face a measure reads: a model, its light's direction, positions."""

    def __init__(self, model, theta_deg):
        from photoshell_cli.shell.light import Light

        self.model, self.n = model, model.n_dofs
        self._light = Light.of(1.0, 30.0, theta_deg)

    def light(self, t):
        return self._light

    def boundary(self, t):
        return None

    def positions(self, u, t):
        return self.model.positions(u)


def _lifted(model, k_along, k_across, angle_deg):
    """The state lifting the flat disc onto ``z = (k_along x'^2 + k_across y'^2) / 2``."""
    a = np.radians(angle_deg)
    X = model.vertices
    x, y = X[:, 0] * np.cos(a) + X[:, 1] * np.sin(a), -X[:, 0] * np.sin(a) + X[:, 1] * np.cos(a)
    U = np.zeros_like(X)
    U[:, 2] = 0.5 * (k_along * x * x + k_across * y * y)
    u = np.zeros(model.n_dofs)
    u[:model.n_position_dofs] = U[model.free_vertices].ravel()
    return u


@pytest.mark.parametrize("axis, expected", [(20.0, 0.0), (65.0, 0.5), (110.0, 1.0)])
def test_the_axis_misalignment_of_a_cylinder(axis, expected):
    """The cylinder's axis is across its curvature: curved along ``axis + 90``. (Its clamped
    vertices, near the centre, stay flat: the fit is off the cylinder by their heights,
    below 1e-3.)"""
    from photoshell_cli.shell.design import AxisAlignment

    model = make_model(disc(1.0, 60), thickness=0.03, clamp=3)
    measure = AxisAlignment(_View(model, 20.0))
    out = measure.evaluate(_lifted(model, 0.5, 0.0, axis + 90.0), 0.0)
    assert out.value == pytest.approx(expected, abs=1e-3)


def test_the_axis_misalignment_gradient_is_its_central_difference():
    from photoshell_cli.shell.design import AxisAlignment

    model = make_model(disc(1.0, 60), thickness=0.03, clamp=3)
    measure = AxisAlignment(_View(model, 20.0))
    rng = np.random.default_rng(3)
    u = _lifted(model, 0.4, 0.1, 50.0) + 1e-3 * rng.normal(size=model.n_dofs)
    g = measure.evaluate(u, 0.0).state_gradient
    v = rng.normal(size=model.n_dofs)
    hs = np.array([1e-3, 5e-4, 2.5e-4])
    gaps = [abs((measure.evaluate(u + h * v, 0.0).value - measure.evaluate(u - h * v, 0.0).value) / (2 * h) - g @ v)
            / abs(g @ v) for h in hs]
    assert gaps[-1] < 1e-6 and observed_order(hs, gaps) == pytest.approx(2.0, abs=0.2), gaps
    # a flat sheet has no axis: misaligned by 1/2, smoothly
    assert measure.evaluate(np.zeros(model.n_dofs), 0.0).value == pytest.approx(0.5)
