"""Several clamped regions, and their prescribed motion along the schedule.

The clamps' displacement is part of the load (the model is immutable): these tests check
that a case without motion evaluates exactly as before, that the motion is interpolated
as documented, that the moved clamps are where the energy sees them, and that the load
derivative includes the clamps' rate exactly (central differences, error falling like
h^2) under both couplings and both bending schemes."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from photoshell_cli.cli.main import app
from photoshell_cli.errors import CaseError
from photoshell_cli.mesh.generate import rectangle
from photoshell_cli.shell.boundary import ClampMotion, clamp_mask, clamp_regions
from photoshell_cli.shell.light import Schedule
from photoshell_cli.shell.model import ShellModel
from photoshell_cli.shell.problem import ShellProblem, StateShellProblem

from helpers import observed_order

LEFT = [-0.6, -0.1, -0.5, 0.1]
RIGHT = [0.5, -0.1, 0.6, 0.1]
STEPS = np.array([1e-2, 5e-3, 2.5e-3])


@pytest.fixture(scope="module")
def strip():
    return rectangle(1.2, 0.2, 300)


def _clamps(left_motion=None, right_motion=None):
    left, right = {"box": LEFT}, {"box": RIGHT}
    if left_motion is not None:
        left["motion"] = left_motion
    if right_motion is not None:
        right["motion"] = right_motion
    return [left, right]


def _frames(*pairs):
    return [{"time": t, "displacement": d} for t, d in pairs]


def test_the_regions_union_is_the_clamp_and_a_single_table_is_one_region(strip):
    X, _ = strip
    masks = clamp_regions(X, _clamps(), "strip.toml")
    assert len(masks) == 2
    assert np.all(X[masks[0], 0] <= -0.5) and np.all(X[masks[1], 0] >= 0.5)
    assert masks[0].sum() > 3 and masks[1].sum() > 3
    both = clamp_mask(X, _clamps(), "strip.toml")
    assert np.array_equal(both, masks[0] | masks[1])
    # one table means what it always did, and an array of one table is the same region
    one = clamp_mask(X, {"box": LEFT}, "strip.toml")
    assert np.array_equal(one, masks[0])
    assert np.array_equal(clamp_mask(X, [{"box": LEFT}], "strip.toml"), one)


@pytest.mark.parametrize("clamp, key, text", [
    ([{"box": LEFT}, {"box": [-0.55, -0.1, -0.45, 0.1]}], "boundary.clamp[1]", "overlaps boundary.clamp[0]"),
    ([{"box": LEFT}, {"box": [5.0, 5.0, 6.0, 6.0]}], "boundary.clamp[1]", "selects no vertex"),
    ([{"box": [-1, -1, 0.01, 1]}, {"box": [0.0100001, -1, 1, 1]}], "boundary.clamp", "selects every vertex"),
])
def test_a_bad_set_of_regions_names_the_region(strip, clamp, key, text):
    X, _ = strip
    with pytest.raises(CaseError) as err:
        clamp_regions(X, clamp, "strip.toml")
    msg = str(err.value)
    assert msg.startswith(f"strip.toml: {key}: ") and text in msg, msg


def test_the_motion_is_piecewise_linear_and_constant_outside_its_keyframes(strip):
    X, _ = strip
    clamp = _clamps(_frames((0.2, [0.0, 0.0]), (1.0, [0.4, 0.0, 0.8]), (2.0, [0.4, 0.2, 0.8])))
    masks = clamp_regions(X, clamp, "strip.toml")
    motion = ClampMotion.of_case(clamp, masks)
    clamped = np.flatnonzero(masks[0] | masks[1])
    left = masks[0][clamped]
    assert np.allclose(motion.at(0.6)[left], [0.2, 0.0, 0.4])
    assert np.allclose(motion.at(1.5)[left], [0.4, 0.1, 0.8])
    assert np.allclose(motion.at(0.0)[left], 0.0) and np.allclose(motion.at(3.0)[left], [0.4, 0.2, 0.8])
    assert np.all(motion.at(0.6)[~left] == 0.0)  # the region without motion stays at rest
    assert np.allclose(motion.rate(0.6)[left], [0.5, 0.0, 1.0])
    # at a keyframe: the segment ahead, or the one behind
    assert np.allclose(motion.rate(1.0)[left], [0.0, 0.2, 0.0])
    assert np.allclose(motion.rate(1.0, ahead=False)[left], [0.5, 0.0, 1.0])
    assert np.all(motion.rate(2.0) == 0.0) and np.all(motion.rate(0.1) == 0.0)
    assert list(motion.times) == [0.0, 0.2, 1.0, 2.0]  # the resting region's one keyframe at 0
    assert ClampMotion.of_case(_clamps(), masks) is None


def test_without_motion_the_model_evaluates_exactly_as_before(strip):
    X, T = strip
    mask = clamp_mask(X, _clamps(), "strip.toml")
    model = ShellModel(X, T, 0.01, 1.0, 0.4, mask)
    u = 1e-3 * np.random.default_rng(0).normal(size=model.n_dofs)
    light = Schedule.from_keyframes([{"time": 0, "intensity": 0.7, "psi": 20, "theta": 10}]).light(0.0)
    a = model.evaluate(u, light)
    b = model.evaluate(u, light, boundary=np.zeros((int(mask.sum()), 3)))
    assert a.energy == b.energy
    assert np.array_equal(a.gradient, b.gradient) and np.array_equal(a.hessian, b.hessian)


def test_a_rigid_translation_of_every_clamp_costs_no_energy(strip):
    """Both clamps and every free vertex moved by the same vector: a rigid motion, so the
    energy and the force are those of the state at rest (the clamps' positions are where
    the energy sees them)."""
    X, T = strip
    mask = clamp_mask(X, _clamps(), "strip.toml")
    model = ShellModel(X, T, 0.01, 1.0, 0.4, mask)
    shift = np.array([0.3, -0.2, 0.1])
    u = np.tile(shift, len(model.free_vertices))
    ev = model.evaluate(u, order=1, boundary=np.tile(shift, (int(mask.sum()), 1)))
    assert abs(ev.energy) < 1e-20 and np.max(np.abs(ev.gradient)) < 1e-14
    # the clamps moved alone stretch the sheet
    assert model.energy(np.zeros(model.n_dofs), boundary=np.tile(shift, (int(mask.sum()), 1))) > 1e-6


@pytest.mark.parametrize("bending", ["midedge_average", "midedge_angle"])
@pytest.mark.parametrize("problem_type", [ShellProblem, StateShellProblem])
def test_the_load_derivative_includes_the_clamps_motion_exactly(strip, bending, problem_type):
    """dg/dt with the light and both clamps moving (in and out of plane) against central
    differences of the gradient in t: the error falls like h^2, and without the clamps'
    part the derivative is wrong by far more than that error."""
    X, T = strip
    clamp = _clamps(_frames((0.0, [0.0, 0.0]), (1.0, [0.02, 0.01, 0.03])),
                    _frames((0.0, [0.0, 0.0]), (1.0, [-0.02, 0.0, -0.01])))
    masks = clamp_regions(X, clamp, "strip.toml")
    model = ShellModel(X, T, 0.01, 1.0, 0.4, masks[0] | masks[1], bending=bending)
    schedule = Schedule.from_keyframes([{"time": 0, "intensity": 0.0, "psi": 0, "theta": 0},
                                        {"time": 1, "intensity": 2.0, "psi": 30, "theta": 20}])
    problem = problem_type(model, schedule, ClampMotion.of_case(clamp, masks))
    u = 0.01 * np.random.default_rng(1).normal(size=model.n_dofs)
    t = 0.4
    exact = problem.load_derivative(u, t)
    errors = []
    for h in STEPS:
        fd = (problem.evaluate(u, t + h, 1).gradient - problem.evaluate(u, t - h, 1).gradient) / (2 * h)
        errors.append(np.linalg.norm(fd - exact) / np.linalg.norm(exact))
    assert errors[-1] < 1e-3
    assert observed_order(STEPS, errors) == pytest.approx(2.0, abs=0.1)
    light_only = model.light_derivative(u, problem.light(t), schedule.vector_rate(t),
                                        frozen=problem_type is StateShellProblem, boundary=problem.boundary(t))
    assert np.linalg.norm(light_only - exact) / np.linalg.norm(exact) > 100 * errors[0]


def _strip_case(folder, clamp_text, extra=""):
    case = folder / "strip.toml"
    case.write_text(f"""
[geometry]
shape = "rectangle"
width = 1.2
height = 0.2
[mesh]
nodes = 300
[material]
thickness = 0.01
[boundary]
clamp = {clamp_text}
[light]
step = 0.25
keyframes = [
  {{ time = 0.0, intensity = 0.0, psi = 0.0, theta = 0.0 }},
  {{ time = 1.0, intensity = 0.0, psi = 0.0, theta = 0.0 }},
]
{extra}
""")
    return case


def _run(case, out, *sets):
    args = ["run", str(case), "-o", str(out), "-q"]
    for s in sets:
        args += ["--set", s]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    return json.loads((out / "summary.json").read_text())


@pytest.mark.parametrize("coupling", ["energy", "state"])
def test_a_run_lands_on_the_motions_keyframes_and_shows_the_clamps_moved(tmp_path, coupling):
    """A clamp lifted by 0.05 in z and slid by 0.02 in y between t = 0.3 and 0.6: the steps
    land on both keyframes (the light's are only 0 and 1, the step 0.25), and the written
    states put the clamped vertices where the motion says."""
    from photoshell_cli.output.xdmf import read_series

    motion = "[{ time = 0.3, displacement = [0.0, 0.0] }, { time = 0.6, displacement = [0.0, 0.02, 0.05] }]"
    case = _strip_case(tmp_path, f"[{{ box = {LEFT} }}, {{ box = {RIGHT}, motion = {motion} }}]")
    s = _run(case, tmp_path / coupling, f"model.coupling={coupling}")
    assert s["status"] == "complete"
    times = [st["time"] for st in s["steps"]]
    assert 0.3 in times and 0.6 in times
    clamped = np.array(s["model"]["clamped_vertices"])
    series = read_series(tmp_path / coupling)
    assert [st["time"] for st in series] == times
    rest = series[0]["points"] - series[0]["point_data"]["displacement"]
    right, left = clamped[rest[clamped, 0] > 0], clamped[rest[clamped, 0] < 0]
    assert len(right) and len(left)
    for st in series:
        t, U = st["time"], st["point_data"]["displacement"]
        moved = [0.0, np.interp(t, [0.3, 0.6], [0.0, 0.02]), np.interp(t, [0.3, 0.6], [0.0, 0.05])]
        assert np.allclose(U[right], moved, rtol=0, atol=1e-12), t
        assert np.allclose(st["points"][right], rest[right] + moved, rtol=0, atol=1e-12), t
        assert np.all(U[left] == 0.0)


def test_with_units_the_regions_and_their_motion_are_lengths():
    """[units] length = 0.01: a region's box and its motion's displacements are in metres,
    divided into the model's unit; its times are not lengths."""
    from photoshell_cli.case.load import validate
    from photoshell_cli.case.units import model_data

    raw = {"units": {"length": 0.01},
           "geometry": {"shape": "rectangle", "width": 0.012, "height": 0.002},
           "material": {"thickness": 1e-4},
           "boundary": {"clamp": [{"box": [-0.007, -0.001, -0.005, 0.001],
                                   "motion": [{"time": 0.5, "displacement": [0.0002, 0.0, 0.0001]}]},
                                  {"nearest": 3, "point": [0.006, 0.0]}]},
           "light": {"keyframes": [{"time": 0.0, "intensity": 0.0, "psi": 0.0, "theta": 0.0}]}}
    clamp = model_data(validate(raw))["boundary"]["clamp"]
    assert clamp[0]["box"] == pytest.approx([-0.7, -0.1, -0.5, 0.1])
    assert clamp[0]["motion"][0]["displacement"] == pytest.approx([0.02, 0.0, 0.01])
    assert clamp[0]["motion"][0]["time"] == 0.5
    assert clamp[1]["point"] == pytest.approx([0.6, 0.0]) and clamp[1]["nearest"] == 3


def test_set_addresses_a_region_and_its_motion():
    from photoshell_cli.case.load import apply_overrides, validate

    raw = {"boundary": {"clamp": _clamps(None, _frames((0.0, [0.0, 0.0]), (1.0, [-0.01, 0.0])))},
           "light": {"keyframes": [{"time": 0.0, "intensity": 0.0, "psi": 0.0, "theta": 0.0}]}}
    out = validate(apply_overrides(raw, ["boundary.clamp[1].motion[1].displacement[0]=-0.02",
                                         "boundary.clamp[0].box[2]=-0.45",
                                         "boundary.clamp[1].motion[2]={ time = 2.0, displacement = [0.0, 0.0] }"]))
    clamp = out["boundary"]["clamp"]
    assert clamp[0]["box"][2] == -0.45 and clamp[1]["motion"][1]["displacement"] == [-0.02, 0.0]
    assert [f["time"] for f in clamp[1]["motion"]] == [0.0, 1.0, 2.0]
    with pytest.raises(CaseError, match=r"boundary\.clamp\[1\]\.motoin: unknown key"):
        apply_overrides(raw, ["boundary.clamp[1].motoin=[]"])


def test_a_kinetic_run_follows_the_clamps_like_the_static_one(tmp_path):
    """Without light the photo-curvature stays 0 and each kinetic step is the mechanical
    equilibrium with the clamps where the motion puts them at its end: the kinetic run's
    states at the motion's keyframes are the static run's (to the solver's tolerance), and
    it lands on those keyframes."""
    from photoshell_cli.output.xdmf import read_series

    motion = "[{ time = 0.3, displacement = [0.0, 0.0] }, { time = 0.6, displacement = [0.0, 0.02, 0.05] }]"
    clamp = f"[{{ box = {LEFT} }}, {{ box = {RIGHT}, motion = {motion} }}]"
    static = _run(_strip_case(tmp_path, clamp), tmp_path / "static")
    kinetic_case = tmp_path / "kinetic"
    kinetic_case.mkdir()
    kinetic = _run(_strip_case(kinetic_case, clamp, "[light.kinetics]\ntau = 1.0\nscheme = \"backward_euler\""),
                   tmp_path / "kinetic_out")
    assert static["status"] == kinetic["status"] == "complete"
    for s in (static, kinetic):
        times = [st["time"] for st in s["steps"]]
        assert 0.3 in times and 0.6 in times
    a = {st["time"]: st for st in read_series(tmp_path / "static")}
    b = {st["time"]: st for st in read_series(tmp_path / "kinetic_out")}
    for t in (0.6, 1.0):
        Ua, Ub = a[t]["point_data"]["displacement"], b[t]["point_data"]["displacement"]
        assert np.max(np.abs(Ua)) > 0.04  # the clamp lifted the strip
        assert np.max(np.abs(Ua - Ub)) < 1e-6 * np.max(np.abs(Ua)), t
