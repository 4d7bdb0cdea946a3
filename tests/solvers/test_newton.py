"""Newton and load stepping on small problems with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from helpers import make_model


def _solver(model):
    from photoshell_cli.solvers.linear import make_solver

    pattern = model.hessian_matrix(np.ones(len(model.pattern.indices)))
    return make_solver("auto", pattern), model.pattern.diagonal


def _factor(model):
    from photoshell_cli.solvers.newton import HessianFactor

    return HessianFactor(*_solver(model))


def test_small_intensity_gives_a_bowl(small_disc):
    """Below the critical intensity the minimiser is the bowl H = I Id (MODEL.md)."""
    from photoshell_cli.solvers.newton import minimize

    model = make_model(small_disc, thickness=0.03, clamp=5)
    factor = _factor(model)
    intensity = 0.01
    model.set_light(intensity, 0.0, 0.0)
    res = minimize(model, np.zeros(model.n_dofs), factor, tolerance=1e-10)
    assert res.converged and res.residual <= 1e-10
    f = model.fields(res.u)
    interior = np.all(model.stencil[:, 3:] >= 0, axis=1)
    k = f["principal_curvatures"][interior]
    w = model.area[interior]
    H = np.average(f["mean_curvature"][interior], weights=w)
    assert abs(H / intensity - 1) < 0.02
    # per-triangle principal curvatures of the mid-edge scheme scatter by ~6 %
    # on this 300-vertex mesh; their means bracket I closely
    assert 0.92 < np.average(k[:, 1], weights=w) / intensity <= 1.0
    assert 1.0 <= np.average(k[:, 0], weights=w) / intensity < 1.08
    # edges rise toward the light source (+z): a bowl curving toward the light
    U = model.displacement(res.u)
    rim = np.hypot(model.vertices[:, 0], model.vertices[:, 1]) > 0.99
    assert np.all(U[rim, 2] > 0)
    # the minimiser is stable: the exact Hessian there is positive definite
    factor.factorize(model.evaluate(res.u, order=2).hessian)
    assert factor.negative_pivots == 0 and factor.tau == 0.0


def test_newton_converges_quadratically(small_disc):
    from photoshell_cli.solvers.newton import minimize

    model = make_model(small_disc, thickness=0.01, clamp=5)
    model.set_light(0.1, 0.0, 0.0)
    res = minimize(model, np.zeros(model.n_dofs), _factor(model), tolerance=1e-12, max_iterations=60,
                   reuse=False)
    assert res.converged
    r = [h[2] for h in res.history]
    assert r[-1] <= 1e-12
    # in the asymptotic range (above the round-off floor ~1e-13) each residual is
    # at most a constant times the previous one squared
    pairs = [(a, b) for a, b in zip(r, r[1:]) if a < 1e-3 and b > 1e-13]
    assert pairs, r
    assert all(b <= 1000 * a**2 for a, b in pairs), r


def test_chord_iterations_reach_the_same_equilibrium(small_disc):
    """Reusing factorisations changes the path of the iteration, not its limit."""
    from photoshell_cli.solvers.newton import minimize

    model = make_model(small_disc, thickness=0.01, clamp=5)
    model.set_light(0.05, 20.0, 0.0)
    full = minimize(model, np.zeros(model.n_dofs), _factor(model), tolerance=1e-11, reuse=False,
                    max_iterations=80)
    chord = minimize(model, np.zeros(model.n_dofs), _factor(model), tolerance=1e-11, reuse=True,
                     max_iterations=80)
    assert full.converged and chord.converged
    assert chord.factorizations < full.factorizations
    assert np.max(np.abs(chord.u - full.u)) < 1e-8 * np.max(np.abs(full.u))


def test_load_stepping_cuts_and_reports(small_disc):
    """A jump of the intensity in one step is cut and still reaches the end."""
    from photoshell_cli.solvers.continuation import LoadStepper, Schedule, StepControl

    model = make_model(small_disc, thickness=0.01, clamp=5)
    solver, diag = _solver(model)
    sch = Schedule.from_keyframes([dict(time=0, intensity=0, psi=0, theta=0),
                                   dict(time=1, intensity=0.2, psi=30, theta=0)])
    ctl = StepControl(step=1.0, max_step=1.0, max_iterations=10)
    recs = []
    st = LoadStepper(model, solver, diag, sch, ctl)
    u = st.initial(np.zeros(model.n_dofs), lambda r, u: recs.append(r))
    status = st.run(u, 0.0, 0, lambda r, u: recs.append(r))
    assert status == "complete"
    assert recs[-1].time == pytest.approx(1.0) and recs[-1].intensity == pytest.approx(0.2)
    assert sum(r.step_cuts for r in recs) >= 1
    assert all(r.residual <= ctl.tolerance for r in recs)
    assert [r.index for r in recs] == list(range(len(recs)))


def test_convergence_error_names_the_step(small_disc):
    from photoshell_cli.errors import ConvergenceError
    from photoshell_cli.solvers.continuation import LoadStepper, Schedule, StepControl

    model = make_model(small_disc, thickness=0.003, clamp=5)
    solver, diag = _solver(model)
    sch = Schedule.from_keyframes([dict(time=0, intensity=0, psi=0, theta=0),
                                   dict(time=1, intensity=1.0, psi=0, theta=0)])
    ctl = StepControl(step=1.0, max_step=1.0, max_iterations=1, max_cuts=2)
    st = LoadStepper(model, solver, diag, sch, ctl)
    with pytest.raises(ConvergenceError, match=r"step 1 .*after 2 step cuts"):
        st.run(np.zeros(model.n_dofs), 0.0, 0, lambda r, u: None)
