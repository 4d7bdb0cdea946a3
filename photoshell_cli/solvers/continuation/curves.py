"""What the curves followed in a second parameter share (:mod:`.hopf`, :mod:`.fold`): their
result's points, its stop and costs, and the unit vector of a mode."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def normalised(x):
    """``x / ||x||_2`` (``x`` itself when it is zero)."""
    n = float(np.linalg.norm(x))
    return x / n if n > 0.0 else x


@dataclass
class CurveResult:
    """A point followed in ``p``: its points (the start's first, each with its ``parameter``,
    ``time`` and costs), why it stopped (``stop``, ``note``), and its wall time."""

    points: list
    stop: str
    note: str
    wall_time: float = 0.0

    @property
    def parameters(self) -> np.ndarray:
        return np.array([q.parameter for q in self.points])

    @property
    def times(self) -> np.ndarray:
        return np.array([q.time for q in self.points])

    def total(self, name: str):
        """A cost summed over the points (the names of their ``costs()``)."""
        return sum(getattr(q, name) for q in self.points)
