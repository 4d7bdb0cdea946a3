"""Stability: eigenvalues against dense linear algebra, null modes of the pinned
sheet, the constrained Newton, the critical-point root finder, and a run that
finds, refines and switches at the disc's bifurcation."""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.linalg as la

from photoshell_cli.solvers import stability as st
from photoshell_cli.solvers.linear import make_solver

from helpers import make_model


def _solver(model):
    return make_solver("superlu", model.hessian_matrix(np.ones(len(model.pattern.indices))))


def _curled_state(model, intensity, psi=0.0):
    from photoshell_cli.solvers.newton import HessianFactor, minimize

    solver = _solver(model)
    factor = HessianFactor(solver, model.pattern.diagonal)
    u = np.zeros(model.n_dofs)
    for s in np.linspace(0.1, 1.0, 10):  # a short ramp: Newton from flat to I at once is too far
        model.set_light(s * intensity, psi, 0.0)
        r = minimize(model, u, factor, max_iterations=60)
        assert r.converged
        u = r.u
    return u, solver


def test_smallest_eigenvalues_match_dense_generalised_problem(small_disc):
    model = make_model(small_disc, thickness=0.01, clamp=5)
    u, solver = _curled_state(model, 0.3)
    ev = model.evaluate(u, order=2)
    mass = st.lumped_mass(model)
    spec = st.spectrum(model, u, ev.hessian, solver, k=5, mass=mass)
    H = model.hessian_matrix(ev.hessian).toarray()
    dense = la.eigh(H, np.diag(mass), eigvals_only=True)
    np.testing.assert_allclose(spec.eigenvalues, dense[:5], rtol=1e-7, atol=1e-12 * abs(dense).max())
    assert spec.negative == int(np.sum(dense < 0))
    # M-orthonormal eigenvectors that satisfy H v = lam M v
    V = spec.vectors
    np.testing.assert_allclose(V.T @ (mass[:, None] * V), np.eye(5), atol=1e-8)
    resid = H @ V - (mass[:, None] * V) * spec.eigenvalues
    assert np.max(np.abs(resid)) < 1e-6 * np.max(np.abs(H @ V))


def test_lumped_mass_is_the_area():
    from photoshell_cli.mesh.generate import disc

    X, T = disc(1.0, 400)
    model = make_model((X, T), clamp=1)
    mass = st.lumped_mass(model)
    clamped_area = 0.0
    for f in range(len(T)):
        clamped_area += model.area[f] / 3.0 * np.sum(model.clamped[T[f]])
    assert abs(mass.sum() / 3.0 + clamped_area - model.area.sum()) < 1e-12


def test_pinned_sheet_null_modes_without_light(small_disc):
    model = make_model(small_disc, thickness=0.01, clamp=1)
    u = np.zeros(model.n_dofs)
    model.set_light(0.0, 0.0, 0.0)
    ev = model.evaluate(u, order=2)
    mass = st.lumped_mass(model)
    H = model.hessian_matrix(ev.hessian)
    null = st.null_modes(model, u, H, mass)
    assert null is not None and null.shape[1] == 3  # every rotation about the pin is free
    assert np.max(np.abs(H @ null)) < 1e-8 * np.max(np.abs(H.diagonal()))
    spec = st.spectrum(model, u, ev.hessian, _solver(model), k=3, mass=mass)
    dense = la.eigh(H.toarray(), np.diag(mass), eigvals_only=True)
    near_zero = np.argsort(np.abs(dense))[:3]
    assert np.max(np.abs(dense[near_zero])) < 1e-9 * dense.max()  # three rigid rotations
    physical = np.sort(np.delete(dense, near_zero))
    assert spec.null_modes == 3
    assert spec.negative == 0
    # the dense solver's absolute accuracy is ~1e-16 of the largest eigenvalue
    np.testing.assert_allclose(spec.eigenvalues, physical[:3], rtol=1e-6, atol=1e-14 * dense.max())


def test_pinned_sheet_turns_edge_on_and_keeps_two_null_modes(small_disc):
    """Under light the pinned sheet turns edge-on (m.n = 0); then only rotations
    about the light's direction and about the sheet's normal are free."""
    model = make_model(small_disc, thickness=0.01, clamp=1)
    mass = st.lumped_mass(model)
    from photoshell_cli.solvers.newton import HessianFactor, minimize

    factor = HessianFactor(_solver(model), model.pattern.diagonal)
    u = np.zeros(model.n_dofs)
    for s in np.linspace(0.1, 1.0, 10):
        model.set_light(0.05 * s, 30.0, 40.0)
        r = minimize(model, u, factor, max_iterations=60)
        assert r.converged
        u = r.u
    ev = model.evaluate(r.u, order=2)
    H = model.hessian_matrix(ev.hessian)
    null = st.null_modes(model, r.u, H, mass)
    # edge-on to the light (m.n = 0): rotations about m and about the normal are free,
    # the rotation that tilts the sheet toward the light is not
    assert null is not None and null.shape[1] == 2
    fields = model.fields(r.u)
    assert np.max(np.abs(fields["m_dot_n"])) < 1e-6
    R = st.rotation_generators(model, r.u)
    X = model.vertices + model.displacement(r.u)
    tri = model.triangles[0]
    normal = np.cross(X[tri[1]] - X[tri[0]], X[tri[2]] - X[tri[0]])
    normal /= np.linalg.norm(normal)
    for axis in (model.direction, normal, np.cross(model.direction, normal)):
        rot = R @ axis
        inside = null @ (null.T @ (mass * rot))
        share = np.sqrt((inside @ (mass * inside)) / (rot @ (mass * rot)))
        expected = 0.0 if abs(axis @ model.direction) < 1e-9 and abs(axis @ normal) < 1e-9 else 1.0
        assert abs(share - expected) < 1e-4  # the sheet is flat to ~1e-6 (one face's normal is used)
    spec = st.spectrum(model, r.u, ev.hessian, _solver(model), k=2, mass=mass)
    assert spec.null_modes == 2 and spec.negative == 0 and spec.eigenvalues[0] > 0


def test_no_null_modes_with_a_clamp_of_several_vertices(small_disc):
    model = make_model(small_disc, clamp=5)
    u = np.zeros(model.n_dofs)
    ev = model.evaluate(u, order=2)
    assert st.null_modes(model, u, model.hessian_matrix(ev.hessian), st.lumped_mass(model)) is None


def test_constrained_newton_satisfies_kkt(small_disc):
    model = make_model(small_disc, thickness=0.01, clamp=5)
    u, solver = _curled_state(model, 0.2)
    mass = st.lumped_mass(model)
    ev = model.evaluate(u, order=2)
    spec = st.spectrum(model, u, ev.hessian, solver, k=2, mass=mass)
    C = (spec.vectors * mass[:, None]).T
    c = C @ u + np.array([1e-3, -2e-3])  # move the held amplitudes off the equilibrium
    model.set_light(0.25, 0.0, 0.0)
    r = st.newton_constrained(model, u, solver, C, c, tolerance=1e-10)
    assert r.converged
    np.testing.assert_allclose(C @ r.u, c, atol=1e-12)
    g = r.evaluation.gradient
    mu = r.evaluation.multipliers
    assert np.linalg.norm(g + C.T @ mu) <= 1e-10 * np.linalg.norm(r.evaluation.force_scale)
    assert np.linalg.norm(mu) > 0  # the constraint holds the state off equilibrium


@pytest.mark.parametrize("root", [0.3, 0.5123, 0.9])
def test_refine_critical_brackets_the_root(root):
    calls = []

    def lam_of(t):
        calls.append(t)
        return np.tanh(3 * (root - t)) + 0.2 * (root - t) ** 3

    lo, llo, hi, lhi, n = st.refine_critical(lam_of, 0.0, lam_of(0.0), 1.0, lam_of(1.0), tol=1e-9,
                                             intensity_of=lambda t: 2.0 * t)
    assert lo <= root <= hi
    assert 2.0 * (hi - lo) <= 1e-9
    assert n < 20  # superlinear, not plain bisection (which needs 31)


def test_mode_direction_of_a_saddle_mode(small_disc):
    model = make_model(small_disc, clamp=5)
    X = model.vertices[model.free_vertices]
    for angle in (0.0, 30.0, 100.0):
        a = np.radians(angle)
        x = X[:, 0] * np.cos(a) + X[:, 1] * np.sin(a)
        y = -X[:, 0] * np.sin(a) + X[:, 1] * np.cos(a)
        v = np.zeros((len(X), 3))
        v[:, 2] = x**2 - y**2  # curls across x' (larger curvature along x')
        d, an = st.mode_direction_deg(model, np.zeros(model.n_dofs), v.ravel())
        assert abs((d - angle + 90) % 180 - 90) < 1.0
        assert an > 0.95


def test_run_finds_refines_and_switches_at_the_bifurcation(tmp_path):
    """A 1000-node disc under normal light: the symmetric branch loses stability
    to a near-double eigenvalue; the critical point is refined to the tolerance,
    the path switches to the cylinder branch and comes back to a bowl."""
    from typer.testing import CliRunner

    from photoshell_cli.cli.main import app

    case = tmp_path / "bif.toml"
    case.write_text("""
[mesh]
nodes = 1000
[material]
thickness = 0.003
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
tolerance = 1e-4
""")
    out = tmp_path / "out"
    res = CliRunner().invoke(app, ["run", str(case), "-o", str(out), "-q"])
    assert res.exit_code == 0, res.output
    s = json.loads((out / "summary.json").read_text())
    loss = [b for b in s["bifurcations"] if b["kind"] == "loss_of_stability"]
    assert len(loss) == 1
    b = loss[0]
    lo, hi = b["bracket"]["intensity"]
    assert lo <= b["intensity"] <= hi and b["tolerance"] <= 1e-4
    assert b["eigenvalues_below"][0] > 0 > b["eigenvalues_above"][0]
    assert b["negative_above"] >= 1
    assert 0.02 < b["intensity"] < 0.05
    assert abs(b["eigenvalue_gap"]) < 0.2  # near-double under normal light
    assert 0.0 <= b["mode_direction_deg"] < 180.0
    assert b["constraint_force"] < 1e-3  # the imperfection is small
    # the chosen branch curls across a direction in [0, 90) (sign = +1)
    assert b["branch_chosen"]["curvature_direction_deg"] < 90.0
    steps = s["steps"]
    assert all(st_["branch"] == "primary" for st_ in steps if st_["intensity"] < lo and st_["time"] < 0.05)
    top = max(steps, key=lambda r: r["intensity"])
    assert top["branch"] == "secondary" and top["anisotropy"] > 0.1 and top["stable"]
    assert all(r["smallest_eigenvalues"] and len(r["smallest_eigenvalues"]) == 4 for r in steps)
    # the eigenvalue along the primary branch falls toward the critical point
    prim = [r for r in steps if r["branch"] == "primary" and r["time"] < 0.05]
    assert prim[-1]["smallest_eigenvalues"][0] < prim[0]["smallest_eigenvalues"][0]
    ret = [b for b in s["bifurcations"] if b["kind"] == "return"]
    assert len(ret) == 1 and ret[0]["intensity"] < b["first_split_intensity"]
    assert steps[-1]["branch"] == "primary"


def test_sign_minus_one_takes_the_perpendicular_branch(tmp_path):
    """stability.sign = -1 leaves the critical point along -v: the branch that
    curls across a direction in [90, 180)."""
    from typer.testing import CliRunner

    from photoshell_cli.cli.main import app

    case = tmp_path / "bif.toml"
    case.write_text("""
[mesh]
nodes = 1000
[material]
thickness = 0.003
[boundary]
clamp = { nearest = 5 }
[light]
step = 0.005
keyframes = [
  { time = 0.0, intensity = 0.0, psi = 0.0, theta = 0.0 },
  { time = 0.05, intensity = 0.05, psi = 0.0, theta = 0.0 },
]
[stability]
tolerance = 1e-3
sign = -1
stop = "bifurcation"
""")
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


def _held(before, after, intensities=(0.145, 0.1475)):
    """Columns _critical_modes holds for two primary states with these smallest
    eigenvalues (eigenvectors: the unit vectors, unit mass)."""
    from photoshell_cli.solvers.bifurcation import BifurcationAnalysis, PrimaryState

    n = len(before)
    an = BifurcationAnalysis.__new__(BifurcationAnalysis)
    an.mass = np.ones(n)
    an.history = [PrimaryState(t, t, np.zeros(n), np.asarray(v, float), np.eye(n), 0.0)
                  for t, v in zip(intensities, (before, after))]
    Phi = an._critical_modes()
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


def test_refinement_keeps_a_solved_bracket_when_a_trial_fails():
    """A trial the constrained Newton cannot solve (lam_of -> None) must not
    become an end of the bracket: the caller looks the ends' states up (the
    KeyError of the t = 1e-4 robustness row)."""
    from photoshell_cli.solvers.stability import refine_critical

    solved = {}

    def lam_of(t):
        if 0.40 < t < 0.47:
            return None
        solved[t] = 0.42 - t
        return solved[t]

    t_lo, lam_lo, t_hi, lam_hi, n = refine_critical(lam_of, 0.0, 0.42, 1.0, -0.58, tol=1e-6,
                                                    intensity_of=lambda t: t)
    assert t_lo in solved or t_lo == 0.0
    assert t_hi in solved or t_hi == 1.0
    assert lam_lo > 0.0 > lam_hi and t_lo < 0.42 < t_hi
    # without failures the bracket closes to the tolerance
    t_lo, _, t_hi, _, _ = refine_critical(lambda t: 0.42 - t, 0.0, 0.42, 1.0, -0.58, tol=1e-6,
                                          intensity_of=lambda t: t)
    assert t_hi - t_lo <= 1e-6 and t_lo < 0.42 <= t_hi
