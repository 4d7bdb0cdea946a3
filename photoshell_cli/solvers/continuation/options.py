"""How a path is followed: the options every piece of :mod:`.continuation` reads."""

from __future__ import annotations

from dataclasses import dataclass

from ..bifurcation import BifurcationOptions
from ..newton import NewtonOptions


@dataclass(frozen=True)
class PathOptions:
    """How the path is followed (the case's ``[light]``, ``[solver]`` and ``[stability]``;
    every default is the schema's, docs/guide/cases.md)."""

    step: float
    min_step: float
    max_step: float
    grow: float
    easy_iterations: int
    max_cuts: int
    path: str
    newton: NewtonOptions
    check_stability: bool
    eigenvalues: int
    eigensolver: str
    predictor: str   # "tangent" or "none" (each step starts from the last equilibrium)
    stop_after_split: bool
    bifurcation: BifurcationOptions
    #: the eigenpairs at every point (else only where a crossing may be within reach)
    every_step: bool = False
