"""The one reader of a design folder: its design.json, its iterates, its shape targets.

>>> from photoshell_cli.output.design_reader import Design
>>> design = Design("results/design_saddle")           # doctest: +SKIP
>>> design.best, design.objectives()[:2]               # doctest: +SKIP
(40, array([0.01284123, 0.01118662]))
>>> design.iterate().points.shape                      # doctest: +SKIP
(300, 3)

:class:`Design` opens a folder written by ``photoshell design`` (the layout of :mod:`.layout`,
documented in docs/guide/design.md) read-only: ``record`` (the dict of design.json, read once,
when the folder is opened), ``status``, ``iterations`` (one dict per accepted iterate),
``best`` (the best iteration's index, or None), ``terms`` (the objective's terms as design.json
resolves them); :meth:`Design.iterate` reads one iteration's shape and designed fields from
``iterates.h5``, :meth:`Design.targets` the shape targets of ``targets.npz``.

Iteration ``k`` is step ``k`` of the iterates' series (its time is ``k``). Like
:class:`~.reader.Run`, the reader neither locks the folder nor refuses a design still running:
what may be drawn is the caller's to decide. Every failure is an
:class:`~photoshell_cli.errors.OutputError` whose one line names the folder or file and the value.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import OutputError
from .layout import DESIGN, ITERATES, TARGETS, target_key
from .reader import read_json, read_npz, read_series

__all__ = ["Design", "Iterate", "is_design_folder", "read_design"]


#: The suffixes of design.json's parts that are measures of a term, not terms summed into the
#: objective: an observable's value, a tracked axis's rms angle.
MEASURES = ("_value", "_rms_deg")


def is_term(part: str) -> bool:
    """Is the part ``part`` of design.json's ``parts`` a term of the objective (or the smoothness)?"""
    return not part.endswith(MEASURES)


def is_design_folder(directory: str | os.PathLike[str]) -> bool:
    """Whether ``directory`` is the output folder of a design (it holds design.json)."""
    return (Path(directory) / DESIGN).is_file()


def read_design(directory: str | os.PathLike[str]) -> dict:
    """The design.json of the design folder ``directory``, checked to be a design's record."""
    path = Path(directory) / DESIGN
    if not path.is_file():
        raise OutputError(f"{path.parent}: no {DESIGN}; give the output folder of a photoshell design")
    data = read_json(path)
    if not isinstance(data, dict) or not isinstance(data.get("iterations", []), list):
        raise OutputError(f"{path}: not a photoshell design record (no 'iterations' list)")
    return data


@dataclass(frozen=True)
class Iterate:
    """One iteration's shape: ``points`` (n, 3) the equilibrium, ``reference`` (n, 3) the flat
    sheet it deformed from, ``triangles`` (F, 3), ``fields`` the designed fields per face
    (``director_angle_deg``, ``light_weight``: whichever the design has) and its design.json
    ``entry``."""

    index: int
    entry: dict
    points: np.ndarray
    reference: np.ndarray
    triangles: np.ndarray
    fields: dict[str, np.ndarray]

    @property
    def objective(self) -> float:
        return float(self.entry["objective"])


class Design:
    """A design folder, read-only (the module's docstring)."""

    def __init__(self, directory: str | os.PathLike[str]):
        self.dir = Path(directory)
        if not self.dir.exists():
            raise OutputError(f"{self.dir}: no such design folder")
        if not self.dir.is_dir():
            raise OutputError(f"{self.dir}: not a folder; give the output folder of a photoshell design")
        #: The dict of design.json as it was when the folder was opened.
        self.record: dict = read_design(self.dir)
        #: One dict per accepted iterate (docs/guide/design.md lists their keys).
        self.iterations: list[dict] = [it for it in self.record.get("iterations", []) if isinstance(it, dict)]

    def __repr__(self) -> str:
        return f"Design({str(self.dir)!r}, status={self.status!r}, iterations={len(self.iterations)})"

    @property
    def status(self) -> str:
        """``running``, ``complete``, ``interrupted`` or ``failed``."""
        return str(self.record.get("status", ""))

    @property
    def best(self) -> int | None:
        """The best iteration's index (the lowest objective), None before the first."""
        best = self.record.get("best")
        return int(best["iteration"]) if isinstance(best, dict) and "iteration" in best else None

    @property
    def terms(self) -> list[dict]:
        """The objective's terms as design.json records them (``kind``, ``label``, ``weight``,
        a shape's ``target``, an observable's ``name`` and ``value``)."""
        return [t for t in self.record.get("objective") or [] if isinstance(t, dict)]

    def objectives(self) -> np.ndarray:
        """The objective of each iteration, ``(n_iterations,)``."""
        return np.array([float(it["objective"]) for it in self.iterations])

    def parts(self) -> dict[str, np.ndarray]:
        """Each part of the objective over the iterations (design.json's ``parts``: a term's
        label, an observable's ``NAME_value``, a tracked axis's ``NAME_rms_deg``,
        ``smoothness``), NaN where an iteration lacks it; :func:`is_term` tells the terms."""
        names = dict.fromkeys(k for it in self.iterations for k in it.get("parts") or {})
        return {name: np.array([float((it.get("parts") or {}).get(name, np.nan)) for it in self.iterations])
                for name in names}

    def select(self, iteration: int | None = None) -> int:
        """The index of iteration ``iteration`` (default: the best); one design.json does not
        list is an error naming the folder, the value and the iterations there are."""
        n = len(self.iterations)
        if iteration is None:
            if self.best is not None:
                return self.best
            if not n:
                raise OutputError(f"{self.dir}: the design has no iteration in {DESIGN} (status {self.status!r})")
            return int(np.argmin(self.objectives()))
        if not 0 <= iteration < n:
            there = f"iterations 0..{n - 1}" if n else "none"
            raise OutputError(f"{self.dir}: there is no iteration {iteration} in {DESIGN} ({there})")
        return int(iteration)

    def iterate(self, iteration: int | None = None) -> Iterate:
        """Iteration ``iteration`` (default: the best) read from ``iterates.h5``."""
        k = self.select(iteration)
        step = read_series(self.dir, name=ITERATES, steps=[k])[0]
        if step["time"] != float(k):
            raise OutputError(f"{self.dir / f'{ITERATES}.h5'}: step {k} is at time {step['time']:g}, "
                              f"not iteration {k}'s")
        points = np.asarray(step["points"], np.float64)
        displacement = step["point_data"].get("displacement")
        reference = points if displacement is None else points - np.asarray(displacement, np.float64)
        return Iterate(k, self.iterations[k], points, reference, np.asarray(step["triangles"], np.int64),
                       dict(step["cell_data"]))

    def targets(self) -> dict[int, np.ndarray]:
        """The target of each shape term that has one recorded (term index -> ``(N, 3)``);
        empty for a design without a shape term (or written before targets were recorded)."""
        path = self.dir / TARGETS
        if not path.is_file():
            return {}
        arrays = read_npz(path, "the shape targets")
        return {i: arrays[target_key(i)] for i, term in enumerate(self.terms)
                if term.get("kind") == "shape" and target_key(i) in arrays}
