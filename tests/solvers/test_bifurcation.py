"""The symmetric branch: constrained Newton, the critical-point refinement, which modes
are held, and whole runs that find, refine and switch at the disc's bifurcation."""

from __future__ import annotations

import json

import numpy as np
import pytest

from shell_fixtures import curled, options


def test_constrained_newton_satisfies_kkt(small_disc):
    import photoshell_cli.solvers.spectrum as sp
    from photoshell_cli.solvers.bifurcation import newton_constrained

    model, p, u, f = curled(small_disc, 0.2)
    spec = sp.analyse(p, u, 1.0, p.evaluate(u, 1.0, 2).hessian, f, 2)
    C = (spec.vectors * p.mass[:, None]).T
    c = C @ u + np.array([1e-3, -2e-3])  # move the held amplitudes off the equilibrium
    r = newton_constrained(p, u, 1.0, f, C, c, options())
    assert r.converged
    np.testing.assert_allclose(C @ r.u, c, atol=1e-12)
    g, mu = r.evaluation.gradient, r.multipliers
    assert np.linalg.norm(g + C.T @ mu) <= 1e-10 * np.linalg.norm(r.evaluation.force_scale)
    assert np.linalg.norm(mu) > 0  # the constraint holds the state off equilibrium


def test_constrained_tangent_keeps_the_held_amplitudes_and_is_the_derivative(small_disc):
    """z = du/dt on the constrained branch: C z = 0, and z is the central difference of
    two constrained solves."""
    import photoshell_cli.solvers.spectrum as sp
    from photoshell_cli.solvers.bifurcation import constrained_tangent, newton_constrained

    model, p, u, f = curled(small_disc, 0.2)
    t = 0.9  # inside the ramp: the load derivative is two-sided there
    from photoshell_cli.solvers.newton import minimize

    u = minimize(p, u, t, f, options(tolerance=1e-13)).u
    spec = sp.analyse(p, u, t, p.evaluate(u, t, 2).hessian, f, 2)
    C = (spec.vectors * p.mass[:, None]).T
    c = C @ u
    f.exact(p.evaluate(u, t, 2).hessian, key=t)
    z = constrained_tangent(p, u, t, f, C)
    assert np.max(np.abs(C @ z)) < 1e-10 * np.max(np.abs(C)) * np.max(np.abs(z))
    h = 1e-4
    up = newton_constrained(p, u, t + h, f, C, c, options(tolerance=1e-13)).u
    um = newton_constrained(p, u, t - h, f, C, c, options(tolerance=1e-13)).u
    fd = (up - um) / (2 * h)
    assert np.linalg.norm(fd - z) < 1e-5 * np.linalg.norm(z)


@pytest.mark.parametrize("root", [0.3, 0.5123, 0.9])
def test_refine_critical_brackets_the_root(root):
    from photoshell_cli.solvers.bifurcation import refine_critical

    def lam_of(t):
        return np.tanh(3 * (root - t)) + 0.2 * (root - t) ** 3

    lo, llo, hi, lhi, n = refine_critical(lam_of, 0.0, lam_of(0.0), 1.0, lam_of(1.0), tol=1e-9)
    assert lo <= root <= hi and hi - lo <= 1e-9
    assert n < 20  # superlinear, not plain bisection (which needs 31)


def test_refinement_keeps_a_solved_bracket_when_a_trial_fails():
    """A trial the constrained Newton cannot solve (lam_of -> None) must not become an
    end of the bracket: the caller looks the ends' states up."""
    from photoshell_cli.solvers.bifurcation import refine_critical

    solved = {}

    def lam_of(t):
        if 0.40 < t < 0.47:
            return None
        solved[t] = 0.42 - t
        return solved[t]

    t_lo, lam_lo, t_hi, lam_hi, n = refine_critical(lam_of, 0.0, 0.42, 1.0, -0.58, tol=1e-6)
    assert t_lo in solved or t_lo == 0.0
    assert t_hi in solved or t_hi == 1.0
    assert lam_lo > 0.0 > lam_hi and t_lo < 0.42 < t_hi
    t_lo, _, t_hi, _, _ = refine_critical(lambda t: 0.42 - t, 0.0, 0.42, 1.0, -0.58, tol=1e-6)
    assert t_hi - t_lo <= 1e-6 and t_lo < 0.42 <= t_hi


def _held(before, after, times=(0.145, 0.1475)):
    """Columns ``critical_modes`` holds for two primary states with these smallest
    eigenvalues (eigenvectors: the unit vectors, unit mass)."""
    from photoshell_cli.solvers.bifurcation import PrimaryState, SymmetricBranch

    n = len(before)

    class Unit:
        mass = np.ones(n)

    sym = SymmetricBranch.__new__(SymmetricBranch)
    sym.problem = Unit()
    sym.history = [PrimaryState(t, np.zeros(n), np.asarray(v, float), np.eye(n), 0.0)
                   for t, v in zip(times, (before, after))]
    Phi = sym.critical_modes()
    return [int(np.argmax(np.abs(Phi[:, j]))) for j in range(Phi.shape[1])]


def test_both_halves_of_the_pair_are_held_even_when_slant_pulls_them_apart():
    """The cap at psi = 60 (3000 vertices), anchor I = 0.1475: the pair falls at
    rates 3.8e-7 and 2.1e-7 per unit I, 32 % apart; both halves are held (one
    alone left the symmetric branch stable to I = 0.25: no crossing found)."""
    assert _held([4.6174e-9, 5.3728e-9, 1.6750e-8, 1.8752e-8],
                 [3.6608e-9, 4.8511e-9, 1.6700e-8, 1.8795e-8]) == [0, 1]


def test_a_near_double_pair_is_held_and_a_rising_mode_is_not():
    assert _held([2.0e-9, 2.1e-9, 1.0e-8], [1.0e-9, 1.1e-9, 1.1e-8]) == [0, 1]
    # one falling mode, its neighbour rising: only the falling one
    assert _held([2.0e-9, 2.1e-9, 1.0e-8], [1.0e-9, 2.3e-9, 1.1e-8]) == [0]


def test_imperfection_is_a_saddle_of_the_given_amplitude_and_angle():
    from photoshell_cli.mesh.generate import disc
    from photoshell_cli.run import imperfect

    X, _ = disc(1.0, 300)
    assert imperfect(X, {"imperfection": 0.0}) is X
    Y = imperfect(X, {"imperfection": 1e-3, "imperfection_angle": 30.0})
    # documented: x' along the angle from the planform's bounding-box centre, R half its larger side
    lo, hi = X[:, :2].min(axis=0), X[:, :2].max(axis=0)
    c, R = 0.5 * (lo + hi), 0.5 * float(np.max(hi - lo))
    assert abs(R - 1.0) < 1e-2
    a = np.radians(30.0)
    x = (X[:, 0] - c[0]) * np.cos(a) + (X[:, 1] - c[1]) * np.sin(a)
    y = -(X[:, 0] - c[0]) * np.sin(a) + (X[:, 1] - c[1]) * np.cos(a)
    np.testing.assert_allclose(Y[:, 2], 1e-3 * (x**2 - y**2) / R, atol=1e-15)
    np.testing.assert_array_equal(Y[:, :2], X[:, :2])


BIFURCATION_CASE = """
[mesh]
nodes = 1000
[material]
thickness = 0.003
poisson = 0.3
[boundary]
clamp = { nearest = 5 }
[light]
step = 0.005
keyframes = [
  { time = 0.0, intensity = 0.0, psi = 0.0, theta = 0.0 },
  { time = 0.05, intensity = 0.05, psi = 0.0, theta = 0.0 },
  { time = 0.1, intensity = 0.0, psi = 0.0, theta = 0.0 },
]
[stability]
critical_tolerance = 1e-4
"""


@pytest.mark.slow
def test_run_finds_refines_and_switches_at_the_bifurcation(tmp_path):
    """A 1000-node disc under normal light: the symmetric branch loses stability
    to a near-double eigenvalue; the critical point is refined to the tolerance,
    the path switches to the cylinder branch and comes back to a bowl."""
    from typer.testing import CliRunner

    from photoshell_cli.cli.main import app

    case = tmp_path / "bif.toml"
    case.write_text(BIFURCATION_CASE)
    out = tmp_path / "out"
    res = CliRunner().invoke(app, ["run", str(case), "-o", str(out), "-q"])
    assert res.exit_code == 0, res.output
    s = json.loads((out / "summary.json").read_text())
    loss = [b for b in s["bifurcations"] if b["kind"] == "loss_of_stability"]
    assert len(loss) == 1
    b = loss[0]
    lo, hi = b["bracket_intensity"]
    assert lo <= b["intensity"] <= hi and b["tolerance"] <= 1e-4
    assert b["eigenvalues_below"][0] > 0 > b["eigenvalues_above"][0]
    assert b["negative_above"] >= 1
    assert 0.02 < b["intensity"] < 0.05
    assert abs(b["eigenvalue_gap"]) < 0.2  # near-double under normal light
    assert 0.0 <= b["mode_direction_deg"] < 180.0
    assert b["constraint_force"] < 1e-3  # the imperfection is small
    chosen = b["branch_chosen"]
    assert 0.0 <= chosen["push_direction_deg"] < 90.0  # sign = +1: the push curls across [0, 90)
    # where the sheet lands is the mesh's and the clamp's business (a near-double mode); the
    # record says whether it is the side asked for
    assert chosen["as_requested"] == (0.0 <= chosen["curvature_direction_deg"] < 90.0)
    steps = s["steps"]
    assert all(st_["branch"] == "primary" for st_ in steps if st_["intensity"] < lo and st_["time"] < 0.05)
    # up to the critical point the steps are the schedule's (light.step)
    prim = [r for r in steps if r["branch"] == "primary" and r["time"] < 0.05]
    assert np.allclose(np.diff([r["time"] for r in prim]), 0.005)
    top = max(steps, key=lambda r: r["intensity"])
    assert top["branch"] == "secondary" and top["anisotropy"] > 0.1 and top["stable"]
    # every step has its 4 smallest eigenvalues, but a stable step past the critical point with
    # none near zero may have its inertia alone (StepControl.quiet; the step of the return is
    # recorded on the primary branch it returned to)
    for r in steps:
        if r["smallest_eigenvalues"] is None:
            assert r["time"] > b["time"] and r["stable"] and r["negative_pivots"] == 0
        else:
            assert len(r["smallest_eigenvalues"]) == 4
    # the eigenvalue along the primary branch falls toward the critical point
    assert prim[-1]["smallest_eigenvalues"][0] < prim[0]["smallest_eigenvalues"][0]
    ret = [b for b in s["bifurcations"] if b["kind"] == "return"]
    assert len(ret) == 1 and ret[0]["intensity"] < b["first_split_intensity"]
    # in intensity: the split on the way up (t = I) minus the return on the way down (t = 0.1 - I)
    assert ret[0]["hysteresis"] == pytest.approx(b["split_intensity"] - ret[0]["intensity"], abs=1e-15)
    assert abs(ret[0]["hysteresis"]) < 0.005  # a supercritical pitchfork: none to speak of
    assert steps[-1]["branch"] == "primary"


@pytest.mark.slow
def test_sign_minus_one_takes_the_perpendicular_branch(tmp_path):
    """stability.sign = -1 leaves the critical point along -v: the branch that
    curls across a direction in [90, 180)."""
    from typer.testing import CliRunner

    from photoshell_cli.cli.main import app

    case = tmp_path / "bif.toml"
    case.write_text(BIFURCATION_CASE.replace("critical_tolerance = 1e-4",
                                             'critical_tolerance = 1e-3\nsign = -1\nstop = "bifurcation"'))
    out = tmp_path / "out"
    res = CliRunner().invoke(app, ["run", str(case), "-o", str(out), "-q"])
    assert res.exit_code == 0, res.output
    s = json.loads((out / "summary.json").read_text())
    b = s["bifurcations"][0]
    assert b["kind"] == "loss_of_stability"
    chosen = b["branch_chosen"]
    assert 90.0 <= chosen["push_direction_deg"] < 180.0  # the push curls across [90, 180)
    landed = 90.0 <= chosen["curvature_direction_deg"] < 180.0
    assert chosen["as_requested"] == landed
    assert s["reason"].startswith("stopped after the first bifurcation")
    last = s["steps"][-1]
    assert last["anisotropy"] > 0.1 and last["time"] < 0.05  # stopped once visibly split


def test_a_return_record_gives_its_hysteresis_in_intensity():
    """A swivel's schedule: I rises 0 -> 1 over t in [0, 1], holds to t = 2.8 and falls back
    to 0 at t = 3.8. The state split at t = 0.0358 on the way up (I = 0.0358) and is symmetric
    again at t = 3.7647 (I = 0.0353): the hysteresis is 0.0358 - 0.0353 in intensity, not the
    difference of the two schedule times (-3.73)."""
    from photoshell_cli.solvers.records import Return

    def describe(t):
        i = t if t <= 1.0 else 1.0 if t <= 2.8 else 3.8 - t
        return {"intensity": i, "psi": 30.0, "theta": 0.0}

    r = Return(time=3.7647, step=119, step_time=3.7665, asymmetry=0.004, rose_time=0.0358).to_dict(describe)
    assert r["rose_intensity"] == 0.0358
    np.testing.assert_allclose(r["intensity"], 0.0353, rtol=1e-12)
    np.testing.assert_allclose(r["hysteresis"], 0.0358 - 0.0353, rtol=1e-9)
    assert r["rose_time"] == 0.0358 and r["time"] == 3.7647
    # no split recorded on the way up: no hysteresis
    assert "hysteresis" not in Return(time=3.7647, step=119, step_time=3.7665, asymmetry=0.004).to_dict(describe)
