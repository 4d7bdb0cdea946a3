"""Exact gradients of a static objective through an equilibrium, by the adjoint.

An equilibrium ``u*(p)`` solves ``F(u, p) = 0`` (``F`` the energy's gradient of a potential
problem, or a non-potential problem's residual) at a load ``t``; an objective ``g(u, p)`` is
measured there. Its total derivative by the ``m`` parameters ``p`` is

    ``dg/dp = g_p - lambda^T F_p``,   ``J^T lambda = g_u``,   ``J = dF/du`` at ``u*``

(the implicit function theorem, ``du*/dp = -J^-1 F_p``, with the solve moved onto ``g_u``:
one linear solve whatever ``m``; Tortorelli & Michaleris, "Design sensitivity analysis:
overview and review", Inverse Problems in Engineering 1 (1994) 71; Giles & Pierce, Flow,
Turbulence and Combustion 65 (2000) 393). ``J`` is the Hessian ``H`` of a potential problem
(symmetric: ``J^T = H``), else the non-symmetric Jacobian, with its part outside the pattern
``U V^T`` (:class:`~.problem.Evaluation` ``low_rank``) transposed to ``V U^T``. The
``(n, m)`` matrix ``F_p`` is never formed: the problem gives ``F_p^T lambda``
(:class:`~.problem.DesignProblem`).

**No new factorisation.** The adjoint system is solved on the factorisation the caller
holds (:class:`~.linear.Factor`). When it is labelled ``key`` (the path follower's
``("state", t)``, the Jacobian at ``u*`` itself), that is one solve. Otherwise the matrix it
holds is taken as a near one (Newton's last factorisation is of the iterate before the
converged state; a shifted Hessian): it preconditions iterative refinement against the
exact ``J(u*)``, ``lambda += K^-T (g_u - J^T lambda)``, a solve and a product per sweep,
until the residual is below ``tolerance`` of ``g_u``'s (or stops falling at round-off,
:data:`ADJOINT_ROUNDOFF`). Only when the sweeps stall above round-off (or nothing is held)
is ``J(u*)`` factorised, and counted (the factor is then left holding it, labelled ``key``).

Nothing here knows what the unknowns or the parameters are.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from .problem import hessian_matrix

#: The adjoint residual ``||g_u - J^T lambda||`` aimed at, relative to ``||g_u||``.
ADJOINT_TOLERANCE = 1e-10
#: A refinement that stops gaining (a sweep cuts the residual by less than ``SWEEP_RATE``)
#: below this residual is at the factorisation's round-off (a shell's Hessian is ill
#: conditioned: PARDISO's solves stalled at 7e-11 on a 200-vertex disc's): accepted. Above it, the held
#: matrix is too far from ``J``, which is then factorised; and if ``J``'s own factorisation
#: stalls above it the solve fails.
ADJOINT_ROUNDOFF = 1e-8
#: Refinement sweeps on one factorisation at most.
MAX_SWEEPS = 8
#: A sweep that cuts the residual by less than this factor has stopped gaining.
SWEEP_RATE = 0.5


class ObjectiveValue(NamedTuple):
    """An objective at a state: its ``value``, ``state_gradient`` ``g_u`` (n,) and
    ``parameter_gradient`` ``g_p`` (m,), or None where it does not depend on ``p``."""

    value: float
    state_gradient: np.ndarray
    parameter_gradient: np.ndarray | None = None


@dataclass
class AdjointResult:
    """The gradient of an objective at an equilibrium, and what it cost.

    ``solves`` counts the solves with a factorisation, ``factorizations`` the matrices
    factorised for it (0 on a held one), ``residual`` the adjoint system's final relative
    residual; ``timings`` the wall time (s) of its phases: ``assembly`` (``J`` at ``u*``,
    when no evaluation was handed in), ``solve``, ``factorization`` and ``mixed`` (the
    product ``F_p^T lambda``)."""

    value: float
    gradient: np.ndarray
    adjoint: np.ndarray
    solves: int = 0
    factorizations: int = 0
    residual: float = 0.0
    timings: dict = field(default_factory=dict)

    @property
    def seconds(self) -> float:
        return float(sum(self.timings.values()))


def transpose_product(problem, evaluation):
    """``x -> J^T x`` of ``problem``'s Jacobian in ``evaluation`` (its Hessian data and
    ``low_rank`` part)."""
    A = hessian_matrix(problem, evaluation.hessian)
    At = A if getattr(problem, "potential", True) else A.T.tocsr()
    low = evaluation.low_rank

    def product(x):
        y = At @ x
        if low is not None:
            U, V = low
            y = y + np.asarray(V) @ (np.asarray(U).T @ x)
        return y

    return product


def adjoint_solve(problem, evaluation, rhs, factor, *, key=None, tolerance=ADJOINT_TOLERANCE,
                  max_sweeps=MAX_SWEEPS, timings=None, roundoff=ADJOINT_ROUNDOFF):
    """``lambda`` with ``J^T lambda = rhs`` (module doc), ``J`` in ``evaluation`` at the
    equilibrium; returns ``(lambda, solves, factorizations, residual)``. Raises
    FloatingPointError when even ``J``'s own factorisation leaves a residual above
    ``roundoff`` (default ``ADJOINT_ROUNDOFF``)."""
    timings = {} if timings is None else timings
    transpose = not getattr(problem, "potential", True)
    product = transpose_product(problem, evaluation)
    scale = float(np.linalg.norm(rhs))
    if scale == 0.0:
        return np.zeros_like(rhs), 0, 0, 0.0
    solves = 0

    def refine(lam):
        """Sweeps on whatever ``factor`` holds, from ``lam``: ``(lambda, residual, stalled)``."""
        nonlocal solves
        r = rhs - product(lam)
        res = float(np.linalg.norm(r)) / scale
        for _ in range(max_sweeps):
            if res <= tolerance:
                break
            t0 = time.perf_counter()
            step = factor.solve(r, transpose=True) if transpose else factor.solve(r)
            timings["solve"] = timings.get("solve", 0.0) + time.perf_counter() - t0
            solves += 1
            if not np.all(np.isfinite(step)):
                return lam, res, True
            trial = lam + step
            r_trial = rhs - product(trial)
            res_trial = float(np.linalg.norm(r_trial)) / scale
            gained = res_trial <= SWEEP_RATE * res
            if res_trial < res:
                lam, r, res = trial, r_trial, res_trial
            if not gained:
                return lam, res, True
        return lam, res, res > tolerance

    lam = np.zeros_like(rhs)
    res = np.inf
    try:
        lam, res, _ = refine(lam)
    except RuntimeError:   # nothing factorised yet
        pass
    if res <= roundoff:
        return lam, solves, 0, res
    t0 = time.perf_counter()
    factor.exact(evaluation.hessian, key=key, low_rank=evaluation.low_rank)
    timings["factorization"] = timings.get("factorization", 0.0) + time.perf_counter() - t0
    lam, res, _ = refine(lam if np.isfinite(res) and res < 1.0 else np.zeros_like(rhs))
    if res > roundoff:
        raise FloatingPointError(f"the adjoint solve did not converge (residual {res:.3g})")
    return lam, solves, 1, res


def adjoint_gradient(problem, u, t, objective, factor, *, key=None, evaluation=None,
                     tolerance=ADJOINT_TOLERANCE) -> AdjointResult:
    """``dg/dp`` of ``objective`` at the equilibrium ``u`` of ``problem`` (a
    :class:`~.problem.DesignProblem` at its ``parameters``) under the load ``t``.

    ``objective.evaluate(u, t, p)`` gives an :class:`ObjectiveValue`. ``factor`` holds the
    equilibrium's factorisation, labelled ``key`` (module doc); ``evaluation`` is the
    problem's order-2 evaluation at ``u`` when the caller has it (a Newton result's
    ``evaluation`` with its Hessian fresh), else it is assembled here."""
    timings = {"assembly": 0.0, "solve": 0.0, "factorization": 0.0, "mixed": 0.0}
    p = np.asarray(problem.parameters, dtype=float)
    obj = objective.evaluate(u, t, p)
    ev = evaluation
    if ev is None or ev.hessian is None:
        t0 = time.perf_counter()
        ev = problem.evaluate(u, t, 2)
        timings["assembly"] = time.perf_counter() - t0
    lam, solves, factorizations, res = adjoint_solve(problem, ev, np.asarray(obj.state_gradient, float), factor,
                                                     key=key, tolerance=tolerance, timings=timings)
    t0 = time.perf_counter()
    gradient = -np.asarray(problem.parameter_jacobian_T(u, t, lam), dtype=float)
    if obj.parameter_gradient is not None:
        gradient = gradient + np.asarray(obj.parameter_gradient, dtype=float)
    timings["mixed"] = time.perf_counter() - t0
    return AdjointResult(float(obj.value), gradient, lam, solves, factorizations, res, timings)
