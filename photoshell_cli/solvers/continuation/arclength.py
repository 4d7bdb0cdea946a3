"""Pseudo-arclength continuation (Keller 1977): the corrector of a step along the curve
``g(u, t) = 0`` where ``t`` itself may turn back (a fold).

Unknowns ``(u, t)``; the arclength ``ds^2 = du^T M du + w^2 dt^2``; a tangent
predictor (or the Hermite cubic through the last two points); Newton on
``g = 0`` and the plane through the predictor normal to the tangent, the
bordered system solved on the factorised Hessian
(:func:`..linear.bordered_solve`).
"""

from __future__ import annotations

import math
import time as _time

import numpy as np

from ..linear import bordered_solve
from ..problem import hessian_matrix
from .point import hermite
from .state import ArcResult

#: Halvings of an arclength step whose corrector failed.
ARCLENGTH_CUTS = 8
#: Corrector iterations of one arclength step (at most ``solver.max_iterations``): from the
#: tangent predictor it converges in a few; one that needs more is cut, not iterated on.
ARCLENGTH_ITERATIONS = 8
#: An arclength corrector that converges farther than this times the step from its predictor
#: has jumped to another branch of the curve (near a fold two branches lie close): the step
#: is cut. The predictor's own error is of higher order in the step.
ARCLENGTH_DRIFT = 0.5


def arc_tangent(z, w, mass, previous=None):
    """Unit tangent ``(tau_u, tau_t)`` in the metric ``du^T M du + w^2 dt^2`` along
    ``(z, 1)``, signed to continue ``previous`` (or toward increasing ``t``)."""
    norm = math.sqrt(float(z @ (mass * z)) + w * w)
    tu, tt = z / norm, 1.0 / norm
    if previous is not None:
        pu, pt = previous
        if float(tu @ (mass * pu)) + w * w * tt * pt < 0.0:
            tu, tt = -tu, -tt
    return tu, tt


def correct(corrector, u0, t0, tau, w, ds, back=None):
    """Pseudo-arclength corrector from the predictor ``(u0, t0) + ds tau``, or, with
    ``back = (u_b, t_b, tau_b, h)`` (the point before, its tangent and the arclength
    between the two), the Hermite cubic through both points and tangents.

    Newton on ``g(u, t) = 0`` and ``(M tau_u).(u - u_p) + w^2 tau_t (t - t_p) = 0``.
    Returns ``(u, t, result-like, converged)``."""
    problem, o, factor = corrector.problem, corrector.options, corrector.factor
    mass = problem.mass
    tu, tt = tau
    c = mass * tu
    d = w * w * tt
    u = u0 + ds * tu
    t = t0 + ds * tt
    if back is not None:
        ub, tb, (bu, bt), h = back
        sig = 1.0 + ds / h
        u = hermite(sig, h, ub, bu, u0, tu)
        t = hermite(sig, h, tb, bt, t0, tt)
        # the corrector's plane goes through this predictor, normal to the last tangent
    u_pred, t_pred = u, t
    iterations = 0
    budget = min(o.newton.max_iterations, ARCLENGTH_ITERATIONS)
    ev = problem.evaluate(u, t, 2)
    res = ev.residual
    t_start = _time.perf_counter()
    weight = math.sqrt(float(np.mean(mass)))
    while True:
        if res <= o.newton.tolerance and iterations > 0:
            break
        if iterations >= budget or not np.isfinite(res):
            return u, t, ArcResult(u, ev, iterations, res, False, "no convergence"), False
        if ev.hessian is None:
            ev = problem.evaluate(u, t, 2)
        try:
            factor.exact(ev.hessian, key=("arc", t))
        except (FloatingPointError, RuntimeError) as exc:
            return u, t, ArcResult(u, ev, iterations, res, False, str(exc)), False
        gt = problem.load_derivative(u, t)
        H = []

        def matvec(x, ev=ev, H=H):
            if not H:
                H.append(hessian_matrix(problem, ev.hessian))
            return H[0] @ x

        du, dtt = bordered_solve(factor, matvec, gt, c, d, -ev.gradient, 0.0,
                                 scale=float(np.linalg.norm(ev.gradient)) or 1.0, weight=weight)
        alpha = 1.0
        for _ in range(ARCLENGTH_CUTS):  # trials without their Hessian: only the accepted one needs it
            ev_t = problem.evaluate(u + alpha * du, t + alpha * dtt, 1)
            if np.isfinite(ev_t.energy) and (ev_t.residual < res or ev_t.residual <= o.newton.tolerance):
                break
            alpha *= 0.5
        else:
            return u, t, ArcResult(u, ev, iterations, res, False, "no damped step lowers the residual"), False
        u, t, ev = u + alpha * du, t + alpha * dtt, ev_t
        res = ev.residual
        iterations += 1
    drift = math.sqrt(float((u - u_pred) @ (mass * (u - u_pred))) + (w * (t - t_pred)) ** 2)
    if drift > ARCLENGTH_DRIFT * abs(ds):
        # converged, but far from the predictor: on another branch of the curve
        return u, t, ArcResult(u, ev, iterations, res, False, "left the curve"), False
    if ev.hessian is None:  # the converged state's Hessian: its stability and tangent
        ev = problem.evaluate(u, t, 2)
    corrector.accounts.add("assembly", _time.perf_counter() - t_start)
    return u, t, ArcResult(u, ev, iterations, res, True, ""), True
