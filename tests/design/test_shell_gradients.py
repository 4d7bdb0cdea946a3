"""Exact gradients through a shell's equilibrium (shell/design.py, solvers/adjoint.py).

On a 300-vertex disc clamped at its centre, with a director that turns across it and a light
mask, under an oblique light (so ``m . n`` varies and the energy coupling's torque acts):

* the mixed derivative ``F_p`` (the bending kernels' derivative by ``K0``) against central
  differences of the force at a fixed state, no solves;
* the adjoint gradient of three objectives (the area-weighted distance to a target shape, the
  rim height and the mean ``m . n``) against central differences of the equilibrium, solved at ``p +- h e`` from the
  same start, for both variables and both couplings: relative error below 1e-6, falling like
  ``h^2``.
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers import observed_order

from photoshell_cli.mesh.generate import disc
from photoshell_cli.shell.boundary import nearest
from photoshell_cli.shell.design import (DIRECTOR, WEIGHT, MeanMDotN, RimHeight, ShapeDistance, ShellDesign,
                                         director_angles, director_frame, director_from_angles)
from photoshell_cli.shell.light import Schedule
from photoshell_cli.shell.model import ShellModel
from photoshell_cli.shell.problem import ShellProblem, StateShellProblem
from photoshell_cli.shell.shading import SmoothShadows
from photoshell_cli.solvers.adjoint import adjoint_gradient
from photoshell_cli.solvers.linear import Factor, make_solver
from photoshell_cli.solvers.newton import NewtonOptions, minimize, solve
from photoshell_cli.solvers.unsymmetric import make_unsymmetric_solver

COUPLINGS = {"energy": ShellProblem, "state": StateShellProblem}
#: Newton to round-off: the central differences divide the equilibrium's error by 2 h.
NEWTON = NewtonOptions(tolerance=1e-13, max_iterations=60, line_search=True, reuse="exact", valley_walks=0)
#: The steps of the central differences (radians of director angle, or of weight), along a
#: direction of rms 1 over the faces.
STEPS = np.array([2e-3, 1e-3, 5e-4, 2.5e-4])
#: The gradient's relative error at the smallest step must be below this.
EXACT = 1e-6
SCHEDULE = Schedule.from_keyframes([{"time": 0.0, "intensity": 0.4, "psi": 30.0, "theta": 20.0}])


def _model(bending="midedge_average", nodes=300, clamp=5):
    X, T = disc(1.0, nodes)
    clamped = np.zeros(len(X), bool)
    clamped[nearest(X, [0.0, 0.0], clamp)] = True
    c = X[T].mean(axis=1)
    a = 0.5 + 0.8 * c[:, 0]
    director = np.stack([np.cos(a), np.sin(a), np.zeros(len(a))], 1)
    return ShellModel(X, T, 0.02, 1.0, 0.4, clamped, director=director, threads=1, bending=bending)


@pytest.fixture(scope="module")
def model():
    return _model()


def _design(model, coupling, **kw):
    design = ShellDesign(COUPLINGS[coupling](model, SCHEDULE, **kw))
    p = design.initial()
    p[design.slice(WEIGHT)] = 0.6 + 0.3 * np.random.default_rng(2).random(design.n_faces)
    return design, p


def _factor(problem):
    make = make_solver if problem.potential else make_unsymmetric_solver
    return Factor(make("auto", problem.pattern), problem.pattern)


def _equilibrium(problem, u0):
    factor = _factor(problem)
    run = minimize if problem.potential else solve
    r = run(problem, u0, 0.0, factor, NEWTON)
    assert r.converged, r.reason
    return r, factor


def _direction(design, variable, seed):
    """A random direction of ``variable`` alone, rms 1 over the faces."""
    v = np.zeros(design.m)
    part = np.random.default_rng(seed).normal(size=design.n_faces)
    v[design.slice(variable)] = part / np.sqrt(np.mean(part**2))
    return v


def _curled(model):
    """A smooth curled state far from flat."""
    X = model.vertices[model.free_vertices]
    r2 = (X[:, :2] ** 2).sum(axis=1)
    U = np.stack([-0.05 * X[:, 0] * r2, -0.03 * X[:, 1] * r2, 0.3 * r2 + 0.1 * X[:, 0] * X[:, 1]], 1)
    u = U.ravel()
    if model.n_dofs > u.size:   # mid-edge angles: small, not zero
        u = np.concatenate([u, 0.01 * np.sin(np.arange(model.n_dofs - u.size))])
    return u


# -- the variables ------------------------------------------------------------------------
def test_director_angles_round_trip_and_the_initial_design_is_the_base_problem(model):
    frame = director_frame(model.vertices, model.triangles)
    angles = director_angles(frame, model.director)
    np.testing.assert_allclose(director_from_angles(frame, angles), model.director, atol=1e-14)
    design = ShellDesign(ShellProblem(model, SCHEDULE))
    u = _curled(model)
    base = ShellProblem(model, SCHEDULE).evaluate(u, 0.0, 2)
    at = design.problem(design.initial()).evaluate(u, 0.0, 2)
    np.testing.assert_allclose(at.gradient, base.gradient, rtol=0, atol=1e-14 * np.abs(base.gradient).max())
    np.testing.assert_allclose(at.hessian, base.hessian, rtol=0, atol=1e-12 * np.abs(base.hessian).max())


def test_with_director_is_the_model_built_with_that_director(model):
    rng = np.random.default_rng(5)
    a = rng.uniform(0, np.pi, len(model.triangles))
    d = np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], 1)
    fresh = ShellModel(model.vertices, model.triangles, model.thickness, model.young, model.poisson, model.clamped,
                       director=d, threads=1)
    moved = model.with_director(d)
    np.testing.assert_array_equal(moved.rest.K0, fresh.rest.K0)
    u = _curled(model)
    light = SCHEDULE.light(0.0)
    np.testing.assert_array_equal(moved.evaluate(u, light, 1).gradient, fresh.evaluate(u, light, 1).gradient)
    assert model.rest.K0 is not moved.rest.K0 and model.director is not moved.director


def test_the_design_refuses_what_it_cannot_differentiate(model):
    iso = ShellModel(model.vertices, model.triangles, 0.02, 1.0, 0.4, model.clamped, threads=1)
    with pytest.raises(ValueError, match="nematic"):
        ShellDesign(ShellProblem(iso, SCHEDULE), (DIRECTOR,))
    with pytest.raises(ValueError, match="distinct names"):
        ShellDesign(ShellProblem(model, SCHEDULE), ("shape",))
    ShellDesign(ShellProblem(iso, SCHEDULE), (WEIGHT,))   # a mask on an isotropic sheet is fine


# -- the mixed derivative F_p ----------------------------------------------------------------
@pytest.mark.parametrize("bending", ["midedge_average", "midedge_angle"])
@pytest.mark.parametrize("coupling", ["energy", "state"])
@pytest.mark.parametrize("variable", [DIRECTOR, WEIGHT])
def test_the_mixed_derivative_is_the_forces_central_difference(model, bending, coupling, variable):
    m = model if bending == "midedge_average" else _model(bending)
    design, p = _design(m, coupling)
    problem = design.problem(p)
    u = _curled(m)
    v = _direction(design, variable, 11)
    exact = problem.parameter_jacobian(u, 0.0, v)
    errors = []
    for h in STEPS:
        fp = design.problem(p + h * v).evaluate(u, 0.0, 1).gradient
        fm = design.problem(p - h * v).evaluate(u, 0.0, 1).gradient
        errors.append(np.linalg.norm((fp - fm) / (2 * h) - exact) / np.linalg.norm(exact))
    errors = np.array(errors)
    assert errors[-1] < EXACT, errors
    _falls_like_h2(errors, "F_p")   # the director's; the force is polynomial in the weight (exact)
    # the adjoint product is the transpose of the forward one
    lam = np.random.default_rng(4).normal(size=problem.n)
    assert abs(problem.parameter_jacobian_T(u, 0.0, lam) @ v - lam @ exact) <= 1e-12 * np.abs(lam) @ np.abs(exact)


def test_the_mixed_derivative_under_smooth_shadows_carries_the_visibility(model):
    """The state coupling with a shade: ``c_f = w_f v_f I (m . n_f)``, ``v`` held with the
    state; the oblique light on the curled sheet leaves faces in the penumbra."""
    shadows = SmoothShadows(model, 2.0)
    design, p = _design(model, "state", shadows=shadows)
    problem = design.problem(p)
    u = 3.0 * _curled(model)
    light = problem.light(0.0)
    vis = shadows.visibility(u, light)
    assert len(vis.penumbra) > 0 and np.min(vis.v) < 0.5
    for variable in (DIRECTOR, WEIGHT):
        v = _direction(design, variable, 12)
        exact = problem.parameter_jacobian(u, 0.0, v)
        h = STEPS[-1]
        fp = design.problem(p + h * v).evaluate(u, 0.0, 1).gradient
        fm = design.problem(p - h * v).evaluate(u, 0.0, 1).gradient
        assert np.linalg.norm((fp - fm) / (2 * h) - exact) < EXACT * np.linalg.norm(exact)


def test_without_light_nothing_depends_on_the_design(model):
    dark = Schedule.from_keyframes([{"time": 0.0, "intensity": 0.0, "psi": 0.0, "theta": 0.0}])
    design = ShellDesign(ShellProblem(model, dark))
    problem = design.problem(design.initial())
    assert not np.any(problem.parameter_jacobian_T(_curled(model), 0.0, np.ones(problem.n)))


# -- the adjoint gradient ---------------------------------------------------------------------
#: The scenes of the gradient test: the clamped disc under each coupling, and the disc pinned
#: at its centre without springs under the state coupling (its orientation held by the
#: problem's gauge: three unknowns whose rows are no equations).
SCENES = {"energy": ("energy", 5), "state": ("state", 5), "state-pinned": ("state", 1)}


@pytest.fixture(scope="module")
def equilibria(model):
    """Per scene: the model, the design, its values, the equilibrium and its factorisation."""
    out = {}
    for scene, (coupling, clamp) in SCENES.items():
        m = model if clamp == 5 else _model(clamp=clamp)
        design, p = _design(m, coupling)
        problem = design.problem(p)
        assert (getattr(problem, "gauge", None) is not None) == (clamp == 1)
        r, factor = _equilibrium(problem, np.zeros(problem.n))
        out[scene] = m, design, p, problem, r, factor
    return out


def _objectives(problem, model):
    X = model.vertices
    target = X + np.stack([np.zeros(len(X)), np.zeros(len(X)), 0.15 * (X[:, 0] ** 2 - X[:, 1] ** 2)], 1)
    return {"shape": ShapeDistance(problem, target), "rim": RimHeight(problem), "m.n": MeanMDotN(problem)}


def _face_direction(design, variable, face):
    e = np.zeros(design.m)
    e[design.slice(variable).start + face] = 1.0
    return e


@pytest.mark.parametrize("scene", list(SCENES))
@pytest.mark.parametrize("variable", [DIRECTOR, WEIGHT])
def test_the_adjoint_gradient_is_the_central_difference_of_the_equilibrium(equilibria, scene, variable):
    model, design, p, problem, r, factor = equilibria[scene]
    objectives = _objectives(problem, model)
    grads = {}
    for name, obj in objectives.items():
        out = adjoint_gradient(problem, r.u, 0.0, obj, factor,
                               evaluation=r.evaluation if r.hessian_fresh else None)
        assert out.factorizations == 0 and out.solves <= 3
        grads[name] = out.gradient
    # one face near the rim, one near the clamp, and every face at once
    rim_face = int(np.argmax(np.linalg.norm(model.vertices[model.triangles].mean(axis=1), axis=1)))
    directions = {"rim face": _face_direction(design, variable, rim_face),
                  "inner face": _face_direction(design, variable, 40),
                  "all faces": _direction(design, variable, 21)}
    for label, v in directions.items():
        errors = {name: [] for name in objectives}
        for h in STEPS:
            values = []
            for sign in (1.0, -1.0):
                at = design.problem(p + sign * h * v)
                ra, _ = _equilibrium(at, r.u)
                values.append({name: obj.evaluate(ra.u, 0.0).value for name, obj in _objectives(at, model).items()})
            for name in objectives:
                fd = (values[0][name] - values[1][name]) / (2 * h)
                exact = grads[name] @ v
                errors[name].append(abs(fd - exact) / abs(exact))
        for name, e in errors.items():
            e = np.array(e)
            assert e[-1] < EXACT, (label, name, e)
            _falls_like_h2(e, (label, name))


#: Relative errors below this are the equilibria's round-off over 2 h, not the difference's
#: truncation: the order is fitted above it.
NOISE = 1e-7


def _falls_like_h2(errors, label):
    """The central difference's error falls like h^2 where it is above the noise."""
    above = errors > NOISE
    if above.sum() >= 2:
        assert abs(observed_order(STEPS[above], errors[above]) - 2.0) < 0.15, (label, errors)


@pytest.mark.parametrize("coupling", ["energy", "state"])
def test_the_path_followers_factorisation_serves_the_adjoint_in_one_solve(model, coupling):
    """The follower holds the exact Jacobian of its last equilibrium (labelled ``("state",
    t)``): the gradient there is one solve, and the same as on a factorisation of its own."""
    from photoshell_cli.case.load import Case, apply_overrides, validate
    from photoshell_cli.run import path_options
    from photoshell_cli.solvers.continuation.follower import Follower

    keyframes = [{"time": 0.0, "intensity": 0.0, "psi": 30.0, "theta": 20.0},
                 {"time": 0.4, "intensity": 0.4, "psi": 30.0, "theta": 20.0}]
    schedule = Schedule.from_keyframes(keyframes)
    design = ShellDesign(COUPLINGS[coupling](model, schedule))
    p = design.initial()
    p[design.slice(WEIGHT)] = 0.6 + 0.3 * np.random.default_rng(2).random(design.n_faces)
    problem = design.problem(p)
    case = Case(validate(apply_overrides({"light": {"keyframes": keyframes}}, ("light.step=0.1",))), "<test>")
    make = make_solver if problem.potential else make_unsymmetric_solver
    extra = {} if problem.potential else {"mechanical_solver": make_solver("auto", problem.pattern)}
    follower = Follower(problem, make("auto", problem.pattern), path_options(case), start=0.0, end=0.4,
                        landings=schedule.times, **extra)
    assert follower.run(np.zeros(problem.n), 0.0, 0, lambda *a, **k: None) == "complete"
    here = follower.state.here
    key = ("state", here.t)
    assert here.t == 0.4 and follower.factor.holds(key)
    count = follower.factor.count
    objective = _objectives(problem, model)["shape"]
    out = adjoint_gradient(problem, here.u, here.t, objective, follower.factor, key=key)
    assert out.solves == 1 and out.factorizations == 0 and follower.factor.count == count
    own = adjoint_gradient(problem, here.u, here.t, objective, _factor(problem))
    assert own.factorizations == 1
    np.testing.assert_allclose(out.gradient, own.gradient, rtol=0, atol=1e-9 * np.abs(own.gradient).max())


def test_the_observable_objectives_are_the_summarys_numbers(model):
    from photoshell_cli.shell.observables import step_observables

    problem = ShellProblem(model, SCHEDULE)
    u = _curled(model)
    light = SCHEDULE.light(0.0)
    summary = step_observables(model, u, model.fields(u, light), light)
    assert RimHeight(problem).evaluate(u, 0.0).value == pytest.approx(summary["rim_height"], rel=1e-14)
    assert MeanMDotN(problem).evaluate(u, 0.0).value == pytest.approx(summary["mean_m_dot_n"], rel=1e-14)
