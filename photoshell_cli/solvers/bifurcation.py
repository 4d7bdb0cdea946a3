"""Critical points of the symmetric branch and branch switching.

A symmetric structure (the light-curled disc is a bowl) stays on its
symmetric branch until a critical load, where a (near-double) eigenvalue of
the Hessian crosses zero and the structure gives way to a less symmetric
shape (a cylinder, a cone). A real mesh and support are slightly imperfect,
so the path that minimisation follows leaves the symmetric branch smoothly,
a little before the perfect structure's critical point, and its own
smallest eigenvalue never crosses zero. The critical point is therefore
found on the *symmetric branch itself*:

1. **Trigger.** Every converged primary state reports its spectrum and the
   monitor's ``asymmetry``. The analysis starts when a state has a negative
   eigenvalue or its asymmetry grew by more than ``detect`` over the last
   symmetric state (the *anchor*).
2. **Critical modes.** Among the anchor's smallest eigenpairs, the mode
   whose eigenvalue extrapolates to zero first (slope against the previous
   primary state, modes matched by M-overlap) is critical; every falling
   mode that reaches zero within ``PAIR_REACH`` times as far is held with it
   (the other half of a near-double pair); when that leaves one mode, the
   falling mode that reaches zero next is held too (under a strong slant the
   two halves of a double mode fall at different rates). Their amplitudes
   ``Phi^T M u`` are fixed at the anchor's.
3. **Symmetric branch.** Newton on the constrained problem
   (:func:`newton_constrained`) follows the branch from the anchor, each
   solve started from the constrained tangent predictor, until the smallest
   eigenvalue of the *unconstrained* Hessian is negative.
4. **Refinement.** Illinois regula falsi on the smallest eigenvalue, each
   evaluation a constrained solve from the nearest bracket state, until the
   load bracket is below the tolerance.
5. **Branch switching.** At the current load the symmetric branch is solved
   again and pushed along the critical eigenvector, with a deterministic sign
   (``sign = +1``: the branch the monitor orients in [0, 90) degrees, ``-1``:
   [90, 180)), and minimised (``switch = "mode"``), or the imperfect path's
   own choice is kept (``"natural"``).

The analysis never writes files: it returns typed records (:mod:`.records`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from . import spectrum as sp
from .newton import NewtonOptions
from .records import LossOfStability, NoCrossing, code

#: Without a slope: modes whose eigenvalues lie within this relative gap of the smallest are held.
PAIR_GAP = 0.25
#: Falling modes that extrapolate to zero within this factor of the critical one's distance are held.
PAIR_REACH = 2.0
#: Halvings of a follow step of the symmetric branch whose constrained Newton failed.
FOLLOW_CUTS = 4
#: Largest number of follow steps of the symmetric branch beyond the anchor.
MAX_FOLLOW_STEPS = 60
#: Push along the critical mode, relative to the problem's size, for branch switching.
SWITCH_AMPLITUDE = 1e-3
#: The held amplitudes are met when ``|C u - c|`` is below this, relative to ``1 + |c|``.
CONSTRAINT_TOLERANCE = 1e-10
#: The shortest first step of a critical-point search (intensity units).
MIN_SEARCH_STEP = 1e-12
#: Halvings of a constrained Newton step whose residual did not fall.
CONSTRAINED_BACKTRACKS = 12
#: Evaluations of the eigenvalue before the refinement stops where it is.
MAX_REFINE_EVALUATIONS = 40


@dataclass(frozen=True)
class BifurcationOptions:
    """The case's ``[stability]`` keys the analysis uses (docs/guide/cases.md)."""

    eigenvalues: int
    tolerance: float     # load bracket of a refined critical point
    detect: float
    split: float
    sign: int
    switch: str
    refine: bool


@dataclass
class PrimaryState:
    time: float
    u: np.ndarray
    eigenvalues: np.ndarray
    vectors: np.ndarray | None
    asymmetry: float


@dataclass
class ConstrainedResult:
    u: np.ndarray
    converged: bool
    iterations: int
    residual: float
    evaluation: object
    multipliers: np.ndarray
    reason: str = ""


def newton_constrained(problem, u0, t, factor, C, c, options: NewtonOptions, *, predictor=None):
    """Newton on the stationarity of ``E(., t)`` subject to ``C u = c``.

    ``C`` (m, n) holds the amplitudes held fixed (``Phi^T M`` for critical
    modes ``Phi``): with them held, a symmetric branch can be followed past
    its critical point. The KKT system ``[H C^T; C 0]`` is solved by a Schur
    complement on a factorisation of ``H`` (indefinite allowed): ``m + 1``
    solves per factorisation. Converged when ``||g + C^T mu|| / ||f||`` is
    below the tolerance; ``mu`` (the constraint forces) measures how far the
    state is from being on the symmetric branch by itself. ``predictor``
    (n,) replaces ``u0`` as the first iterate."""
    u = np.array(u0 if predictor is None else predictor, dtype=float, copy=True)
    C = np.atleast_2d(C)
    m = C.shape[0]
    mu = np.zeros(m)
    ev = problem.evaluate(u, t, 2)

    def kkt(ev, mu):
        fn = float(np.linalg.norm(ev.force_scale)) or 1.0
        return float(np.linalg.norm(ev.gradient + C.T @ mu)) / fn

    res = kkt(ev, mu)
    for it in range(options.max_iterations + 1):
        feasible = float(np.max(np.abs(C @ u - c))) <= CONSTRAINT_TOLERANCE * (1.0 + float(np.max(np.abs(c))))
        if it > 0 and res <= options.tolerance and feasible:
            return ConstrainedResult(u, True, it, res, ev, mu)
        if it == options.max_iterations:
            break
        try:
            factor.exact(ev.hessian)
        except (FloatingPointError, RuntimeError) as exc:
            return ConstrainedResult(u, False, it, res, ev, mu, f"factorisation failed: {exc}")
        Z = factor.solve(np.column_stack([ev.gradient, *C]))
        y, X = -Z[:, 0], Z[:, 1:]          # H y = -g, H X = C^T
        S = C @ X
        # H du + C^T mu = -g ; C du = c - C u   =>   mu = S^-1 (C y - (c - C u))
        mu_new = np.linalg.solve(S, C @ y - (c - C @ u))
        du = y - X @ mu_new
        if not np.all(np.isfinite(du)):
            return ConstrainedResult(u, False, it, res, ev, mu, "non-finite Newton step")
        alpha = 1.0
        for _ in range(CONSTRAINED_BACKTRACKS):
            trial = u + alpha * du
            ev_t = problem.evaluate(trial, t, 2)
            if np.isfinite(ev_t.energy):
                res_t = kkt(ev_t, mu_new)
                if res_t < res or res_t <= options.tolerance or (alpha == 1.0 and it == 0):
                    break
            alpha *= 0.5
        else:
            return ConstrainedResult(u, False, it, res, ev, mu, "no damped step lowers the residual")
        u, ev, res, mu = trial, ev_t, res_t, mu_new
    return ConstrainedResult(u, False, options.max_iterations, res, ev, mu,
                             f"no convergence in {options.max_iterations} iterations (residual {res:.3g})")


def constrained_tangent(problem, u, t, factor, C):
    """``du/dt`` along the constrained branch at ``(u, t)`` (``factor`` holds ``H(u, t)``):
    ``H z + C^T nu = -dg/dt``, ``C z = 0``."""
    gt = problem.load_derivative(u, t)
    Z = factor.solve(np.column_stack([gt, *np.atleast_2d(C)]))
    y, X = -Z[:, 0], Z[:, 1:]
    nu = np.linalg.solve(C @ X, C @ y)
    return y - X @ nu


def refine_critical(lam_of, t_lo, lam_lo, t_hi, lam_hi, *, tol, max_evaluations=MAX_REFINE_EVALUATIONS):
    """A zero of the smallest eigenvalue in ``[t_lo, t_hi]`` (``lam_lo > 0 > lam_hi``).

    ``lam_of(t)`` returns the smallest eigenvalue on the branch at ``t`` (or
    None when the branch cannot be followed there). Illinois regula falsi
    (Dowell & Jarratt 1971), each trial kept a quarter of the target width
    away from the bracket's ends so that the bracket closes from both sides,
    until the bracket is below ``tol`` or a trial cannot be solved (then the
    last bracket is kept, both of its ends solved). Returns ``(t_lo, lam_lo,
    t_hi, lam_hi, evaluations)``; the eigenvalues are the true ones at the ends."""
    side = 0
    n = 0
    f_lo, f_hi = lam_lo, lam_hi  # Illinois-weighted values
    while abs(t_hi - t_lo) > tol and n < max_evaluations:
        w = t_hi - t_lo
        eps = 0.25 * tol * math.copysign(1.0, w)
        t = t_lo + f_lo / (f_lo - f_hi) * w
        lo, hi = sorted((t_lo + eps, t_hi - eps))
        t = min(max(t, lo), hi)
        if not min(t_lo, t_hi) < t < max(t_lo, t_hi):
            t = 0.5 * (t_lo + t_hi)
        lam = lam_of(t)
        n += 1
        if lam is None:
            break  # keep the last bracket whose ends were both solved
        if lam > 0.0:
            t_lo, lam_lo, f_lo = t, lam, lam
            if side == 1:
                f_hi *= 0.5
            side = 1
        else:
            t_hi, lam_hi, f_hi = t, lam, lam
            if side == -1:
                f_lo *= 0.5
            side = -1
    return t_lo, lam_lo, t_hi, lam_hi, n


class SymmetricBranch:
    """Watches the primary path; finds, refines and switches at its critical point."""

    def __init__(self, problem, monitor, factor, newton: NewtonOptions, options: BifurcationOptions,
                 *, step: float, eigensolver: str = "lobpcg"):
        self.problem = problem
        self.monitor = monitor
        self.factor = factor
        self.newton = newton
        self.options = options
        self.step = step
        self.eigensolver = eigensolver
        self.history: list[PrimaryState] = []  # the last symmetric states (anchor candidates)

    # -- observation ---------------------------------------------------------------
    def remember(self, t, u, spectrum, asymmetry):
        """Keep a symmetric primary state as a possible anchor."""
        self.history.append(PrimaryState(t, u.copy(), spectrum.eigenvalues, spectrum.vectors, asymmetry))
        del self.history[:-2]

    def triggered(self, spectrum, asymmetry) -> bool:
        """Has the state left the symmetric branch (or lost stability)?"""
        if spectrum.negative:
            return True
        if not self.history:
            return False
        return asymmetry - self.history[-1].asymmetry > self.options.detect

    def critical_modes(self) -> np.ndarray:
        """Columns of the modes held on the symmetric branch (module doc, item 2)."""
        a = self.history[-1]
        vals = a.eigenvalues
        mass = self.problem.mass
        if len(self.history) == 2 and self.history[0].vectors is not None:
            b = self.history[0]
            dt = a.time - b.time
            prev = b.eigenvalues[sp.mode_matching(b.vectors, a.vectors, mass)]
            slope = (vals - prev) / dt if dt != 0.0 else np.zeros_like(vals)
            falling = slope * np.sign(dt) < 0.0
            reach = np.where(falling, vals / np.maximum(np.abs(slope), 1e-300), np.inf)
            if np.isfinite(reach).any():
                first = float(np.min(reach))
                held = [j for j in range(len(vals)) if reach[j] <= PAIR_REACH * first]
                if len(held) == 1:
                    k = held[0]
                    others = [j for j in range(len(vals)) if j != k and np.isfinite(reach[j])]
                    if others:
                        held.append(min(others, key=lambda j: reach[j]))
                return a.vectors[:, sorted(held)]
        lam = vals[0]
        held = [j for j in range(len(vals)) if abs(vals[j] - lam) <= PAIR_GAP * abs(lam)]
        return a.vectors[:, held]

    def _spectrum(self, u, t, hessian, start=None):
        return sp.analyse(self.problem, u, t, hessian, self.factor, max(self.options.eigenvalues, 2),
                          start=start, method=self.eigensolver)

    # -- the analysis --------------------------------------------------------------
    def locate(self, t_now: float, step_index: int):
        """Follow the symmetric branch from the anchor and refine its critical point.

        Returns ``(record, critical)`` with ``critical`` the private state the
        switch needs (or None with a :class:`NoCrossing`), or None without an anchor."""
        if not self.history or self.history[-1].vectors is None:
            return None
        clock = time.perf_counter()
        problem = self.problem
        anchor = self.history[-1]
        Phi = self.critical_modes()
        C = (Phi * problem.mass[:, None]).T
        c = C @ anchor.u
        end_sign = math.copysign(1.0, t_now - anchor.time) if t_now != anchor.time else 1.0
        # follow in steps no longer than the schedule's nor than the step that triggered
        h = end_sign * min(self.step, max(abs(t_now - anchor.time), MIN_SEARCH_STEP))
        t_lo, u_lo, lam_lo = anchor.time, anchor.u, float(anchor.eigenvalues[0])
        vec_lo = anchor.vectors
        hi = None
        lo_solved = None
        evaluations = 0
        cuts = 0
        tangent = None
        for _ in range(MAX_FOLLOW_STEPS + FOLLOW_CUTS):
            t_try = t_lo + h
            pred = None if tangent is None else u_lo + h * tangent
            r = newton_constrained(problem, u_lo, t_try, self.factor, C, c, self.newton, predictor=pred)
            evaluations += 1
            if not r.converged:
                cuts += 1
                if cuts > FOLLOW_CUTS:
                    break
                h *= 0.5
                continue
            spec = self._spectrum(r.u, t_try, r.evaluation.hessian, start=vec_lo)
            lam = float(spec.eigenvalues[0])
            if lam < 0.0 or spec.negative:
                hi = (t_try, r, spec)
                break
            t_lo, u_lo, lam_lo, vec_lo = t_try, r.u, lam, spec.vectors
            lo_solved = (r, spec)
            tangent = constrained_tangent(problem, r.u, t_try, self.factor, C)
            if abs(t_try - anchor.time) > MAX_FOLLOW_STEPS * self.step:
                break
        if hi is None:
            rec = NoCrossing(step=step_index, followed_to_time=float(t_lo), modes_held=int(Phi.shape[1]),
                             code=code("held_stable"),
                             evaluations=evaluations, wall_time=time.perf_counter() - clock)
            return rec, None
        t_hi, r_hi, spec_hi = hi
        solved = {t_hi: (r_hi, spec_hi)}  # time -> (constrained result, spectrum)
        if lo_solved is not None:
            solved[t_lo] = lo_solved
        starts = {anchor.time: anchor.u}

        def lam_of(tt):
            nonlocal evaluations
            starts.update({k: v[0].u for k, v in solved.items()})
            near = min(starts, key=lambda s: abs(s - tt))
            r = newton_constrained(problem, starts[near], tt, self.factor, C, c, self.newton)
            evaluations += 1
            if not r.converged:
                return None
            vec = (solved.get(near) or (None, spec_hi))[1].vectors
            spec = self._spectrum(r.u, tt, r.evaluation.hessian, start=vec)
            solved[tt] = (r, spec)
            return float(spec.eigenvalues[0])

        lam_hi0 = float(spec_hi.eigenvalues[0])
        lam_hi = lam_hi0
        if self.options.refine:
            t_lo, lam_lo, t_hi, lam_hi, _ = refine_critical(lam_of, t_lo, lam_lo, t_hi, lam_hi,
                                                            tol=self.options.tolerance)
        if t_lo not in solved:  # the anchor itself: solve it on the constrained branch
            lam_of(t_lo)
        s_lo = solved[t_lo][1] if t_lo in solved else sp.Spectrum(anchor.eigenvalues, anchor.vectors, 0)
        r_hi, s_hi = solved[t_hi]
        l0, l1 = float(s_lo.eigenvalues[0]), float(s_hi.eigenvalues[0])
        t_c = t_lo + (t_hi - t_lo) * (l0 / (l0 - l1) if l0 != l1 else 0.5)
        v = s_hi.vectors[:, 0]
        direction, mode_aniso = self.monitor.orientation(r_hi.u, v, t=t_hi)
        fscale = float(np.linalg.norm(r_hi.evaluation.force_scale)) or 1.0
        lam_c = s_lo.eigenvalues + (s_hi.eigenvalues - s_lo.eigenvalues) * (t_c - t_lo) / (t_hi - t_lo)
        rec = LossOfStability(
            time=float(t_c), step=step_index, bracket_time=(float(t_lo), float(t_hi)),
            tolerance=float(abs(t_hi - t_lo)), tolerance_requested=self.options.tolerance,
            critical_eigenvalues=[float(x) for x in lam_c],
            eigenvalues_below=[float(x) for x in s_lo.eigenvalues],
            eigenvalues_above=[float(x) for x in s_hi.eigenvalues],
            eigenvalue_gap=float((lam_c[1] - lam_c[0]) / abs(anchor.eigenvalues[0])) if len(lam_c) > 1 else None,
            negative_above=s_hi.negative, mode_direction_deg=direction, mode_anisotropy=mode_aniso,
            modes_held=int(Phi.shape[1]), anchor_time=float(anchor.time), anchor_asymmetry=float(anchor.asymmetry),
            constraint_force=float(np.linalg.norm(C.T @ r_hi.multipliers)) / fscale,
            evaluations=evaluations, first_crossing_step_eigenvalue=lam_hi0,
            wall_time=time.perf_counter() - clock)
        critical = {"u": r_hi.u, "v": v, "t": float(t_hi), "V": s_hi.vectors[:, :max(int(Phi.shape[1]), 1)],
                    "C": C, "c": c}
        return rec, critical

    def switch(self, rec: LossOfStability, critical: dict, minimize_at, t_now, u_natural):
        """Leave the critical point along its mode with the configured sign.

        At the current load ``t_now`` the symmetric branch is solved again
        (constrained) and pushed along the critical mode ``v`` by the amplitude
        the path's own state has in the critical modes there, with the sign
        that makes the monitor orient the push in [0, 90) degrees (``sign =
        +1``) or [90, 180) (``-1``); the pushed state is minimised. Near a
        double eigenvalue the orientation may be almost free: if the requested
        one is not stable, the minimisation turns it, and ``branch_chosen``
        says where it landed. ``minimize_at(t, u0)`` returns a converged result
        or None. Returns ``(t, result)`` or None."""
        problem, monitor = self.problem, self.monitor
        v, V = critical["v"], critical["V"]
        t = t_now
        r = newton_constrained(problem, critical["u"], t, self.factor, critical["C"], critical["c"], self.newton)
        if r.converged:
            u_sym = r.u
        else:  # fall back on the critical state itself
            u_sym, t = critical["u"], critical["t"]
        d = u_natural - u_sym if t == t_now else np.zeros_like(u_sym)
        amp = float(np.linalg.norm(V.T @ (problem.mass * d)))  # M-norm of the path's mode content
        floor = SWITCH_AMPLITUDE * problem.size / max(float(np.max(np.abs(v))), 1e-300)
        amp = max(amp, floor)
        plus = monitor.orientation(u_sym, v, t=t)[0]
        s = 1.0 if (plus < 90.0) == (self.options.sign > 0) else -1.0
        pushed = u_sym + s * amp * v
        push_dir = monitor.orientation(u_sym, pushed - u_sym, t=t)[0]
        result = minimize_at(t, pushed)
        if result is None:
            return None
        direction = monitor.orientation(result.u, t=t)[0]
        want = (0.0, 90.0) if self.options.sign > 0 else (90.0, 180.0)
        rec.branch_chosen = {
            "sign": self.options.sign, "push": s, "push_amplitude": amp, "push_direction_deg": float(push_dir),
            "curvature_direction_deg": direction, "asymmetry": monitor.asymmetry(result.u, t=t),
            "as_requested": bool(want[0] <= direction < want[1]),
        }
        return t, result
