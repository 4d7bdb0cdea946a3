"""Exact gradients of an objective summed over the backward-Euler steps of a problem with a
history, by the discrete adjoint, backward through the steps from checkpoints.

A problem with a history (:mod:`.kinetic`) is stepped on a given grid of times ``t_0 < t_1 <
... < t_N``: step ``k`` is the zero ``u_k`` of the step problem ``problem.step(h_{k-1},
u_{k-1}, t_{k-1})`` at its load parameter ``t_k``, its differential state ``y_k =
step.value(u_k, t_k)`` (backward Euler's ``y_k = y_{k-1} + dt f(y_k, u_k)``; ``y_0`` the
first step's ``state``) and its history ``h_k = problem.advance(step, u_k, t_k)`` (``y_k``
and what else the problem keeps: a lagged shade, held through a step). The design
parameters ``p`` enter the steps (the light's schedule, say); ``y_0`` does not depend on them.
An objective adds a term at every step, ``Phi = sum_k phi_k(u_k, y_k, p)`` (its quadrature
weights inside the terms: a tracking error integrated over the schedule).

With the linearisation a step offers (``step.sensitivity(u, t) = (F_known, Y_u, Y_known)``,
:mod:`.kinetic`, and ``step.parameter_sensitivity(u, t) = (F_p, Y_p)``: the residual's and the
value's derivatives in ``p`` at fixed ``u`` and ``known``; or, where ``p`` is large,
``step.parameter_vjp(u, t, ybar, lambda) = Y_p^T ybar - F_p^T lambda`` without the matrices),
a change of the step's start and of ``p`` moves it by

    ``J_k du_k = -F_known dy_{k-1} - F_p dp``,   ``dy_k = Y_u du_k + Y_known dy_{k-1} + Y_p dp``,

``J_k`` the step's Jacobian at ``u_k``. Running that backward (Giles and Pierce, Flow,
Turbulence and Combustion 65 (2000) 393, on discrete adjoints; Hairer, Lubich and Wanner's
reverse differentiation of one-step methods): with ``ybar_k`` the total derivative of ``Phi``
in ``y_k``, from the last step down,

    ``ubar_k = phi_u + Y_u^T ybar_k``,   ``J_k^T lambda_k = ubar_k``,
    ``ybar_{k-1} = phi_y(k-1) + Y_known^T ybar_k - F_known^T lambda_k``,
    ``dPhi/dp = sum_k (phi_p + Y_p^T ybar_k - F_p^T lambda_k)``,

one transposed solve a step, whatever the number of parameters: the gradient of the discrete
map itself (exact to the steps' Newton tolerance), not of the continuous dynamics.

**Memory.** The forward pass keeps the state at every ``checkpoint``-th step (and the step
times); the backward pass re-runs each stretch between checkpoints from its start, keeping
that stretch's states, then walks it backward: ``N / checkpoint + checkpoint`` states at most
held at once, for one more forward solve of every step but those at checkpoints (Griewank and
Walther, *Evaluating Derivatives*, 2nd ed. 2008, ch. 12, uniform checkpoints). Each backward
step factorises its Jacobian once (a step's Newton leaves the factorisation of the iterate
before the converged one, which :func:`.adjoint.adjoint_solve` refines against; a step's
residual is asked of the converged state), and counts it.

Nothing here knows what the state, the history or the parameters are: the step problems do.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import ConvergenceError
from .adjoint import adjoint_solve
from .linear import Factor
from .newton import solve

#: Steps between the states the forward pass keeps (module doc).
CHECKPOINT = 32
#: The largest relative residual of a step's transposed solve accepted: a thin sheet's step
#: Jacobian, near a flat state with the light off, stalls its refinement near 1e-8 (a 600-vertex
#: disc 0.003 thick: 1.0e-8 to 1.2e-8), above the static adjoint's bound; each step's residual
#: enters the gradient once, and the largest is reported (``KineticGradient.residual``).
STEP_ROUNDOFF = 1e-6


@dataclass
class KineticTerm:
    """One step's term of a kinetic objective: its ``value`` and its derivatives in the step's
    state ``u`` (n,), differential state ``y`` (m,) and the parameters ``p`` (None: none)."""

    value: float
    state_gradient: np.ndarray | None = None
    history_gradient: np.ndarray | None = None
    parameter_gradient: np.ndarray | None = None


@dataclass
class Tape:
    """What the forward pass keeps: the step ``times`` (N + 1), the states at the checkpoints
    (``{k: (u_k, h_k, y_k)}``), the last step's (``last``), the objective's value, and its
    counts (``newton_iterations``, ``factorizations``)."""

    times: np.ndarray
    checkpoints: dict
    last: tuple
    value: float
    counts: dict = field(default_factory=dict)

    @property
    def steps(self) -> int:
        return len(self.times) - 1


@dataclass
class KineticGradient:
    """``dPhi/dp`` and what it cost: the backward pass's re-run steps, transposed solves and
    factorisations, and the most states held at once."""

    value: float
    gradient: np.ndarray
    rerun_steps: int = 0
    solves: int = 0
    factorizations: int = 0
    held_states: int = 0
    residual: float = 0.0   #: the largest relative residual of a step's transposed solve


def _step(problem, history, u, t0, t1, factor, newton, guess=None):
    """One backward-Euler step from ``(u, history)`` at ``t0`` to ``t1``, Newton from
    ``guess`` (a predictor; None: ``u``) and then, if that fails, from ``u``:
    ``((u1, h1, y1), Newton's result)``; a step Newton does not converge is a
    ConvergenceError (a snap, say: the map is not differentiable there)."""
    stage = problem.step(history, u, t0)
    r = solve(stage, u if guess is None else guess, t1, factor, newton)
    if not r.converged and guess is not None:
        r = solve(stage, u, t1, factor, newton)
    if not r.converged:
        raise ConvergenceError(f"the step to t = {t1:.6g} did not converge: {r.reason}", time=t1)
    return (r.u, problem.advance(stage, r.u, t1), np.asarray(stage.value(r.u, t1), float)), r


def forward(problem, u0, times, objective, newton, factor: Factor, *, checkpoint: int = CHECKPOINT) -> Tape:
    """Step ``problem`` from ``u0`` and its initial history over ``times``, adding the
    objective's terms (``objective.term(k, u, y, t)``, a :class:`KineticTerm`, at ``k = 0 ...
    N``); keeps every ``checkpoint``-th state."""
    times = np.asarray(times, float)
    if times.ndim != 1 or len(times) < 2 or np.any(np.diff(times) <= 0.0):
        raise ValueError("times must rise strictly, at least two of them")
    if checkpoint < 1:
        raise ValueError(f"checkpoint must be >= 1, got {checkpoint!r}")
    u, h = np.array(u0, float), problem.initial_history()
    state = (u, h, np.array(problem.step(h, u, times[0]).state, float))
    value = float(objective.term(0, state[0], state[2], times[0]).value)
    keep, iterations, count0 = {0: state}, 0, factor.count
    for k in range(1, len(times)):
        state, r = _step(problem, state[1], state[0], times[k - 1], times[k], factor, newton)
        iterations += r.iterations
        value += float(objective.term(k, state[0], state[2], times[k]).value)
        if k % checkpoint == 0:
            keep[k] = state
    return Tape(times, keep, state, value, {"newton_iterations": iterations,
                                            "factorizations": factor.count - count0})


def _rerun(problem, tape: Tape, start: int, end: int, newton, factor) -> tuple[list, int]:
    """The states ``(u_k, h_k, y_k)`` for ``k = start ... end`` from the checkpoint at
    ``start``, and how many of them were solved again (those the tape does not keep)."""
    out, solved = [tape.checkpoints[start]], 0
    for k in range(start + 1, end + 1):
        if k in tape.checkpoints:
            out.append(tape.checkpoints[k])
        elif k == tape.steps:
            out.append(tape.last)
        else:
            u, h, _ = out[-1]
            t0, t1 = tape.times[k - 1], tape.times[k]
            guess = None
            if len(out) > 1:   # the secant through the last two states, as the forward run's predictor
                before = out[-2][0]
                guess = u + (t1 - t0) / (t0 - tape.times[k - 2]) * (u - before)
            out.append(_step(problem, h, u, t0, t1, factor, newton, guess)[0])
            solved += 1
    return out, solved


def _t(matrix, vector):
    """``matrix^T vector`` of a dense or sparse matrix or a LinearOperator."""
    return np.asarray(matrix.T @ vector, float).ravel()


def gradient(problem, tape: Tape, objective, newton, factor: Factor, parameters: int) -> KineticGradient:
    """``dPhi/dp`` (``parameters`` of them) of the run ``tape`` recorded (module doc):
    backward from its last step, stretch by stretch between checkpoints."""
    grad = np.zeros(int(parameters))
    ybar = None
    marks = sorted(set(tape.checkpoints) | {tape.steps})
    rerun = solves = factorizations = held = 0
    residual = 0.0
    for start, end in reversed(list(zip(marks[:-1], marks[1:]))):
        states, solved = _rerun(problem, tape, start, end, newton, factor)
        rerun += solved
        held = max(held, len(tape.checkpoints) + len(states))
        for k in range(end, start, -1):
            (u0, h0, _), (u1, _, y1) = states[k - start - 1], states[k - start]
            t0, t1 = tape.times[k - 1], tape.times[k]
            term = objective.term(k, u1, y1, t1)
            yb = np.zeros_like(y1) if term.history_gradient is None else np.array(term.history_gradient, float)
            if ybar is not None:
                yb += ybar
            stage = problem.step(h0, u0, t0)
            F_known, Y_u, Y_known = stage.sensitivity(u1, t1)
            ub = _t(Y_u, yb)
            if term.state_gradient is not None:
                ub = ub + np.asarray(term.state_gradient, float)
            ev = stage.evaluate(u1, t1, 2)
            factor.exact(ev.hessian, low_rank=ev.low_rank)
            lam, n_solves, n_fact, res = adjoint_solve(stage, ev, ub, factor, roundoff=STEP_ROUNDOFF)
            solves, factorizations = solves + n_solves, factorizations + 1 + n_fact
            residual = max(residual, res)
            if hasattr(stage, "parameter_vjp"):   # many parameters: the products, no F_p
                grad += stage.parameter_vjp(u1, t1, yb, lam)
            else:
                F_p, Y_p = stage.parameter_sensitivity(u1, t1)
                grad += _t(Y_p, yb) - _t(F_p, lam)
            if term.parameter_gradient is not None:
                grad += np.asarray(term.parameter_gradient, float)
            ybar = _t(Y_known, yb) - _t(F_known, lam)
    u0, _, y0 = tape.checkpoints[0]
    term0 = objective.term(0, u0, y0, tape.times[0])
    if term0.parameter_gradient is not None:
        grad += np.asarray(term0.parameter_gradient, float)
    return KineticGradient(tape.value, grad, rerun, solves, factorizations, held, residual)
