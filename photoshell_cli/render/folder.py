"""A run folder as the renderer sees it: what ``--field`` names, and one step's values per triangle.

The folder is read by the package's one reader, :class:`~photoshell_cli.output.reader.Run`,
one step and one field per call, so a picture of one step of a long series reads
a few hundred kilobytes, not the whole file, and a movie holds one frame's data at
a time. This module adds what a picture needs on top: :func:`open_run` (a run with
something to draw), the ``--field`` names (:func:`colour_names`, a vector's and a
tensor's components among them), their resolution (:func:`field_spec`) and the
per-triangle values of a step (:func:`read_step`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import OutputError
from ..output.layout import SUMMARY
from ..output.reader import Run, WrittenStep

#: 3-component fields stored as a 2x2 tensor's (xx, yy, xy) (docs/guide/output.md);
#: every other 3-component field is a vector (x, y, z).
TENSOR_FIELDS = frozenset({"curvature_tensor", "spontaneous_curvature"})
TENSOR_COMPONENTS = ("xx", "yy", "xy")
VECTOR_COMPONENTS = ("x", "y", "z")

#: The field drawn as line segments on the top view, coloured by its in-plane angle.
DIRECTOR = "director"


@dataclass(frozen=True)
class FieldSpec:
    """What to colour by: a dataset of a triangle's or a vertex's data and how to reduce it.

    ``component`` is ``None`` for a scalar, a column index, ``"magnitude"``
    (a vector's length) or ``"angle"`` (the director's in-plane angle,
    degrees in [0, 180)). Point data are averaged over each triangle's vertices.
    """

    name: str
    center: str  #: ``"cell"`` or ``"point"`` (:data:`~photoshell_cli.output.reader.CENTERS`)
    dataset: str
    component: Any = None

    @property
    def label(self) -> str:
        if self.component == "angle":
            return "director angle from x (deg)"
        return self.name + (" (vertex mean)" if self.center == "point" else "")

    @property
    def cyclic(self) -> bool:
        return self.component == "angle"


@dataclass
class StepData:
    """The deformed surface of one step and the per-triangle values to colour it by."""

    step: WrittenStep
    points: np.ndarray  # (n, 3) float64, deformed positions
    triangles: np.ndarray  # (F, 3) int64
    values: np.ndarray  # (F,) float64
    director: np.ndarray | None = None  # (F, 3) when the field is the director


def open_run(directory, *, need_series: bool = True) -> Run:
    """The run folder ``directory`` with something to draw: a completed step and, unless
    ``need_series=False`` (the path plot), a step in the series; else a one-line OutputError."""
    run = Run(directory)
    if not run.steps:
        raise OutputError(f"{run.dir / SUMMARY}: the run has no completed step yet")
    if need_series and not run.written:
        raise OutputError(f"{run.dir}: the series holds no step listed in {SUMMARY}; nothing to draw")
    return run


def colour_names(run: Run) -> list[str]:
    """Every name ``--field`` accepts for this series (from its last written step)."""
    names: list[str] = []
    stored = run.stored_fields()
    for center in ("cell", "point"):
        for f in stored:
            if f.center != center or f.kind not in "fiub":
                continue
            if len(f.shape) == 1 or f.name == DIRECTOR:
                names.append(f.name)
            elif f.name in TENSOR_FIELDS:
                names.extend(f"{f.name}.{c}" for c in TENSOR_COMPONENTS)
            else:
                names.extend(f"{f.name}.{c}" for c in (*VECTOR_COMPONENTS, "magnitude"))
    return names


def field_spec(run: Run, name: str) -> FieldSpec:
    """Resolve a ``--field`` name; an unknown one is an error listing the available ones."""
    available = colour_names(run)
    if name not in available:
        hint = ""
        if any(a.startswith(name + ".") for a in available):
            hint = f" ({name} has components; name one)"
        raise OutputError(f"{run.dir}: unknown field {name!r}{hint}; available: {', '.join(available)}")
    base, _, comp = name.partition(".")
    cells = {f.name for f in run.stored_fields() if f.center == "cell"}
    center = "cell" if base in cells else "point"
    if base == DIRECTOR and not comp:
        return FieldSpec(name, center, base, "angle")
    if not comp:
        return FieldSpec(name, center, base)
    if comp == "magnitude":
        return FieldSpec(name, center, base, "magnitude")
    comps = TENSOR_COMPONENTS if base in TENSOR_FIELDS else VECTOR_COMPONENTS
    return FieldSpec(name, center, base, comps.index(comp))


def read_step(run: Run, step: WrittenStep, spec: FieldSpec) -> StepData:
    """Deformed points and the per-triangle values of ``spec`` at ``step``."""
    points = run.positions(step)
    raw = np.asarray(run.field(spec.dataset, step, center=spec.center), dtype=np.float64)
    tri = run.triangles
    director = None
    if spec.component is None:
        values = raw
    elif spec.component == "angle":
        director = raw
        values = np.degrees(np.arctan2(raw[:, 1], raw[:, 0])) % 180.0
    elif spec.component == "magnitude":
        values = np.linalg.norm(raw, axis=1)
    else:
        values = raw[:, spec.component]
    if spec.center == "point":
        values = values[tri].mean(axis=1)
    return StepData(step, points, tri, values, director)
