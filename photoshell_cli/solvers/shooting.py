"""Periodic orbits of a problem with a history by shooting, and their Floquet multipliers.

Under a constant load a problem with a history (:mod:`.kinetic`) is an autonomous system in
its differential state ``y`` (m numbers; the shell's per-face photo-curvature factor ``c``):
``dy/dt = f(y, u)`` with the state ``u`` (n unknowns) in the equilibrium ``g(u; y) = 0`` at
``y`` held. What is computed here is the periodic orbit of its **discretised** dynamics,
N backward-Euler steps of ``dt = T / N`` a period:

    ``y_{k+1} = y_k + dt f(y_{k+1}, u_{k+1})``, the zero ``u_{k+1}`` of the stage
    ``template.stage(y_k, dt)`` (:mod:`.kinetic`) at ``t_{k+1} = t_0 + (k + 1) dt``,

the **period map** ``P(y_0, T) = y_N`` (:class:`PeriodMap`). ``template`` is any step problem
of the run (the one at its last step, say): under a constant load a stage depends on its
``known`` and ``w`` only (a shell's stage keeps the template's visibility: shadows held).

**Shooting** (Keller 1968; Doedel, Keller and Kernevez 1991, sec. 7; Seydel, *Practical
Bifurcation and Stability Analysis*, 3rd ed. 2010, ch. 7) solves for ``(y_0, T)``

    ``G(y_0, T) = [P(y_0, T) - y_0,  p . (y_0 - a)] = 0``,

the second row a phase condition: the orbit is sought where it crosses the hyperplane
through the start ``a`` normal to the direction of motion there, ``p = (y_1 - y_0) / |y_1 -
y_0|`` of the first trajectory (a Poincare section, fixed for the whole solve). Newton's
correction solves

    ``[[M - I, P_T], [p^T, 0]] [dy, dT] = -G``,  ``M = dP/dy_0`` (the monodromy), ``P_T = dP/dT``,

by GMRES (Saad and Schultz 1986) without a matrix: a Newton-Krylov method (Kelley, *Solving
Nonlinear Equations with Newton's Method*, SIAM 2003, ch. 3), its forcing term (GMRES's
relative tolerance) the relative residual itself, clipped to ``[KRYLOV_MIN, KRYLOV_MAX]``
(Eisenstat and Walker 1996: quadratic convergence). A correction that does not lower
``|G|`` is halved (at most ``HALVINGS`` times).

**The products.** Each step's zero is found by Newton (:func:`.newton.solve`); once
converged, one more Newton step is taken on the factorisation of the Jacobian ``J_k`` there,
which the step keeps (its own solver instance). With the stage's linearisation
``(F_known, Y_u, Y_known) = stage.sensitivity(u_{k+1}, t_{k+1})`` (:mod:`.kinetic`), a
perturbation of the step's ``known`` moves its end by

    ``L_k d = Y_known d + Y_u du``,  ``J_k du = -F_known d``,

and the stage's weight moves it by ``dy/dw = L_k f_{k+1}``, ``f_{k+1} = (y_{k+1} - y_k) / dt``
exact: ``y = known + w f(y, u(y))`` gives ``(I - w Df) dy = dknown + f dw``, and ``L_k = (I -
w Df)^-1``. So one sweep

    ``z_0 = dy``,  ``z_{k+1} = L_k (z_k + (dT / N) f_{k+1})``,  ``z_N = M dy + P_T dT``

gives the whole product exactly, the derivative in the period included (no difference in
``T``): **a product costs N solves and N products with the sensitivities, no factorisation**
(the factorisations are the trajectory's, N held at once: the memory of N factors). A
strongly damped system's monodromy has few multipliers away from 0, ``M - I`` is ``-I`` on
the rest, and GMRES converges in about as many iterations as there are multipliers near the
unit circle: the observation behind the Newton-Picard methods (Lust, Roose, Spence and
Champneys, SIAM J. Sci. Comput. 19, 1998), whose Krylov form this is.

**Floquet multipliers** (:func:`floquet`) are the eigenvalues of ``M`` at the orbit: the few
of largest modulus by Arnoldi (ARPACK through ``scipy.sparse.linalg.eigs`` on a
``LinearOperator`` of the product; Lehoucq, Sorensen and Yang 1998), densely from the m
products of the unit vectors up to ``DENSE_SIZE``. One of them is the **trivial** multiplier,
1 on the continuous flow (the motion along the orbit, eigenvector ``f``): the one nearest 1
is taken for it and left out; ``trivial_alignment`` is ``|cos|`` of the angle between its
eigenvector and the orbit's direction at ``y_0``, ``y_1 - y_{N-1}`` (a central difference),
near 1 when that is right. The orbit is
stable when every other multiplier is inside the unit circle. The discrete orbit's trivial
multiplier is 1 only to the scheme's order in general (a backward-Euler map that keeps the
flow's symmetry, as the test toy's, keeps it 1 exactly).

Backward Euler only: a TR-BDF2 step (:mod:`.kinetic`) starts its trapezoid stage from the
rate ``f_0 = f(y_0, u(y_0))``, whose derivative in ``y_0`` no stage linearisation gives (every
later rate is a stage's exact ``(y - known) / w``); with the rate law's own linearisation in the
protocol (``df/dy``, ``df/du``) the same sweep would carry it, for a second-order orbit.

Costs of one shooting iteration: a trajectory (N Newton solves, each its own factorisations
plus the one kept), then ``i`` GMRES iterations of N solves each; the multipliers another
``m`` (dense) or a few times ``k`` (Arnoldi) products. :attr:`PeriodicOrbit.counts` keeps
them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import ConvergenceError
from .linear import Factor
from .names import SHOOT_STEPS
from .newton import solve

#: Backward-Euler steps a period, unless the caller says otherwise.
STEPS = SHOOT_STEPS
#: The shooting converges when ``|P(y_0) - y_0|_inf`` is below this times the largest ``|y|``
#: along the orbit (and the phase condition too).
TOLERANCE = 1e-8
#: Newton iterations of the shooting at most.
MAX_ITERATIONS = 20
#: Halvings of a Newton correction that does not lower the residual.
HALVINGS = 6
#: GMRES's relative tolerance: the shooting's relative residual, clipped to these.
KRYLOV_MIN, KRYLOV_MAX = 1e-12, 1e-3
#: GMRES iterations per Newton iteration at most (its restart length is the same).
KRYLOV_ITERATIONS = 200
#: Floquet multipliers reported (besides the trivial one).
MULTIPLIERS = 6
#: Monodromies up to this size are built densely (m products) for the multipliers.
DENSE_SIZE = 64
#: ARPACK's relative tolerance on the multipliers.
ARNOLDI_TOLERANCE = 1e-10


@dataclass
class Trajectory:
    """One evaluation of the period map: ``y`` (N + 1, m) and ``u`` (N + 1, n) at the steps
    (``u[0]`` the start's guess), and each step's kept factorisation and sensitivity."""

    period: float
    dt: float
    y: np.ndarray
    u: np.ndarray
    sensitivities: list
    newton_iterations: int

    @property
    def rates(self) -> np.ndarray:
        """``f_{k+1} = (y_{k+1} - y_k) / dt`` of each step (N, m): backward Euler's rates."""
        return np.diff(self.y, axis=0) / self.dt


class PeriodMap:
    """``P(y_0, T)``: N backward-Euler steps of ``T / N`` (module doc) from the stages of
    ``template`` (a step problem of the kinetic protocol with ``stage`` and ``sensitivity``),
    each step's Newton with ``newton`` (:class:`.newton.NewtonOptions`) on its own solver
    from ``solver_factory()`` (non-symmetric, on ``template.pattern``); ``t0`` the start's
    load parameter."""

    def __init__(self, template, steps: int, newton, *, solver_factory=None, t0: float = 0.0):
        if steps < 3:
            raise ValueError(f"a period needs at least 3 steps, got {steps!r}")
        if not hasattr(template, "sensitivity"):
            raise TypeError("shooting needs the step problem's linearisation: stage.sensitivity(u, t) "
                            "(solvers/kinetic.py)")
        if solver_factory is None:
            from .unsymmetric import make_unsymmetric_solver

            def solver_factory():
                return make_unsymmetric_solver("superlu", template.pattern)
        self.template, self.steps, self.newton, self.t0 = template, int(steps), newton, float(t0)
        self.factors = [Factor(solver_factory(), template.pattern) for _ in range(self.steps)]
        self.trajectory: Trajectory | None = None
        self._guess = None   # the last trajectory's states: the next one's Newton starts
        self.maps = self.products = self.newton_iterations = 0

    @property
    def counts(self) -> dict:
        """What the map has cost: trajectories, their Newton iterations, factorisations
        (Newton's and the kept ones), monodromy products and their solves."""
        return {"maps": self.maps, "newton_iterations": self.newton_iterations,
                "factorizations": sum(f.count for f in self.factors), "products": self.products,
                "product_solves": self.products * self.steps}

    def __call__(self, y0, period: float, u0) -> np.ndarray:
        """``y_N`` from ``y0`` over ``period``, each step started from the last trajectory's
        state there if there is one (else the secant of the last two); ``u0`` the first step's
        start. Raises ConvergenceError when a step's Newton fails."""
        if not period > 0.0:
            raise ConvergenceError(f"the period must be > 0, got {period!r}")
        N, dt = self.steps, period / self.steps
        before = self._guess
        self.trajectory = None  # until every step has its factorisation again
        ys, us, sens = [np.array(y0, float)], [np.array(u0, float)], []
        iterations = 0
        for k in range(N):
            t = self.t0 + (k + 1) * dt
            stage = self.template.stage(ys[-1], dt)
            if before is not None:
                start = before[k + 1]
            elif k:
                start = 2.0 * us[-1] - us[-2]
            else:
                start = us[-1]
            r = solve(stage, stage.improve(start, t), t, self.factors[k], self.newton)
            if not r.converged and start is not us[-1]:
                r = solve(stage, us[-1], t, self.factors[k], self.newton)
            iterations += r.iterations
            if not r.converged:
                raise ConvergenceError(f"Newton failed at step {k + 1} of the period map (dt {dt:.6g}): "
                                       f"{r.reason}", step=k + 1, time=t)
            ev = r.evaluation if r.evaluation.hessian is not None else stage.evaluate(r.u, t, 2)
            try:
                self.factors[k].exact(ev.hessian)  # kept: the step's linearisation
            except (FloatingPointError, RuntimeError) as exc:
                raise ConvergenceError(f"the Jacobian of step {k + 1} of the period map is singular: {exc}",
                                       step=k + 1, time=t) from None
            u = r.u - self.factors[k].solve(ev.gradient)  # one more Newton step on it
            ys.append(np.asarray(stage.value(u, t), float))
            us.append(u)
            sens.append(stage.sensitivity(u, t))
        self.maps += 1
        self.newton_iterations += iterations
        self.trajectory = Trajectory(float(period), dt, np.array(ys), np.array(us), sens, iterations)
        self._guess = self.trajectory.u
        return self.trajectory.y[-1]

    def apply(self, v, d_period: float = 0.0) -> np.ndarray:
        """``M v + P_T d_period`` at the last trajectory (module doc): N solves."""
        traj = self.trajectory
        if traj is None:
            raise RuntimeError("the period map has no trajectory to linearise about")
        z = np.array(v, float)
        rates = traj.rates
        share = d_period / self.steps
        for k, (F_known, Y_u, Y_known) in enumerate(traj.sensitivities):
            d = z + share * rates[k] if share else z
            du = -self.factors[k].solve(F_known @ d)
            z = np.asarray(Y_known @ d + Y_u @ du, float).ravel()
        self.products += 1
        return z

    def monodromy(self):
        """``M`` at the last trajectory as a ``scipy.sparse.linalg.LinearOperator``."""
        from scipy.sparse.linalg import LinearOperator

        m = self.trajectory.y.shape[1]
        return LinearOperator((m, m), matvec=lambda v: self.apply(np.ravel(v)), dtype=float)


@dataclass
class Multipliers:
    """The Floquet multipliers of an orbit (module doc): ``values`` the nontrivial ones by
    decreasing modulus, ``trivial`` the one taken for 1 and ``trivial_alignment`` its
    eigenvector's ``|cos|`` with the orbit's direction."""

    values: np.ndarray
    trivial: complex | None
    trivial_alignment: float

    @property
    def stable(self) -> bool | None:
        return None if not len(self.values) else bool(np.max(np.abs(self.values)) < 1.0)


def floquet(pmap: PeriodMap, k: int = MULTIPLIERS, *, dense_size: int = DENSE_SIZE) -> Multipliers:
    """The ``k`` nontrivial Floquet multipliers of largest modulus at ``pmap``'s trajectory,
    and the trivial one (module doc)."""
    traj = pmap.trajectory
    m = traj.y.shape[1]
    if m <= dense_size:
        Mat = np.column_stack([pmap.apply(e) for e in np.eye(m)])
        values, vectors = np.linalg.eig(Mat)
    else:
        from scipy.sparse.linalg import eigs

        values, vectors = eigs(pmap.monodromy(), k=min(k + 1, m - 2), which="LM", tol=ARNOLDI_TOLERANCE)
    order = np.argsort(-np.abs(values), kind="stable")
    values, vectors = values[order], vectors[:, order]
    i = int(np.argmin(np.abs(values - 1.0)))
    f = traj.y[1] - traj.y[-2]  # the orbit's direction at y_0 = y_N (a central difference)
    v = vectors[:, i]
    alignment = float(abs(np.vdot(v, f)) / max(np.linalg.norm(v) * np.linalg.norm(f), 1e-300))
    rest = np.delete(values, i)[:k]
    return Multipliers(rest, complex(values[i]), alignment)


@dataclass
class PeriodicOrbit:
    """A periodic orbit by shooting: ``y0`` on the phase section, ``period``, ``steps`` a
    period; ``y`` and ``u`` along it (N + 1 rows, the last the first again); ``residual`` the
    final relative ``|G|``; the Floquet multipliers (``multipliers`` nontrivial, ``trivial``,
    ``trivial_alignment``, ``stable``); ``history`` the residual at each iteration; ``counts``
    the costs (:attr:`PeriodMap.counts` and GMRES's iterations)."""

    y0: np.ndarray
    period: float
    steps: int
    converged: bool
    iterations: int
    residual: float
    y: np.ndarray
    u: np.ndarray
    multipliers: np.ndarray = field(default_factory=lambda: np.empty(0, complex))
    trivial: complex | None = None
    trivial_alignment: float = math.nan
    stable: bool | None = None
    history: list = field(default_factory=list)
    counts: dict = field(default_factory=dict)
    reason: str = ""


def _gap(pmap, y, p, anchor):
    """``(G, |G|_inf / max |y|)`` of the trajectory ``pmap`` holds, from ``y`` (module doc)."""
    traj = pmap.trajectory
    G = np.append(traj.y[-1] - y, p @ (y - anchor))
    return G, float(np.max(np.abs(G))) / max(float(np.max(np.abs(traj.y))), 1e-300)


#: A converged period below this fraction of the start's is a steady state found, not an orbit.
COLLAPSED = 0.1


def shoot(template, period: float, newton, *, u=None, t: float = 0.0, steps: int = STEPS,
          solver_factory=None, tolerance: float = TOLERANCE, max_iterations: int = MAX_ITERATIONS,
          multipliers: int = MULTIPLIERS, dense_size: int = DENSE_SIZE) -> PeriodicOrbit:
    """The periodic orbit through (near) ``template.state`` of period near ``period``, with
    ``steps`` backward-Euler steps a period (module doc).

    ``template``: a step problem of the kinetic protocol (``problem.step(history, u, t)`` at
    a state on or near the cycle, such as a time run's last); ``u``: its state there (the
    first step's Newton start; zeros if None); ``t``: its load parameter (the load is held
    constant); ``newton``: each step's :class:`.newton.NewtonOptions`; ``solver_factory()``:
    a non-symmetric solver for ``template.pattern`` (SuperLU's if None), one per step.
    ``multipliers``: how many nontrivial Floquet multipliers to report (0: none computed).
    An orbit that does not converge is returned with ``converged`` False and its ``reason``;
    a step whose Newton fails on the first trajectory raises ConvergenceError."""
    from scipy.sparse.linalg import LinearOperator, gmres

    pmap = PeriodMap(template, steps, newton, solver_factory=solver_factory, t0=t)
    y = np.array(template.state, float)
    u0 = np.zeros(template.n) if u is None else np.asarray(u, float)
    T, T_ref = float(period), float(period)
    anchor = y.copy()
    pmap(y, T, u0)
    p = pmap.trajectory.rates[0]
    if not np.linalg.norm(p) > 0.0:
        raise ConvergenceError("the state does not move: no orbit passes through it (a steady state?)")
    p = p / np.linalg.norm(p)
    G, res = _gap(pmap, y, p, anchor)
    history, krylov, reason = [res], 0, ""
    m = len(y)
    iterations = 0
    converged = res <= tolerance
    while not converged and iterations < max_iterations:
        iterations += 1

        def matvec(z):
            z = np.ravel(z)
            dy, dT = z[:m], z[m] * T_ref
            return np.append(pmap.apply(dy, dT) - dy, p @ dy)

        A = LinearOperator((m + 1, m + 1), matvec=matvec, dtype=float)
        count = [0]

        def callback(_):
            count[0] += 1

        eta = min(KRYLOV_MAX, max(KRYLOV_MIN, res))
        delta, _ = gmres(A, -G, rtol=eta, atol=0.0, restart=min(KRYLOV_ITERATIONS, m + 1),
                         maxiter=max(1, KRYLOV_ITERATIONS // min(KRYLOV_ITERATIONS, m + 1)),
                         callback=callback, callback_type="pr_norm")
        krylov += count[0]
        dy, dT = delta[:m], delta[m] * T_ref
        alpha, accepted = 1.0, False
        norm = float(np.linalg.norm(G))
        for _ in range(HALVINGS + 1):
            try:
                pmap(y + alpha * dy, T + alpha * dT, u0)
            except ConvergenceError:
                alpha *= 0.5
                continue
            trial_G, trial_res = _gap(pmap, y + alpha * dy, p, anchor)
            if float(np.linalg.norm(trial_G)) < norm:
                accepted = True
                break
            alpha *= 0.5
        if not accepted:
            reason = f"no fraction of the Newton correction lowers the shooting residual {res:.3g}"
            pmap(y, T, u0)  # the linearisation at the last iterate again (the trials overwrote it)
            break
        y, T, G, res = y + alpha * dy, T + alpha * dT, trial_G, trial_res
        history.append(res)
        converged = res <= tolerance
    if not converged and not reason:
        reason = f"no convergence in {max_iterations} iterations (residual {res:.3g})"
    if converged and not T > COLLAPSED * T_ref:
        # a steady state is a "periodic orbit" of every period: the iteration slid onto one
        converged = False
        reason = (f"the period collapsed to {T:.3g} from {T_ref:.6g}: the iteration found a steady state, "
                  "not a periodic orbit")
    traj = pmap.trajectory
    orbit = PeriodicOrbit(y0=y, period=T, steps=steps, converged=converged, iterations=iterations, residual=res,
                          y=traj.y, u=traj.u, history=history, reason=reason)
    if multipliers > 0:
        mult = floquet(pmap, multipliers, dense_size=dense_size)
        orbit.multipliers, orbit.trivial = mult.values, mult.trivial
        orbit.trivial_alignment, orbit.stable = mult.trivial_alignment, mult.stable
    orbit.counts = pmap.counts | {"krylov_iterations": krylov}
    return orbit
