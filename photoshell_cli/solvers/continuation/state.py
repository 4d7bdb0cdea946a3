"""The state of a path: its points, what the follower remembers between steps, and the
round trip of all of it through ``state.npz``.

A :class:`Point` is a converged equilibrium with what the next step needs
(its spectrum, tangent and load derivative). :class:`PathState` is the
follower's whole memory between two steps: the last two points of the
current smooth piece, the branch, the step size, the spectra's recent trend,
the symmetric branch's anchors, the split monitor's last value and the
records so far. :func:`to_arrays` and :func:`from_arrays` are its only
serialisation: a run resumed from them takes the steps the uninterrupted run
takes.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field

import numpy as np

from .. import records as rec_
from .. import spectrum as sp

#: A mode with at least this share of its M-norm in the problem's candidate null space (a
#: pinned sheet's rigid rotation) that falls toward zero is a symmetry becoming exact as the
#: light goes out, not a critical point: it does not hold the steps back.
RIGID_SHARE = 0.9
#: The smallest eigenvalue's mode is a fold's (not a symmetric bifurcation's) when its
#: alignment with the load derivative, |v . dg/dt| / (||v||_M ||dg/dt||_{M^-1}), is above this.
FOLD_ALIGNMENT = 1e-3


@dataclass
class Point:
    """A converged point of the path with what the next step needs."""

    u: np.ndarray
    t: float
    result: object                  # the Newton (or arclength) result that found it
    spectrum: sp.Spectrum | None
    tangent: np.ndarray | None      # du/dt at (u, t), on the side of increasing t
    load_derivative: np.ndarray | None = None


@dataclass
class ArcResult:
    """A converged (or failed) corrector, shaped like a Newton result for the records."""

    u: np.ndarray
    evaluation: object
    iterations: int
    residual: float
    converged: bool
    reason: str
    shifted_iterations: int = 0
    hessian_fresh: bool = True

    @property
    def energy(self):
        return self.evaluation.energy

    @property
    def timings(self):
        return {}


def load_alignments(spec, gt, mass) -> np.ndarray:
    """|v . dg/dt| / (||v||_M ||dg/dt||_{M^-1}) of each of the smallest modes: 0 at a
    symmetric bifurcation, of order 1 at a fold."""
    if spec is None or spec.vectors is None or gt is None or not spec.vectors.shape[1]:
        return np.zeros(0)
    V = spec.vectors
    den = np.sqrt(np.sum(V * V * mass[:, None], axis=0)) * math.sqrt(float(gt @ (gt / mass)))
    return np.abs(V.T @ gt) / np.where(den > 0, den, np.inf)


class Trend:
    """The smallest eigenvalues of the last two points (and the earlier one's modes): how
    fast the spectrum falls toward zero, which bounds the next step."""

    def __init__(self):
        #: (t, eigenvalues, vectors, rigid shares or None) of the last two spectra
        self.items: list[tuple] = []

    def remember(self, t, spec):
        if spec is not None and spec.inertia_only:
            return  # eigenpairs left out by choice: the last two computed spectra stand
        if spec is None or not len(spec.eigenvalues):
            self.items.clear()
            return
        self.items.append((t, np.asarray(spec.eigenvalues, float), spec.vectors, spec.rigid))
        del self.items[:-2]

    def clear(self):
        self.items.clear()

    def matched(self, mass):
        """``(t0, lam0, t1, lam1)`` of the last two spectra, the earlier eigenvalues
        reordered to match the later modes (by M-overlap of the eigenvectors), or None."""
        if len(self.items) < 2:
            return None
        (t0, l0, V0, _), (t1, l1, V1, _) = self.items
        if len(l0) != len(l1):
            return None
        if V0 is not None and V1 is not None and V0.shape == V1.shape:
            l0 = l0[sp.mode_matching(V0, V1, mass)]
        return t0, l0, t1, l1

    @property
    def vectors(self):
        """The modes of the last spectrum remembered (a warm start for the next), or None."""
        return self.items[-1][2] if self.items else None

    def reach(self, mass, t: float | None = None) -> float:
        """The load beyond the last spectrum remembered (beyond ``t`` if given, at least 0)
        at which an eigenvalue, extrapolated, reaches zero."""
        m = self.matched(mass)
        if m is None:
            return math.inf
        rigid = self.items[-1][3]
        reach = sp.zero_reach(*m, ignore=None if rigid is None else np.asarray(rigid) >= RIGID_SHARE)
        if t is not None and math.isfinite(reach):
            reach = max(reach - abs(t - m[2]), 0.0)
        return reach

    def fold_reach(self, here: Point | None, mass) -> float:
        """The load beyond the last equilibrium at which a fold is expected: the smallest,
        over the modes the load moves (alignment above ``FOLD_ALIGNMENT``), of the load
        where the eigenvalue reaches zero, its square extrapolated linearly (near a
        fold an eigenvalue goes like ``sqrt(t_fold - t)``); inf when none falls."""
        m = self.matched(mass)
        if m is None or here is None:
            return math.inf
        t0, l0, t1, l1 = m
        align = load_alignments(here.spectrum, here.load_derivative, mass)
        best = math.inf
        for j in range(min(len(align), len(l1))):
            a, b = l0[j] * abs(l0[j]), l1[j] * abs(l1[j])
            if align[j] > FOLD_ALIGNMENT and t1 != t0 and 0.0 < b < a:
                best = min(best, b * abs(t1 - t0) / (a - b))
        return best


@dataclass
class PathState:
    """What the follower remembers between two steps (module doc)."""

    dt: float
    here: Point | None = None
    previous: Point | None = None       # the equilibrium before ``here`` on the same smooth piece
    fold_point: Point | None = None     # the located fold's point (within one way round a fold)
    branch: str = "primary"
    critical_seen: bool = False         # a critical point or fold has been passed
    path_time: float = 0.0              # the load travelled along the path (the XDMF's clock)
    last_time: float | None = None
    last_split: tuple | None = None     # (t, asymmetry) of the last step, for split and return
    events: list = field(default_factory=list)    # typed records (summary.json ``bifurcations``)
    trend: Trend = field(default_factory=Trend)
    anchors: list = field(default_factory=list)   # the symmetric branch's last states
    #: where the next shifted factorisation starts (the shared Factor's ``shift_hint``,
    #: carried from step to step)
    shift_hint: float = 0.0


def json_default(x):
    if hasattr(x, "item"):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    raise TypeError(type(x))


def to_arrays(state: PathState) -> dict:
    """Everything the next step needs, as arrays and one JSON string (for state.npz)."""
    h = state.here
    spec = h.spectrum
    out = {"u": h.u, "time": h.t}
    if h.tangent is not None:
        out["tangent"] = h.tangent
    if h.load_derivative is not None:
        out["load_derivative"] = h.load_derivative
    p = state.previous
    if p is not None and p.tangent is not None:
        out["previous_u"], out["previous_time"], out["previous_tangent"] = p.u, p.t, p.tangent
    if spec is not None:
        out["eigenvalues"] = spec.eigenvalues
        if spec.vectors is not None:
            out["eigenvectors"] = spec.vectors
    for i, a in enumerate(state.anchors):
        out[f"anchor{i}_u"] = a.u
        out[f"anchor{i}_eigenvalues"] = a.eigenvalues
        if a.vectors is not None:
            out[f"anchor{i}_vectors"] = a.vectors
    for i, (tt, lam, vecs, rigid) in enumerate(state.trend.items):
        out[f"spectrum{i}"] = np.concatenate([[tt], lam])
        if vecs is not None and (i == 0 or spec is None or vecs is not spec.vectors):
            out[f"spectrum{i}_vectors"] = vecs  # the later one's are here's, unless here's left out
        if rigid is not None:
            out[f"spectrum{i}_rigid"] = rigid
    if spec is not None and spec.rigid is not None:
        out["rigid"] = spec.rigid
    rates = None if spec is None else spec.rates
    if rates is not None:  # a steady state's growth rates (the next Arnoldi start is their modes)
        out["rates"] = rates.rates
        if rates.vectors is not None:
            out["rate_vectors"] = rates.vectors
        if rates.mechanical_vectors is not None:
            out["mechanical_vectors"] = rates.mechanical_vectors
    meta = {"branch": state.branch, "critical_seen": state.critical_seen, "dt": state.dt,
            "path_time": state.path_time, "last_time": state.last_time,
            "negative": None if spec is None else spec.negative,
            "null_modes": 0 if spec is None else spec.null_modes, "shift": 0.0 if spec is None else spec.shift,
            "inertia_only": spec is not None and spec.inertia_only,
            "rates": None if rates is None else {
                "radius": rates.radius, "mechanical_negative": rates.mechanical_negative,
                "converged": bool(rates.converged),
                "mechanical": None if rates.mechanical is None else [float(x) for x in rates.mechanical]},
            "anchors": [{"time": a.time, "asymmetry": a.asymmetry} for a in state.anchors],
            "last_split": state.last_split,
            "events": rec_.dump_events(state.events), "shift_hint": state.shift_hint,
            "result": {"iterations": int(h.result.iterations), "residual": float(h.result.residual),
                       # why Newton stopped: a "stress-free" state is its own next predictor
                       "reason": getattr(h.result, "reason", "")}}
    out["meta"] = np.array(json.dumps(meta, default=json_default))
    return out


def from_arrays(data, state: PathState, evaluate) -> PathState:
    """Take up :func:`to_arrays`' output again into ``state`` (in place: its anchors list
    stays the one the symmetric branch holds); ``evaluate(u, t)`` gives the evaluation
    (with the Hessian) of the saved point."""
    from ..bifurcation import PrimaryState

    meta = json.loads(str(data["meta"]))
    u, t = np.array(data["u"]), float(data["time"])
    state.branch, state.critical_seen, state.dt = meta["branch"], meta["critical_seen"], float(meta["dt"])
    state.path_time, state.last_time = float(meta["path_time"]), meta["last_time"]
    state.last_split = None if meta["last_split"] is None else tuple(meta["last_split"])
    spec = None
    if "eigenvalues" in data:
        spec = sp.Spectrum(np.array(data["eigenvalues"]),
                           np.array(data["eigenvectors"]) if "eigenvectors" in data else None,
                           meta["negative"], meta["null_modes"], meta["shift"],
                           rigid=np.array(data["rigid"]) if "rigid" in data else None,
                           inertia_only=bool(meta.get("inertia_only", False)))
        if meta.get("rates") is not None:
            from ..relaxation import Rates

            spec.rates = Rates(np.array(data["rates"]),
                               np.array(data["rate_vectors"]) if "rate_vectors" in data else None,
                               float(meta["rates"]["radius"]), meta["rates"]["mechanical_negative"],
                               mechanical=None if meta["rates"].get("mechanical") is None
                               else np.array(meta["rates"]["mechanical"]),
                               mechanical_vectors=np.array(data["mechanical_vectors"])
                               if "mechanical_vectors" in data else None,
                               converged=bool(meta["rates"].get("converged", True)))
    state.trend.items = [(float(data[f"spectrum{i}"][0]), np.array(data[f"spectrum{i}"][1:]),
                          np.array(data[f"spectrum{i}_vectors"]) if f"spectrum{i}_vectors" in data
                          else (None if spec is None else spec.vectors),
                          np.array(data[f"spectrum{i}_rigid"]) if f"spectrum{i}_rigid" in data else None)
                         for i in range(2) if f"spectrum{i}" in data]
    state.anchors[:] = [
        PrimaryState(a["time"], np.array(data[f"anchor{i}_u"]), np.array(data[f"anchor{i}_eigenvalues"]),
                     np.array(data[f"anchor{i}_vectors"]) if f"anchor{i}_vectors" in data else None,
                     a["asymmetry"]) for i, a in enumerate(meta["anchors"])]
    state.events = rec_.load_events(meta["events"])
    state.shift_hint = float(meta.get("shift_hint", 0.0))  # (a state file of an older version has none)
    ev = evaluate(u, t)
    result = ArcResult(u, ev, meta["result"]["iterations"], meta["result"]["residual"], True,
                       meta["result"].get("reason", ""))
    tangent = np.array(data["tangent"]) if "tangent" in data else None
    gt = np.array(data["load_derivative"]) if "load_derivative" in data else None
    state.here = Point(u, t, result, spec, tangent, gt)
    state.previous = None
    if "previous_u" in data:
        state.previous = Point(np.array(data["previous_u"]), float(data["previous_time"]), None, None,
                               np.array(data["previous_tangent"]))
    return state
