"""One point of a non-potential problem's path: its steady state, stability and tangent.

A problem whose ``potential`` is False (:mod:`..problem`) has a residual ``F`` in
the gradient's place and its Jacobian ``J`` (not symmetric) in the Hessian's,
and no energy to go downhill on. :class:`SteadyCorrector` is the
:class:`.point.Corrector` for it, with the same interface, so the follower,
the arclength corrector and the fold's way round take it as they take the
other:

* **correct**: Newton on ``F = 0`` (:func:`..newton.solve`, whose line search
  judges ``||F||``) from the predictor, then from the last steady state; there
  is no minimiser to fall back on, and :meth:`minimize` is Newton too;
* **settle**: one factorisation of ``J`` at the steady state gives the tangent
  ``du/dt = -J^-1 dF/dt`` and is the shift-invert operator of the growth rates
  (:mod:`..relaxation`); one factorisation of the relaxation matrix ``B``
  (symmetric, on the second :class:`~..linear.Factor`) gives the mechanical
  inertia and its smallest eigenpairs. The point's :class:`~..spectrum.Spectrum`
  carries both (``Spectrum.rates``), and its ``negative`` counts the unstable
  directions;
* **leave** a mechanically unstable steady state (``B`` indefinite: the problem
  ``held(u, t)`` at the state's photo-curvature has a saddle there): on the fast
  time scale the state goes down the held problem's energy from ``B``'s lowest
  mode (:func:`held_descent`); the slow state then relaxes (the held problem of
  the new state, minimised again, until the state stops moving), and Newton on
  ``F`` settles it. Newton alone would come back to the unstable steady state it
  started next to: it finds a zero of ``F``, not a stable one.
"""

from __future__ import annotations

import time as _time

import numpy as np

from .. import relaxation as rx
from .. import spectrum as sp
from ..newton import minimize, solve
from .point import Corrector, jump, moved_along
from .snap import snap_budget
from .state import Point

#: The mechanical matrix's smallest eigenpairs computed at each steady state (the buckling
#: modes of a symmetric sheet come in pairs).
MECHANICAL_MODES = 2
#: Relaxations of the slow state after a mechanical escape (each the held problem minimised
#: at the last state's photo-curvature), at most...
MAX_RELAXATIONS = 30
#: ...until one moves no vertex farther than this times the problem's size.
RELAXED = 1e-6


def held_descent(problem, u, t, start, factor, options, *, relaxations=0, method="lobpcg"):
    """``(result, relaxations)``: the minimum of ``problem.held(u, t)`` (the potential
    problem of the state ``u``'s photo-curvature held) from ``start``, on ``factor`` (a
    symmetric solver's; a snap's budget of iterations, :func:`.snap.snap_budget`); then up to ``relaxations`` times the held problem of the minimum's
    own photo-curvature, minimised again from it, until a minimisation moves no vertex
    farther than ``RELAXED`` of the size (module doc). ``result`` is the last minimisation's
    (not converged if one failed); ``relaxations`` how many were made."""
    held = problem.held(u, t)
    eig = sp.eigensolver_for(held, method)
    r = minimize(held, start, t, factor, snap_budget(options), eigensolver=eig)
    done = 0
    while r.converged and done < relaxations:
        held = problem.held(r.u, t)
        nxt = minimize(held, r.u, t, factor, options, eigensolver=eig)
        done += 1
        moved = jump(nxt.u, r.u)
        r = nxt
        if moved <= RELAXED * problem.size:
            break
    return r, done


def decay_spectrum(rates: rx.Rates, mass) -> sp.Spectrum:
    """The :class:`~..spectrum.Spectrum` of a steady state: its ``eigenvalues`` the decay
    rates ``Re mu = -Re lambda`` (ascending: positive is stable; a potential problem's
    eigenvalues of ``H v = lambda M v`` are the same for its own relaxation), its ``vectors``
    the modes' real parts (M-normalised), so that the step control, the trend and the fold's
    way round read a steady state's spectrum as they read an energy's; ``negative`` the
    unstable directions, ``rates`` the rates themselves."""
    vals = -np.real(rates.rates)
    vecs = None
    if rates.vectors is not None and rates.vectors.shape[1]:
        vecs = np.real(rates.vectors).copy()
        norm = np.sqrt(np.sum(vecs * vecs * mass[:, None], axis=0))
        vecs /= np.where(norm > 0, norm, 1.0)
    return sp.Spectrum(vals, vecs, rates.unstable, rates=rates)


class SteadyCorrector(Corrector):
    """The corrector of a non-potential problem (module doc). ``factor`` factorises ``J``
    (a non-symmetric solver's), ``mechanical`` factorises ``B`` (a symmetric one's)."""

    can_snap = False   # no energy to go down

    def __init__(self, problem, factor, options, accounts, mechanical):
        super().__init__(problem, factor, options, accounts)
        self.mechanical = mechanical
        self.eigensolver = None   # no energy: no negative-curvature steps, no neutral-mode check

    # -- correct ----------------------------------------------------------------------
    def minimize(self, u0, t, **kw):
        """Newton on ``F = 0`` from ``u0`` (no energy to minimise); ``budget`` iterations at
        most (``solver.max_iterations`` without)."""
        r = solve(self.problem, u0, t, self.factor, self.options.newton, held_key=kw.get("held_key"),
                  max_iterations=kw.get("budget"))
        self.accounts.absorb(r)
        return r

    def correct(self, here: Point | None, start, t_next, *, minimise=True, budget=None):
        """The steady state at ``t_next`` next to ``start``: Newton from the predictor, then
        (``minimise``) from the last steady state ``here``; ``budget`` iterations each at most."""
        held = None if here is None else ("state", here.t)
        r = self.minimize(start, t_next, held_key=held, budget=budget)
        if not r.converged and minimise and here is not None and start is not here.u:
            r = self.minimize(here.u, t_next, budget=budget)
        return r

    # -- settle -----------------------------------------------------------------------
    def _mechanical(self, u, t, relaxation, k, start=None) -> sp.Spectrum | None:
        """The inertia of ``B`` (its null modes, ``problem.null_space``, not counted:
        :func:`..spectrum.analyse`) and its ``k`` smallest eigenpairs, or None when it cannot
        be factorised."""
        return sp.analyse_or_inertia(self.problem, u, t, relaxation, self.mechanical, k, start=start,
                                     method=self.options.eigensolver, key=("relaxation", t))

    def _reduced(self, u, t, relaxation) -> dict:
        """The growth rates' reduced operator (:func:`..relaxation.growth_rates`, "Through the
        state") where the problem offers ``coupling`` and is not solved densely: ``B``
        factorised again only if the eigen-solve left another matrix on the factor."""
        coupling = getattr(self.problem, "coupling", None)
        if coupling is None or self.problem.n <= rx.DENSE_SIZE:
            return {}
        if not self.mechanical.holds(("relaxation", t)):
            self.mechanical.exact(relaxation, key=("relaxation", t))
        return {"coupling": coupling(u, t), "relaxation_factor": self.mechanical}

    def leave(self, point: Point):
        """The stable steady state below a mechanically unstable ``point`` (module doc), or
        None when ``B`` is positive definite there or its modes are unknown."""
        spec = point.spectrum
        rates = None if spec is None else spec.rates
        if rates is None or not rates.mechanical_negative or rates.mechanical_vectors is None:
            return None
        u, t = point.u, point.t
        start = moved_along(self.problem, u, rates.mechanical_vectors[:, 0])
        down, _ = held_descent(self.problem, u, t, start, self.mechanical, self.options.newton,
                               relaxations=MAX_RELAXATIONS, method=self.options.eigensolver)
        self.accounts.absorb(down)
        if not down.converged:
            return down
        return self.minimize(down.u, t)

    def settle(self, u, t, result, here: Point | None, *, quiet=False, warm=None, rates=True) -> Point:
        """Tangent, mechanical inertia and (``rates``) growth rates at a converged steady
        state (the Arnoldi iteration started from ``here``'s leading modes)."""
        o = self.options
        asked = o.eigenvalues > 0 and rates
        ev = self._hessian_at(result, t)
        t0 = _time.perf_counter()
        try:
            self.factor.exact(ev.hessian, key=("state", t), low_rank=ev.low_rank)
        except (FloatingPointError, RuntimeError):
            self.accounts.add("stability", _time.perf_counter() - t0)
            return Point(u, t, result, None, None, None)
        spec = None
        if o.check_stability:
            B = self.problem.relaxation(u, t)
            before = None if here is None or here.spectrum is None else here.spectrum.rates
            warm = None if before is None else before.mechanical_vectors
            k = MECHANICAL_MODES if o.eigenvalues > 0 else 0
            mech = self._mechanical(u, t, B, k, start=warm)
            neg = None if mech is None else mech.negative
            rates = None
            if asked:
                try:
                    reduced = self._reduced(u, t, B)
                    rates = rx.growth_rates(self.problem, ev.hessian, B, self.factor, o.eigenvalues,
                                            start=rx.leading_mode_start(before), mechanical_negative=neg,
                                            low_rank=ev.low_rank, **reduced)
                except Exception:  # noqa: BLE001 - ARPACK did not converge: the inertia alone
                    rates = None
            if rates is None:   # none asked for (True), or ARPACK failed outright (False)
                rates = rx.Rates(np.empty(0, complex), None, 0.0, neg, converged=not asked)
            if mech is not None and len(mech.eigenvalues):
                rates.mechanical, rates.mechanical_vectors = mech.eigenvalues, mech.vectors
            spec = decay_spectrum(rates, self.problem.mass)
        self.accounts.add("stability", _time.perf_counter() - t0)
        z, gt = (None, None)
        if o.predictor == "tangent":
            z, gt = self.tangent(u, t)
        return Point(u, t, result, spec, z, gt)
