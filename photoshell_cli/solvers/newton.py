"""Newton's method with a shifted Hessian, factorisation reuse and a line search.

Algorithm (Nocedal & Wright, *Numerical Optimization*, 2nd ed., Alg. 3.3 and
3.1, with the chord/"modified Newton" reuse of Kelley, *Solving Nonlinear
Equations with Newton's Method*, SIAM 2003, sec. 2.3):

* The step is ``dx = -K^-1 g`` with ``K`` a factorised Hessian: the exact one
  when it is positive definite, else ``H + tau I`` with ``tau`` grown from the
  last successful shift (or a fraction of the mean |diagonal|) until the
  factorisation reports no negative pivot. ``dx`` is then a descent direction.
* The factorisation is reused (a chord step, costing a gradient and a solve
  instead of a Hessian and a factorisation) while it keeps working: a step that
  reduces the residual by less than ``slow_ratio`` marks it stale and the next
  iteration refactorises at the current iterate. A factorisation handed over
  from the previous load step starts the next one.
* A backtracking (Armijo) line search on the energy keeps every iterate
  admissible (an inverted triangle has infinite energy). A fresh full Newton
  step that fails the Armijo test is still taken once (a watchdog step): the
  step from the new point must then end below the Armijo line of the old one,
  or the iteration returns there and backtracks. This keeps the fast local
  convergence that a stiff membrane would otherwise spoil (the Maratos effect:
  the step is right in its bending part but stretches to second order).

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
#: Factor by which a shift grows until the shifted Hessian is positive definite.
SHIFT_GROWTH = 10.0
#: Energy differences below this (relative to the energy scale) are round-off.
ENERGY_ROUNDOFF = 1e-11
#: Negative-curvature steps per call before Newton relies on the shift alone.
MAX_CURVATURE_STEPS = 6
#: Round-off floor of the energy of a stress-free state, in units of the
#: stretching energy ``Y t A`` of a strain ``eps L / h`` (the strain that round-off
#: in positions of size ``L`` gives over edges of length ``h``).
ROUNDOFF_ENERGY = 100.0
#: First trial length of a negative-curvature step, relative to the model's size.
CURVATURE_STEP_START = 1e-4


class HessianFactor:
    """A factorised (possibly shifted) Hessian that Newton iterations may reuse.

    ``negative_pivots`` is the count of negative eigenvalues of the *unshifted*
    Hessian at ``state`` (None if the backend cannot tell), i.e. its stability.
    """

    def __init__(self, solver, diag_idx):
        self.solver = solver
        self.diag_idx = diag_idx
        self.valid = False
        self.tau = 0.0
        self.last_tau = 0.0
        self.negative_pivots = None
        self.count = 0
        self.seconds = 0.0

    def factorize(self, data):
        """Factorise ``H`` or, if it is not positive definite, ``H + tau I``."""
        t0 = time.perf_counter()
        try:
            self._factorize(data)
        finally:
            self.seconds += time.perf_counter() - t0
        self.valid = True

    def _try(self, data):
        self.count += 1
        try:
            self.solver.factorize(data)
        except NotPositiveDefinite:
            return False, None
        inertia = self.solver.inertia()
        if inertia is None:
            return True, None
        return inertia[1] == 0 and inertia[2] == 0, inertia[1]

    def _factorize(self, data):
        ok, neg = self._try(data)
        self.negative_pivots = neg
        if ok:
            self.tau = 0.0
            return
        idx = self.diag_idx
        scale = float(np.mean(np.abs(data[idx]))) or 1.0
        tau = max(SHIFT_START * scale, self.last_tau)
        shifted = data.copy()
        while tau <= SHIFT_MAX * scale:
            shifted[idx] = data[idx] + tau
            ok, _ = self._try(shifted)
            if ok:
                self.tau = tau
                self.last_tau = tau / SHIFT_GROWTH  # try a smaller shift first next time
                return
            tau *= SHIFT_GROWTH
        self.valid = False
        raise FloatingPointError("no shift made the Hessian positive definite")

    def solve(self, rhs):
        return self.solver.solve(rhs)


@dataclass
class NewtonResult:
    u: np.ndarray
    converged: bool
    iterations: int
    residual: float
    energy: float
    reason: str = ""
    shifted_iterations: int = 0
    evaluation: object = None
    history: list = field(default_factory=list)
    factorizations: int = 0
    curvature_steps: int = 0
    rigid_rotation: float = 0.0  # radians turned about the pin before Newton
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


def lowest_mode(model, hessian_data, solver):
    """Eigenpair of the Hessian nearest zero: shift-invert Lanczos on ``solver``,
    which is left holding the factorisation of the unshifted Hessian. The sign
    of the eigenvector is fixed so that its largest component is positive."""
    import scipy.sparse.linalg as sla

    H = model.hessian_matrix(hessian_data)
    solver.factorize(hessian_data)
    n = H.shape[0]
    op = sla.LinearOperator((n, n), matvec=solver.solve, dtype=float)
    v0 = np.ones(n) / math.sqrt(n)
    vals, vecs = sla.eigsh(H, k=1, sigma=0.0, OPinv=op, which="LM", v0=v0, tol=1e-8, maxiter=500)
    v = vecs[:, 0]
    if v[np.argmax(np.abs(v))] < 0:
        v = -v
    return float(vals[0]), v


def curvature_step(model, u, ev, hessian_data, factor):
    """Move along a direction of negative curvature (Moré & Sorensen 1979):
    the Hessian's eigenvector ``v`` of its negative eigenvalue nearest zero,
    signed downhill (``g . v <= 0``), with the length found by doubling while the
    energy keeps falling. Returns the new state or None."""
    factor.count += 1
    try:
        lam, v = lowest_mode(model, hessian_data, factor.solver)
    except Exception:  # ARPACK failed to converge: let the shifted Newton step work
        return None
    finally:
        factor.valid = False  # the solver now holds the unshifted factorisation
    if lam >= 0.0:
        return None
    # a shift of twice |lambda| makes the next shifted factorisation succeed at once
    factor.last_tau = max(factor.last_tau, 2.0 * abs(lam))
    if float(ev.gradient @ v) > 0.0:
        v = -v
    size = float(np.ptp(model.vertices, axis=0).max()) or 1.0
    s = CURVATURE_STEP_START * size / max(float(np.max(np.abs(v))), 1e-300)
    best, best_e = None, ev.energy
    for _ in range(40):
        e = model.energy(u + s * v)
        if not (np.isfinite(e) and e < best_e):
            break
        best, best_e = s, e
        s *= 2.0
    return None if best is None else u + best * v


def roundoff_energy(model) -> float:
    """The energy a stress-free state of ``model`` shows through round-off alone."""
    cached = getattr(model, "_roundoff_energy", None)
    if cached is None:
        X = model.vertices
        size = float(np.ptp(X, axis=0).max()) or 1.0
        h = float(np.median(np.sqrt(model.rest.det_abar))) ** 0.5 or size
        strain = np.finfo(float).eps * size / h
        cached = ROUNDOFF_ENERGY * model.young * model.thickness * float(np.sum(model.area)) * strain**2
        model._roundoff_energy = cached
    return cached


def light_energy_bound(model) -> float:
    """An upper bound of the reference state's energy under the current light
    (the bending of ``I K0`` on every face at ``|m . n| = 1``, times 10)."""
    if model.intensity == 0.0:
        return 0.0
    K0 = model.rest.K0
    k2 = np.einsum("fij,fij->f", K0, K0) + np.einsum("fii->f", K0) ** 2
    m = model.material
    coef = model.rest.bend_coef
    return 10.0 * (m.mu + m.lam + m.c2) * model.intensity**2 * float(np.sum(coef * k2))


def stress_free_reference(model) -> float:
    """Energy of the reference state (``u = 0``) under the model's current light,
    cached per light. The energy is a sum of non-negative terms, so a state whose
    energy is below ``tolerance**2`` of this (plus the round-off floor) is a
    global minimiser to the solver's tolerance, whatever its residual."""
    key = (model.intensity, *np.asarray(model.direction, float).tolist())
    cache = getattr(model, "_reference_cache", None)
    if cache is None or cache[0] != key:
        cache = (key, float(model.energy(np.zeros(model.n_dofs))))
        model._reference_cache = cache
    return cache[1]


def _backtrack(model, u, ev, res, dx, slope, alpha, line_search, first_only=False):
    """Armijo backtracking along ``dx`` from step length ``alpha``; (accepted, alpha)."""
    escale = ENERGY_ROUNDOFF * max(abs(ev.energy), float(np.linalg.norm(ev.force_scale))
                                   * float(np.max(np.abs(dx))) + 1e-300)
    tries = 1 if (first_only or not line_search) else MAX_BACKTRACKS
    for _ in range(tries):
        trial = u + alpha * dx
        e_trial = model.energy(trial)
        if np.isfinite(e_trial):
            if not line_search or e_trial <= ev.energy + ARMIJO_C * alpha * slope:
                return True, alpha
            if abs(e_trial - ev.energy) <= escale and residual_of(model.evaluate(trial, 1)) < res:
                return True, alpha  # round-off level: accept what lowers the residual
        alpha *= 0.5
    return False, alpha


def minimize(model, u0, factor: HessianFactor, *, tolerance=1e-9, max_iterations=30,
             line_search=True, reuse=True, slow_ratio=0.25, rigid=True,
             max_curvature_steps=MAX_CURVATURE_STEPS):
    """Minimise ``model``'s energy from ``u0``; returns a :class:`NewtonResult`.

    ``factor`` is the :class:`HessianFactor` to use (and reuse when ``reuse``
    and it is valid); it is left holding the last factorisation. A sheet held
    at a single vertex is first turned rigidly about it to its best
    orientation (:mod:`.rigid`) when ``rigid``. At most ``max_curvature_steps``
    negative-curvature steps are taken (a snap over a fold needs many).
    """
    clock = time.perf_counter
    out = NewtonResult(np.array(u0, dtype=float, copy=True), False, 0, math.inf, math.nan)
    tm = out.timings
    count0, sec0 = factor.count, factor.seconds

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
        out.factorizations = factor.count - count0
        tm["factorization"] = factor.seconds - sec0
        return out

    if not reuse:
        factor.valid = False
    pinned = False
    if rigid:
        from .rigid import best_rotation, pin_of

        pinned = pin_of(model) is not None
        if pinned:
            t0 = clock()
            out.u, out.rigid_rotation = best_rotation(model, out.u)
            tm["line_search"] += clock() - t0
            if out.rigid_rotation:
                factor.valid = False
    u = out.u
    watch = None
    ev = evaluate(u, 1)
    res = residual_of(ev)
    e_floor = roundoff_energy(model)
    # below this no state can be stress-free to the tolerance (the light is fixed here)
    e_gate = tolerance**2 * light_energy_bound(model) + e_floor
    out.history.append((0, ev.energy, res, 0.0, 0.0))
    if not np.isfinite(ev.energy):
        return finish(False, "the starting state is inverted")
    for it in range(1, max_iterations + 1):
        if res <= tolerance:
            return finish(True)
        if ev.energy <= e_gate:
            # a (nearly) stress-free state, e.g. a pinned sheet turned edge-on to the
            # light or a shell back at its rest shape without light: its forces are all
            # round-off, so its own relative residual means nothing. The energy is a
            # sum of non-negative terms: below tolerance^2 of the reference state's
            # (plus the round-off floor) the state is a global minimiser.
            e_ref = stress_free_reference(model)
            if ev.energy <= tolerance**2 * e_ref + e_floor:
                # reported as the certificate: sqrt of the energy above round-off
                # relative to the reference's, a relative strain like the residual
                res = 0.0 if e_ref == 0.0 else math.sqrt(max(ev.energy - e_floor, 0.0) / e_ref)
                return finish(True, "stress-free")
        if not np.all(np.isfinite(ev.gradient)):
            return finish(False, "non-finite gradient")
        fresh = not (factor.valid and reuse)
        if fresh:
            full = evaluate(u, 2)
            if not np.all(np.isfinite(full.hessian_data)):
                return finish(False, "non-finite Hessian")
            try:
                factor.factorize(full.hessian_data)
            except (FloatingPointError, RuntimeError) as exc:
                return finish(False, f"factorisation failed: {exc}")
            out.shifted_iterations += factor.tau > 0.0
            if factor.negative_pivots and out.curvature_steps < max_curvature_steps:
                t0 = clock()
                moved = curvature_step(model, u, ev, full.hessian_data, factor)
                tm["line_search"] += clock() - t0
                out.curvature_steps += 1
                if moved is not None:
                    u = out.u = moved
                    ev = evaluate(u, 1)
                    res = residual_of(ev)
                    out.history.append((it, ev.energy, res, -1.0, factor.tau))
                    continue
        t0 = clock()
        dx = -factor.solve(ev.gradient)
        tm["solve"] += clock() - t0
        if not np.all(np.isfinite(dx)):
            factor.valid = False
            return finish(False, "the linear solve gave non-finite values")
        slope = float(ev.gradient @ dx)
        if slope >= 0.0 and not fresh:
            factor.valid = False  # a stale factorisation gave no descent: refactorise
            continue
        t0 = clock()
        if watch is not None:
            # at a watchdog point: keep it if the step from it ends below the
            # Armijo line of the point the watchdog left; else go back there
            u0, ev0, res0, dx0, slope0 = watch
            watch = None
            trial = u + dx
            e_trial = model.energy(trial)
            if np.isfinite(e_trial) and e_trial <= ev0.energy + ARMIJO_C * slope0:
                accepted, alpha = True, 1.0
            else:
                u, ev, res, dx, slope = u0, ev0, res0, dx0, slope0
                accepted, alpha = _backtrack(model, u, ev, res, dx, slope, 0.5, line_search)
                trial = u + alpha * dx
        else:
            accepted, alpha = _backtrack(model, u, ev, res, dx, slope, 1.0, line_search, first_only=True)
            if not accepted and line_search:
                trial = u + dx
                if np.isfinite(model.energy(trial)):
                    # watchdog (Chamberlain et al. 1982; Nocedal & Wright sec. 15.6):
                    # the full Newton step of a stiff shell is right in its bending
                    # part but stretches to second order, so the energy can rise
                    # (the Maratos effect); accept it for one iteration
                    watch = (u, ev, res, dx, slope)
                    accepted, alpha = True, 1.0
                    factor.valid = False
            if not accepted:
                accepted, alpha = _backtrack(model, u, ev, res, dx, slope, 0.5, line_search)
                trial = u + alpha * dx
            elif watch is None:
                trial = u + alpha * dx
        tm["line_search"] += clock() - t0
        if not accepted:
            if not fresh:
                factor.valid = False
                continue
            return finish(False, "the line search found no decrease")
        u = out.u = trial
        out.iterations = it
        ev_new = evaluate(u, 1)
        res_new = residual_of(ev_new)
        if res_new > slow_ratio * res or watch is not None:
            factor.valid = False  # slow progress: refactorise at the new iterate
        ev, res = ev_new, res_new
        out.history.append((it, ev.energy, res, alpha, factor.tau))
    if res <= tolerance:
        return finish(True)
    return finish(False, f"no convergence in {max_iterations} iterations (residual {res:.3g})")
