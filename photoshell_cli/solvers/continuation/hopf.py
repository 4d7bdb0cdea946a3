"""A Hopf point of a non-potential problem, located at a fixed second parameter and followed in it.

A non-potential problem (``potential`` False, :mod:`..problem`) has steady states ``F(u; t) =
0`` along its load ``t`` and near them the motion ``B du/ds = -J du`` (:mod:`..relaxation`):
its modes ``exp(lambda s) v`` solve ``J v = mu B v``, ``lambda = -mu``. A Hopf point is a
load where a complex pair ``lambda = +-i omega`` crosses the imaginary axis: there

    ``A(t, omega) = J(u(t), t) - i omega B(u(t), t)``

is singular, ``u(t)`` the steady state at ``t``. The path follower brackets one along ``t``
(:class:`.events.RateCrossing`: a :class:`..records.Hopf`). Here it is located by Newton's
method on the two real unknowns ``(t, omega)`` (:func:`locate_hopf`), and followed in a
second parameter ``p`` of the problem's family (:func:`follow_hopf`; ``family(p)`` builds
the problem: the model is immutable).

**The minimally augmented system** (Govaerts, *Numerical Methods for Bifurcations of
Dynamical Equilibria*, SIAM 2000, its bordered systems in ch. 3; Kuznetsov, *Elements of
Applied Bifurcation Theory*, 3rd ed., ch. 10; BifurcationKit.jl's Hopf problem is built the
same way). With two complex borders ``b, c`` of unit 2-norm, the bordered matrix and its two
solutions

    ``M = [[A, b], [c^H, 0]]``,  ``M [v; g] = [0; 1]``,  ``[w^H, g] M = [0, 1]``

define a complex scalar ``g(t, omega)``, the same in both. It is zero exactly where ``A`` is
singular: ``M`` stays regular there as long as ``c`` is not orthogonal to ``A``'s null vector
and ``b`` is not orthogonal to its left one. ``v`` is then the critical mode (``A v = 0``,
``c^H v = 1``) and ``w`` the adjoint (``A^H w = 0``, ``b^H w = 1``). Differentiating ``M``
gives ``dg = -w^H dA v``, so

* ``dg/domega = i w^H B v``, exactly;
* ``dg/dt = -w^H (dA/dt) v``, where ``dA/dt`` is the derivative along the steady states:
  ``J`` and ``B`` move with ``t`` and with the state, ``du/dt = -J^-1 dF/dt``
  (``problem.load_derivative``). Computing it exactly would need the second derivatives of
  ``F``, which the protocol does not give. Instead it is the central difference along the
  state's tangent, ``(A(u + h du/dt, t + h) - A(u - h du/dt, t - h)) v / (2 h)`` with ``h =
  time_difference max(|t|, 1)``. Its truncation error is ``h^2/6`` times the third
  derivative of ``A v`` along the tangent, and its rounding error about ``eps ||A|| / h``
  (1e-8 and 1e-12 relative at the default 1e-4). The states ``u +- h du/dt`` are not solved
  again: each is off the steady states by ``O(h^2)``, and the difference of the two is still
  within ``O(h^2)`` of the derivative. The difference enters only Newton's Jacobian, not
  ``g``: it can slow the last step down, but it does not move the point located.

Each Newton iteration on ``(Re g, Im g) = 0`` solves the steady state at ``t``
(:func:`..newton.solve`, from the tangent predictor ``u + dt du/dt``), factorises ``J``
there (one real factorisation, for the tangent), and factorises the pattern part of ``A``
with SciPy's SuperLU in complex arithmetic (one complex factorisation). It then solves ``A z
= b`` and ``A^H y = c``, which give ``g = -1 / (c^H z)``, ``v = z / (c^H z)`` and ``w = y / (b^H
y)``. This block elimination is inverse iteration: the directions of ``z`` and ``y`` are
accurate however nearly singular ``A`` is, and ``g`` is the bordered system's value for a
matrix within rounding of ``A``. The last ``w`` and ``v``, normalised, become the next borders
(borders near the null vectors keep ``M`` well conditioned). At a start the borders come from
:data:`INVERSE_ITERATIONS` of inverse iteration on ``A`` and ``A^H``, from the start's mode (or
its conjugate, whichever fits) or else from a fixed random vector.

The iteration has converged when its step is below ``tolerance``, relative: ``omega`` to
``|omega|``, ``t`` to ``max(|t|, 1)``, or when a step stops falling after one below
:data:`NOISE_FLOOR` (the steady states' own accuracy: a shell's Newton tolerance leaves ``g``
noisy at about that level). It returns the last point solved, so that the state,
the modes and ``g`` all belong to one ``(t, omega)``; that point is within one step of the
root. The point is only as accurate as its steady state: the state's Newton stops anywhere
below its tolerance, and near a Bogdanov-Takens point, where ``J`` is nearly singular, the
state's error grows like ``1 / omega^2`` (tests/solvers/test_hopf_curve.py: 1e-10 with the
default tolerance on a curve, 9e-7 at ``omega = 0.04`` next to a BT point, 1e-9 there with the
tolerance at 1e-12).

The iteration fails (:class:`~photoshell_cli.errors.ConvergenceError` from
:func:`locate_hopf`, naming why) when a steady state cannot be solved (the step to that
load is first halved up to :data:`STATE_HALVINGS` times), when a step is not shorter than
the one before it (:data:`CONTRACTION`: no Hopf point within Newton's reach), when ``omega``
falls through zero or ends below :data:`LOST_FREQUENCY` of its start (a real eigenvalue
crosses there: a fold or a branch point, not a Hopf pair), or after ``max_iterations``.

**A low-rank part of the Jacobian.** An evaluation may carry ``low_rank = (U, V)``, real
``(n, k)`` arrays: the Jacobian is then ``hessian_matrix(problem, ev.hessian) + U V^T`` (a
non-local coupling outside the pattern). Every solve with ``J`` (Newton's and the
tangent's) and with ``A`` applies the low-rank part by the Woodbury identity on the
factorisation of the pattern part ``S``:

    ``(S + U V^T)^-1 r = S^-1 r - Z (I + V^T Z)^-1 V^T S^-1 r``,  ``Z = S^-1 U``

(``k`` more solves per factorisation and a ``k x k`` dense system), and ``(S + U V^T)^-H`` is
the same with ``U`` and ``V`` exchanged. The pattern part must be regular on its own, and the
identity loses accuracy as ``S`` approaches singularity (:class:`..linear.Woodbury`; the real
solves are :class:`..linear.Factor`'s, which Newton's and the tangent's share).

**Following in p** is natural-parameter continuation (Allgower & Georg, *Introduction to
Numerical Continuation Methods*, SIAM 2003, ch. 1). From a start located at ``p0``, the point
at ``p + h`` is corrected as above. Its predictor is the secant through the last two points in
``(t, omega^2, u)`` (for the first step, the start itself), and its borders are the last
point's modes. ``h`` is sized by the path follower's rule (:class:`.steps.StepControl`): it
grows by ``grow`` after an easy point (at most ``easy_iterations`` iterations, no cut) up to
``max_step``; it is halved when the correction fails, down to ``min_step`` and at most
``max_cuts`` times; and a step that ends within a quarter of itself of the range's end lands
on it. A correction whose mode has turned away from the last one (``|c^H v| <``
:data:`.curves.MODE_OVERLAP`) has jumped to another pair, and counts as failed.

A **Bogdanov-Takens point** ends a Hopf curve: the pair meets at zero in a Jordan block. There
``omega`` falls like ``sqrt(p_BT - p)`` while ``omega^2`` passes smoothly through zero
(Kuznetsov sec. 8.4), and both derivatives of ``g`` vanish like ``omega`` (``w^H B v -> 0``:
the Jordan chain). So the curve approaches the point without crossing it. Each step is held
so that the secant of ``omega^2`` predicts at least ``bt_approach^2`` of the last ``omega^2``
(at the default, ``omega`` halves per step). The curve stops with ``"bogdanov_takens"`` once
``omega`` is below ``bt_frequency`` times the largest ``omega`` on the curve, or once the
approach would need a step below ``min_step``. The BT point is estimated at the root of that
secant, exact where ``omega^2`` is linear in ``p`` (else to the order of the last step
squared), with ``t`` on the secant of ``t`` there. The other ends of a curve are ``"end"``
(the range's end reached), ``"correction_failed"`` (no correction at the smallest step: a
fold of the curve in ``p``, where two Hopf points meet, or a lost steady state) and
``"max_points"``.

**Costs** (each point's in :class:`HopfPoint`; a curve point's include its failed tries).
Each Newton iteration costs the state's Newton (its real factorisations: one or two
iterations from the tangent predictor), one real factorisation of ``J`` for the tangent,
one complex factorisation, ``2 + 2k`` complex solves (a start's inverse iterations add ``2
INVERSE_ITERATIONS``), three relaxation matrices and two evaluations besides the Newton's.
On the toys a curve point from the secant predictor takes 3.1 iterations: 5.3 real and 3.1
complex factorisations and 21 evaluations. Near a fold of the curve the failed tries raise
this to 22 real and 10 complex factorisations.
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass

import numpy as np

from ...errors import ConvergenceError
from ..linear import Factor, Woodbury
from ..newton import NewtonOptions, solve
from ..problem import hessian_matrix
from ..records import HopfCurve
from ..unsymmetric import make_unsymmetric_solver
from .curves import CurveOptions, CurvePoint, CurveResult, follow, secant
from .curves import normalised as _normalised

#: Newton steps on ``(t, omega)`` below this (relative: module doc) end the iteration.
TOLERANCE = 1e-10
#: Newton iterations on ``(t, omega)`` at most.
MAX_ITERATIONS = 12
#: The step of the central difference of ``A`` along the state's tangent, times ``max(|t|, 1)``.
TIME_DIFFERENCE = 1e-4
#: Inverse iterations on ``A`` and ``A^H`` for a start's borders.
INVERSE_ITERATIONS = 3
#: A located frequency below this times its start's: a real eigenvalue crosses, not a pair.
LOST_FREQUENCY = 1e-3
#: A Newton step on ``(t, omega)`` (relative, as the tolerance) longer than this times the one
#: before it fails the iteration: it does not contract (a bad start, no Hopf point near).
CONTRACTION = 1.0
#: ...unless the step before it was already below this (relative): the iteration has reached the
#: accuracy of the steady states it solves (their Newton's tolerance), and is converged there.
NOISE_FLOOR = 1e-7
#: Halvings of a Newton step on ``(t, omega)`` whose steady state cannot be solved.
STATE_HALVINGS = 4
#: The stop reasons of a curve (module doc).
STOPS = ("end", "bogdanov_takens", "correction_failed", "max_points")


@dataclass(frozen=True)
class HopfOptions:
    """How a Hopf point is located (module doc). ``newton`` is the steady state's Newton
    (the case's ``[solver]``); ``solver`` the real non-symmetric backend
    (:func:`..unsymmetric.make_unsymmetric_solver`)."""

    newton: NewtonOptions
    tolerance: float = TOLERANCE
    max_iterations: int = MAX_ITERATIONS
    time_difference: float = TIME_DIFFERENCE
    solver: str = "superlu"


@dataclass
class HopfStart:
    """Where a Hopf point is sought: a load ``time``, a ``frequency`` ``omega > 0``, a state
    near the steady state there, and optionally the critical mode (complex: of ``J - i omega
    B`` or of its conjugate, whichever fits better)."""

    time: float
    frequency: float
    state: np.ndarray
    mode: np.ndarray | None = None

    @classmethod
    def from_record(cls, record) -> "HopfStart":
        """The start a path's :class:`..records.Hopf` gives (its ``state`` and ``mode``, kept on
        the record by :class:`.events.RateCrossing`, where it has them)."""
        state = getattr(record, "state", None)
        if state is None:
            raise ValueError("the Hopf record holds no state (one read back from a file has none): "
                             "give the steady state at its time")
        return cls(float(record.time), abs(float(record.frequency)), np.asarray(state, float),
                   getattr(record, "mode", None))


@dataclass(kw_only=True)
class HopfPoint(CurvePoint):
    """A located Hopf point, and what locating it cost (:class:`.curves.CurvePoint`: ``state``
    the steady state at ``time``; ``mode`` complex, the critical mode ``v``, ``(J - i omega B)
    v = 0``, and ``adjoint`` ``w``, ``(J - i omega B)^H w = 0``; ``residual`` ``|g| /
    ||A||_1``; ``iterations`` of Newton on ``(t, omega)``, each one complex factorisation;
    ``evaluations`` counts ``evaluate`` and ``relaxation`` calls; ``history`` ``(t, omega,
    |g| / ||A||_1)`` at each iteration)."""

    frequency: float
    #: (n,) the steady state's tangent ``du/dt``
    tangent: np.ndarray
    #: the state's Newton iterations in all, and the complex factorisations
    newton_iterations: int = 0
    complex_factorizations: int = 0

    COSTS = ("newton_iterations", "factorizations", "complex_factorizations", "evaluations")


@dataclass
class HopfCurveResult(CurveResult):
    """A Hopf point followed in ``p`` (:class:`.curves.CurveResult`), and the Bogdanov-Takens
    point it stopped at (``(p, t)``, None elsewhere)."""

    bogdanov_takens: tuple | None = None

    @property
    def frequencies(self) -> np.ndarray:
        return np.array([q.frequency for q in self.points])

    def record(self) -> HopfCurve:
        """The curve as a :class:`..records.HopfCurve` (what the output layer writes)."""
        pts = self.points
        bt = self.bogdanov_takens
        return HopfCurve(
            parameter=[float(q.parameter) for q in pts], time=[float(q.time) for q in pts],
            frequency=[float(q.frequency) for q in pts], residual=[float(q.residual) for q in pts],
            state_residual=[float(q.state_residual) for q in pts], iterations=[q.iterations for q in pts],
            newton_iterations=[q.newton_iterations for q in pts], factorizations=[q.factorizations for q in pts],
            complex_factorizations=[q.complex_factorizations for q in pts],
            evaluations=[q.evaluations for q in pts], wall_times=[float(q.wall_time) for q in pts],
            cuts=[q.cuts for q in pts], stops=list(self.stops), toward=list(self.toward),
            bogdanov_takens_parameter=None if bt is None else float(bt[0]),
            bogdanov_takens_time=None if bt is None else float(bt[1]),
            total_factorizations=int(self.total("factorizations")),
            total_complex_factorizations=int(self.total("complex_factorizations")),
            wall_time=float(self.wall_time))

    def as_dict(self) -> dict:
        """:meth:`record` as a plain JSON-safe dict (:meth:`..records.HopfCurve.as_dict`)."""
        return self.record().as_dict()


# -- linear algebra --------------------------------------------------------------------------
class _Evaluations:
    """The problem as the state's Newton sees it, its evaluations counted."""

    def __init__(self, problem):
        self._problem = problem
        self.count = 0

    def __getattr__(self, name):
        return getattr(self._problem, name)

    def evaluate(self, u, t, order=2):
        self.count += 1
        return self._problem.evaluate(u, t, order)

    def relaxation(self, u, t):
        self.count += 1
        return self._problem.relaxation(u, t)


class ShiftedFactor:
    """``A = J - i omega B`` factorised (``J`` its pattern part plus ``low_rank``'s ``U V^T``,
    applied by the Woodbury identity): :meth:`solve` is ``A^-1 r``, :meth:`solve_h`
    ``A^-H r``, :meth:`matvec` ``A x``. One complex SuperLU factorisation of the pattern part."""

    def __init__(self, problem, jacobian, relaxation, omega: float, low_rank=None):
        import scipy.sparse.linalg as sla

        J = hessian_matrix(problem, jacobian)
        B = hessian_matrix(problem, relaxation)
        self.S = (J.astype(complex) - 1j * float(omega) * B).tocsc()
        self.low_rank = low_rank
        try:
            self.lu = sla.splu(self.S)
        except RuntimeError as exc:   # an exactly singular pattern part
            raise FloatingPointError(f"SuperLU (complex): {exc}") from None
        lu = self.lu
        self._plain = lambda r: lu.solve(np.asarray(r, complex))
        self._plain_h = lambda r: lu.solve(np.asarray(r, complex), trans="H")
        self._w = None
        if low_rank is not None:
            self._w = Woodbury(self._plain, low_rank[0], low_rank[1], solve_h=self._plain_h, dtype=complex)

    def solve(self, r):
        return self._plain(r) if self._w is None else self._w.solve(r)

    def solve_h(self, r):
        return self._plain_h(r) if self._w is None else self._w.solve_h(r)

    def matvec(self, x):
        y = self.S @ x
        if self.low_rank is not None:
            U, V = self.low_rank
            y = y + U @ (V.T @ x)
        return y

    def scale(self) -> float:
        """``||A||_1`` (the low-rank part's by its bound ``max_j sum_i |U_i| . |V_j|``)."""
        s = float(abs(self.S).sum(axis=0).max())
        if self.low_rank is not None:
            U, V = self.low_rank
            s += float(np.max(np.abs(V) @ np.abs(U).sum(axis=0)))
        return s


# -- locating a point -------------------------------------------------------------------------
class _Failed(Exception):
    """A correction failed (the caller raises or cuts the step)."""


@dataclass
class _Solved:
    """One evaluation of the Hopf system at ``(t, omega)``."""

    t: float
    omega: float
    u: np.ndarray
    ut: np.ndarray
    v: np.ndarray
    w: np.ndarray
    g: complex
    gt: complex
    gw: complex
    residual: float
    state_residual: float


class _Locator:
    """Newton on ``(t, omega)`` for one problem (module doc), with its own factorisations and
    counts."""

    def __init__(self, problem, options: HopfOptions):
        if getattr(problem, "potential", True):
            raise ValueError("a Hopf point needs a non-potential problem (potential = False, with a "
                             "relaxation matrix): an energy's equilibria have real growth rates")
        self.problem, self.options = problem, options
        solver = make_unsymmetric_solver(options.solver, problem.pattern)
        self.factor = Factor(solver, problem.pattern)
        self.view = _Evaluations(problem)
        self.newton_iterations = 0
        self.complex_factorizations = 0

    # -- one evaluation --------------------------------------------------------------
    def _state(self, u0, t):
        r = solve(self.view, u0, t, self.factor, self.options.newton)
        self.newton_iterations += r.iterations
        if not r.converged:
            raise _Failed(f"no steady state at load {t:.12g}: {r.reason}")
        return r

    def _evaluation(self, u, t):
        """``(hessian data, low rank)`` at ``(u, t)``."""
        ev = self.view.evaluate(u, t, 2)
        return ev.hessian, ev.low_rank

    def _shifted(self, jac, lr, relax, omega):
        try:
            op = ShiftedFactor(self.problem, jac, relax, omega, lr)
        except FloatingPointError:
            # exactly singular (a toy's exact Hopf point): a hair away from it
            op = ShiftedFactor(self.problem, jac, relax, omega * (1.0 + 1e-13), lr)
            self.complex_factorizations += 1
        self.complex_factorizations += 1
        return op

    def evaluate(self, t, omega, u0, borders, mode=None) -> tuple[_Solved, tuple]:
        """The Hopf system at ``(t, omega)`` from the state ``u0``; ``borders`` ``(b, c)`` or
        None (a start's: by inverse iteration, from ``mode`` where given). Returns the
        evaluation and the borders it used."""
        r = self._state(u0, t)
        u = r.u
        ev = r.evaluation
        jac, lr = ev.hessian, ev.low_rank
        if jac is None:
            jac, lr = self._evaluation(u, t)
        relax = self.view.relaxation(u, t)
        try:
            self.factor.exact(jac, low_rank=lr)
        except (FloatingPointError, RuntimeError) as exc:
            raise _Failed(f"the Jacobian at load {t:.12g} cannot be factorised: {exc}") from None
        ut = -self.factor.solve(self.problem.load_derivative(u, t))
        op = self._shifted(jac, lr, relax, omega)
        if borders is None:
            borders = self._start_borders(op, mode)
        b, c = borders
        try:
            z, y = op.solve(b), op.solve_h(c)
        except np.linalg.LinAlgError:   # the Woodbury capacitance is singular: so is A
            raise _Failed(f"J - i omega B is singular to rounding at load {t:.12g}, omega {omega:.12g} "
                          "(its low-rank part's capacitance)") from None
        cz, by = np.vdot(c, z), np.vdot(b, y)
        if cz == 0.0 or by == 0.0 or not (np.all(np.isfinite(z)) and np.all(np.isfinite(y))):
            raise _Failed(f"the bordered system at load {t:.12g}, omega {omega:.12g} is singular")
        g = -1.0 / cz
        v, w = z / cz, y / by
        B = hessian_matrix(self.problem, relax)
        gw = 1j * np.vdot(w, B @ v)
        # dA/dt v along the tangent (u + h u_t, t + h): central difference (module doc)
        h = self.options.time_difference * max(abs(t), 1.0)
        Av = []
        for s in (1.0, -1.0):
            us, ts = u + s * h * ut, t + s * h
            jac_s, lr_s = self._evaluation(us, ts)
            y_s = hessian_matrix(self.problem, jac_s) @ v - 1j * omega * (
                hessian_matrix(self.problem, self.view.relaxation(us, ts)) @ v)
            if lr_s is not None:
                y_s = y_s + lr_s[0] @ (lr_s[1].T @ v)
            Av.append(y_s)
        gt = -np.vdot(w, (Av[0] - Av[1]) / (2.0 * h))
        scale = op.scale()
        return _Solved(t, omega, u, ut, v, w, complex(g), complex(gt), complex(gw),
                       abs(g) / scale if scale > 0 else math.inf, float(r.residual)), borders

    def _start_borders(self, op: ShiftedFactor, mode):
        """``(b, c)`` at a start: inverse iteration on ``A`` (from ``mode`` or its conjugate,
        whichever ``A`` maps to less, else a fixed random vector) and on ``A^H``."""
        n = self.problem.n
        rng = np.random.default_rng(0)
        random = rng.standard_normal(n) + 1j * rng.standard_normal(n)
        c = random
        if mode is not None:
            m = np.asarray(mode, complex)
            if np.any(m):
                c = min((m, np.conj(m)), key=lambda x: float(np.linalg.norm(op.matvec(x)) / np.linalg.norm(x)))
        c = _normalised(c)
        b = _normalised(np.conj(random[::-1]))
        for _ in range(INVERSE_ITERATIONS):
            c = _normalised(op.solve(c))
            b = _normalised(op.solve_h(b))
        if not (np.all(np.isfinite(b)) and np.all(np.isfinite(c))):
            raise _Failed("inverse iteration for the borders gave non-finite values")
        return b, c

    # -- Newton on (t, omega) ----------------------------------------------------------
    def locate(self, t, omega, u0, borders=None, mode=None) -> tuple[_Solved, int, list]:
        """``(solved, iterations, history)`` of Newton on ``(t, omega)``; raises :class:`_Failed`."""
        o = self.options
        omega0 = float(omega)
        if not omega0 > 0.0:
            raise ValueError(f"a Hopf point's frequency must be positive, got {omega!r}")
        history = []
        last, last_size = None, math.inf   # (solved, step) of the last iterate solved, the step's size
        halvings = 0
        it = 0
        u_start = np.asarray(u0, float)
        while it < o.max_iterations:
            it += 1
            try:
                e, borders = self.evaluate(t, omega, u_start, borders, mode)
            except _Failed:
                if last is None or halvings >= STATE_HALVINGS:
                    raise
                halvings += 1   # the state is lost at the new load: half the step from the last
                prev, step = last
                step = 0.5 * step   # the next step is judged against the full one (a damped step's)
                last = (prev, step)
                t, omega = prev.t + step[0], prev.omega + step[1]
                u_start = prev.u + step[0] * prev.ut
                continue
            halvings = 0
            history.append((e.t, e.omega, e.residual))
            jac = np.array([[e.gt.real, e.gw.real], [e.gt.imag, e.gw.imag]])
            try:
                step = np.linalg.solve(jac, -np.array([e.g.real, e.g.imag]))
            except np.linalg.LinAlgError:
                raise _Failed(f"the Hopf system is singular at load {e.t:.12g}, omega {e.omega:.12g} "
                              "(a Bogdanov-Takens point?)") from None
            if not np.all(np.isfinite(step)):
                raise _Failed(f"the Newton step at load {e.t:.12g} is not finite")
            borders = (_normalised(e.w), _normalised(e.v))
            size = max(abs(step[0]) / max(abs(e.t), 1.0), abs(step[1]) / abs(e.omega))
            if last is not None and size > CONTRACTION * last_size:
                if last_size <= NOISE_FLOOR:
                    # the steps stopped falling at the steady states' own accuracy: converged there
                    return e, it, history
                raise _Failed(f"the Newton iteration does not contract at load {e.t:.12g}, omega {e.omega:.12g} "
                              f"(a step of {size:.3g} after one of {last_size:.3g}, relative)")
            if abs(step[0]) <= o.tolerance * max(abs(e.t), 1.0) and abs(step[1]) <= o.tolerance * abs(e.omega):
                if e.omega < LOST_FREQUENCY * omega0:
                    raise _Failed(f"the frequency fell to {e.omega:.3g} (from {omega0:.6g}): a real eigenvalue "
                                  f"crosses zero at load {e.t:.12g} (a fold or a branch point), not a Hopf pair")
                return e, it, history
            if e.omega + step[1] <= 0.0:
                raise _Failed(f"the frequency fell through zero (omega {e.omega:.6g}, step {step[1]:.3g} at load "
                              f"{e.t:.12g}): no Hopf pair near the start (a real eigenvalue crossing is near)")
            last, last_size = (e, step), size
            t, omega = e.t + step[0], e.omega + step[1]
            u_start = e.u + step[0] * e.ut
        raise _Failed(f"no convergence in {o.max_iterations} iterations (last load {t:.12g}, omega {omega:.12g})")

    def point(self, solved: _Solved, iterations, history, wall) -> HopfPoint:
        """The :class:`HopfPoint` of ``solved``, with everything this locator spent."""
        return HopfPoint(
            time=float(solved.t), frequency=float(solved.omega), state=solved.u, tangent=solved.ut,
            mode=_normalised(solved.v), adjoint=_normalised(solved.w), residual=float(solved.residual),
            state_residual=solved.state_residual, iterations=iterations, newton_iterations=self.newton_iterations,
            factorizations=self.factor.count, complex_factorizations=self.complex_factorizations,
            evaluations=self.view.count, wall_time=wall, history=history)


def locate_hopf(problem, start: HopfStart, options: HopfOptions) -> HopfPoint:
    """The Hopf point of ``problem`` (non-potential) next to ``start``, by Newton on the
    minimally augmented system (module doc). Raises
    :class:`~photoshell_cli.errors.ConvergenceError` (with ``time``) when there is none to find
    from there."""
    clock = _time.perf_counter()
    loc = _Locator(problem, options)
    try:
        solved, it, history = loc.locate(start.time, start.frequency, start.state, mode=start.mode)
    except _Failed as exc:
        raise ConvergenceError(f"no Hopf point found from load {start.time:.12g}, omega {start.frequency:.12g}: "
                               f"{exc}", time=start.time) from None
    return loc.point(solved, it, history, _time.perf_counter() - clock)


# -- following in p ----------------------------------------------------------------------------
class _HopfCorrector:
    """The Hopf point as :func:`.curves.follow` corrects it (:class:`.curves.Corrector`): the
    frequency is predicted as ``omega^2`` on the secant, and a step may not lower it below
    ``bt_approach`` of the last one; the curve ends at a Bogdanov-Takens point (module doc)."""

    kind = "pair"
    failure_hint = "a fold of the Hopf curve in p, or a lost steady state"

    def __init__(self, options: HopfOptions, curve: CurveOptions):
        self.options, self.curve = options, curve
        self.bogdanov_takens = None

    def locate(self, problem, start: HopfStart) -> HopfPoint:
        return locate_hopf(problem, start, self.options)

    def correct(self, problem, last, prev, r, borders):
        if prev is None:
            t_pred, k_pred, u_pred = last.time, last.frequency**2, last.state
        else:
            t_pred = secant(last.time, prev.time, r)
            k_pred = secant(last.frequency**2, prev.frequency**2, r)
            u_pred = secant(last.state, prev.state, r)
        omega_pred = math.sqrt(max(k_pred, (self.curve.bt_approach * last.frequency) ** 2))
        loc = _Locator(problem, self.options)
        try:
            solved, it, history = loc.locate(t_pred, omega_pred, u_pred, borders=borders)
            point, why = loc.point(solved, it, history, 0.0), ""
        except _Failed as exc:
            point, why = None, str(exc)
        return point, why, {"newton_iterations": loc.newton_iterations, "factorizations": loc.factor.count,
                            "complex_factorizations": loc.complex_factorizations, "evaluations": loc.view.count}

    def reach(self, last, prev, sign) -> float:
        """The step that lowers the predicted omega to ``bt_approach`` of the last one (the
        secant of omega^2 against the distance travelled in p), where it falls."""
        if prev is None:
            return math.inf
        slope = (last.frequency**2 - prev.frequency**2) / (sign * (last.parameter - prev.parameter))
        return math.inf if slope >= 0.0 else (1.0 - self.curve.bt_approach**2) * last.frequency**2 / -slope

    def reach_stop(self, points):
        bt = self.bogdanov_takens = _bt_estimate(points)
        return "bogdanov_takens", (
            f"the frequency falls toward zero (omega {points[-1].frequency:.3g}) and the approach needs a "
            f"p-step below the smallest ({self.curve.min_step:g}): a Bogdanov-Takens point near p = "
            f"{bt[0]:.12g}, load {bt[1]:.12g} (omega^2 extrapolated to zero)")

    def finished(self, points):
        omega_max = max(q.frequency for q in points)
        point = points[-1]
        if point.frequency >= self.curve.bt_frequency * omega_max:
            return None
        bt = self.bogdanov_takens = _bt_estimate(points)
        return "bogdanov_takens", (
            f"the frequency fell to {point.frequency:.3g}, below {self.curve.bt_frequency:g} of its largest "
            f"{omega_max:.6g}: a Bogdanov-Takens point near p = {bt[0]:.12g}, load {bt[1]:.12g} "
            "(omega^2 extrapolated to zero)")


def follow_hopf(family, p_range: tuple, start: HopfStart, options: HopfOptions,
                curve: CurveOptions) -> HopfCurveResult:
    """Follow the Hopf point of ``family(p)`` from ``start`` (near a Hopf point at ``p =
    p_range[0]``) toward ``p_range[1]`` (either way) by natural-parameter continuation (module
    doc, :func:`.curves.follow`). The start is located first:
    :class:`~photoshell_cli.errors.ConvergenceError` when it is not near a Hopf point. Later
    failures end the curve (its ``stop``, one of :data:`STOPS`, and ``note``)."""
    clock = _time.perf_counter()
    corrector = _HopfCorrector(options, curve)
    points, stop, note = follow(family, p_range, start, corrector, curve)
    return HopfCurveResult(points, stop, note, wall_time=_time.perf_counter() - clock,
                           toward_end=float(p_range[1]), bogdanov_takens=corrector.bogdanov_takens)


def _bt_estimate(points) -> tuple[float, float]:
    """``(p, t)`` where the secant of ``omega^2`` through the last two points is zero, and the
    secant of ``t`` there."""
    a, b = points[-2], points[-1]
    ka, kb = a.frequency**2, b.frequency**2
    if kb == ka:
        return float(b.parameter), float(b.time)
    r = -kb / (kb - ka)
    return (float(b.parameter + r * (b.parameter - a.parameter)), float(b.time + r * (b.time - a.time)))
