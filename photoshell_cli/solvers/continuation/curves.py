"""What the curves followed in a second parameter share (:mod:`.hopf`, :mod:`.fold`): their
points and result, the p-steps, and the natural-parameter loop that follows them.

A curve is a point of a kind (a fold, a Hopf point) located at each value of a second
parameter ``p`` of a family of problems, ``family(p)`` (the model is immutable). The loop,
:func:`follow`, knows a kind only through its :class:`Corrector`: how to locate the first
point, how to correct one at a new ``p`` from the last two, how far a step may go, and when
the curve ends on its own. It steps ``p`` by natural-parameter continuation (Allgower &
Georg, *Introduction to Numerical Continuation Methods*, SIAM 2003, ch. 1): ``h`` grows by
``grow`` after an easy point up to ``max_step``, is halved when the correction fails (down
to ``min_step``, at most ``max_cuts`` times), and lands on the range's end
(:class:`.steps.StepControl`, the path follower's rule). A correction whose mode has turned
away from the last point's (``|c^H v| <`` :data:`MODE_OVERLAP`) has jumped to another point
of the kind, and counts as failed. A point's costs include its failed tries; the tries that
end the curve are added to its last point.
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass, field
from typing import ClassVar, Protocol

import numpy as np

from .steps import StepControl

#: A corrected point whose mode has ``|c^H v|`` below this against the last one has jumped.
MODE_OVERLAP = 0.3
#: Points of a curve at most.
MAX_POINTS = 2000
#: The p-step rule's defaults (the path follower's, :mod:`.steps`).
GROW, EASY_ITERATIONS, MAX_CUTS = 1.5, 4, 12
#: A step may lower the predicted frequency to this fraction of the last one, at most (Hopf).
BT_APPROACH = 0.5
#: A Hopf curve ends at a Bogdanov-Takens point once the frequency is below this fraction of
#: the largest on the curve.
BT_FREQUENCY = 1e-3


def normalised(x):
    """``x / ||x||_2`` (``x`` itself when it is zero)."""
    n = float(np.linalg.norm(x))
    return x / n if n > 0.0 else x


def secant(x1, x0, r):
    """The secant through ``x0`` and ``x1``, ``r`` of the last step beyond ``x1``."""
    return x1 + r * (x1 - x0)


@dataclass(frozen=True)
class CurveOptions:
    """How a point is followed in ``p`` (module doc): the p-steps (as the path follower's,
    :class:`.steps.StepControl`) and, for a Hopf curve, the approach to a Bogdanov-Takens point."""

    step: float
    min_step: float
    max_step: float
    grow: float = GROW
    easy_iterations: int = EASY_ITERATIONS
    max_cuts: int = MAX_CUTS
    bt_approach: float = BT_APPROACH
    bt_frequency: float = BT_FREQUENCY
    max_points: int = MAX_POINTS


@dataclass(kw_only=True)
class CurvePoint:
    """A located point, and what locating it cost (a kind adds its own unknowns and costs)."""

    time: float
    #: (n,) the state at the point
    state: np.ndarray
    #: (n,) the critical mode ``v`` and the adjoint ``w``, unit 2-norm
    mode: np.ndarray
    adjoint: np.ndarray
    #: ``|g|`` against the matrix's scale: the bordered system's value
    residual: float
    #: the state's relative residual ``||F|| / ||force_scale||``
    state_residual: float
    #: Newton iterations of the kind's corrector, then the counts in :attr:`COSTS`, then the
    #: wall time (s); a curve point's include its failed tries
    iterations: int = 0
    factorizations: int = 0
    evaluations: int = 0
    wall_time: float = 0.0
    #: the second parameter (on a curve), the failed tries before it, the p-step taken
    parameter: float | None = None
    cuts: int = 0
    step: float = 0.0
    #: the corrector's iterates
    history: list = field(default_factory=list)

    #: the counts a try spends, summed over a point's tries
    COSTS: ClassVar[tuple] = ("factorizations", "evaluations")

    def costs(self) -> dict:
        return {k: getattr(self, k) for k in ("iterations", *self.COSTS, "wall_time")}


@dataclass
class CurveResult:
    """A point followed in ``p``: its points (the start's first, each with its ``parameter``,
    ``time`` and costs), why it stopped (``stop``, ``note``), and its wall time."""

    points: list
    stop: str
    note: str
    wall_time: float = 0.0
    #: the end of the range followed toward
    toward_end: float = math.nan
    #: a curve merged from several directions: ``(stop, toward_end)`` of each
    parts: list = field(default_factory=list)

    @property
    def stops(self) -> list:
        """Why the curve ended toward each end (codes: :data:`..records.CODES`)."""
        return [s for s, _ in self.parts] if self.parts else [self.stop]

    @property
    def toward(self) -> list:
        """The ends of :attr:`stops`."""
        return [float(e) for _, e in self.parts] if self.parts else [float(self.toward_end)]

    @property
    def parameters(self) -> np.ndarray:
        return np.array([q.parameter for q in self.points])

    @property
    def times(self) -> np.ndarray:
        return np.array([q.time for q in self.points])

    def total(self, name: str):
        """A cost summed over the points (the names of their ``costs()``)."""
        return sum(getattr(q, name) for q in self.points)


class Corrector(Protocol):
    """One kind of curve point, as :func:`follow` sees it."""

    #: what a jump lands on ("fold", "pair"), and what a failed correction may mean
    kind: str
    failure_hint: str

    def locate(self, problem, start) -> CurvePoint:
        """The first point, near ``start`` (raises :class:`~photoshell_cli.errors.ConvergenceError`)."""

    def correct(self, problem, last: CurvePoint, prev: CurvePoint | None, r: float,
                borders: tuple) -> tuple[CurvePoint | None, str, dict]:
        """The point of ``problem`` predicted from ``last`` and ``prev`` (``r``: the step
        against the last one; ``prev`` None: from ``last`` itself), with ``borders``:
        ``(point, "", spent)``, or ``(None, why, spent)`` when the correction fails; ``spent``
        the try's counts (:attr:`CurvePoint.COSTS`)."""

    def reach(self, last: CurvePoint, prev: CurvePoint | None, sign: float) -> float:
        """The longest p-step the kind allows from ``last`` (``inf``: the step rule's)."""

    def reach_stop(self, points: list) -> tuple[str, str]:
        """``(stop, note)`` when :meth:`reach` is below the smallest step."""

    def finished(self, points: list) -> tuple[str, str] | None:
        """``(stop, note)`` when the curve ends at its newest point on its own, else None."""


def follow(family, p_range: tuple, start, corrector: Corrector, curve: CurveOptions) -> tuple[list, str, str]:
    """Follow ``corrector``'s point of ``family(p)`` from ``start`` (near one at ``p =
    p_range[0]``) toward ``p_range[1]`` (either way): ``(points, stop, note)`` (module doc).
    The start is located first, and its failure raised."""
    p0, p1 = float(p_range[0]), float(p_range[1])
    sign = 1.0 if p1 >= p0 else -1.0
    span = abs(p1 - p0)
    first = corrector.locate(family(p0), start)
    first.parameter = p0
    points = [first]
    steps = StepControl(curve, start=0.0, end=span, grid=False, stretch=0.25, span_floor=max(span, 1e-300))
    s, h = 0.0, curve.step
    while not steps.done(s):
        if len(points) >= curve.max_points:
            return points, "max_points", f"stopped after {curve.max_points} points (curve.max_points)"
        last = points[-1]
        prev = points[-2] if len(points) > 1 else None
        borders = (last.adjoint, last.mode)
        reach = corrector.reach(last, prev, sign)
        spent = dict.fromkeys(last.COSTS, 0)
        clock = _time.perf_counter()
        cuts, why, point = 0, "", None
        while True:
            if reach < curve.min_step:
                why = None
                break
            dh = min(h, reach)
            s_next = steps.land(s, dh)
            taken = s_next - s
            p = p0 + sign * s_next
            r = 0.0 if prev is None else taken / (sign * (last.parameter - prev.parameter))
            point, why, costs = corrector.correct(family(p), last, None if prev is None else prev, r, borders)
            for k in spent:
                spent[k] += costs.get(k, 0)
            if point is not None:
                overlap = abs(np.vdot(borders[1], point.mode))
                if overlap >= MODE_OVERLAP:
                    break
                point, why = None, (f"the mode turned away from the last point's (overlap {overlap:.3g}): "
                                    f"the correction jumped to another {corrector.kind}")
            cuts += 1
            h = 0.5 * dh
            if steps.exhausted(cuts, h):
                break
        if point is None:
            for k, v in spent.items():   # the failed tries' costs: on the curve's last point
                setattr(last, k, getattr(last, k) + v)
            last.wall_time += _time.perf_counter() - clock
            if why is None:
                return (points, *corrector.reach_stop(points))
            return points, "correction_failed", (f"no correction at p = {p:.12g} after {cuts} cuts (last step "
                                                 f"{dh:.3g}): {why} ({corrector.failure_hint})")
        for k, v in spent.items():
            setattr(point, k, v)
        point.wall_time = _time.perf_counter() - clock
        point.parameter, point.cuts, point.step = p, cuts, sign * taken
        points.append(point)
        s = s_next
        h = steps.after(taken, dh, point.iterations, cuts)
        ended = corrector.finished(points)
        if ended is not None:
            return (points, *ended)
    return points, "end", f"reached the end of the range at p = {p1:.12g}"
