"""Photo-kinetics and physical units (docs/guide/cases.md "Units" and docs/report/derivation.md "Photo-kinetics")."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from helpers import SigtermAtStep, directional_errors, make_model, observed_order, small_case_text

from photoshell_cli.case.units import photo_alpha
from photoshell_cli.mesh.generate import disc
from photoshell_cli.shell.kinetics import (
    KineticShellProblem,
    StepProblem,
    euler_coefficients,
)
from photoshell_cli.shell.light import Light, Schedule

PAPER = dict(photocompliance=5.4e-5, depth=0.56e-6, thickness=30e-6)


# --------------------------------------------------------------------------- units
def test_alpha_and_intensity_scale_are_the_papers():
    """The paper's appendix: alpha = 0.194 m/W and I_bar = 1 / (L alpha) = 515 W/m^2 at L = 1 cm."""
    alpha = photo_alpha(PAPER["photocompliance"], PAPER["depth"], PAPER["thickness"])
    assert round(alpha, 3) == 0.194
    assert round(1.0 / (0.01 * alpha)) == 515


@pytest.mark.parametrize("ratio", [0.001, 0.02, 0.5, 0.999, 1.0, 3.0, 100.0, 1e5])
def test_alpha_matches_a_quadrature_of_the_papers_integral(ratio):
    """The closed form (and its series for d > t) against scipy's adaptive quadrature of
    (12 c_p / t^3) |integral_{-t/2}^{t/2} exp(-(t/2 - z)/d) z dz|, for any d / t."""
    from scipy.integrate import quad

    t, cp = 30e-6, 5.4e-5
    d = ratio * t
    z0 = t / 2
    # integral of z vanishes: integrate (exp(.) - 1) z, which keeps its digits for d >> t
    val, _ = quad(lambda z: math.expm1(-(z0 - z) / d) * z / t**2, -z0, z0, epsabs=0, epsrel=1e-12, limit=200,
                  points=[z0 - 5 * d] if 5 * d < t else None)
    expected = 12 * cp / t * abs(val)
    assert photo_alpha(cp, d, t) == pytest.approx(expected, rel=1e-9)


def test_alpha_limits():
    """Shallow penetration: alpha -> 6 c_p d / t^2 (1 - 2 d / t); deep: alpha -> c_p / d."""
    t, cp = 1.0, 1.0
    d = 1e-4
    assert photo_alpha(cp, d, t) == pytest.approx(6 * cp * d / t**2 * (1 - 2 * d / t), rel=1e-12)
    d = 1e6
    assert photo_alpha(cp, d, t) == pytest.approx(cp / d, rel=1e-5)


UNITS_CASE = """\
[units]
length = 0.01
[geometry]
shape = "disc"
radius = 0.01
[mesh]
nodes = 200
[material]
thickness = 3e-5
young = 1.5e6
[boundary]
clamp = {{ nearest = 5, point = [0.0, 0.0] }}
springs = {{ stiffness = {k!r}, nearest = 4, point = [0.002, 0.001] }}
[light]
intensity_unit = "W/m2"
step = 0.01
keyframes = [
  {{ time = 0.0, intensity = 0.0, psi = 30.0, theta = 0.0 }},
  {{ time = 0.02, intensity = {intensity!r}, psi = 30.0, theta = 0.0 }},
]
"""

MODEL_CASE = """\
[geometry]
shape = "disc"
radius = 1.0
[mesh]
nodes = 200
[material]
thickness = 0.003
young = 1.5e6
[boundary]
clamp = { nearest = 5, point = [0.0, 0.0] }
springs = { stiffness = 300.0, nearest = 4, point = [0.2, 0.1] }
[light]
step = 0.01
keyframes = [
  { time = 0.0, intensity = 0.0, psi = 30.0, theta = 0.0 },
  { time = 0.02, intensity = 0.02, psi = 30.0, theta = 0.0 },
]
"""


def test_a_case_in_metres_and_watts_runs_as_its_non_dimensional_twin(tmp_path):
    """The 1 cm disc in metres, Pa, N/m and W/m^2 (I = 0.02 is 0.02 * 515.27 W/m^2; springs
    of 300 model units are 300 * L = 3 N/m) gives the run of the same disc in model units,
    and its summary records alpha and the intensity scale."""
    from photoshell_cli.case import load_case
    from photoshell_cli.run import run_case

    alpha = photo_alpha(PAPER["photocompliance"], PAPER["depth"], PAPER["thickness"])
    scale = 1.0 / (alpha * 0.01)
    (tmp_path / "si.toml").write_text(UNITS_CASE.format(k=3.0, intensity=0.02 * scale))
    (tmp_path / "nd.toml").write_text(MODEL_CASE)
    si = run_case(load_case(tmp_path / "si.toml"), tmp_path / "si")
    nd = run_case(load_case(tmp_path / "nd.toml"), tmp_path / "nd")
    assert si["status"] == nd["status"] == "complete"
    assert si["model"]["alpha"] == pytest.approx(0.19407, rel=1e-4)
    assert si["model"]["intensity_scale"] == pytest.approx(scale, rel=1e-12)
    assert "alpha" not in nd["model"]
    assert si["case"]["geometry"]["radius"] == 0.01  # the record keeps what was written
    assert [s["intensity"] for s in si["steps"]] == pytest.approx([s["intensity"] for s in nd["steps"]], rel=1e-12)
    assert [s["energy"] for s in si["steps"]] == pytest.approx([s["energy"] for s in nd["steps"]], rel=1e-7)
    assert si["steps"][-1]["max_displacement"] == pytest.approx(nd["steps"][-1]["max_displacement"], rel=1e-7)
    assert si["steps"][-1]["springs_energy"] > 0


# --------------------------------------------------------------------------- the step energy
@pytest.fixture(scope="module")
def model():
    return make_model(disc(1.0, 120), thickness=0.02, clamp=3)


def _step(model, law, shadows=False, seed=0):
    rng = np.random.default_rng(seed)
    F = len(model.triangles)
    history = np.stack([rng.normal(0.0, 0.3, F), (rng.random(F) > 0.3).astype(float)])
    sched = Schedule.from_keyframes([{"time": 0.0, "intensity": 0.4, "psi": 25.0, "theta": 40.0},
                                     {"time": 1.0, "intensity": 0.9, "psi": 50.0, "theta": 70.0}])
    return StepProblem(model, sched, 0.5, law, history, 0.2)


@pytest.mark.parametrize("law", ["relax", "accumulate"])
def test_step_force_and_jacobian_against_central_differences(model, law):
    """The kinetic step (a random history, a random visibility) at a random state: its force
    is the energy's gradient at the step's photo-curvature held (central differences of the
    energy under the held light, error ~ h^2), and its Jacobian (not symmetric) the force's
    derivative with the photo-curvature following the state (central differences of the
    force, error ~ h^2)."""
    step = _step(model, law)
    rng = np.random.default_rng(1)
    u = 0.02 * rng.normal(size=model.n_dofs)
    v = rng.normal(size=model.n_dofs)
    v /= np.linalg.norm(v)
    t = 0.55
    steps = np.array([4e-3, 2e-3, 1e-3])
    held = step.held_light(u, t)

    def energy(x):
        return model.evaluate(x, held, 0).energy

    def force_at_held(x):
        return model.evaluate(x, held, 1).gradient

    err, exact = directional_errors(energy, force_at_held, u, v, steps)
    assert abs(exact) > 1e-6 and err[-1] < 1e-5 * abs(exact)
    assert 1.8 < observed_order(steps, err) < 2.2
    np.testing.assert_allclose(step.evaluate(u, t, 1).gradient, force_at_held(u), rtol=1e-10,
                               atol=1e-12 * np.abs(force_at_held(u)).max())

    def force(x):
        return step.evaluate(x, t, 1).gradient

    J = model.hessian_matrix(step.evaluate(u, t, 2).hessian)
    assert abs(J - J.T).max() > 1e-6 * abs(J).max()  # the light's share makes it non-symmetric
    Jv = J @ v
    errs = np.array([np.linalg.norm((force(u + h * v) - force(u - h * v)) / (2 * h) - Jv) for h in steps])
    assert errs[-1] < 1e-5 * np.linalg.norm(Jv)
    assert 1.8 < observed_order(steps, errs) < 2.2


def test_step_energy_is_the_static_energy_of_the_substituted_curvature(model):
    """No time passed (t = t0): the step's spontaneous curvature is the history's ``c K0``.
    On a flat state lit straight down (m . n = -1 on every face), a uniform history ``c``
    is the static light of intensity ``-c``: the offset path (folded into the reference
    curvature) against the light path of the kernels. With time passed, a uniform
    history of zero is the static light scaled by B."""
    F = len(model.triangles)
    sched = Schedule.from_keyframes([{"time": 0.0, "intensity": 0.7, "psi": 0.0, "theta": 0.0}])
    rng = np.random.default_rng(2)
    u = np.zeros(model.n_dofs)
    u[0::3] = 0.01 * rng.normal(size=model.n_dofs // 3)  # in-plane only: the state stays flat
    u[1::3] = 0.01 * rng.normal(size=model.n_dofs // 3)
    c = -0.3
    step = StepProblem(model, sched, 1.0, "relax", np.stack([np.full(F, c), np.ones(F)]), 0.0)
    a = step.evaluate(u, 0.0, 1)
    b = model.evaluate(u, Light.of(-c, 0.0, 0.0), 1)
    assert a.energy == pytest.approx(b.energy, rel=1e-12)
    np.testing.assert_allclose(a.gradient, b.gradient, rtol=1e-9, atol=1e-12 * np.abs(b.gradient).max())
    # a curved state, zero history, dt = 0.6 tau: the static light times B = h / (1 + h)
    u = 0.03 * rng.normal(size=model.n_dofs)
    step = StepProblem(model, sched, 1.0, "relax", np.stack([np.zeros(F), np.ones(F)]), 0.0)
    A, B = euler_coefficients(0.6, "relax")
    assert (A, B) == pytest.approx((1 / 1.6, 0.6 / 1.6))
    assert step.evaluate(u, 0.6, 0).energy == pytest.approx(model.energy(u, Light.of(0.7 * B)), rel=1e-12)


def test_advance_is_backward_euler(model):
    """c1 = A c0 + B v I (m . n(u1)), with the laws' (A, B)."""
    rng = np.random.default_rng(3)
    u1 = 0.02 * rng.normal(size=model.n_dofs)
    for law, (A, B) in (("relax", (1 / 1.25, 0.25 / 1.25)), ("accumulate", (1.0, 0.25))):
        step = _step(model, law)
        kin = KineticShellProblem(model, step.schedule, 0.5, law)
        c1 = kin.advance(step, u1, 0.325)  # dt = 0.125 = 0.25 tau
        I, psi, theta = step.schedule.at(0.325)
        m_dot_n = model.face_normals(u1) @ Light.of(I, psi, theta).direction
        np.testing.assert_allclose(c1[0], A * step.history[0] + B * step.history[1] * I * m_dot_n, rtol=1e-12,
                                   atol=1e-15)


# --------------------------------------------------------------------------- runs
KINETIC = """
[light.kinetics]
tau = {tau!r}
law = "{law}"
"""


def _run(tmp_path, name, text, overrides=()):
    from photoshell_cli.case import load_case
    from photoshell_cli.run import run_case

    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    return run_case(load_case(path, list(overrides)), tmp_path / name)


def test_tau_to_zero_is_the_static_model(tmp_path):
    """tau = 1e-12 s against steps of 0.01 s: A = 1e-10, so each step's state is the
    state-coupled static equilibrium at the step's light (slanted light, below any
    buckling); and not the energy-coupled one, whose torque moves it measurably."""
    text = small_case_text(nodes=200, step=0.01, end=0.04, psi=30.0)
    energy = _run(tmp_path, "energy", text, ["light.max_step=0.01"])
    static = _run(tmp_path, "static", text, ["model.coupling=state", "light.max_step=0.01"])
    kinetic = _run(tmp_path, "kinetic", text + KINETIC.format(tau=1e-12, law="relax") + BACKWARD_EULER)
    assert [s["time"] for s in kinetic["steps"]] == pytest.approx([s["time"] for s in static["steps"]])
    from photoshell_cli.output.xdmf import read_series

    a, b = read_series(tmp_path / "static")[-1], read_series(tmp_path / "kinetic")[-1]
    scale = np.abs(a["point_data"]["displacement"]).max()
    assert scale > 1e-3
    np.testing.assert_allclose(b["point_data"]["displacement"], a["point_data"]["displacement"],
                               atol=1e-7 * scale)
    assert kinetic["steps"][-1]["energy"] == pytest.approx(static["steps"][-1]["energy"], rel=1e-7)
    c = read_series(tmp_path / "energy")[-1]["point_data"]["displacement"]
    assert np.abs(c - a["point_data"]["displacement"]).max() > 1e-4 * scale
    np.testing.assert_allclose(b["cell_data"]["photo_curvature"],
                               b["cell_data"]["spontaneous_curvature"][:, 0], rtol=1e-12)  # isotropic: c = kappa_xx


BACKWARD_EULER = 'scheme = "backward_euler"\n'

STEP_RESPONSE = """\
[geometry]
shape = "disc"
[mesh]
nodes = 200
[material]
thickness = 0.01
[light]
step = {step!r}
keyframes = [
  {{ time = 0.0, intensity = {I!r}, psi = 0.0, theta = 0.0 }},
  {{ time = 1.0, intensity = {I!r}, psi = 0.0, theta = 0.0 }},
]
[light.kinetics]
tau = 1.0
"""


def test_step_response_backward_euler_error_falls_like_dt(tmp_path):
    """Light on at t = 0 at I = 1e-4 (linear: kappa R^2 / t = 0.01): the rim height at t =
    tau is its static value times 1 - (1 + h)^(-n) after n steps of h = dt / tau (backward
    Euler's own solution of the linear law, to the geometric nonlinearity 1e-4), and its
    error against 1 - 1/e falls like dt."""
    I = 1e-4
    static = _run(tmp_path, "static", STEP_RESPONSE.format(step=0.5, I=I).split("[light.kinetics]")[0])
    rim_static = static["steps"][-1]["rim_height"]
    assert rim_static > 0
    errors, steps = [], [0.25, 0.125, 0.0625]
    for dt in steps:
        s = _run(tmp_path, f"dt{dt}", STEP_RESPONSE.format(step=dt, I=I) + BACKWARD_EULER)
        assert {x["scheme"] for x in s["steps"]} == {"backward_euler"}
        last = s["steps"][-1]
        assert last["time"] == pytest.approx(1.0)
        n = round(1.0 / dt)
        ratio = last["rim_height"] / rim_static
        assert ratio == pytest.approx(1 - (1 + dt) ** (-n), rel=2e-3)
        errors.append(abs(ratio - (1 - math.exp(-1.0))))
    assert 0.9 < observed_order(np.array(steps), np.array(errors)) < 1.1


def _tr_bdf2_step_response(tmp_path, dt, I):
    """The rim height at t = tau of the step response (STEP_RESPONSE) by TR-BDF2 at fixed
    steps ``dt`` (the integrator with its error control off: steps of ``light.step``, as
    ``light.max_step = light.step``), and the number of steps."""
    from photoshell_cli.case import load_case
    from photoshell_cli.case.load import Case
    from photoshell_cli.mesh.build import build_mesh
    from photoshell_cli.run import build_model, linear_solver, path_options
    from photoshell_cli.shell.observables import step_observables
    from photoshell_cli.solvers.kinetic import Integrator

    path = tmp_path / f"trbdf2_{dt}.toml"
    path.write_text(STEP_RESPONSE.format(step=dt, I=I))
    case = load_case(path, [f"light.max_step={dt!r}"])
    model = build_model(case, *build_mesh(case))
    schedule = Schedule.from_keyframes(case.data["light"]["keyframes"])
    kp = KineticShellProblem(model, schedule, 1.0)
    f = Integrator(kp, linear_solver(case, kp.pattern, unsymmetric=True), path_options(case), start=0.0, end=1.0,
                   landings=schedule.times, mechanical_solver=linear_solver(case, kp.pattern), scheme="tr_bdf2")
    records = []
    u = f.initial(np.zeros(model.n_dofs), lambda rec, u: records.append(rec))
    last = {}

    def on_step(rec, u):
        records.append(rec)
        light = kp.output_light(rec.time, f.history)
        last.update(step_observables(model, u, model.fields(u, light), light), time=rec.time)

    assert f.run(u, 0.0, 0, on_step) == "complete"
    assert {r.scheme for r in records[1:]} == {"tr_bdf2"}
    return last, len(records) - 1


def test_step_response_tr_bdf2_error_falls_like_dt_squared(tmp_path):
    """The step response of test_step_response_backward_euler_error_falls_like_dt by TR-BDF2
    at fixed steps dt = 0.25, 0.125, 0.0625 tau: the rim height at t = tau against the static
    one times 1 - 1/e; its error falls like dt^2, and at dt = 0.0625 it is below backward
    Euler's at that step by a factor of more than 30."""
    I = 1e-4
    static = _run(tmp_path, "static", STEP_RESPONSE.format(step=0.5, I=I).split("[light.kinetics]")[0])
    rim_static = static["steps"][-1]["rim_height"]
    steps = [0.25, 0.125, 0.0625]
    errors = []
    for dt in steps:
        last, n = _tr_bdf2_step_response(tmp_path, dt, I)
        assert last["time"] == pytest.approx(1.0) and n == round(1.0 / dt)
        errors.append(abs(last["rim_height"] / rim_static - (1 - math.exp(-1.0))))
    assert 1.8 < observed_order(np.array(steps), np.array(errors)) < 2.2
    euler = abs((1 - 1.0625 ** -16) - (1 - math.exp(-1.0)))
    assert errors[-1] < euler / 30


def test_adaptive_tr_bdf2_is_more_accurate_in_fewer_steps(tmp_path):
    """The step response to t = tau by adaptive TR-BDF2 (the default scheme) at tolerances
    1e-3 and 1e-4: fewer steps than backward Euler at dt = 0.0625 tau, each more accurate,
    and the error falls with the tolerance; each step records its scheme, an error within
    the tolerance and its rejected tries."""
    I = 1e-4
    static = _run(tmp_path, "static", STEP_RESPONSE.format(step=0.5, I=I).split("[light.kinetics]")[0])
    rim_static = static["steps"][-1]["rim_height"]

    def error(s):
        assert s["steps"][-1]["time"] == pytest.approx(1.0)
        return abs(s["steps"][-1]["rim_height"] / rim_static - (1 - math.exp(-1.0)))

    euler = _run(tmp_path, "euler", STEP_RESPONSE.format(step=0.0625, I=I) + BACKWARD_EULER)
    got = {}
    for tol in (1e-3, 1e-4):
        s = _run(tmp_path, f"tol{tol}", STEP_RESPONSE.format(step=0.0625, I=I) + f"tolerance = {tol!r}\n")
        steps = s["steps"][1:]
        assert {x["scheme"] for x in steps} == {"tr_bdf2"}
        assert all(0 <= x["error_estimate"] <= tol and x["rejected_steps"] >= 0 for x in steps)
        assert s["model"]["kinetics"]["scheme"] == "tr_bdf2" and s["model"]["kinetics"]["tolerance"] == tol
        got[tol] = (len(steps), error(s))
    assert got[1e-3][0] < got[1e-4][0] < len(euler["steps"]) - 1
    assert got[1e-4][1] < got[1e-3][1] < error(euler)


@pytest.mark.parametrize("scheme", ["tr_bdf2", "backward_euler"])
def test_a_kinetic_run_resumes_to_the_same_numbers(tmp_path, scheme):
    """SIGTERM after step 3 of a kinetic run with shadows (both rows of the history in
    state.npz), under either scheme; --resume ends where an uninterrupted run ends, bitwise
    (TR-BDF2: the same adaptive steps and error estimates too)."""
    from photoshell_cli.case import load_case
    from photoshell_cli.output.xdmf import read_series
    from photoshell_cli.run import run_case

    path = tmp_path / "k.toml"
    path.write_text(small_case_text(nodes=200, step=0.2, end=0.2, psi=40.0)
                    .replace("time = 0.2, intensity = 0.2", "time = 1.2, intensity = 0.3")
                    + "shadows = true\n" + KINETIC.format(tau=0.5, law="relax") + f'scheme = "{scheme}"\n')
    case = load_case(path)


    full = run_case(case, tmp_path / "full")
    part = run_case(case, tmp_path / "part", reporter=SigtermAtStep(3))
    assert part["status"] == "interrupted" and [s["index"] for s in part["steps"]] == [0, 1, 2, 3]
    done = run_case(case, tmp_path / "part", resume=True)
    assert done["status"] == full["status"] == "complete"
    keys = ("time", "energy", "newton_iterations", "residual", "smallest_eigenvalues", "scheme", "error_estimate",
            "rejected_steps")
    assert [{k: s[k] for k in keys} for s in done["steps"]] == [{k: s[k] for k in keys} for s in full["steps"]]
    a, b = read_series(tmp_path / "full"), read_series(tmp_path / "part")
    assert len(a) == len(b) == len(full["steps"])
    for ga, gb in zip(a, b):
        np.testing.assert_array_equal(ga["points"], gb["points"])
        np.testing.assert_array_equal(ga["cell_data"]["photo_curvature"], gb["cell_data"]["photo_curvature"])
        np.testing.assert_array_equal(ga["cell_data"]["lit"], gb["cell_data"]["lit"])
    assert json.loads((tmp_path / "full" / "summary.json").read_text())["model"]["kinetics"] == \
        {"tau": 0.5, "law": "relax", "shadows": "lagged", "scheme": scheme} | \
        ({"tolerance": 1e-5} if scheme == "tr_bdf2" else {})
