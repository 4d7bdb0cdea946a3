"""Newton's method with a shifted Hessian and a backtracking line search.

Algorithm (Nocedal & Wright, *Numerical Optimization*, 2nd ed., Alg. 3.3 and
3.1): at each iterate the exact Hessian ``H`` is factorised; if the
factorisation reports negative (or zero) pivots, ``H + tau I`` is factorised
instead with ``tau`` grown tenfold from a fraction of the mean diagonal until
it is positive definite. The step ``dx = -(H + tau I)^-1 g`` is then a descent
direction, and a backtracking (Armijo) line search on the energy keeps every
iterate admissible (an inverted triangle has infinite energy).

Convergence is scale-free: the residual is ``||g|| / ||f||``, ``f`` the sum
of the magnitudes of every element's contribution to each unknown (the
"internal force" scale). Energies of thin shells are ~1e-13, so no absolute
tolerance would be right for every case. The same energies make the Armijo
test meaningless once the energy change is at round-off level; a step is then
accepted when it reduces the residual instead.

The solver never writes files: it returns a :class:`NewtonResult`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from .linear import NotPositiveDefinite

#: Armijo sufficient-decrease constant.
ARMIJO_C = 1e-4
#: Backtracking halvings before the line search gives up.
MAX_BACKTRACKS = 30
#: First Hessian shift, relative to the mean |diagonal| of the Hessian.
SHIFT_START = 1e-6
#: Largest relative shift tried before giving up on a factorisation.
SHIFT_MAX = 1e6
#: Energy differences below this (relative to the energy scale) are round-off.
ENERGY_ROUNDOFF = 1e-11


@dataclass
class NewtonResult:
    u: np.ndarray
    converged: bool
    iterations: int
    residual: float
    energy: float
    reason: str = ""
    shifted_iterations: int = 0
    negative_pivots: int | None = None  # of the unshifted Hessian at the last factorised iterate
    evaluation: object = None
    history: list = field(default_factory=list)
    factorizations: int = 0
    #: wall time spent in each phase (s): assembly, factorization, solve, line_search
    timings: dict = field(default_factory=lambda: dict.fromkeys(
        ("assembly", "factorization", "solve", "line_search"), 0.0))


def residual_of(ev) -> float:
    """``||g|| / ||f||`` (0 when no force acts at all)."""
    gn = float(np.linalg.norm(ev.gradient))
    fn = float(np.linalg.norm(ev.force_scale))
    if fn == 0.0:
        return 0.0 if gn == 0.0 else math.inf
    return gn / fn


def _factorize_shifted(solver, data, diag_idx, counter):
    """Factorise ``H`` (or ``H + tau I``); return (tau, negative pivots of H or None)."""
    neg = None
    try:
        counter[0] += 1
        solver.factorize(data)
        inertia = solver.inertia()
        if inertia is None:
            return 0.0, None
        neg = inertia[1]
        if inertia[1] == 0 and inertia[2] == 0:
            return 0.0, 0
    except NotPositiveDefinite:
        neg = None
    scale = float(np.mean(np.abs(data[diag_idx]))) or 1.0
    tau = SHIFT_START * scale
    shifted = data.copy()
    while tau <= SHIFT_MAX * scale:
        shifted[diag_idx] = data[diag_idx] + tau
        try:
            counter[0] += 1
            solver.factorize(shifted)
            inertia = solver.inertia()
            if inertia is None or (inertia[1] == 0 and inertia[2] == 0):
                return tau, neg
        except NotPositiveDefinite:
            pass
        tau *= 10.0
    raise FloatingPointError("no shift made the Hessian positive definite")


def minimize(model, u0, solver, diag_idx, *, tolerance=1e-9, max_iterations=25, line_search=True):
    """Minimise ``model``'s energy from ``u0``; returns a :class:`NewtonResult`.

    ``solver`` is a :class:`~photoshell_cli.solvers.linear.LinearSolver` on
    the model's pattern; ``diag_idx`` the positions of the diagonal in its CSR data.
    """
    clock = time.perf_counter
    out = NewtonResult(np.array(u0, dtype=float, copy=True), False, 0, math.inf, math.nan)
    tm = out.timings
    counter = [0]

    def evaluate(u, order):
        t0 = clock()
        ev = model.evaluate(u, order)
        tm["assembly"] += clock() - t0
        return ev

    def finish(converged, reason=""):
        out.converged = converged
        out.reason = reason
        out.residual = res
        out.energy = ev.energy
        out.evaluation = ev
        out.factorizations = counter[0]
        return out

    u = out.u
    ev = evaluate(u, 2)
    res = residual_of(ev)
    out.history.append((0, ev.energy, res, 0.0, 0.0))
    if not np.isfinite(ev.energy):
        return finish(False, "the starting state is inverted")
    for it in range(1, max_iterations + 1):
        if res <= tolerance:
            return finish(True)
        if not (np.all(np.isfinite(ev.gradient)) and np.all(np.isfinite(ev.hessian_data))):
            return finish(False, "non-finite gradient or Hessian")
        t0 = clock()
        try:
            tau, out.negative_pivots = _factorize_shifted(solver, ev.hessian_data, diag_idx, counter)
        except (FloatingPointError, RuntimeError) as exc:
            return finish(False, f"factorisation failed: {exc}")
        finally:
            tm["factorization"] += clock() - t0
        out.shifted_iterations += tau > 0.0
        t0 = clock()
        dx = -solver.solve(ev.gradient)
        tm["solve"] += clock() - t0
        if not np.all(np.isfinite(dx)):
            return finish(False, "the linear solve gave non-finite values")
        t0 = clock()
        slope = float(ev.gradient @ dx)
        alpha = 1.0
        accepted = False
        escale = ENERGY_ROUNDOFF * max(abs(ev.energy), float(np.linalg.norm(ev.force_scale))
                                       * float(np.max(np.abs(dx))) + 1e-300)
        for _ in range(MAX_BACKTRACKS if line_search else 1):
            trial = u + alpha * dx
            e_trial = model.energy(trial)
            if np.isfinite(e_trial):
                if not line_search or e_trial <= ev.energy + ARMIJO_C * alpha * slope:
                    accepted = True
                    break
                if abs(e_trial - ev.energy) <= escale and residual_of(model.evaluate(trial, 1)) < res:
                    accepted = True  # round-off level: accept what lowers the residual
                    break
            alpha *= 0.5
        tm["line_search"] += clock() - t0
        if not accepted:
            return finish(False, "the line search found no decrease")
        u = out.u = trial
        out.iterations = it
        ev = evaluate(u, 2)
        res = residual_of(ev)
        out.history.append((it, ev.energy, res, alpha, tau))
    if res <= tolerance:
        return finish(True)
    return finish(False, f"no convergence in {max_iterations} iterations (residual {res:.3g})")
