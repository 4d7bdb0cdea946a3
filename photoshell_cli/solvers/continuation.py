"""Quasi-static load stepping along a light schedule.

The light follows keyframes of (time, intensity, psi, theta), interpolated
linearly. Each load step starts Newton from the previous equilibrium. A step
whose Newton iteration fails is halved and retried (up to ``max_cuts``
consecutive halvings, never below ``min_step``); a step that converges in at
most ``easy_iterations`` iterations, or with at most three factorisations (the
rest chord iterations), lets the next one grow by ``grow`` (up to
``max_step``). Steps end on every keyframe time and, while the step is not
larger than the nominal ``step``, on the nominal grid ``t0 + k step``, so
outputs land on the schedule's own times.

After every converged step the exact Hessian is factorised once: its inertia
is the state's stability and shift-invert Lanczos on the same factorisation
gives the smallest eigenvalues (:mod:`.stability`). On the primary branch a
state that lost stability or left the bowl starts the bifurcation analysis
(:mod:`.bifurcation`): the critical point of the symmetric branch is refined,
recorded, and the path switches to the branch picked by the critical mode.
A saddle found later (on the secondary branch) is left along its unstable
mode (sign fixed so that its largest component is positive) and minimised
again, landing on a stable branch.

Nothing here writes files: each completed step is handed to ``on_step``.
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import asdict, dataclass

import numpy as np

from ..errors import ConvergenceError
from . import stability as st
from .bifurcation import BifurcationAnalysis, StabilityOptions, shape_of
from .newton import HessianFactor, lowest_mode, minimize

#: Times closer than this (relative to the schedule's length) are the same time.
TIME_EPS = 1e-12
#: A step ending this close (relative to the schedule's span) before a keyframe ends on it.
SNAP_EPS = 1e-9
#: A snap (see ``Stepper._snap``) may take this many times ``solver.max_iterations``.
SNAP_ITERATIONS = 20
#: A fold: the smallest eigenvalue has fallen below this fraction of its largest over
#: the last ``FOLD_MEMORY`` steps (or is negative).
FOLD_FRACTION = 0.05
FOLD_MEMORY = 10
#: Amplitude of the perturbation along an unstable mode, relative to the mesh size.
ESCAPE_AMPLITUDE = 1e-3
#: Attempts to leave a saddle before accepting it as it is.
ESCAPE_ATTEMPTS = 3


@dataclass
class Schedule:
    """Keyframes of the light; angles in degrees."""

    times: np.ndarray
    intensity: np.ndarray
    psi: np.ndarray
    theta: np.ndarray

    @classmethod
    def from_keyframes(cls, keyframes):
        kf = list(keyframes)
        return cls(
            np.array([k["time"] for k in kf], float),
            np.array([k["intensity"] for k in kf], float),
            np.array([k["psi"] for k in kf], float),
            np.array([k["theta"] for k in kf], float),
        )

    @property
    def start(self) -> float:
        return float(self.times[0])

    @property
    def end(self) -> float:
        return float(self.times[-1])

    def at(self, t: float) -> tuple[float, float, float]:
        """Light (intensity, psi, theta) at schedule time ``t``."""
        if len(self.times) == 1:
            return float(self.intensity[0]), float(self.psi[0]), float(self.theta[0])
        return (
            float(np.interp(t, self.times, self.intensity)),
            float(np.interp(t, self.times, self.psi)),
            float(np.interp(t, self.times, self.theta)),
        )


@dataclass
class StepRecord:
    """What a completed load step reports (one entry of summary.json ``steps``)."""

    index: int
    time: float
    intensity: float
    psi: float
    theta: float
    energy: float
    stretching_energy: float
    bending_energy: float
    spring_energy: float
    newton_iterations: int
    residual: float
    step_cuts: int
    shifted_iterations: int
    negative_pivots: int | None
    stable: bool | None
    branch: str
    wall_time: float
    smallest_eigenvalues: list | None = None
    null_modes: int = 0
    factorizations: int = 0
    time_stability: float = 0.0
    time_assembly: float = 0.0
    time_factorization: float = 0.0
    time_solve: float = 0.0
    time_line_search: float = 0.0

    def as_dict(self) -> dict:
        return asdict(self)


def _crossing(a, b, level):
    """Intensity at which the anisotropy passes ``level`` between two (intensity,
    anisotropy) states (linear), or None."""
    if a is None or b is None or (a[1] - level) * (b[1] - level) > 0 or a[1] == b[1]:
        return None
    return float(a[0] + (level - a[1]) * (b[0] - a[0]) / (b[1] - a[1]))


@dataclass
class StepControl:
    step: float = 0.0025
    min_step: float = 1e-6
    max_step: float = 0.0025
    grow: float = 1.5
    easy_iterations: int = 4
    max_cuts: int = 10
    tolerance: float = 1e-9
    max_iterations: int = 30
    line_search: bool = True
    predictor: bool = False
    reuse_factorization: bool = True
    check_stability: bool = True


class LoadStepper:
    """Follows the schedule from a state; see the module docstring."""

    def __init__(self, model, solver, diag_idx, schedule: Schedule, control: StepControl,
                 *, mesh_size: float = 1.0, stability: StabilityOptions | None = None):
        self.model = model
        self.solver = solver
        self.diag_idx = diag_idx
        self.schedule = schedule
        self.control = control
        self.mesh_size = mesh_size
        self.branch = "primary"
        self.factor = HessianFactor(solver, diag_idx)
        self.options = stability or StabilityOptions()
        self.analysis = BifurcationAnalysis(model, solver, schedule, control, self.options,
                                            mesh_size=mesh_size)
        #: bifurcation records (summary.json ``bifurcations``), updated in place
        self.bifurcations: list[dict] = []
        self.spectrum = None
        #: (time, smallest eigenvalues) of the last FOLD_MEMORY steps: step limit and fold test
        self._spectra: list[tuple[float, np.ndarray]] = []
        self._failed_snap = None  # (intensity, iterations, reason) of a snap that did not converge
        self._last_shape = None
        self.stopped = ""  # why the run ended before the schedule's end, if it did
        self._reset_accounts()

    def _solve(self, u0, t, max_iterations=None, **options):
        c = self.control
        self.model.set_light(*self.schedule.at(t))
        result = minimize(self.model, u0, self.factor, tolerance=c.tolerance,
                          max_iterations=max_iterations or c.max_iterations, line_search=c.line_search,
                          reuse=c.reuse_factorization, **options)
        acc = self._acc
        acc["factorizations"] += result.factorizations
        for k, v in result.timings.items():
            acc["time_" + k] += v
        return result

    def _eigenvalue_reach(self, t, floor):
        """A limit on the next step: half the schedule time in which the smallest
        eigenvalues, extrapolated along their slope over the last step (matched
        by order), would reach zero, but never below ``floor`` (light.step).
        A growing step must not jump over a critical point or a fold: the
        analysis of the symmetric branch pairs the modes of two consecutive
        steps, which fails when the pair has moved far between them."""
        if self.spectrum is None or not len(self.spectrum.eigenvalues):
            self._spectra.clear()
            return math.inf
        self._spectra.append((t, np.asarray(self.spectrum.eigenvalues, float)))
        del self._spectra[:-FOLD_MEMORY]
        if len(self._spectra) < 2:
            return math.inf
        (t0, lam0), (t1, lam1) = self._spectra[-2:]
        if t1 <= t0 or len(lam0) != len(lam1):
            return math.inf
        slope = (lam1 - lam0) / (t1 - t0)
        falling = (slope < 0.0) & (lam1 > 0.0)
        if not falling.any():
            return math.inf
        reach = float(np.min(lam1[falling] / -slope[falling]))
        return max(0.5 * reach, floor)

    def _near_fold(self, t) -> bool:
        """Is the last state (at ``t``) at a fold? Its smallest eigenvalue has
        fallen below ``FOLD_FRACTION`` of its largest over the last steps, or,
        falling, would reach zero within one schedule step."""
        recent = [(tt, float(lam[0])) for tt, lam in self._spectra if tt <= t]
        if len(recent) < 2 or recent[-1][0] != t:
            return False
        lam = recent[-1][1]
        if lam <= FOLD_FRACTION * max(x for _, x in recent):
            return True
        (t0, l0), (t1, l1) = recent[-2], recent[-1]
        return l1 < l0 and l1 / ((l0 - l1) / (t1 - t0)) < self.control.step

    def _snap(self, u, t, t_next, index):
        """The path has no equilibrium near ``u`` beyond ``t``: a fold, where the
        smallest eigenvalue reaches zero (:meth:`_near_fold`; otherwise None) and
        the sheet snaps (on coarse meshes the
        cone axis also sticks to the mesh and snaps after a turning light). Every
        step cut has failed, so minimise from ``u`` at ``t_next`` with
        ``SNAP_ITERATIONS`` times the Newton budget; the energy only falls, so
        what it reaches is a state the sheet snaps to. Recorded in
        ``bifurcations`` as kind ``"snap"``; returns the result or None."""
        c = self.control
        if not self._near_fold(t):
            return None  # no sign of a fold: the failure is Newton's, report it
        lam = float(self._spectra[-1][1][0])
        self.model.set_light(*self.schedule.at(t_next))
        e_before = float(self.model.energy(u))  # the old shape under the new light
        clock = _time.perf_counter()
        budget = SNAP_ITERATIONS * c.max_iterations
        # downhill all the way: a negative-curvature step whenever the Hessian is indefinite
        result = self._solve(u, t_next, max_iterations=budget, max_curvature_steps=budget)
        if not result.converged:
            self._failed_snap = (float(self.schedule.at(t)[0]), budget, result.reason)
            return None
        I, psi, theta = self.schedule.at(t_next)
        jump = float(np.max(np.linalg.norm((result.u - u).reshape(-1, 3), axis=1)))
        self.bifurcations.append({
            "kind": "snap", "intensity": float(I), "time": float(t_next), "psi": float(psi),
            "theta": float(theta), "step": index,
            "from_time": float(t), "from_intensity": float(self.schedule.at(t)[0]),
            "smallest_eigenvalue_before": lam,
            "energy_before": e_before, "energy_after": float(result.energy), "jump": jump,
            "newton_iterations": int(result.iterations), "wall_time": _time.perf_counter() - clock,
            "note": "no equilibrium near the last state beyond `from_time` (every step cut failed): "
                    "minimised from it at `time`; `jump` is the largest vertex displacement",
        })
        return result

    def _check_stability(self, result):
        """Factorise the exact Hessian at a converged state once: its inertia is
        the state's stability, Lanczos on it gives the smallest eigenvalues, and
        (when it is positive definite) it starts the next step."""
        self.negative_pivots = None
        self.hessian_data = None
        self.spectrum = None
        if not self.control.check_stability:
            return
        t0 = _time.perf_counter()
        full = self.model.evaluate(result.u, 2)
        t1 = _time.perf_counter()
        self._acc["time_assembly"] += t1 - t0
        self.hessian_data = full.hessian_data
        self.factor.valid = False
        try:
            spec = st.spectrum(self.model, result.u, full.hessian_data, self.solver,
                               self.options.eigenvalues, mass=self.analysis.mass)
        except Exception:  # noqa: BLE001 - ARPACK or the factorisation failed: inertia only
            spec = None
            try:
                self.solver.factorize(full.hessian_data)
                inertia = self.solver.inertia()
                spec = st.Spectrum(np.empty(0), None, None if inertia is None else int(inertia[1]))
            except Exception:  # noqa: BLE001
                pass
        self._acc["factorizations"] += 1
        self._acc["time_stability"] += _time.perf_counter() - t1
        if spec is None:
            return
        self.spectrum = spec
        self.negative_pivots = spec.negative
        if spec.negative == 0 and not spec.info.get("shift"):
            # the solver holds the factorisation of the exact, positive definite Hessian
            self.factor.valid = True
            self.factor.tau = 0.0
            self.factor.negative_pivots = 0

    def _reset_accounts(self):
        self._acc = {"factorizations": 0, "time_stability": 0.0, "time_assembly": 0.0, "time_factorization": 0.0,
                     "time_solve": 0.0, "time_line_search": 0.0}

    def _record(self, index, t, result, cuts, t_wall):
        ev = result.evaluation
        I, psi, theta = self.schedule.at(t)
        neg = self.negative_pivots
        return StepRecord(
            index=index, time=t, intensity=I, psi=psi, theta=theta, energy=ev.energy,
            stretching_energy=ev.stretching, bending_energy=ev.bending, spring_energy=ev.springs,
            newton_iterations=result.iterations, residual=result.residual, step_cuts=cuts,
            shifted_iterations=result.shifted_iterations, negative_pivots=neg,
            stable=None if neg is None else neg == 0, branch=self.branch,
            smallest_eigenvalues=None if self.spectrum is None or not len(self.spectrum.eigenvalues)
            else [float(x) for x in self.spectrum.eigenvalues],
            null_modes=0 if self.spectrum is None else self.spectrum.null_modes,
            wall_time=_time.perf_counter() - t_wall, **self._acc,
        )

    def _escape_saddle(self, result, t):
        """Perturb along the unstable mode and minimise again; returns a result."""
        for _ in range(ESCAPE_ATTEMPTS):
            if not self.negative_pivots or self.hessian_data is None:
                return result
            try:
                _, v = lowest_mode(self.model, self.hessian_data, self.solver)
            except Exception:  # ARPACK failures leave the state as it is
                return result
            finally:
                self.factor.valid = False  # lowest_mode replaced the factorisation
            amp = ESCAPE_AMPLITUDE * self.mesh_size / max(float(np.max(np.abs(v))), 1e-300)
            trial = self._solve(result.u + amp * v, t)
            if not trial.converged:
                return result
            self.branch = "secondary"
            result = trial
            self._check_stability(result)
        return result

    def _minimize_at(self, t, u0):
        self.factor.valid = False
        r = self._solve(u0, t)
        return r if r.converged else None

    def _after_step(self, result, t_prev, t, index):
        """Stability bookkeeping after a converged step; returns the state to keep."""
        if self.spectrum is None or not len(self.spectrum.eigenvalues):
            # no eigenvalues (stability.eigenvalues = 0): inertia only, no analysis
            if self.negative_pivots:
                result = self._escape_saddle(result, t)
            return result
        an = self.analysis
        shape = shape_of(self.model, result.u)
        I_now = an.intensity_of(t)
        if self.branch == "primary":
            if not an.triggered(self.spectrum, shape):
                an.remember(t, result.u, self.spectrum, shape)
                self._last_shape = (I_now, shape["anisotropy"])
                return result
            t0 = _time.perf_counter()
            rec = an.locate(t)
            if rec is not None and rec["kind"] == "loss_of_stability":
                natural = {"curvature_direction_deg": shape["direction"], "anisotropy": shape["anisotropy"]}
                if self.options.switch == "mode":
                    switched = an.switch(rec, self._minimize_at, t, result.u)
                    if switched is not None:
                        trial = switched[1] if switched[0] == t else self._minimize_at(t, switched[1].u)
                        if trial is not None:
                            result = trial
                rec["natural"] = natural
                rec["step"] = index
                self.bifurcations.append(an.public(rec))
                self.branch = "secondary"
            elif rec is not None:  # no crossing on the symmetric branch
                rec["step"] = index
                self.bifurcations.append(an.public(rec))
                self.branch = "secondary"
            self._acc["time_stability"] += _time.perf_counter() - t0
            self._check_stability(result)
            shape = shape_of(self.model, result.u)
        if self.branch == "secondary" and self.negative_pivots:
            result = self._escape_saddle(result, t)
            shape = shape_of(self.model, result.u)
        last = next((b for b in reversed(self.bifurcations)
                     if b["kind"] in ("loss_of_stability", "no_crossing")), None)
        prev = self._last_shape
        self._last_shape = (an.intensity_of(t), shape["anisotropy"])
        split = self.options.split
        if last is not None and "first_split_intensity" not in last and shape["anisotropy"] > split:
            last.update(first_split_intensity=I_now, first_split_time=t, first_split_step=index,
                        split_intensity=_crossing(prev, self._last_shape, split))
        if (self.branch == "secondary" and last is not None and I_now < an.intensity_of(t_prev)
                and shape["anisotropy"] < split):
            down = _crossing(prev, self._last_shape, split)
            up = last.get("split_intensity")
            self.bifurcations.append({
                "kind": "return", "intensity": down, "time": t, "step": index,
                "step_intensity": I_now,
                "psi": float(self.schedule.at(t)[1]), "theta": float(self.schedule.at(t)[2]),
                "anisotropy": shape["anisotropy"],
                "hysteresis": None if up is None or down is None else float(up - down),
                "note": f"the anisotropy falls below {split:g} on the way down at `intensity` "
                        "(linear between the two steps); `hysteresis` is the intensity at which it "
                        "rose above it on the way up minus that",
            })
            self.branch = "primary"
            an.history.clear()
        return result

    def run(self, u, t, index, on_step, should_stop=lambda: False, progress=None):
        """Advance from state ``u`` at time ``t`` (step ``index`` done) to the end.

        Returns ``"complete"`` or ``"interrupted"``; raises ConvergenceError.
        """
        c = self.control
        sch = self.schedule
        span = max(sch.end - sch.start, 1.0)
        dt = c.step
        breakpoints = sch.times
        prev = None
        while t < sch.end - TIME_EPS * span:
            if should_stop():
                return "interrupted"
            cuts = 0
            snapped_step = False
            t_wall = _time.perf_counter()
            self._reset_accounts()
            while True:
                t_next = t + dt
                nxt_kf = breakpoints[breakpoints > t + TIME_EPS * span]
                if len(nxt_kf):
                    kf = float(nxt_kf[0])
                    # land exactly on a keyframe that round-off in t would just miss
                    t_next = kf if t_next >= kf - SNAP_EPS * span else t_next
                if dt <= c.step * (1 + 1e-9):
                    k = math.floor((t - sch.start) / c.step + 1e-9) + 1
                    t_next = min(t_next, sch.start + k * c.step)
                t_next = min(t_next, sch.end)
                start = u
                if c.predictor and prev is not None and cuts == 0:
                    # secant predictor along the path of the last two equilibria
                    start = u + (t_next - t) / (t - prev[0]) * (u - prev[1])
                if cuts == 0:
                    t_first = t_next
                result = self._solve(start, t_next)
                if not result.converged and start is not u:
                    result = self._solve(u, t_next)
                if result.converged:
                    break
                cuts += 1
                dt = 0.5 * (t_next - t)
                if cuts > c.max_cuts or dt < c.min_step:
                    # snap over the fold at the schedule's step (just past it the
                    # landscape is too flat for Newton to leave the old state)
                    ahead = breakpoints[breakpoints > t + TIME_EPS * span]
                    t_snap = max(t_first, min(t + c.step, float(ahead[0]) if len(ahead) else sch.end))
                    snapped = self._snap(u, t, t_snap, index + 1)
                    if snapped is not None:
                        t_next = t_snap
                        result = snapped
                        snapped_step = True
                        break
                    I, psi, theta = sch.at(t_next)
                    failed_snap = self._failed_snap
                    snap_note = "" if failed_snap is None else (
                        f"; the state at I = {failed_snap[0]:.6g} is at a fold and a snap over it "
                        f"({failed_snap[1]} iterations) did not converge either")
                    raise ConvergenceError(
                        f"Newton failed at step {index + 1} (time {t_next:.6g}, intensity {I:.6g}, "
                        f"psi {psi:g}, theta {theta:g}) after {cuts - 1} step cuts: {result.reason}{snap_note}; "
                        "try a smaller light.step, a larger solver.max_iterations or a finer mesh",
                        step=index + 1, time=t_next)
            branch_before = self.branch
            self._check_stability(result)
            result = self._after_step(result, t, t_next, index + 1)
            taken = t_next - t
            prev = (t, u) if self.branch == branch_before else None
            t = t_next
            u = result.u
            index += 1
            rec = self._record(index, t, result, cuts, t_wall)
            on_step(rec, u)
            if progress is not None:
                progress(rec)
            if self.options.stop == "bifurcation" and any(
                    b["kind"] in ("loss_of_stability", "no_crossing") and "first_split_intensity" in b
                    for b in self.bifurcations):
                self.stopped = "stopped after the first bifurcation (stability.stop = \"bifurcation\")"
                return "complete"
            # easy: Newton needed few iterations, or few factorisations (chord steps)
            easy = result.iterations <= c.easy_iterations or result.factorizations <= 3
            if snapped_step:  # after a snap: back to the schedule's step
                dt = c.step
            elif easy and cuts == 0:
                dt = min(max(taken, dt) * c.grow, c.max_step)
            else:
                dt = max(taken, c.min_step)
            dt = min(dt, self._eigenvalue_reach(t, c.step))
        return "complete"

    def initial(self, u0, on_step):
        """Equilibrium at the schedule's first time (step 0)."""
        t_wall = _time.perf_counter()
        self._reset_accounts()
        result = self._solve(u0, self.schedule.start)
        if not result.converged:
            raise ConvergenceError(f"Newton failed at the first keyframe: {result.reason}", step=0,
                                   time=self.schedule.start)
        self._check_stability(result)
        result = self._after_step(result, self.schedule.start, self.schedule.start, 0)
        rec = self._record(0, self.schedule.start, result, 0, t_wall)
        on_step(rec, result.u)
        return result.u
