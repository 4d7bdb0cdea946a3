"""Critical points of the symmetric branch, branch switching and the return path.

The light-curled disc stays a bowl (equal principal curvatures) until a
critical intensity, where a near-double eigenvalue of the Hessian crosses
zero and the bowl gives way to a cylinder or a cone. A real mesh and clamp
are slightly imperfect, so a sheet followed by minimisation leaves the bowl
smoothly, a little before the perfect sheet's critical point, and its own
smallest eigenvalue never crosses zero. This module therefore finds the
critical point on the *symmetric branch* itself:

1. **Trigger.** Along the primary branch every converged step reports its
   spectrum (:mod:`.stability`) and its shape anisotropy
   ``(k1 - k2) / (|k1| + |k2|)`` of the area-averaged curvature tensor. The
   analysis starts when a state has a negative eigenvalue or its anisotropy
   has grown by more than ``detect`` over the last symmetric state (the
   *anchor*).
2. **Critical modes.** Among the smallest eigenpairs at the anchor, the mode
   whose eigenvalue extrapolates to zero first (slope against the previous
   primary step), together with every falling mode that reaches zero within
   ``PAIR_REACH`` times as far (the other half of the near-double pair), is
   held; when that leaves one mode, the falling mode that reaches zero next is
   held with it (under strongly slanted light the two halves of the bowl's
   double mode fall at different rates). Their
   amplitudes ``Phi^T M u`` are fixed at the anchor's.
3. **Symmetric branch.** Newton on the constrained problem
   (:func:`.stability.newton_constrained`) follows the branch from the
   anchor in steps of the schedule's step until the smallest eigenvalue of the
   *unconstrained* Hessian is negative; the constraint forces stay at the
   level of the imperfection (they are reported relative to the force scale).
4. **Refinement.** Illinois regula falsi on the smallest eigenvalue, each
   evaluation a constrained Newton solve from the nearest bracket state, until
   the intensity bracket is below ``tolerance`` (default 1e-5).
5. **Branch switching.** At the unstable end of the bracket the state is
   pushed along the critical eigenvector, with a deterministic sign
   (``sign = +1``: the branch that curls across a direction in [0, 90)
   degrees, ``-1``: in [90, 180)), and minimised; the main path continues from
   there (``switch = "mode"``) or keeps the imperfect sheet's own choice
   (``switch = "natural"``).

On the way back (the intensity falling on the secondary branch) the first
state whose anisotropy drops below ``split`` is the return to a bowl; its
intensity and the hysteresis ``I_c - I_return`` are recorded.

The analysis never writes files; it returns plain dicts for ``summary.json``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from . import stability as st

#: Without a slope: modes whose eigenvalues lie within this relative gap of the smallest are held.
PAIR_GAP = 0.25
#: Falling modes that extrapolate to zero within this factor of the critical one's distance are held.
PAIR_REACH = 2.0
#: Halvings of a follow step of the symmetric branch whose constrained Newton failed.
FOLLOW_CUTS = 4
#: Largest number of schedule steps the symmetric branch is followed beyond the anchor.
MAX_FOLLOW_STEPS = 60
#: Push along the critical mode, relative to the sheet's size, for branch switching.
SWITCH_AMPLITUDE = 1e-3


@dataclass
class StabilityOptions:
    eigenvalues: int = 4
    tolerance: float = 1e-5
    detect: float = 0.02
    split: float = 0.1
    sign: int = 1
    switch: str = "mode"
    refine: bool = True
    stop: str = "never"


def principal(c) -> tuple[float, float, float]:
    """Principal values (larger first) and the direction (deg, mod 180) of the
    larger one, of a tensor given as (xx, yy, xy)."""
    K = np.array([[c[0], c[2]], [c[2], c[1]]])
    w, V = np.linalg.eigh(K)
    direction = float(np.degrees(np.arctan2(V[1, 1], V[0, 1])) % 180.0)
    return float(w[1]), float(w[0]), direction


#: Curvatures below this (times the sheet's size) count as flat: their anisotropy is 0.
FLAT_CURVATURE = 1e-9


def anisotropy(k1: float, k2: float, size: float = 1.0) -> float:
    """``(k1 - k2) / (|k1| + |k2|)``: 0 for a bowl, 1 for a cylinder, 0 when flat
    (``|k1| + |k2|`` below ``FLAT_CURVATURE / size``)."""
    s = abs(k1) + abs(k2)
    return 0.0 if s * size <= FLAT_CURVATURE else float(abs(k1 - k2) / s)


def shape_of(model, u) -> dict:
    k1, k2, d = principal(model.mean_curvature_tensor(u))
    size = float(np.ptp(model.vertices, axis=0).max()) or 1.0
    return {"k1": k1, "k2": k2, "direction": d, "anisotropy": anisotropy(k1, k2, size)}


@dataclass
class PrimaryState:
    time: float
    intensity: float
    u: np.ndarray
    eigenvalues: np.ndarray
    vectors: np.ndarray | None
    anisotropy: float


class BifurcationAnalysis:
    """Watches the main path; finds, refines and switches at critical points."""

    def __init__(self, model, solver, schedule, control, options: StabilityOptions, *, mesh_size=1.0):
        self.model = model
        self.solver = solver
        self.schedule = schedule
        self.control = control
        self.options = options
        self.mesh_size = mesh_size
        self.mass = st.lumped_mass(model)
        self.history: list[PrimaryState] = []  # the last symmetric states (anchor candidates)
        self.records: list[dict] = []
        self.critical_intensity = None
        self.first_split_reported = False
        self.peak_intensity = 0.0

    # -- observation ---------------------------------------------------------------
    def intensity_of(self, t):
        return float(self.schedule.at(t)[0])

    def remember(self, t, u, spectrum, shape):
        """Keep a symmetric primary state as a possible anchor."""
        self.history.append(PrimaryState(t, self.intensity_of(t), u.copy(), spectrum.eigenvalues,
                                         spectrum.vectors, shape["anisotropy"]))
        del self.history[:-2]

    def triggered(self, spectrum, shape) -> bool:
        """Has the state left the symmetric branch (or lost stability)?"""
        if spectrum.negative:
            return True
        if not self.history:
            return False
        return shape["anisotropy"] - self.history[-1].anisotropy > self.options.detect

    # -- the analysis --------------------------------------------------------------
    def _critical_modes(self) -> np.ndarray:
        """Columns of the modes held on the symmetric branch (see module doc).

        With the previous primary step at hand, each anchor mode's eigenvalue is
        extrapolated to zero along its slope (modes matched by M-overlap); the
        mode that gets there first is critical, and every falling mode that
        gets there within ``PAIR_REACH`` times as far is its partner (the other
        half of a near-double pair, split by the mesh's imperfection). Without
        a previous step, the modes within ``PAIR_GAP`` of the smallest are held."""
        a = self.history[-1]
        vals = a.eigenvalues
        if len(self.history) == 2 and self.history[0].vectors is not None:
            b = self.history[0]
            dI = a.intensity - b.intensity
            ov = np.abs(b.vectors.T @ (self.mass[:, None] * a.vectors))
            prev = b.eigenvalues[np.argmax(ov, axis=0)]
            slope = (vals - prev) / dI if dI != 0.0 else np.zeros_like(vals)
            falling = slope * np.sign(dI) < 0.0
            reach = np.where(falling, vals / np.maximum(np.abs(slope), 1e-300), np.inf)
            if np.isfinite(reach).any():
                first = float(np.min(reach))
                held = [j for j in range(len(vals)) if reach[j] <= PAIR_REACH * first]
                if len(held) == 1:
                    # a strong slant (psi = 60) pulls the pair's descent apart, but the
                    # bowl's critical mode is double (the axis may point anywhere): the
                    # next falling mode is still the other half of the same bifurcation
                    k = held[0]
                    others = [j for j in range(len(vals)) if j != k and np.isfinite(reach[j])]
                    if others:
                        held.append(min(others, key=lambda j: reach[j]))
                return a.vectors[:, sorted(held)]
        lam = vals[0]
        held = [j for j in range(len(vals)) if abs(vals[j] - lam) <= PAIR_GAP * abs(lam)]
        return a.vectors[:, held]

    def _solve_constrained(self, t, u0, C, c):
        self.model.set_light(*self.schedule.at(t))
        return st.newton_constrained(self.model, u0, self.solver, C, c,
                                     tolerance=self.control.tolerance,
                                     max_iterations=self.control.max_iterations)

    def _spectrum(self, u, hdata, k=None):
        return st.spectrum(self.model, u, hdata, self.solver, k or max(self.options.eigenvalues, 2),
                           mass=self.mass)

    def locate(self, t_now) -> dict | None:
        """Follow the symmetric branch from the anchor and refine its critical point.

        Returns the bifurcation record with the critical state attached under
        the private keys ``_u`` (unstable side) and ``_v`` (critical mode)."""
        if not self.history or self.history[-1].vectors is None:
            return None
        clock = time.perf_counter()
        anchor = self.history[-1]
        Phi = self._critical_modes()
        C = (Phi * self.mass[:, None]).T
        c = C @ anchor.u
        sch = self.schedule
        # follow in steps no longer than the schedule's nor than the step that triggered
        h = min(self.control.step, max(t_now - anchor.time, 1e-12 * max(sch.end - sch.start, 1.0)))
        t_lo, u_lo, lam_lo = anchor.time, anchor.u, float(anchor.eigenvalues[0])
        hi = None
        lo_solved = None
        evaluations = 0
        cuts = 0
        for _ in range(MAX_FOLLOW_STEPS + FOLLOW_CUTS):
            t_try = min(t_lo + h, sch.end)
            r = self._solve_constrained(t_try, u_lo, C, c)
            evaluations += 1
            if not r.converged:
                cuts += 1
                if cuts > FOLLOW_CUTS:
                    break
                h *= 0.5
                continue
            t = t_try
            spec = self._spectrum(r.u, r.hessian_data)
            lam = float(spec.eigenvalues[0])
            if lam < 0.0 or spec.negative:
                hi = (t, r.u, lam, spec, r)
                break
            t_lo, u_lo, lam_lo = t, r.u, lam
            lo_solved = (r, spec)
            if t >= sch.end:
                break
        if hi is None:
            return {"kind": "no_crossing", "intensity": None, "time": None,
                    "note": f"the symmetric branch held its {Phi.shape[1]} critical mode(s) stable up to "
                            f"intensity {self.intensity_of(t_lo):.6g}",
                    "evaluations": evaluations, "wall_time": time.perf_counter() - clock}
        t_hi, u_hi, lam_hi, spec_hi, r_hi = hi
        solved = {t_hi: (r_hi, spec_hi)}  # time -> (constrained result, spectrum)
        if lo_solved is not None:
            solved[t_lo] = lo_solved

        starts = {anchor.time: anchor.u}  # states on the constrained branch, by time

        def lam_of(tt):
            nonlocal evaluations
            starts.update({k: v[0].u for k, v in solved.items()})
            near = min(starts, key=lambda s: abs(s - tt))
            r = self._solve_constrained(tt, starts[near], C, c)
            evaluations += 1
            if not r.converged:
                return None
            spec = self._spectrum(r.u, r.hessian_data)
            solved[tt] = (r, spec)
            return float(spec.eigenvalues[0])

        lam_hi0 = lam_hi
        if self.options.refine:
            t_lo, lam_lo, t_hi, lam_hi, _ = st.refine_critical(
                lam_of, t_lo, lam_lo, t_hi, lam_hi, tol=self.options.tolerance,
                intensity_of=self.intensity_of)
        if t_lo not in solved:  # the anchor itself: solve it on the constrained branch
            lam_of(t_lo)
        if t_lo in solved:
            s_lo = solved[t_lo][1]
        else:  # the anchor as the primary path found it
            s_lo = st.Spectrum(anchor.eigenvalues, anchor.vectors, 0)
        r_hi, s_hi = solved[t_hi]
        l0, l1 = float(s_lo.eigenvalues[0]), float(s_hi.eigenvalues[0])
        t_c = t_lo + (t_hi - t_lo) * (l0 / (l0 - l1) if l0 != l1 else 0.5)
        I_c, psi, theta = sch.at(t_c)
        v = s_hi.vectors[:, 0]
        direction, mode_aniso = st.mode_direction_deg(self.model, r_hi.u, v)
        fscale = float(np.linalg.norm(r_hi.evaluation.force_scale)) or 1.0
        mu = getattr(r_hi.evaluation, "multipliers", np.zeros(1))
        lam_interp = s_lo.eigenvalues + (s_hi.eigenvalues - s_lo.eigenvalues) * (t_c - t_lo) / (t_hi - t_lo)
        rec = {
            "kind": "loss_of_stability",
            "intensity": float(I_c), "time": float(t_c), "psi": float(psi), "theta": float(theta),
            "bracket": {"time": [float(t_lo), float(t_hi)],
                        "intensity": [self.intensity_of(t_lo), self.intensity_of(t_hi)]},
            "tolerance": float(abs(self.intensity_of(t_hi) - self.intensity_of(t_lo))),
            "tolerance_requested": self.options.tolerance,
            "critical_eigenvalues": [float(x) for x in lam_interp],
            "eigenvalues_below": [float(x) for x in s_lo.eigenvalues],
            "eigenvalues_above": [float(x) for x in s_hi.eigenvalues],
            "eigenvalue_gap": float((lam_interp[1] - lam_interp[0]) / abs(anchor.eigenvalues[0]))
            if len(lam_interp) > 1 else None,
            "negative_above": s_hi.negative,
            "mode_direction_deg": direction,
            "mode_anisotropy": mode_aniso,
            "modes_held": int(Phi.shape[1]),
            "anchor": {"time": float(anchor.time), "intensity": float(anchor.intensity),
                       "anisotropy": float(anchor.anisotropy)},
            "constraint_force": float(np.linalg.norm(C.T @ mu)) / fscale,
            "evaluations": evaluations,
            "first_crossing_step_eigenvalue": float(lam_hi0),
            "wall_time": time.perf_counter() - clock,
            "_u": r_hi.u, "_v": v, "_t": float(t_hi), "_V": s_hi.vectors[:, :max(int(Phi.shape[1]), 1)],
            "_C": C, "_c": c,
        }
        return rec

    def switch(self, rec, minimize_at, t_now, u_natural):
        """Leave the critical point along its mode with the configured sign.

        At the current step ``t_now`` the symmetric branch is solved again
        (constrained) and pushed along the critical mode ``v`` by the amplitude
        the sheet's own path has in the critical modes there (the branch's
        amplitude), with the sign that makes the push curl the sheet across a
        direction in [0, 90) degrees (``sign = +1``) or [90, 180) (``-1``); the
        pushed state is minimised. Near a double eigenvalue the cylinder's axis
        may be almost free: if the requested orientation is not a stable state
        the minimisation turns it, and ``branch_chosen`` says where it landed.

        ``minimize_at(t, u0)`` returns a converged Newton result or None.
        Returns ``(t, result)`` or None."""
        v, V = rec["_v"], rec["_V"]
        t = t_now
        r = self._solve_constrained(t, rec["_u"], rec["_C"], rec["_c"])
        if r.converged:
            u_sym = r.u
        else:  # fall back on the critical state itself
            u_sym, t = rec["_u"], rec["_t"]
        d = u_natural - u_sym if t == t_now else np.zeros_like(u_sym)
        amp = float(np.linalg.norm(V.T @ (self.mass * d)))  # M-norm of the natural path's mode content
        floor = SWITCH_AMPLITUDE * self.mesh_size / max(float(np.max(np.abs(v))), 1e-300)
        amp = max(amp, floor)
        self.model.set_light(*self.schedule.at(t))
        base = self.model.mean_curvature_tensor(u_sym)
        plus = principal(self.model.mean_curvature_tensor(u_sym + floor * v) - base)
        s = 1.0 if (plus[2] < 90.0) == (self.options.sign > 0) else -1.0
        pushed = u_sym + s * amp * v
        push_dir = principal(self.model.mean_curvature_tensor(pushed) - base)[2]
        result = minimize_at(t, pushed)
        if result is None:
            return None
        shape = shape_of(self.model, result.u)
        want = (0.0, 90.0) if self.options.sign > 0 else (90.0, 180.0)
        rec["branch_chosen"] = {
            "sign": self.options.sign, "push": s, "push_amplitude": amp,
            "push_direction_deg": float(push_dir),
            "curvature_direction_deg": shape["direction"], "anisotropy": shape["anisotropy"],
            "as_requested": bool(want[0] <= shape["direction"] < want[1]),
        }
        return t, result

    def public(self, rec) -> dict:
        return {k: v for k, v in rec.items() if not k.startswith("_")}
