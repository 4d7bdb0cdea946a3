"""Shell problems for the solver tests: a small disc under a fixed or ramped light."""

from __future__ import annotations

import numpy as np

from helpers import make_model


def problem(model, intensity=0.0, psi=0.0, theta=0.0, end=None):
    """The :class:`ShellProblem` of ``model`` under a constant light (``end`` None) or a
    ramp from 0 at t = 0 to ``intensity`` at ``t = end``."""
    from photoshell_cli.shell.light import Schedule
    from photoshell_cli.shell.problem import ShellProblem

    if end is None:
        kf = [dict(time=0.0, intensity=intensity, psi=psi, theta=theta)]
    else:
        kf = [dict(time=0.0, intensity=0.0, psi=psi, theta=theta), dict(time=end, intensity=intensity, psi=psi,
                                                                         theta=theta)]
    return ShellProblem(model, Schedule.from_keyframes(kf))


def factor(problem_, backend="superlu"):
    from photoshell_cli.solvers.linear import make_solver
    from photoshell_cli.solvers.linear import Factor

    return Factor(make_solver(backend, problem_.pattern), problem_.pattern)


def options(**kw):
    from photoshell_cli.solvers.newton import NewtonOptions

    base = dict(tolerance=1e-10, max_iterations=60, line_search=True, reuse="exact", valley_walks=8)
    base.update(kw)
    return NewtonOptions(**base)


def curled(mesh, intensity, psi=0.0, thickness=0.01, clamp=5, steps=10):
    """``(model, problem, u, factor)``: the disc minimised at ``intensity`` after a short ramp."""
    from photoshell_cli.solvers.newton import minimize

    model = make_model(mesh, thickness=thickness, clamp=clamp)
    p = problem(model, intensity, psi, end=1.0)
    f = factor(p)
    u = np.zeros(model.n_dofs)
    for t in np.linspace(1.0 / steps, 1.0, steps):
        r = minimize(p, u, t, f, options())
        assert r.converged, r.reason
        u = r.u
    return model, p, u, f
