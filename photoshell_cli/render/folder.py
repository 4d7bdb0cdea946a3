"""A run folder as the renderer sees it: the summary, the written steps, one field at a time.

``shell.h5`` is read directly with h5py, one step and one field per call, so a
picture of one step of a long series reads a few hundred kilobytes, not the
whole file, and a movie holds one frame's data at a time. The layout read
here is the one documented in docs/output.md ("shell.h5 layout").

A step of the series is matched to its ``summary.json`` entry by time (both
hold the same float64); a series step the summary does not list yet (a run
writes the series before the summary) is left out.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import OutputError
from ..output.run_folder import H5, SUMMARY, XDMF, step_group


#: Relative tolerance when matching a series step's time to a summary step's.
TIME_MATCH_RTOL = 1e-9

#: 3-component fields stored as a 2x2 tensor's (xx, yy, xy) (docs/output.md);
#: every other 3-component field is a vector (x, y, z).
TENSOR_FIELDS = frozenset({"curvature_tensor", "spontaneous_curvature"})
TENSOR_COMPONENTS = ("xx", "yy", "xy")
VECTOR_COMPONENTS = ("x", "y", "z")

#: The field drawn as line segments on the top view, coloured by its in-plane angle.
DIRECTOR = "director"


@dataclass(frozen=True)
class WrittenStep:
    """One step that is both in ``summary.json`` (``entry``) and in the series (``series_index``)."""

    series_index: int
    entry: dict

    @property
    def index(self) -> int:
        return int(self.entry["index"])

    @property
    def time(self) -> float:
        return float(self.entry["time"])


@dataclass(frozen=True)
class FieldSpec:
    """What to colour by: a dataset of ``cell_data`` or ``point_data`` and how to reduce it.

    ``component`` is ``None`` for a scalar, a column index, ``"magnitude"``
    (a vector's length) or ``"angle"`` (the director's in-plane angle,
    degrees in [0, 180)). Point data are averaged over each triangle's vertices.
    """

    name: str
    group: str
    dataset: str
    component: Any = None

    @property
    def label(self) -> str:
        if self.component == "angle":
            return "director angle from x (deg)"
        return self.name + (" (vertex mean)" if self.group == "point_data" else "")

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


class RunFolder:
    """Read-only view of a run folder ``OUTDIR`` for pictures.

    ``need_series=False`` opens only ``summary.json`` (the path plot).
    """

    def __init__(self, directory, *, need_series: bool = True):
        self.dir = Path(directory)
        if not self.dir.exists():
            raise OutputError(f"{self.dir}: no such run folder")
        if not self.dir.is_dir():
            raise OutputError(f"{self.dir}: not a folder; give the output folder of a photoshell run")
        self.summary = _read_summary(self.dir / SUMMARY)
        self.steps: list[dict] = [s for s in self.summary["steps"] if isinstance(s, dict) and "index" in s]
        self.h5_path = self.dir / H5
        self.written: list[WrittenStep] = []
        self._triangles: np.ndarray | None = None
        if need_series:
            self._open_series()

    # ------------------------------------------------------------------ series
    def _open_series(self) -> None:
        if not (self.dir / XDMF).is_file():
            raise OutputError(f"{self.dir}: no {XDMF} (the run wrote no steps yet, "
                              "or this is not a run folder)")
        if not self.h5_path.is_file():
            raise OutputError(f"{self.dir}: {XDMF} is there but {H5} is missing; "
                              "the two must stay side by side")
        with self._h5() as f:
            if "topology" not in f:
                raise OutputError(f"{self.h5_path}: not a photoshell time series (no /topology)")
            self._triangles = np.asarray(f["topology"][()], dtype=np.int64)
            n = int(f.attrs.get("n_steps", 0))
            times = np.array([float(f[step_group(i)].attrs["time"]) for i in range(n)])
        for entry in self.steps:
            # the series' clock is the load travelled along the path (``path_time``): the
            # schedule's time while that only grows (older runs: ``time``)
            clock = entry.get("path_time", entry.get("time"))
            if not entry.get("written") or not _is_number(clock):
                continue
            t = float(clock)
            k = int(np.searchsorted(times, t))
            for i in (k - 1, k):
                if 0 <= i < n and abs(times[i] - t) <= TIME_MATCH_RTOL * max(1.0, abs(t)):
                    self.written.append(WrittenStep(i, entry))
                    break
        if not self.written:
            raise OutputError(f"{self.dir}: the series holds no step listed in {SUMMARY}; nothing to draw")

    def _h5(self):
        import h5py

        try:
            # No HDF5 file locking, like the writer: a running run is not disturbed.
            return h5py.File(self.h5_path, "r", locking=False)
        except OSError as exc:
            raise OutputError(f"{self.h5_path}: cannot open ({exc})") from None

    @property
    def triangles(self) -> np.ndarray:
        return self._triangles

    # ------------------------------------------------------------------ steps
    def select(self, *, step: int | None = None, time: float | None = None) -> WrittenStep:
        """The written step with summary index ``step``, the one nearest ``time``, or the last."""
        if step is not None:
            for w in self.written:
                if w.index == step:
                    return w
            indices = [int(s["index"]) for s in self.steps]
            if step not in indices:
                lo, hi = (min(indices), max(indices)) if indices else (0, -1)
                raise OutputError(f"{self.dir}: there is no step {step} in {SUMMARY} (steps {lo}..{hi}); "
                                  f"written steps: {_describe(self.written, step)}")
            raise OutputError(f"{self.dir}: step {step} was not written to {XDMF} (output.every); "
                              f"nearest written steps: {_describe(self._nearest(step), step)}")
        if time is not None:
            return min(self.written, key=lambda w: (abs(w.time - time), w.time))
        return self.written[-1]

    def _nearest(self, step: int, count: int = 2) -> list[WrittenStep]:
        below = [w for w in self.written if w.index < step][-count:]
        above = [w for w in self.written if w.index > step][:count]
        return below + above

    def thinned(self, every: int = 1) -> list[WrittenStep]:
        """Every ``every``-th written step, always ending with the last one."""
        frames = self.written[::every]
        if frames[-1] is not self.written[-1]:
            frames.append(self.written[-1])
        return frames

    # ------------------------------------------------------------------ fields
    def field_names(self) -> list[str]:
        """Every name ``--field`` accepts for this series (from its last step)."""
        names: list[str] = []
        with self._h5() as f:
            g = f[step_group(self.written[-1].series_index)]
            for group in ("cell_data", "point_data"):
                for name, ds in (g[group].items() if group in g else ()):
                    if ds.dtype.kind not in "fiub":
                        continue
                    if ds.ndim == 1 or name == DIRECTOR:
                        names.append(name)
                    elif name in TENSOR_FIELDS:
                        names.extend(f"{name}.{c}" for c in TENSOR_COMPONENTS)
                    else:
                        names.extend(f"{name}.{c}" for c in (*VECTOR_COMPONENTS, "magnitude"))
        return names

    def field(self, name: str) -> FieldSpec:
        """Resolve a ``--field`` name; an unknown one is an error listing the available ones."""
        available = self.field_names()
        if name not in available:
            hint = ""
            if any(a.startswith(name + ".") for a in available):
                hint = f" ({name} has components; name one)"
            raise OutputError(f"{self.dir}: unknown field {name!r}{hint}; available: {', '.join(available)}")
        base, _, comp = name.partition(".")
        with self._h5() as f:
            g = f[step_group(self.written[-1].series_index)]
            group = "cell_data" if "cell_data" in g and base in g["cell_data"] else "point_data"
        if base == DIRECTOR and not comp:
            return FieldSpec(name, group, base, "angle")
        if not comp:
            return FieldSpec(name, group, base)
        if comp == "magnitude":
            return FieldSpec(name, group, base, "magnitude")
        comps = TENSOR_COMPONENTS if base in TENSOR_FIELDS else VECTOR_COMPONENTS
        return FieldSpec(name, group, base, comps.index(comp))

    def read(self, step: WrittenStep, spec: FieldSpec) -> StepData:
        """Deformed points and the per-triangle values of ``spec`` at ``step``."""
        path = f"{step_group(step.series_index)}"
        try:
            with self._h5() as f:
                g = f[path]
                points = np.asarray(g["points"][()], dtype=np.float64)
                raw = np.asarray(g[spec.group][spec.dataset][()], dtype=np.float64)
        except KeyError:
            raise OutputError(f"{self.h5_path}: step {step.index} (series group {path}) has no "
                              f"{spec.group} field {spec.dataset!r}") from None
        tri = self._triangles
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
        if spec.group == "point_data":
            values = values[tri].mean(axis=1)
        return StepData(step, points, tri, values, director)


# ---------------------------------------------------------------------- helpers
def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _describe(steps: list[WrittenStep], around: int, limit: int = 6) -> str:
    if not steps:
        return "none"
    steps = sorted(steps, key=lambda w: abs(w.index - around))[:limit]
    return ", ".join(f"{w.index} (t={w.time:.6g})" for w in sorted(steps, key=lambda w: w.index))


def _read_summary(path: Path) -> dict:
    if not path.is_file():
        raise OutputError(f"{path.parent}: no {SUMMARY}; give the output folder of a photoshell run")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise OutputError(f"{path}: cannot read ({exc})") from None
    if not isinstance(data, dict) or not isinstance(data.get("steps"), list):
        raise OutputError(f"{path}: not a photoshell summary (no 'steps' list)")
    if not data["steps"]:
        raise OutputError(f"{path}: the run has no completed step yet")
    return data
