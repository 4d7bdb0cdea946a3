"""The one reader of a run folder: its summary, its steps, its fields, its state.

>>> from photoshell_cli.output.reader import Run
>>> run = Run("results/flat_normal")                 # doctest: +SKIP
>>> run.series("intensity"), run.series("rim_height")  # doctest: +SKIP
(array([0.  , 0.02, ...]), array([0.  , 0.0011, ...]))
>>> run.positions().shape                            # doctest: +SKIP
(12417, 3)

:class:`Run` opens a folder written by ``photoshell run`` (the layout of
:mod:`.layout`, documented in docs/guide/output.md) read-only:

* ``summary`` (the dict of ``summary.json``), ``status``, ``case`` (the resolved
  case), ``steps`` (one dict per completed step), ``records`` (the summary's
  ``bifurcations``: critical points, folds, events);
* ``series(key)``: one step key over the steps as a numpy array (``"rim_height"``,
  ``"mean_principal_curvatures"``, ``"smallest_eigenvalues[0]"``);
* ``written``: the steps that are in ``shell.h5`` (``output.every``), each a
  :class:`WrittenStep`; ``triangles``, ``positions(step)``, ``field(name, step)``,
  ``field_names(step)`` read one step and one field at a time from ``shell.h5``;
* ``state()``: the arrays of ``state.npz``; ``modes()``: the critical modes' series.

A step is named by its summary index (``steps[*].index``, as ``photoshell render
--step``); ``None`` is the last written step. The summary is read once, when the
folder is opened: open it again to see a running run's later steps. ``shell.h5`` is
opened for each read with HDF5's file locking off, like its writer's, so a run
writing the folder is not disturbed (a read that meets a step being written may
fail: read again).

A step of the series is matched to its summary entry by time (both hold the same
float64, the step's ``path_time``); a series step the summary does not list yet (a
run writes the series before the summary) is left out of ``written``.

Every failure is an :class:`~photoshell_cli.errors.OutputError` whose one line names
the folder or file and what is missing. Importing this module imports numpy only
(h5py when a series is read).
"""

from __future__ import annotations

import json
import math
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from ..errors import OutputError
from .layout import (CELL_DATA, FORMAT_NAME, H5, MODES, POINT_DATA, RESOLVED_CASE, SERIES, STATE,
                     SUMMARY, TOPOLOGY, XDMF, step_group)

__all__ = ["Run", "WrittenStep", "StoredField", "read_json", "read_summary", "read_npz", "read_series",
           "TIME_MATCH_RTOL", "CENTERS"]

#: Relative tolerance when matching a series step's time to a summary step's.
TIME_MATCH_RTOL = 1e-9
#: ``field(..., center=)``: a triangle's data or a vertex's, and their groups in ``shell.h5``.
CENTERS = {"cell": CELL_DATA, "point": POINT_DATA}

_KEY = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)(?:\[(\d+)\])?")


# ------------------------------------------------------------------ files
def read_json(path: str | os.PathLike[str], what: str = "") -> Any:
    """The value of a JSON file; an OutputError ``"<path>: cannot read <what> (<why>)"``."""
    path = Path(path)
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise OutputError(f"{path}: cannot read{' ' + what if what else ''} ({exc})") from None


def read_summary(directory: str | os.PathLike[str]) -> dict:
    """The ``summary.json`` of the run folder ``directory``, checked to be a run's summary."""
    path = Path(directory) / SUMMARY
    if not path.is_file():
        raise OutputError(f"{path.parent}: no {SUMMARY}; give the output folder of a photoshell run")
    data = read_json(path)
    if not isinstance(data, dict) or not isinstance(data.get("steps"), list):
        raise OutputError(f"{path}: not a photoshell summary (no 'steps' list)")
    return data


def read_npz(path: str | os.PathLike[str], what: str) -> dict[str, np.ndarray]:
    """Every array of an ``.npz`` file, loaded; an OutputError names the file and ``what``."""
    try:
        with np.load(path) as z:
            return {k: z[k].copy() for k in z.files}
    except (OSError, ValueError) as exc:
        raise OutputError(f"{path}: cannot read {what} ({exc})") from None


def _open_h5(path: Path):
    import h5py

    try:
        # No HDF5 file locking, like the writer: a running run is not disturbed.
        return h5py.File(path, "r", locking=False)
    except OSError as exc:
        raise OutputError(f"{path}: cannot open ({exc})") from None


def _data_group(grp) -> dict[str, np.ndarray]:
    """A step's ``point_data`` or ``cell_data``, a 2-component field's two stored scalars
    (``NAME_1``, ``NAME_2``) joined back into one ``(k, 2)`` array ``NAME``."""
    out: dict[str, np.ndarray] = {}
    parts: dict[str, dict[int, np.ndarray]] = {}
    for h5name, ds in grp.items():
        base = _component_of(ds)
        if base is not None:
            parts.setdefault(base, {})[int(ds.attrs["component"])] = ds[()]
            out.setdefault(base, None)  # keep the original order
        else:
            out[h5name] = ds[()]
    for base, cols in parts.items():
        out[base] = np.stack([cols[c] for c in sorted(cols)], axis=1)
    return out


def _component_of(ds) -> str | None:
    if "component_of" not in ds.attrs:
        return None
    base = ds.attrs["component_of"]
    return base.decode() if isinstance(base, bytes) else str(base)


def read_series(directory: str | os.PathLike[str], *, name: str = SERIES,
                steps: Sequence[int] | None = None) -> list[dict[str, Any]]:
    """Every completed step of ``directory/name.h5`` at once, or only the series indices
    ``steps`` (in that order; one not completed is an OutputError naming the file).

    Returns one dict per step: ``step`` (int), ``time`` (float), ``points``
    (n, 3), ``triangles`` (F, 3) (the same array for every step),
    ``point_data`` and ``cell_data`` (name -> array, with split 2-component
    fields joined back into (k, 2) arrays under their original name).
    """
    path = Path(directory) / f"{name}.h5"
    if not path.is_file():
        raise OutputError(f"{path}: cannot read the time series: the file does not exist")
    try:
        with _open_h5(path) as f:
            if f.attrs.get("format") != FORMAT_NAME:
                raise OutputError(f"{path}: not a photoshell time series")
            tri = f[TOPOLOGY][()]
            n = int(f.attrs.get("n_steps", 0))
            wanted = range(n) if steps is None else [int(i) for i in steps]
            missing = [i for i in wanted if not 0 <= i < n]
            if missing:
                raise OutputError(f"{path}: the series has no step {missing[0]} (it holds {n} completed)")
            out = []
            for i in wanted:
                g = f[step_group(i)]
                out.append({
                    "step": i,
                    "time": float(g.attrs["time"]),
                    "points": g["points"][()],
                    "triangles": tri,
                    "point_data": _data_group(g[POINT_DATA]) if POINT_DATA in g else {},
                    "cell_data": _data_group(g[CELL_DATA]) if CELL_DATA in g else {},
                })
    except (OSError, KeyError) as exc:
        raise OutputError(f"{path}: cannot read the time series: {exc}") from exc
    return out


def nonfinite_datasets(path: str | os.PathLike[str]) -> list[str]:
    """The floating-point datasets of the HDF5 file ``path`` that hold a NaN or an infinity
    (their names in the file; empty when every value is finite)."""
    import h5py

    bad: list[str] = []

    def visit(name, obj):
        if isinstance(obj, h5py.Dataset) and obj.dtype.kind == "f" and not np.isfinite(obj[()]).all():
            bad.append(name)

    try:
        with _open_h5(Path(path)) as f:
            f.visititems(visit)
    except (OSError, KeyError) as exc:
        raise OutputError(f"{path}: cannot read: {exc}") from exc
    return bad


# ------------------------------------------------------------------ the run
class StoredField(NamedTuple):
    """One dataset of a step: ``center`` (``"cell"``, ``"point"``), its name in ``shell.h5``,
    its shape and numpy dtype kind, and the field it is a column of (a split one's), or None."""

    center: str
    name: str
    shape: tuple[int, ...]
    kind: str
    component_of: str | None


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


class Run:
    """A run folder, read-only (the module's docstring). ``Run(directory)`` reads
    ``summary.json``; ``shell.h5`` is opened only when a step's data is asked for."""

    def __init__(self, directory: str | os.PathLike[str]):
        self.dir = Path(directory)
        if not self.dir.exists():
            raise OutputError(f"{self.dir}: no such run folder")
        if not self.dir.is_dir():
            raise OutputError(f"{self.dir}: not a folder; give the output folder of a photoshell run")
        #: The dict of ``summary.json`` as it was when the folder was opened.
        self.summary: dict = read_summary(self.dir)
        #: One dict per completed step (docs/guide/output.md lists their keys).
        self.steps: list[dict] = [s for s in self.summary["steps"] if isinstance(s, dict) and "index" in s]
        self.h5_path = self.dir / H5

    def __repr__(self) -> str:
        return f"Run({str(self.dir)!r}, status={self.status!r}, steps={len(self.steps)})"

    # ------------------------------------------------------------------ the summary
    @property
    def status(self) -> str:
        """``running``, ``complete``, ``interrupted`` or ``failed``."""
        return str(self.summary.get("status", ""))

    @cached_property
    def case(self) -> dict:
        """The resolved case the run used (every key with its default)."""
        case = self.summary.get("case")
        if isinstance(case, dict):
            return case
        import tomllib

        path = self.dir / RESOLVED_CASE
        try:
            return tomllib.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise OutputError(f"{path}: cannot read the resolved case ({exc})") from None

    @property
    def records(self) -> list[dict]:
        """The summary's ``bifurcations``: critical points, returns, folds, Hopf points, snaps,
        the case's events (``kind`` says which; docs/guide/stability.md)."""
        return [b for b in self.summary.get("bifurcations") or [] if isinstance(b, dict)]

    def step_keys(self) -> list[str]:
        """Every key some step records, in the order the steps have them."""
        return list(dict.fromkeys(k for s in self.steps for k in s))

    def series(self, key: str) -> np.ndarray:
        """The step key ``key`` over the steps, one row per step (``steps`` order).

        A number (or true/false) per step gives a float array ``(n_steps,)``, NaN where a
        step lacks it or holds null; a list per step (``mean_principal_curvatures``) a
        ``(n_steps, k)`` array padded with NaN; ``name[i]`` picks entry ``i`` of a list
        (``"smallest_eigenvalues[0]"``). A key holding text (``branch``) gives an object
        array, ``None`` where a step lacks it.
        """
        m = _KEY.fullmatch(str(key).strip())
        name, index = (m.group(1), None if m.group(2) is None else int(m.group(2))) if m else (key, None)
        if not m or not any(name in s for s in self.steps):
            known = ", ".join(self.step_keys()) or "none (the run has no completed step yet)"
            raise OutputError(f"{self.dir / SUMMARY}: no step records {key!r}; step keys: {known}")
        values = [s.get(name) for s in self.steps]
        if index is not None:
            values = [v[index] if isinstance(v, list) and index < len(v) else None for v in values]
        if all(v is None or _is_number(v) or isinstance(v, bool) for v in values):
            return np.array([np.nan if v is None else float(v) for v in values], dtype=np.float64)
        if all(v is None or (isinstance(v, list) and all(x is None or _is_number(x) for x in v))
               for v in values):
            width = max(len(v) for v in values if v is not None)
            out = np.full((len(values), width), np.nan)
            for i, v in enumerate(values):
                for j, x in enumerate(v or ()):
                    out[i, j] = np.nan if x is None else float(x)
            return out
        return np.array(values, dtype=object)

    # ------------------------------------------------------------------ the series
    @cached_property
    def written(self) -> list[WrittenStep]:
        """The steps in ``shell.h5`` that the summary lists, in order (empty when none is)."""
        if not (self.dir / XDMF).is_file():
            raise OutputError(f"{self.dir}: no {XDMF} (the run wrote no steps yet, "
                              "or this is not a run folder)")
        if not self.h5_path.is_file():
            raise OutputError(f"{self.dir}: {XDMF} is there but {H5} is missing; "
                              "the two must stay side by side")
        with _open_h5(self.h5_path) as f:
            if TOPOLOGY not in f:
                raise OutputError(f"{self.h5_path}: not a photoshell time series (no /{TOPOLOGY})")
            self.__dict__["triangles"] = np.asarray(f[TOPOLOGY][()], dtype=np.int64)
            n = int(f.attrs.get("n_steps", 0))
            times = np.array([float(f[step_group(i)].attrs["time"]) for i in range(n)])
        written = []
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
                    written.append(WrittenStep(i, entry))
                    break
        return written

    @cached_property
    def triangles(self) -> np.ndarray:
        """The mesh's triangles, ``(F, 3)`` int64 vertex indices."""
        self.written  # noqa: B018  (opening the series reads them)
        return self.__dict__["triangles"]

    def select(self, step: int | None = None, *, time: float | None = None) -> WrittenStep:
        """The written step with summary index ``step``, the one nearest ``time``, or the last."""
        written = self.written
        if not written:
            raise OutputError(f"{self.dir}: the series holds no step listed in {SUMMARY}")
        if step is not None:
            for w in written:
                if w.index == step:
                    return w
            indices = [int(s["index"]) for s in self.steps]
            if step not in indices:
                lo, hi = (min(indices), max(indices)) if indices else (0, -1)
                raise OutputError(f"{self.dir}: there is no step {step} in {SUMMARY} (steps {lo}..{hi}); "
                                  f"written steps: {_describe(written, step)}")
            raise OutputError(f"{self.dir}: step {step} was not written to {XDMF} (output.every); "
                              f"nearest written steps: {_describe(self._nearest(step), step)}")
        if time is not None:
            return min(written, key=lambda w: (abs(w.time - time), w.time))
        return written[-1]

    def _nearest(self, step: int, count: int = 2) -> list[WrittenStep]:
        below = [w for w in self.written if w.index < step][-count:]
        above = [w for w in self.written if w.index > step][:count]
        return below + above

    def thinned(self, every: int = 1) -> list[WrittenStep]:
        """Every ``every``-th written step, always ending with the last one."""
        frames = self.written[::every]
        if frames and frames[-1] is not self.written[-1]:
            frames.append(self.written[-1])
        return frames

    def _step(self, step: int | WrittenStep | None) -> WrittenStep:
        return step if isinstance(step, WrittenStep) else self.select(step)

    def positions(self, step: int | WrittenStep | None = None) -> np.ndarray:
        """The deformed vertex positions of a written step, ``(n, 3)`` float64."""
        w = self._step(step)
        with _open_h5(self.h5_path) as f:
            try:
                return np.asarray(f[step_group(w.series_index)]["points"][()], dtype=np.float64)
            except KeyError:
                raise OutputError(f"{self.h5_path}: step {w.index} (series group "
                                  f"{step_group(w.series_index)}) has no points") from None

    def stored_fields(self, step: int | WrittenStep | None = None) -> list[StoredField]:
        """The datasets of a written step as ``shell.h5`` holds them (a 2-component field as
        its two scalars), without reading their data."""
        w = self._step(step)
        out = []
        with _open_h5(self.h5_path) as f:
            g = f[step_group(w.series_index)]
            for center, group in CENTERS.items():
                for h5name, ds in (g[group].items() if group in g else ()):
                    out.append(StoredField(center, h5name, tuple(ds.shape), ds.dtype.kind, _component_of(ds)))
        return out

    def field_names(self, step: int | WrittenStep | None = None) -> dict[str, list[str]]:
        """The fields of a written step: ``{"cell": [...], "point": [...]}``, a split
        2-component field under its own name (``principal_curvatures``)."""
        stored = self.stored_fields(step)
        return {c: list(dict.fromkeys(s.component_of or s.name for s in stored if s.center == c))
                for c in CENTERS}

    def field(self, name: str, step: int | WrittenStep | None = None, *,
              center: str | None = None) -> np.ndarray:
        """The field ``name`` of a written step as stored: ``(F,)`` or ``(F, k)`` for a
        triangle's data, ``(n,)`` or ``(n, k)`` for a vertex's (docs/guide/output.md, "Fields").

        ``center`` is ``"cell"`` or ``"point"``; by default the cell field, or the point
        field when there is no cell field of that name (``mean_curvature`` is both:
        ``center="point"`` gives the vertex average). A split 2-component field reads
        as one ``(F, 2)`` array under its own name, or a column under ``NAME_1``.
        """
        if center is not None and center not in CENTERS:
            raise OutputError(f"{self.dir}: center must be 'cell' or 'point', got {center!r}")
        w = self._step(step)
        where = f"{self.h5_path}: step {w.index}"
        with _open_h5(self.h5_path) as f:
            g = f[step_group(w.series_index)]
            for c in ([center] if center else list(CENTERS)):
                group = CENTERS[c]
                if group not in g:
                    continue
                if name in g[group]:
                    return np.asarray(g[group][name][()])
                parts = {int(ds.attrs["component"]): ds[()] for ds in g[group].values()
                         if _component_of(ds) == name}
                if parts:
                    return np.stack([parts[k] for k in sorted(parts)], axis=1)
        names = self.field_names(w)
        listed = "; ".join(f"{c}: {', '.join(n) or 'none'}" for c, n in names.items() if not center or c == center)
        raise OutputError(f"{where}: no {center + ' ' if center else ''}field {name!r}; {listed}")

    # ------------------------------------------------------------------ the rest
    def state(self) -> dict[str, np.ndarray]:
        """The arrays of ``state.npz`` (what ``--resume`` continues from; ``index`` its step)."""
        path = self.dir / STATE
        if not path.is_file():
            raise OutputError(f"{self.dir}: no {STATE} (the run completed no step, or it was removed)")
        return read_npz(path, "the state")

    def modes(self) -> list[dict[str, Any]]:
        """The critical modes' series (a Hopf point's, docs/guide/coupling.md) as :func:`read_series`
        gives it; empty when the run recorded none."""
        if not (self.dir / f"{MODES}.h5").is_file():
            return []
        return read_series(self.dir, name=MODES)


# ---------------------------------------------------------------------- helpers
def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _describe(steps: list[WrittenStep], around: int, limit: int = 6) -> str:
    if not steps:
        return "none"
    steps = sorted(steps, key=lambda w: abs(w.index - around))[:limit]
    return ", ".join(f"{w.index} (t={w.time:.6g})" for w in sorted(steps, key=lambda w: w.index))
