"""What every design loop shares (:mod:`.loop`'s static one, :mod:`.kinetic`'s): an
:class:`Evaluation` of the objective, the :class:`Evaluations` cached per design and the
accepted iterates, and :class:`Stop`, which ends the optimisation from inside SciPy's loop."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


class Stop(Exception):
    """Ends the optimisation from inside SciPy's loop (``interrupted``: by a signal or the caller)."""

    def __init__(self, reason: str, interrupted: bool = False):
        super().__init__(reason)
        self.reason, self.interrupted = reason, interrupted


@dataclass
class Evaluation:
    """The objective at one ``c``: its value, parts, gradient (by ``c``), the equilibrium and
    its stability (``negative``: the count of negative eigenvalues), and what it cost."""

    index: int
    c: np.ndarray
    value: float
    parts: dict
    gradient: np.ndarray
    u: np.ndarray
    point: object
    negative: int | None
    positions: np.ndarray
    cost: dict = field(default_factory=dict)
    #: a kinetic run's snaps (their times; :mod:`.kinetic`), None where there is no run
    snaps: list | None = None
    #: per-face fields of the evaluation for the iterates' series beyond the designed ones
    cells: dict = field(default_factory=dict)


class Evaluations:
    """What every design loop shares: its evaluations, cached per ``c``, the accepted iterates
    (each one's cost the sum of the evaluations since the last), and the stop asked for. A loop
    gives :meth:`_evaluate` (one new evaluation, its index ``len(self.evaluations)``)."""

    #: the costs an accepted iterate sums over its evaluations
    SUMMED = ("newton_iterations", "factorizations", "adjoint_solves", "wall_time")

    def _start(self, spec, log, should_stop):
        """The design ``spec``'s base case in the model's units (``case``) and its model
        (``model``), and no evaluation yet."""
        from ..case.load import Case
        from ..case.units import model_data
        from ..mesh.build import build_mesh
        from ..run import build_model

        given = spec.case
        self.case = Case(model_data(given.data), given.source)
        self.model = build_model(self.case, *build_mesh(self.case))
        self.spec, self.log = spec, log or (lambda line: None)
        self.should_stop = should_stop
        self.evaluations: list[Evaluation] = []
        self._by_c: dict[bytes, Evaluation] = {}
        self.accepted: list[Evaluation] = []
        self.bifurcations: list[dict] = []
        self._pending: list[Evaluation] = []   # evaluated since the last accepted iterate

    def evaluate(self, c) -> Evaluation:
        """The objective and its gradient at ``c`` (cached per ``c``)."""
        c = np.array(c, dtype=float)
        key = c.tobytes()
        if key in self._by_c:
            return self._by_c[key]
        why = None if self.should_stop is None else self.should_stop()
        if why:
            raise Stop(f"stopped by {why if isinstance(why, str) else 'the caller'} at evaluation "
                        f"{len(self.evaluations)}", interrupted=True)
        ev = self._evaluate(c)
        self.evaluations.append(ev)
        self._by_c[key] = ev
        self._pending.append(ev)
        self._check(ev)
        return ev

    def _check(self, ev: Evaluation) -> None:
        """What a loop watches between its iterates (nothing here)."""

    def _crossed(self, ev: Evaluation, details: dict, what: str, said: str) -> None:
        """The map jumped between the last accepted iterate and ``ev`` (``details``: what
        changed, for ``bifurcations``; ``what`` and ``said``: the jump in words, ``said`` with
        its numbers): recorded, said, and (``optimizer.on_bifurcation = "stop"``) the end."""
        k = len(self.accepted) - 1
        record = {"evaluation": ev.index, "after_iteration": k, **details,
                  "objective_before": self.accepted[-1].value, "objective_after": ev.value,
                  "action": self.spec.on_bifurcation}
        self.bifurcations.append(record)
        stop = self.spec.on_bifurcation == "stop"
        self.log(f"{what} between iteration {k} and evaluation {ev.index}: {said}"
                 + ("; the design stops at the iterate before it" if stop else "; the design goes on"))
        if stop:
            raise Stop(f"{what} after iteration {k} ({said})")

    def accept(self, c) -> Evaluation:
        """Record ``c`` (evaluated) as the next iterate; returns its evaluation."""
        ev = self.evaluate(c)
        self.accepted.append(ev)
        pending, self._pending = self._pending, []
        ev.cost = ev.cost | {"evaluations": len(pending),
                             **{k: type(ev.cost[k])(sum(p.cost[k] for p in pending) if pending else ev.cost[k])
                                for k in self.SUMMED}}
        return ev

    @property
    def best(self) -> Evaluation | None:
        return min(self.accepted, key=lambda e: e.value) if self.accepted else None
