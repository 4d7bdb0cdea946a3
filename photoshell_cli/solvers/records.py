"""What the path following reports: typed records, serialised at the output boundary.

Every record speaks in the load parameter ``t`` of the problem only. The
output layer turns it into a dict with :meth:`Record.to_dict`, which asks
``describe(t)`` (the shell: the light ``{"intensity", "psi", "theta"}`` at
schedule time ``t``) for what each time means. A solver never writes files.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields
from typing import ClassVar


def _clean(x):
    """JSON-safe: numpy scalars to floats, non-finite floats to None, tuples to lists."""
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if hasattr(x, "item") and not isinstance(x, (str, bytes)):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


#: The codes a record carries (``code``; a curve's ``stops``), and what each means: the one
#: list of them (docs/guide/output.md gives it to readers, tests/solvers/test_records.py holds the
#: two together).
CODES = {
    # Snap.code: how the jump was found
    "curve_restabilised": "the equilibrium curve past the fold was followed until it was stable again at the "
                          "fold's load (`time`)",
    "curve_not_restabilised": "the equilibrium curve past the fold did not come back to a stable state near its "
                              "load: minimised from the fold's state just past it",
    "no_equilibrium": "no equilibrium near the last state: minimised from it one schedule step beyond",
    "held_no_equilibrium": "no equilibrium of the time step near the last state (a fold of the mechanical "
                           "equilibrium): the photo-curvature held, the sheet went down to the next minimum",
    "unstable_step": "the time step's equilibrium was unstable: left along its unstable mode to the minimum below",
    # Return.code
    "symmetric_again": "the asymmetry fell below `split_level` at `time` (linear between the two steps): the state "
                       "is symmetric again",
    # NoCrossing.code
    "held_stable": "the symmetric branch held its `modes_held` critical modes stable as far as it was followed "
                   "(`followed_to_time`)",
    # HopfCurve.stops, FoldCurve.stops: why the curve ended toward each end of its range
    "end": "the curve reached the end of its range",
    "correction_failed": "no correction at the next p after the largest number of step cuts: a fold of the curve "
                         "in p, a cusp (fold curves) or a lost steady state",
    "max_points": "the curve stopped after its largest number of points",
    "bogdanov_takens": "the Hopf frequency fell toward zero: a Bogdanov-Takens point, its estimate in "
                       "`bogdanov_takens_parameter` and `bogdanov_takens_time`",
}


def code(name: str) -> str:
    """``name``, checked against :data:`CODES` (a record never carries an unlisted code)."""
    if name not in CODES:
        raise ValueError(f"unknown record code {name!r}")
    return name


@dataclass
class Record:
    """A bifurcation-type event on the path (summary.json ``bifurcations``)."""

    kind: ClassVar[str] = "record"
    #: fields holding a load time: ``describe`` of each is added to the dict under
    #: the same name with ``time`` replaced (``from_time`` -> ``from_intensity``; for
    #: ``time`` itself every key ``describe`` gives: intensity, psi, theta)
    time_fields: ClassVar[tuple] = ()

    def to_dict(self, describe) -> dict:
        out = {"kind": self.kind}
        for f in fields(self):
            out[f.name] = getattr(self, f.name)
        for name in self.time_fields:
            value = out.get(name)
            if value is None:
                continue
            stem = name[: -len("time")]
            if isinstance(value, (list, tuple)):
                if len(value):
                    out[stem + "intensity"] = [describe(v)["intensity"] for v in value]
                continue
            for key, v in describe(value).items():
                if stem == "" or key == "intensity":
                    out[stem + key] = v
        return _clean(out)

    def as_dict(self) -> dict:
        """The fields as a plain JSON-safe dict with the ``kind``, without the loads'
        descriptions (:meth:`Record.to_dict` adds those)."""
        return _clean({"kind": self.kind, **{f.name: getattr(self, f.name) for f in fields(self)}})


@dataclass
class LossOfStability(Record):
    """The symmetric branch's smallest eigenvalue crosses zero (docs/guide/stability.md); on a
    steady state's path (``cause``) its mechanical matrix's smallest eigenvalue
    (``"mechanical"``) or a real growth rate (``"growth_rate"``: a branch point)."""

    kind: ClassVar[str] = "loss_of_stability"
    time: float = math.nan
    step: int = 0
    bracket_time: tuple = ()
    tolerance: float = math.nan             # width of the bracket, in the monitor's load unit
    tolerance_requested: float = math.nan
    critical_eigenvalues: list = field(default_factory=list)
    eigenvalues_below: list = field(default_factory=list)
    eigenvalues_above: list = field(default_factory=list)
    eigenvalue_gap: float | None = None
    negative_above: int | None = None
    mode_direction_deg: float | None = None
    mode_anisotropy: float | None = None
    modes_held: int = 0
    anchor_time: float = math.nan
    anchor_asymmetry: float = math.nan
    constraint_force: float = math.nan
    evaluations: int = 0
    first_crossing_step_eigenvalue: float = math.nan
    wall_time: float = 0.0
    natural: dict | None = None
    branch_chosen: dict | None = None
    first_split_time: float | None = None
    first_split_step: int | None = None
    split_time: float | None = None
    cause: str | None = None
    located: bool = True    # False: the bracket is the two steps' or a jump's (not refined to tolerance)
    jump: bool = False      # the eigenvalue jumps inside the bracket: its ends lie on different branches
    time_fields: ClassVar[tuple] = ("time", "bracket_time", "anchor_time", "first_split_time", "split_time")


@dataclass
class NoCrossing(Record):
    """The symmetric branch held its critical modes stable as far as it was followed."""

    kind: ClassVar[str] = "no_crossing"
    step: int = 0
    followed_to_time: float = math.nan
    modes_held: int = 0
    code: str = ""
    evaluations: int = 0
    wall_time: float = 0.0
    first_split_time: float | None = None
    first_split_step: int | None = None
    split_time: float | None = None
    time_fields: ClassVar[tuple] = ("followed_to_time", "first_split_time", "split_time")

    @property
    def time(self):
        return None


@dataclass
class Fold(Record):
    """A limit point: the path turns back in ``t`` (the smallest eigenvalue is zero
    and the load derivative does not vanish along its mode)."""

    kind: ClassVar[str] = "fold"
    time: float = math.nan
    step: int = 0
    bracket_time: tuple = ()
    tolerance: float = math.nan
    smallest_eigenvalue: float = math.nan  # of the fold's mode: the load-moved mode nearest zero
    load_alignment: float = math.nan   # |v . dg/dt| / (||v||_M ||dg/dt||_M^-1): 0 at a symmetric bifurcation
    energy: float = math.nan
    evaluations: int = 0
    wall_time: float = 0.0
    time_fields: ClassVar[tuple] = ("time", "bracket_time")


@dataclass
class Hopf(Record):
    """A complex pair of a steady state's growth rates crosses zero (solvers/relaxation.py):
    the onset (``direction = "loss"``) or the end (``"gain"``) of an oscillation about it.

    ``frequency`` is ``|Im lambda|`` at the crossing per unit of the problem's time (``omega
    tau`` for the state-coupled shell); the critical mode (complex) and the state it is
    taken at are kept on the record as ``mode`` and ``state`` (not serialised: the output
    writes them as fields, ``mode_index`` the grid of the modes' series)."""

    kind: ClassVar[str] = "hopf"
    time: float = math.nan
    step: int = 0
    bracket_time: tuple = ()
    tolerance: float = math.nan
    direction: str = ""
    frequency: float = math.nan
    growth_rate: float = math.nan        # Re lambda at ``time`` (zero to the bracket)
    rates_below: list = field(default_factory=list)   # ``[re, im]`` of the leading rate at each end
    rates_above: list = field(default_factory=list)
    located: bool = True
    evaluations: int = 0
    wall_time: float = 0.0
    mode_index: int | None = None
    time_fields: ClassVar[tuple] = ("time", "bracket_time")


@dataclass
class HopfCurve(Record):
    """A Hopf point followed in a second parameter ``p`` of the problem's family
    (solvers/continuation/hopf.py): one entry per point of the curve in each list, the start's
    first. ``time`` is the Hopf point's load at each ``parameter``, ``frequency`` its ``omega``
    (as :class:`Hopf`'s); ``residual`` the bordered system's ``|g| / ||J - i omega B||_1``,
    ``state_residual`` the steady state's. The costs of each point (its failed tries
    included): ``iterations`` (Newton on the load and the frequency), ``newton_iterations``
    (the steady states'), ``factorizations`` (real), ``complex_factorizations``,
    ``evaluations``, ``wall_times`` (s); ``cuts`` the halved p-steps before it. ``stops`` says
    why the curve ended toward each end of the range in ``toward`` (a code of :data:`CODES`:
    ``"end"``, ``"bogdanov_takens"``, ``"correction_failed"``, ``"max_points"``); at a
    Bogdanov-Takens point its estimate."""

    kind: ClassVar[str] = "hopf_curve"
    #: what ``parameter`` is (``"light.psi"``: every keyframe's psi set to it)
    parameter_name: str = ""
    parameter: list = field(default_factory=list)
    time: list = field(default_factory=list)
    frequency: list = field(default_factory=list)
    residual: list = field(default_factory=list)
    state_residual: list = field(default_factory=list)
    iterations: list = field(default_factory=list)
    newton_iterations: list = field(default_factory=list)
    factorizations: list = field(default_factory=list)
    complex_factorizations: list = field(default_factory=list)
    evaluations: list = field(default_factory=list)
    wall_times: list = field(default_factory=list)
    cuts: list = field(default_factory=list)
    stops: list = field(default_factory=list)
    toward: list = field(default_factory=list)
    bogdanov_takens_parameter: float | None = None
    bogdanov_takens_time: float | None = None
    total_factorizations: int = 0
    total_complex_factorizations: int = 0
    wall_time: float = 0.0
    time_fields: ClassVar[tuple] = ("time", "bogdanov_takens_time")


@dataclass
class FoldCurve(Record):
    """A fold of the steady states followed in a second parameter ``p`` of the problem's
    family (solvers/continuation/fold.py): one entry per point of the curve in each list, the
    start's first. ``time`` is the fold's load at each ``parameter``; ``residual`` the
    bordered system's ``|g| / ||J||_1``, ``state_residual`` the state's; ``load_alignment``
    ``|w . dF/dt| / (||w|| ||dF/dt||)`` (0 at a branch point, where the load does not move
    the mode). The costs of each point (its failed tries included): ``iterations`` (Newton on
    the state and the load together), ``factorizations``, ``evaluations``, ``wall_times`` (s);
    ``cuts`` the halved p-steps before it. ``stops`` says why the curve ended toward each end
    of the range in ``toward`` (a code of :data:`CODES`: ``"end"``, ``"correction_failed"``,
    ``"max_points"``)."""

    kind: ClassVar[str] = "fold_curve"
    #: what ``parameter`` is (``"light.psi"``: every keyframe's psi set to it)
    parameter_name: str = ""
    parameter: list = field(default_factory=list)
    time: list = field(default_factory=list)
    residual: list = field(default_factory=list)
    state_residual: list = field(default_factory=list)
    load_alignment: list = field(default_factory=list)
    iterations: list = field(default_factory=list)
    factorizations: list = field(default_factory=list)
    evaluations: list = field(default_factory=list)
    wall_times: list = field(default_factory=list)
    cuts: list = field(default_factory=list)
    stops: list = field(default_factory=list)
    toward: list = field(default_factory=list)
    total_factorizations: int = 0
    wall_time: float = 0.0
    time_fields: ClassVar[tuple] = ("time",)


@dataclass
class Snap(Record):
    """A jump at fixed load from an unstable (or vanished) state to a stable one."""

    kind: ClassVar[str] = "snap"
    time: float = math.nan
    step: int = 0
    from_time: float = math.nan
    energy_before: float = math.nan
    energy_after: float = math.nan
    energy_released: float = math.nan
    jump: float = math.nan             # largest change of a displacement component's 3-vector
    how: str = ""                      # "arclength": followed the equilibrium curve; "minimisation"
    path_steps: int = 0
    turned_at_time: float | None = None  # where the followed curve turned forward again
    newton_iterations: int = 0
    smallest_eigenvalue_before: float | None = None
    wall_time: float = 0.0
    code: str = ""                     # how the jump was found (:data:`CODES`)
    time_fields: ClassVar[tuple] = ("time", "from_time", "turned_at_time")


@dataclass
class Return(Record):
    """On the way down, the state is symmetric again (below the split level)."""

    kind: ClassVar[str] = "return"
    time: float = math.nan
    step: int = 0
    step_time: float = math.nan
    asymmetry: float = math.nan
    rose_time: float | None = None  # where the asymmetry rose above the split level on the way up
    split_level: float = math.nan
    code: str = ""
    time_fields: ClassVar[tuple] = ("time", "step_time", "rose_time")

    def to_dict(self, describe) -> dict:
        """As :meth:`Record.to_dict`, with ``hysteresis``: the intensity at which the state
        split on the way up minus the one at which it is symmetric again (in intensity, not
        in schedule time: the way down comes later in time at the same intensities)."""
        out = super().to_dict(describe)
        if out.get("rose_intensity") is not None and out.get("intensity") is not None:
            out["hysteresis"] = float(out["rose_intensity"] - out["intensity"])
        return out


@dataclass
class Crossing(Record):
    """A user's event (the case's ``[[events.crossing]]``): a scalar of the state
    crossed a value between two steps, located to ``tolerance`` in ``t``."""

    kind: ClassVar[str] = "crossing"
    name: str = ""
    observable: str = ""
    value: float = math.nan
    direction: str = ""              # "up" or "down": the way the observable crossed the value
    time: float = math.nan
    step: int = 0                    # the first step past the crossing
    bracket_time: tuple = ()
    tolerance: float = math.nan      # width of the bracket
    located: bool = True             # False: interpolated between the two steps (not solved there)
    jump: bool = False               # the observable jumps inside the bracket (not a crossing)
    stop: bool = False               # the run ended at this step because of it
    evaluations: int = 0
    wall_time: float = 0.0
    time_fields: ClassVar[tuple] = ("time", "bracket_time")


@dataclass
class LimitCycle(Record):
    """A time run under a constant load settled onto a periodic motion (solvers/cycles.py).

    ``time`` is the step at which it was first found settled, ``last_time`` the latest step
    it was measured at; ``period`` (the problem's time units) is the last cycle's, timed by
    the upward crossings of ``observable`` through its mean; ``amplitudes`` the ``max - min``
    of each observable over that cycle; ``cycles`` the cycles seen; ``settled`` whether the
    last successive periods and amplitudes agree within the detector's tolerance, ``change``
    their largest relative disagreement. The ``orbit_*`` fields, ``multipliers`` and
    ``stable`` are the periodic orbit's by shooting (solvers/shooting.py; None when it did not
    run): its period with ``orbit_steps`` steps of backward Euler a period, the nontrivial
    Floquet multipliers of largest modulus (``[re, im]``), the trivial one (which would be 1
    exactly on the continuous flow), the Newton iterations and the final residual."""

    kind: ClassVar[str] = "limit_cycle"
    time: float = math.nan
    period: float = math.nan
    amplitudes: dict = field(default_factory=dict)
    cycles: int = 0
    settled: bool = False
    observable: str | None = None
    change: float = math.nan
    last_time: float = math.nan
    orbit_period: float | None = None
    orbit_steps: int | None = None
    orbit_converged: bool | None = None
    orbit_iterations: int | None = None
    orbit_residual: float | None = None
    multipliers: list | None = None
    trivial_multiplier: list | None = None
    stable: bool | None = None
    #: what shooting cost: trajectories, Newton iterations, factorisations, monodromy products
    orbit_costs: dict | None = None
    time_fields: ClassVar[tuple] = ("time", "last_time")

    def with_orbit(self, orbit) -> "LimitCycle":
        """The record with the fields of a :class:`~.shooting.PeriodicOrbit` filled in."""
        import dataclasses

        pair = lambda z: [complex(z).real, complex(z).imag]  # noqa: E731
        return dataclasses.replace(
            self, orbit_period=float(orbit.period), orbit_steps=int(orbit.steps),
            orbit_converged=bool(orbit.converged), orbit_iterations=int(orbit.iterations),
            orbit_residual=float(orbit.residual), multipliers=[pair(z) for z in orbit.multipliers],
            trivial_multiplier=None if orbit.trivial is None else pair(orbit.trivial),
            stable=None if orbit.stable is None else bool(orbit.stable),
            orbit_costs={k: int(v) for k, v in (orbit.counts or {}).items()})


@dataclass
class StepRecord:
    """What a completed step of the path reports (one entry of summary.json ``steps``)."""

    index: int
    time: float
    energy: float
    energy_parts: dict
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
    neutral_modes: int = 0         # negative eigenvalues within spectrum.NEUTRAL of zero (not unstable)
    factorizations: int = 0
    valley_walks: int = 0          # walks along a neutral valley (newton.valley_walk) in the step
    #: a non-potential problem's steady state: the leading growth rates of its relaxation
    #: (``[re, im]`` pairs, per unit of the problem's time; for a shell ``1/tau``) and the
    #: mechanical inertia's negative count (solvers/relaxation.py)
    growth_rates: list | None = None
    #: False where the Arnoldi iteration stopped before every rate asked for converged
    #: (``growth_rates`` then holds those that did, the nearest zero)
    growth_rates_converged: bool | None = None
    mechanical_negative: int | None = None
    #: ... and the smallest eigenvalues of its mechanical matrix (``B v = beta M v``)
    mechanical_eigenvalues: list | None = None
    path: str = "load"             # how the step was corrected: "load" (t fixed) or "arclength"
    path_time: float = 0.0         # the load travelled along the path: ``time`` while it only grows
    time_stability: float = 0.0
    time_assembly: float = 0.0
    time_factorization: float = 0.0
    time_solve: float = 0.0
    time_line_search: float = 0.0
    time_tangent: float = 0.0
    #: a time step's scheme (``"backward_euler"``, ``"tr_bdf2"``; None on a load path, whose
    #: records then leave out these three), its embedded estimate of the local error of the
    #: differential state relative to its scale (None without one: at most the tolerance on
    #: an accepted step), and the tries the error control rejected before it
    scheme: str | None = None
    error_estimate: float | None = None
    rejected_steps: int = 0

    def as_dict(self) -> dict:
        d = asdict(self)
        if d["scheme"] is None:
            for k in ("scheme", "error_estimate", "rejected_steps"):
                del d[k]
        if d["growth_rates_converged"] is None:   # an energy's step: no rates
            del d["growth_rates_converged"]
        parts = d.pop("energy_parts")
        for k, v in parts.items():
            d[f"{k}_energy" if not k.endswith("energy") else k] = v
        return _clean(d)


def step_record(index, time, result, spectrum, *, cuts, branch, wall_time, factorizations, path="load",
                path_time=0.0, **accounts) -> StepRecord:
    """The record of a converged step: ``result`` the corrector's (its ``evaluation`` at the
    state), ``spectrum`` the state's :class:`~.spectrum.Spectrum` or None."""
    ev = result.evaluation
    neg = None if spectrum is None else spectrum.negative
    rates = None if spectrum is None else spectrum.rates
    return StepRecord(
        index=index, time=time, energy=float(ev.energy), energy_parts=dict(ev.parts),
        newton_iterations=int(result.iterations), residual=float(result.residual), step_cuts=cuts,
        shifted_iterations=int(getattr(result, "shifted_iterations", 0)), negative_pivots=neg,
        stable=None if neg is None else spectrum.unstable == 0, branch=branch, wall_time=wall_time,
        smallest_eigenvalues=None if spectrum is None or not len(spectrum.eigenvalues)
        else [float(x) for x in spectrum.eigenvalues],
        null_modes=0 if spectrum is None else spectrum.null_modes,
        growth_rates=None if rates is None else [[float(x.real), float(x.imag)] for x in rates.rates],
        growth_rates_converged=None if rates is None else bool(rates.converged),
        mechanical_negative=None if rates is None else rates.mechanical_negative,
        mechanical_eigenvalues=None if rates is None or rates.mechanical is None
        else [float(x) for x in rates.mechanical],
        neutral_modes=0 if spectrum is None else spectrum.neutral,
        factorizations=factorizations, path=path, path_time=path_time, **accounts)


#: Every event record by its ``kind`` (what a state file's events are read back as).
KINDS = {c.kind: c for c in (LossOfStability, NoCrossing, Fold, Hopf, HopfCurve, FoldCurve, Snap, Return, Crossing,
                                      LimitCycle)}


def dump_events(events) -> list[dict]:
    """Events as plain dicts (with their ``kind``) for a state file."""
    return [{"kind": e.kind, **{f.name: getattr(e, f.name) for f in fields(e)}} for e in events]


def load_events(items) -> list[Record]:
    """The records of :func:`dump_events` again (JSON's lists back to tuples where a field
    holds times)."""
    out = []
    for item in items:
        e = dict(item)
        cls = KINDS[e.pop("kind")]
        for f in fields(cls):
            if isinstance(e.get(f.name), list) and f.name.endswith("time"):
                e[f.name] = tuple(e[f.name])
        out.append(cls(**e))
    return out
