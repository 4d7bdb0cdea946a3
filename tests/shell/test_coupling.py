"""The state coupling's force and Jacobian (docs/guide/coupling.md): the force at fixed
photo-curvature, and its exact Jacobian with the photo-curvature following the state."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import make_model, observed_order

from photoshell_cli.mesh.generate import disc
from photoshell_cli.shell.light import Light

STEPS = np.array([4e-3, 2e-3, 1e-3, 5e-4])


@pytest.fixture(scope="module", params=["isotropic", "director"])
def model(request):
    X, T = mesh = disc(1.0, 150)
    director = None
    if request.param == "director":  # a nematic director turning across the disc
        c = X[T].mean(axis=1)
        a = 0.8 * c[:, 0] + 0.3
        director = np.stack([np.cos(a), np.sin(a), np.zeros(len(a))], 1)
    return make_model(mesh, thickness=0.02, clamp=3, director=director)


def _state(model, seed=1):
    """A smooth curled state, far from flat (the light's m . n varies over the faces)."""
    X = model.vertices[model.free_vertices]
    rng = np.random.default_rng(seed)
    r2 = (X[:, :2] ** 2).sum(axis=1)
    U = np.stack([-0.05 * X[:, 0] * r2, -0.03 * X[:, 1] * r2, 0.3 * r2 + 0.1 * X[:, 0] * X[:, 1]], 1)
    return U.ravel() + 1e-3 * rng.normal(size=U.size)


LIGHT = Light.of(0.7, 35.0, 20.0)


def test_the_force_is_the_energys_gradient_at_the_photo_curvature_held_fixed(model):
    u = _state(model)
    F = model.evaluate(u, LIGHT, 1, frozen=True).gradient
    c = model.photo_factor(u, LIGHT)                       # kappa = c K0 per face, at this state
    held = Light(LIGHT.intensity, LIGHT.direction, weight=np.zeros(len(c)), offset=c)
    g = model.evaluate(u, held, 1).gradient                # the energy at that kappa, kappa fixed
    np.testing.assert_allclose(F, g, rtol=0, atol=1e-12 * np.abs(g).max())
    # and it is not the energy coupling's gradient: that one has the torque toward the lamp
    ge = model.evaluate(u, LIGHT, 1).gradient
    assert np.abs(ge - F).max() > 1e-5 * np.abs(g).max()


def test_the_jacobian_is_the_forces_derivative_to_second_order(model):
    u = _state(model)
    J = model.hessian_matrix(model.evaluate(u, LIGHT, 2, frozen=True).hessian)
    rng = np.random.default_rng(3)
    v = rng.normal(size=u.size)
    v /= np.linalg.norm(v)
    exact = J @ v

    def force(x):
        return model.evaluate(x, LIGHT, 1, frozen=True).gradient

    errors = np.array([np.linalg.norm((force(u + h * v) - force(u - h * v)) / (2 * h) - exact) for h in STEPS])
    assert observed_order(STEPS, errors) == pytest.approx(2.0, abs=0.25)
    assert errors[-1] < 1e-5 * np.linalg.norm(exact)
    # not symmetric: the light's curvature follows the normals in one factor only
    assert abs(J - J.T).max() > 1e-6 * abs(J).max()


def test_without_light_the_coupling_changes_nothing(model):
    u = _state(model)
    a = model.evaluate(u, Light.of(0.0), 2, frozen=True)
    b = model.evaluate(u, Light.of(0.0), 2)
    np.testing.assert_array_equal(a.gradient, b.gradient)
    np.testing.assert_allclose(a.hessian, b.hessian, rtol=0, atol=1e-14 * np.abs(b.hessian).max())


def test_newton_on_the_jacobian_follows_the_state_coupled_equilibria():
    """The light ramped from 0 to 1 in ten steps (psi = 30): Newton on the exact Jacobian with
    a non-symmetric factorisation converges at every step, quadratically at the end. The
    energy coupling's equilibrium at I = 1 is not one of them: the force at fixed
    photo-curvature there is the torque's (8.3e-4 of the force scale on the 1000-vertex disc
    at I = 0.5; this disc is thicker, its torque larger)."""
    from photoshell_cli.shell.light import Schedule
    from photoshell_cli.shell.problem import ShellProblem, StateShellProblem
    from photoshell_cli.solvers.linear import Factor, make_solver
    from photoshell_cli.solvers.newton import NewtonOptions, minimize, solve
    from photoshell_cli.solvers.unsymmetric import make_unsymmetric_solver

    model = make_model(disc(1.0, 150), thickness=0.02, clamp=3)
    sched = Schedule.from_keyframes([{"time": 0.0, "intensity": 0.0, "psi": 30.0, "theta": 0.0},
                                     {"time": 1.0, "intensity": 1.0, "psi": 30.0, "theta": 0.0}])
    opts = NewtonOptions(tolerance=1e-10, max_iterations=30, line_search=True, reuse="exact", valley_walks=0)
    state = StateShellProblem(model, sched)
    assert not state.potential and ShellProblem.potential
    factor = Factor(make_unsymmetric_solver("superlu", state.pattern), state.pattern)
    u = np.zeros(state.n)
    negative = {}
    for t in np.linspace(0.1, 1.0, 10):
        r = solve(state, u, float(t), factor, opts)
        assert r.converged and r.residual <= 1e-10, (t, r.reason)
        assert r.iterations <= 12
        u = r.u
        H = model.hessian_matrix(state.mechanical_hessian(u, float(t))).toarray()
        negative[round(float(t), 1)] = int(np.sum(np.linalg.eigvalsh(H) < 0.0))
    # the symmetric bowl is stable at fixed photo-curvature at first; past its buckling (a
    # double eigenvalue of the isotropic disc) two modes are unstable, which Newton on F does
    # not see (it follows the symmetric branch): the stability analysis must
    assert negative[0.1] == negative[0.2] == 0 and negative[1.0] == 2
    res = [h[2] for h in r.history]
    # quadratic at the end: the residual about squares (its constant is the curvature's
    # over the Jacobian's scale), and each step's ratio falls
    assert res[-1] <= 1e4 * res[-2] ** 2 and res[-1] / res[-2] < res[-2] / res[-3]
    energy = ShellProblem(model, sched)
    e = minimize(energy, u, 1.0, Factor(make_solver("superlu", energy.pattern), energy.pattern),
                 NewtonOptions(tolerance=1e-10, max_iterations=60, line_search=True, reuse="exact", valley_walks=0))
    assert e.converged and state.evaluate(e.u, 1.0, 1).residual > 1e-4
    # the mechanical Hessian is the derivative of the force with the photo-curvature held
    held = state.held_light(u, 1.0)
    H = model.hessian_matrix(state.mechanical_hessian(u, 1.0))
    assert abs(H - H.T).max() <= 1e-12 * abs(H).max()
    v = np.random.default_rng(5).normal(size=u.size)
    exact = H @ v

    def error(h):
        fd = (model.evaluate(u + h * v, held, 1).gradient - model.evaluate(u - h * v, held, 1).gradient) / (2 * h)
        return float(np.linalg.norm(fd - exact))

    errors = np.array([error(h) for h in STEPS * 0.1])
    assert observed_order(STEPS, errors) == pytest.approx(2.0, abs=0.25)
    assert errors[-1] < 1e-6 * np.linalg.norm(exact)


# --------------------------------------------------------------------------- kinetics
def _kinetic_end(model, dt, end, intensity, psi, scheme="backward_euler"):
    """The state after holding constant light from ``t = 0`` to ``end`` (tau = 1) with fixed
    time steps ``dt`` of ``scheme``, and the size of the last step's change."""
    from solvers.toys import options

    from photoshell_cli.shell.kinetics import KineticShellProblem
    from photoshell_cli.shell.light import Schedule
    from photoshell_cli.solvers.kinetic import Integrator
    from photoshell_cli.solvers.linear import make_solver
    from photoshell_cli.solvers.unsymmetric import make_unsymmetric_solver

    light = {"intensity": intensity, "psi": psi, "theta": 0.0}
    sched = Schedule.from_keyframes([{"time": 0.0, **light}, {"time": end, **light}])
    kp = KineticShellProblem(model, sched, 1.0)
    f = Integrator(kp, make_unsymmetric_solver("superlu", kp.pattern),
                   options(step=dt, max_step=dt, check_stability=False), start=0.0, end=end, landings=[0.0, end],
                   mechanical_solver=make_solver("superlu", kp.pattern), scheme=scheme)
    states = []
    u = f.initial(np.zeros(model.n_dofs), lambda rec, u: states.append(u))
    f.run(u, 0.0, 0, lambda rec, u: states.append(u))
    return states[-1], np.abs(states[-1] - states[-2]).max()


@pytest.mark.parametrize("scheme", ["backward_euler", "tr_bdf2"])
def test_kinetic_steady_state_does_not_depend_on_the_time_step(scheme):
    """The disc under constant slanted light (below the bowl's buckling), held until nothing
    changes, at dt = 0.05 tau, tau and 5 tau, by either scheme: one steady state to 1e-8 relative, and it is
    the static state-coupled equilibrium (Newton on F along a ramp of the same light); the
    energy coupling's equilibrium is measurably elsewhere (its torque)."""
    from solvers.toys import options

    from photoshell_cli.shell.light import Schedule
    from photoshell_cli.shell.problem import ShellProblem, StateShellProblem
    from photoshell_cli.solvers.linear import Factor, make_solver
    from photoshell_cli.solvers.newton import solve
    from photoshell_cli.solvers.unsymmetric import make_unsymmetric_solver

    model = make_model(disc(1.0, 150), thickness=0.02, clamp=3)
    I, psi = 0.03, 20.0
    ends = {dt: end for dt, end in ((0.05, 25.0), (1.0, 60.0), (5.0, 200.0))}
    got = {dt: _kinetic_end(model, dt, end, I, psi, scheme) for dt, end in ends.items()}
    sched = Schedule.from_keyframes([{"time": 0.0, "intensity": 0.0, "psi": psi, "theta": 0.0},
                                     {"time": 1.0, "intensity": I, "psi": psi, "theta": 0.0}])
    static = {}
    for name, cls, make in (("state", StateShellProblem, make_unsymmetric_solver), ("energy", ShellProblem, make_solver)):
        p = cls(model, sched)
        factor = Factor(make("superlu", p.pattern), p.pattern)
        u = np.zeros(model.n_dofs)
        for t in np.linspace(0.1, 1.0, 10):
            r = solve(p, u, t, factor, options().newton)
            assert r.converged
            u = r.u
        static[name] = u
    ref = static["state"]
    scale = np.linalg.norm(ref)
    assert np.abs(ref).max() > 1e-2  # a bowl well off flat
    for dt, (u, change) in got.items():
        assert change < 1e-8 * np.abs(ref).max(), dt  # held until nothing changes
        assert np.linalg.norm(u - ref) <= 1e-8 * scale, dt
    assert np.linalg.norm(static["energy"] - ref) > 1e-4 * scale


def test_both_couplings_run_from_the_command_line_option(tmp_path):
    """``--set model.coupling=state`` runs the static path on the state coupling (a
    non-symmetric backend, growth rates in every step) and ``=energy`` as before."""
    from helpers import write_small_case

    from photoshell_cli.case import load_case
    from photoshell_cli.run import run_case

    path = write_small_case(tmp_path, nodes=200, step=0.01, end=0.03, psi=30.0)
    runs = {c: run_case(load_case(path, [f"model.coupling={c}"]), tmp_path / c) for c in ("energy", "state")}
    for c, s in runs.items():
        assert s["status"] == "complete"
        assert s["case"]["model"]["coupling"] == c
    st, en = runs["state"]["steps"], runs["energy"]["steps"]
    assert all(r["growth_rates"] and r["mechanical_negative"] == 0 and r["stable"] for r in st)
    assert all(r["growth_rates"] is None for r in en)
    # under the same light the two couplings' bowls differ (the energy coupling's torque)
    assert st[-1]["rim_height"] != pytest.approx(en[-1]["rim_height"], rel=1e-4)
    # every rate of a stable bowl decays, at most at the rate 1 / tau of an uncoupled mode
    assert all(-1.0 - 1e-6 <= g[0] < 0.0 for r in st for g in r["growth_rates"])


def test_a_state_coupled_run_resumes_to_the_same_numbers(tmp_path):
    """SIGTERM after step 2 of a state-coupled static run; --resume ends where an
    uninterrupted run ends, bitwise, growth rates included (state.npz keeps them: the
    next Arnoldi iteration starts from their modes)."""
    from helpers import SigtermAtStep, write_small_case

    from photoshell_cli.case import load_case
    from photoshell_cli.output.xdmf import read_series
    from photoshell_cli.run import run_case

    path = write_small_case(tmp_path, nodes=200, step=0.01, end=0.05, psi=30.0)
    case = load_case(path, ["model.coupling=state", "light.max_step=0.01"])
    full = run_case(case, tmp_path / "full")
    part = run_case(case, tmp_path / "part", reporter=SigtermAtStep(2))
    assert part["status"] == "interrupted" and [s["index"] for s in part["steps"]] == [0, 1, 2]
    done = run_case(case, tmp_path / "part", resume=True)
    assert done["status"] == full["status"] == "complete" and len(full["steps"]) == 6
    keys = ("time", "energy", "newton_iterations", "residual", "smallest_eigenvalues", "growth_rates",
            "mechanical_negative", "stable")
    assert [{k: s[k] for k in keys} for s in done["steps"]] == [{k: s[k] for k in keys} for s in full["steps"]]
    for ga, gb in zip(read_series(tmp_path / "full"), read_series(tmp_path / "part")):
        np.testing.assert_array_equal(ga["points"], gb["points"])


def test_a_pinned_sheet_feels_no_moment_and_keeps_its_orientation():
    """Pinned at one vertex without springs: at fixed kappa the force has no moment about
    the pin (``R^T F = 0`` at any state, to round-off), so the state problem holds three
    unknowns (its gauge) and Newton on the rest converges; every one of the full force's
    components then vanishes, the mechanical Hessian with the orientation held is positive
    definite, and the sheet has not turned toward the slanted light (the energy coupling's
    equilibrium has: its torque)."""
    from solvers.toys import options

    from photoshell_cli.shell.light import Schedule
    from photoshell_cli.shell.problem import ShellProblem, StateShellProblem
    from photoshell_cli.solvers.linear import Factor, make_solver
    from photoshell_cli.solvers.newton import solve
    from photoshell_cli.solvers.problem import hessian_matrix
    from photoshell_cli.solvers.unsymmetric import make_unsymmetric_solver

    model = make_model(disc(1.0, 150), thickness=0.02, clamp=1)
    sched = Schedule.from_keyframes([{"time": 0.0, "intensity": 0.0, "psi": 60.0, "theta": 0.0},
                                     {"time": 1.0, "intensity": 0.5, "psi": 60.0, "theta": 0.0}])
    p = StateShellProblem(model, sched)
    assert p.gauge is not None and len(p.gauge) == 3
    R = ShellProblem(model, sched).null_space(np.zeros(p.n), 0.0)
    u = _state(model)
    F = model.evaluate(u, sched.light(1.0), 1, frozen=True).gradient
    moment = ShellProblem(model, sched).null_space(u, 1.0).T @ F
    assert np.abs(moment).max() < 1e-10 * np.abs(F).max() * np.abs(R).max()
    factor = Factor(make_unsymmetric_solver("superlu", p.pattern), p.pattern)
    u = np.zeros(p.n)
    for t in np.linspace(0.1, 1.0, 10):
        r = solve(p, u, t, factor, options().newton)
        assert r.converged, (t, r.reason)
        u = r.u
    full = model.evaluate(u, sched.light(1.0), 1, frozen=True)
    assert np.abs(full.gradient).max() <= 1e-8 * np.abs(full.force_scale).max()
    assert np.abs(u).max() > 1e-2  # it bent
    np.testing.assert_allclose(u[p.gauge], 0.0, atol=1e-14)  # and kept its orientation
    vals = np.linalg.eigvalsh(hessian_matrix(p, p.mechanical_hessian(u, 1.0)).toarray())
    assert vals[0] > 0
    # the energy coupling's pinned sheet turns edge-on: its mean m . n far below the state's
    e = ShellProblem(model, sched)
    fe = Factor(make_solver("superlu", e.pattern), e.pattern)
    ue = np.zeros(p.n)
    for t in np.linspace(0.1, 1.0, 10):
        r = solve(e, e.improve(ue, t), t, fe, options().newton)
        ue = r.u
    mn = {k: abs(float(np.mean(model.face_normals(x) @ sched.light(1.0).direction))) for k, x in
          (("state", u), ("energy", ue))}
    assert mn["energy"] < 0.5 * mn["state"], mn


def test_a_hopf_records_mode_is_written_as_fields(tmp_path, monkeypatch):
    """A Hopf record's critical mode goes to modes.xdmf: one grid per record, at the state it
    was found at, its real and imaginary parts as vertex vectors (the largest 1), and the
    record names the grid (``mode_index``). No other run writes the file. (The record is
    planted at step 2: a shell's own Hopf point needs the oscillation issue's scenes.)"""
    from helpers import write_small_case

    from photoshell_cli.case import load_case
    from photoshell_cli.output.xdmf import read_series
    from photoshell_cli.run import run_case
    from photoshell_cli.solvers.continuation import events
    from photoshell_cli.solvers.records import Hopf

    path = write_small_case(tmp_path, nodes=200, step=0.01, end=0.03, psi=30.0)
    case = load_case(path, ["model.coupling=state", "light.max_step=0.01"])
    plain = run_case(case, tmp_path / "plain")
    assert not (tmp_path / "plain" / "modes.xdmf").exists()
    planted = {}

    def observe(self, obs, path):
        if obs.index != 2:
            return None
        rec = Hopf(time=obs.point.t, step=obs.index, direction="loss", frequency=2.0)
        n = len(obs.point.u)
        rec.mode = np.linspace(0, 1, n) + 1j * np.cos(np.arange(n))
        rec.state = obs.point.u
        planted.update(mode=rec.mode, state=rec.state)
        return events.Outcome(rec)

    monkeypatch.setattr(events.RateCrossing, "observe", observe)
    s = run_case(case, tmp_path / "hopf")
    assert s["status"] == plain["status"] == "complete"
    [h] = [b for b in s["bifurcations"] if b["kind"] == "hopf"]
    assert h["mode_index"] == 0
    [grid] = read_series(tmp_path / "hopf", name="modes")
    from photoshell_cli.case.units import model_data
    from photoshell_cli.case.load import Case
    from photoshell_cli.mesh.build import build_mesh
    from photoshell_cli.run import build_model

    c = Case(model_data(case.data), case.source)
    model = build_model(c, *build_mesh(c))
    re, im = model.displacement(planted["mode"].real), model.displacement(planted["mode"].imag)
    scale = max(np.linalg.norm(re, axis=1).max(), np.linalg.norm(im, axis=1).max())
    np.testing.assert_allclose(grid["point_data"]["mode_real"], re / scale, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(grid["point_data"]["mode_imag"], im / scale, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(grid["points"], model.vertices + model.displacement(planted["state"]), atol=1e-14)
