"""XDMF 3 + HDF5 time series of a deforming triangle mesh (ParaView, meshio).

Written with h5py directly rather than ``meshio.xdmf.TimeSeriesWriter``, which
puts the ``.h5`` in the current working directory instead of beside the
``.xdmf`` and stores the geometry only once (so a deforming shell would show
its reference shape in every frame).

Files, for ``XdmfTimeSeries(outdir, triangles)``::

    outdir/shell.xdmf   XML, one Uniform grid per step in a Temporal collection
    outdir/shell.h5     heavy data: /topology once, /step_NNNNNN/... per step

Decisions (see docs/guide/output.md for the evidence):

* Each step opens ``shell.h5``, writes, flushes and *closes* it (then fsyncs
  it). Opening costs about 0.2 ms, nothing next to a solver step, and a closed
  file is crash-proof whatever the HDF5 superblock version (with
  ``libver="latest"`` a file SIGKILLed while open can no longer be opened at
  all: "file is already open for write"). SWMR is not usable: it forbids
  creating the per-step groups.
* The writer opens ``shell.h5`` with HDF5 file locking off, so that a reader
  keeping the file open (ParaView, meshio's TimeSeriesReader, h5py) never
  makes the next step fail with "unable to lock file", and readers are never
  locked out either. Two writers are kept apart instead by the folder's
  lock (:class:`~.layout.FolderLock`), held while the series is open
  (``lock=False`` when the caller holds it already, as a run does).
* Only components that every reader understands are written: scalars
  (``AttributeType="Scalar"``) and 3-vectors (``"Vector"``). ParaView's legacy
  "XDMF Reader" fixes the component count from the attribute type (Vector = 3,
  anything else = 1), so a 2-component "Vector" would be read wrongly. An
  ``(k, 2)`` array ``name`` is therefore written as two scalars ``name_1`` and
  ``name_2`` (columns 0 and 1); the reader (:mod:`.reader`) puts them back together.
* Integer and boolean data are stored as int32 (``DataType="Int"
  Precision="4"``): the XDMF 3 library reads ``"UInt"`` as 32-bit whatever the
  precision, and meshio has no ``"UChar"``. Floating data is stored as float64.
"""

from __future__ import annotations

import contextlib
import os
import re
from pathlib import Path
from typing import Any, Mapping
from xml.etree import ElementTree as ET

import h5py
import numpy as np

from photoshell_cli.errors import OutputError

from .files import atomic_write_text, fsync_file, temporaries
from .layout import (CELL_DATA, FORMAT_NAME, FORMAT_VERSION, POINT_DATA, SERIES, STEP_GROUP, TOPOLOGY,
                     FolderLock, step_group)
from .reader import read_series

__all__ = ["XdmfTimeSeries", "read_series", "FORMAT_NAME", "FORMAT_VERSION"]

_FIELD_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")
_FILE_STEM = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.-]*$")
_INT32 = np.iinfo(np.int32)


class _Field:
    """One XDMF attribute: an h5 dataset of shape (k,) or (k, 3)."""

    __slots__ = ("name", "center", "h5path", "shape", "is_int")

    def __init__(self, name: str, center: str, h5path: str, shape: tuple[int, ...], is_int: bool):
        self.name = name
        self.center = center  # "Node" or "Cell"
        self.h5path = h5path
        self.shape = shape
        self.is_int = is_int


def _data_item(parent: ET.Element, shape: tuple[int, ...], is_int: bool, precision: int, ref: str) -> None:
    item = ET.SubElement(
        parent,
        "DataItem",
        DataType="Int" if is_int else "Float",
        Precision=str(precision),
        Dimensions=" ".join(str(s) for s in shape),
        Format="HDF",
    )
    item.text = ref


class XdmfTimeSeries:
    """Append-only XDMF/HDF5 time series with per-step geometry.

    ``XdmfTimeSeries(directory, triangles, name="shell", mode="w")`` creates (or
    truncates) ``directory/name.xdmf`` and ``directory/name.h5``;
    ``mode="a"`` reopens an existing series to resume it (``triangles`` must
    be the ones it was written with). After every completed
    :meth:`write_step`, both files are complete, consistent and contain every
    completed step, even if the process is then killed.

    ``fsync=False`` skips the ``fsync`` calls (data still survives the death
    of the process, not a power cut); only tests should need it.
    """

    def __init__(
        self,
        directory: str | os.PathLike[str],
        triangles: Any,
        *,
        name: str = SERIES,
        mode: str = "w",
        fsync: bool = True,
        lock: bool = True,
    ):
        if mode not in ("w", "a"):
            raise OutputError(f"XdmfTimeSeries: mode must be 'w' or 'a', not {mode!r}")
        if not isinstance(name, str) or not _FILE_STEM.match(name):
            raise OutputError(
                f"XdmfTimeSeries: file name {name!r} is not allowed "
                "(letters, digits, '_', '.', '-'; no ':' or '/')"
            )
        self.directory = Path(directory)
        self.name = name
        self.xdmf_path = self.directory / f"{name}.xdmf"
        self.h5_path = self.directory / f"{name}.h5"
        self._fsync = bool(fsync)
        self._closed = False
        self._steps: list[dict[str, Any]] = []  # index, time, n_points, grid_xml

        self._lock = FolderLock(self.directory, "another process (or another open XdmfTimeSeries) "
                                "is writing a time series in this folder")

        tri = self._check_triangles(triangles)
        self._triangles = tri
        self._n_points: int | None = None

        if mode == "w":
            try:
                self.directory.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise OutputError(f"{self.directory}: cannot create output folder: {exc}") from exc
        elif not self.directory.is_dir():
            raise OutputError(f"{self.directory}: cannot resume the time series: the folder does not exist")
        if lock:
            self._lock.acquire()
        try:
            if mode == "w":
                self._create()
            else:
                self._reopen()
        except BaseException:
            self._release_lock()
            raise

    # ------------------------------------------------------------------ setup
    def _check_triangles(self, triangles: Any) -> np.ndarray:
        tri = np.asarray(triangles)
        if tri.ndim != 2 or tri.shape[1] != 3 or tri.shape[0] == 0:
            raise OutputError(
                f"{self.h5_path}: triangles must have shape (F, 3) with F >= 1, got {tri.shape}"
            )
        if not np.issubdtype(tri.dtype, np.integer):
            raise OutputError(f"{self.h5_path}: triangles must be integers, got dtype {tri.dtype}")
        if tri.min() < 0:
            raise OutputError(f"{self.h5_path}: triangles contain a negative vertex index")
        return np.ascontiguousarray(tri, dtype=np.int64)

    def _release_lock(self) -> None:
        self._lock.release()

    def _open_h5(self, mode: str) -> "h5py.File":
        # locking=False: a reader that keeps shell.h5 open (ParaView, a
        # notebook, meshio's TimeSeriesReader) must not make the next step
        # fail with "unable to lock file"; the folder's lock guards writers.
        return h5py.File(self.h5_path, mode, locking=False)

    @contextlib.contextmanager
    def _h5(self, mode: str, failure: str):
        """Open shell.h5, yield it, then make it durable; an OSError becomes
        ``OutputError("<where>: <failure>: <reason>")``."""
        try:
            with self._open_h5(mode) as f:
                yield f
                f.flush()
            if self._fsync:
                fsync_file(self.h5_path)
        except OSError as exc:
            raise OutputError(f"{self.h5_path}: {failure}: {exc}") from exc

    @staticmethod
    def _drop_steps_from(f, n: int) -> None:
        """Delete the step groups with index ``n`` or more."""
        for key in list(f.keys()):
            m = STEP_GROUP.match(key)
            if m and int(m.group(1)) >= n:
                del f[key]

    def _create(self) -> None:
        self._remove_stale_temporaries()
        with self._h5("w", "cannot create HDF5 file") as f:
            f.attrs["format"] = FORMAT_NAME
            f.attrs["format_version"] = FORMAT_VERSION
            f.attrs["n_steps"] = 0
            f.create_dataset(TOPOLOGY, data=self._triangles)
        self._write_xdmf()

    def _reopen(self) -> None:
        for p in (self.h5_path, self.xdmf_path):
            if not p.is_file():
                raise OutputError(f"{p}: cannot resume the time series: the file does not exist")
        self._remove_stale_temporaries()
        with self._h5("a", "cannot reopen the time series") as f:
            if f.attrs.get("format") != FORMAT_NAME or TOPOLOGY not in f:
                raise OutputError(
                    f"{self.h5_path}: not a photoshell time series (no '{FORMAT_NAME}' format tag or /topology)"
                )
            version = int(f.attrs.get("format_version", -1))
            if version != FORMAT_VERSION:
                raise OutputError(
                    f"{self.h5_path}: format version {version} is not supported (expected {FORMAT_VERSION})"
                )
            stored = f[TOPOLOGY][()]
            if stored.shape != self._triangles.shape or not np.array_equal(stored, self._triangles):
                raise OutputError(
                    f"{self.h5_path}: cannot resume: the stored triangles ({stored.shape[0]}) "
                    f"differ from the mesh given ({self._triangles.shape[0]})"
                )
            committed = int(f.attrs.get("n_steps", 0))
            n = 0
            while n < committed and step_group(n) in f:
                g = f[step_group(n)]
                if "points" not in g or "time" not in g.attrs:
                    break
                n += 1
            # Groups past the commit record are leftovers of an interrupted step.
            self._drop_steps_from(f, n)
            f.attrs["n_steps"] = n
            for i in range(n):
                g = f[step_group(i)]
                fields = _fields_from_group(g)
                n_points = int(g["points"].shape[0])
                self._steps.append(
                    {
                        "index": i,
                        "time": float(g.attrs["time"]),
                        "n_points": n_points,
                        "grid_xml": self._grid_xml(i, float(g.attrs["time"]), n_points, fields),
                    }
                )
                self._n_points = n_points
        self._write_xdmf()

    def _remove_stale_temporaries(self) -> None:
        for p in temporaries(self.xdmf_path):
            try:
                p.unlink()
            except OSError:
                pass

    # --------------------------------------------------------------- queries
    @property
    def n_steps(self) -> int:
        """Number of completed steps in the series."""
        return len(self._steps)

    @property
    def times(self) -> list[float]:
        """Times of the completed steps, in order."""
        return [s["time"] for s in self._steps]

    @property
    def triangles(self) -> np.ndarray:
        return self._triangles

    # --------------------------------------------------------------- writing
    def write_step(
        self,
        time: float,
        points: Any,
        point_data: Mapping[str, Any] | None = None,
        cell_data: Mapping[str, Any] | None = None,
    ) -> int:
        """Append one step; return its index. Nothing is written if any input is invalid."""
        self._check_open()
        index = len(self._steps)
        where = f"{self.h5_path}: step {index}"
        try:
            t = float(time)
        except (TypeError, ValueError):
            raise OutputError(f"{where}: time must be a number, got {time!r}") from None
        if not np.isfinite(t):
            raise OutputError(f"{where}: time is {t} (not finite); nothing was written")
        where = f"{self.h5_path}: step {index} (t={t:g})"
        if self._steps and not t > self._steps[-1]["time"]:
            raise OutputError(
                f"{where}: time must increase; the previous step is at t={self._steps[-1]['time']!r}"
            )

        pts = np.asarray(points)
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise OutputError(f"{where}: points must have shape (n, 3), got {pts.shape}")
        if not np.issubdtype(pts.dtype, np.floating) and not np.issubdtype(pts.dtype, np.integer):
            raise OutputError(f"{where}: points must be real numbers, got dtype {pts.dtype}")
        pts = np.ascontiguousarray(pts, dtype=np.float64)
        n = pts.shape[0]
        if self._n_points is not None and n != self._n_points:
            raise OutputError(f"{where}: points has {n} rows but earlier steps have {self._n_points}")
        if int(self._triangles.max()) >= n:
            raise OutputError(
                f"{where}: triangles refer to vertex {int(self._triangles.max())} but there are only {n} points"
            )
        bad = ~np.isfinite(pts)
        if bad.any():
            row = int(np.argwhere(bad)[0][0])
            raise OutputError(
                f"{where}: field 'points' has {int(bad.any(axis=1).sum())} non-finite rows "
                f"(first: vertex {row}); nothing was written"
            )

        n_cells = self._triangles.shape[0]
        # (h5 relative name, array, attrs) per dataset; validated before any I/O.
        datasets: list[tuple[str, str, np.ndarray, dict[str, Any]]] = []
        seen: dict[str, str] = {}
        for kind, data, rows, label in (
            (POINT_DATA, point_data, n, "points"),
            (CELL_DATA, cell_data, n_cells, "triangles"),
        ):
            for fname, value in (data or {}).items():
                for h5name, arr, attrs in self._prepare_field(where, kind, fname, value, rows, label):
                    key = f"{kind}/{h5name}"
                    if key in seen:
                        raise OutputError(
                            f"{where}: {kind} name {h5name!r} is used twice "
                            f"(by {seen[key]!r} and {fname!r}); rename one of them"
                        )
                    seen[key] = fname
                    datasets.append((kind, h5name, arr, attrs))

        group_name = step_group(index)
        try:
            with self._open_h5("a") as f:
                if group_name in f:  # leftover of an interrupted write
                    del f[group_name]
                try:
                    g = f.create_group(group_name)
                    g.attrs["time"] = t
                    g.attrs["step"] = index
                    g.create_dataset("points", data=pts)
                    subgroups = {
                        kind: g.create_group(kind, track_order=True) for kind in (POINT_DATA, CELL_DATA)
                    }
                    for kind, h5name, arr, attrs in datasets:
                        ds = subgroups[kind].create_dataset(h5name, data=arr)
                        for k, v in attrs.items():
                            ds.attrs[k] = v
                    f.attrs["n_steps"] = index + 1  # the commit record
                    f.flush()
                except BaseException:
                    f.attrs["n_steps"] = index
                    if group_name in f:
                        del f[group_name]
                    raise
            if self._fsync:
                fsync_file(self.h5_path)
        except OSError as exc:
            raise OutputError(f"{where}: cannot write the HDF5 data: {exc}") from exc

        fields = [
            _Field(h5name, "Node" if kind == POINT_DATA else "Cell",
                   f"/{group_name}/{kind}/{h5name}", arr.shape, arr.dtype.kind == "i")
            for kind, h5name, arr, _ in datasets
        ]
        self._steps.append(
            {"index": index, "time": t, "n_points": n, "grid_xml": self._grid_xml(index, t, n, fields)}
        )
        self._n_points = n
        try:
            self._write_xdmf()
        except BaseException:
            self._steps.pop()
            raise
        return index

    def _prepare_field(
        self, where: str, kind: str, fname: Any, value: Any, rows: int, label: str
    ) -> list[tuple[str, np.ndarray, dict[str, Any]]]:
        what = "point data" if kind == POINT_DATA else "cell data"
        if not isinstance(fname, str) or not _FIELD_NAME.match(fname):
            raise OutputError(
                f"{where}: {what} name {fname!r} is not allowed (a letter, then letters, digits or '_')"
            )
        arr = np.asarray(value)
        if arr.ndim == 2 and arr.shape[1] == 1:
            arr = arr[:, 0]
        if arr.ndim not in (1, 2) or arr.shape[0] != rows or (arr.ndim == 2 and arr.shape[1] not in (2, 3)):
            raise OutputError(
                f"{where}: {what} field {fname!r} has shape {arr.shape}; allowed shapes are "
                f"({rows},), ({rows}, 2) and ({rows}, 3) (one row per {label[:-1]}); "
                "store a 2x2 tensor as 3 components (xx, yy, xy)"
            )
        if arr.dtype.kind == "f":
            arr = np.ascontiguousarray(arr, dtype=np.float64)
            bad = ~np.isfinite(arr)
            if bad.any():
                nbad = int(bad.reshape(rows, -1).any(axis=1).sum())
                first = int(np.argwhere(bad)[0][0])
                raise OutputError(
                    f"{where}: {what} field {fname!r} has {nbad} non-finite values "
                    f"(NaN or Inf; first at {label[:-1]} {first}); nothing was written"
                )
        elif arr.dtype.kind in "biu":
            if arr.size and (arr.min() < _INT32.min or arr.max() > _INT32.max):
                raise OutputError(f"{where}: {what} field {fname!r} has integers outside the int32 range")
            arr = np.ascontiguousarray(arr, dtype=np.int32)
        else:
            raise OutputError(
                f"{where}: {what} field {fname!r} has dtype {arr.dtype}; only real numbers, integers or booleans"
            )
        if arr.ndim == 2 and arr.shape[1] == 2:
            return [
                (f"{fname}_{c + 1}", np.ascontiguousarray(arr[:, c]), {"component_of": fname, "component": c})
                for c in range(2)
            ]
        return [(fname, arr, {})]

    def truncate(self, n: int) -> None:
        """Drop steps ``>= n`` so that a resumed run can rewrite from step ``n``."""
        self._check_open()
        n = int(n)
        if n < 0:
            raise OutputError(f"{self.h5_path}: cannot truncate to {n} steps")
        if n >= len(self._steps):
            return
        kept = self._steps[:n]
        dropped = self._steps[n:]
        # First stop the XML referring to the steps, then delete their data.
        self._steps = kept
        try:
            self._write_xdmf()
        except BaseException:
            self._steps = kept + dropped
            raise
        with self._h5("a", f"cannot truncate to {n} steps") as f:
            f.attrs["n_steps"] = n
            self._drop_steps_from(f, n)
        if n == 0:
            self._n_points = None

    # ------------------------------------------------------------------- XML
    def _grid_xml(self, index: int, time: float, n_points: int, fields: list[_Field]) -> str:
        h5 = self.h5_path.name
        group = step_group(index)
        grid = ET.Element("Grid", Name=group, GridType="Uniform")
        ET.SubElement(grid, "Time", Value=repr(float(time)))
        topo = ET.SubElement(
            grid, "Topology", TopologyType="Triangle",
            NumberOfElements=str(self._triangles.shape[0]), NodesPerElement="3",
        )
        _data_item(topo, self._triangles.shape, True, 8, f"{h5}:/{TOPOLOGY}")
        geo = ET.SubElement(grid, "Geometry", GeometryType="XYZ")
        _data_item(geo, (n_points, 3), False, 8, f"{h5}:/{group}/points")
        for fld in fields:
            att = ET.SubElement(
                grid, "Attribute", Name=fld.name,
                AttributeType="Scalar" if len(fld.shape) == 1 else "Vector", Center=fld.center,
            )
            _data_item(att, fld.shape, fld.is_int, 4 if fld.is_int else 8, f"{h5}:{fld.h5path}")
        ET.indent(grid, space="  ", level=3)
        return "      " + ET.tostring(grid, encoding="unicode").rstrip()

    def _write_xdmf(self) -> None:
        body = "\n".join(s["grid_xml"] for s in self._steps)
        text = (
            '<?xml version="1.0" encoding="utf-8"?>\n'
            '<Xdmf Version="3.0">\n'
            "  <Domain>\n"
            f'    <Grid Name="{self.name}" GridType="Collection" CollectionType="Temporal">\n'
            + (body + "\n" if body else "")
            + "    </Grid>\n"
            "  </Domain>\n"
            "</Xdmf>\n"
        )
        try:
            atomic_write_text(self.xdmf_path, text, fsync=self._fsync)
        except OSError as exc:
            raise OutputError(f"{self.xdmf_path}: cannot write the XDMF file: {exc}") from exc

    # ------------------------------------------------------------- lifetime
    def _check_open(self) -> None:
        if self._closed:
            raise OutputError(f"{self.xdmf_path}: the time series is closed")

    def close(self) -> None:
        """Finish the series and release the folder lock.

        Both files are already complete after each step; closing writes nothing.
        """
        self._closed = True
        self._release_lock()

    def __del__(self) -> None:
        try:
            self._release_lock()
        except Exception:
            pass

    def __enter__(self) -> "XdmfTimeSeries":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"XdmfTimeSeries({str(self.xdmf_path)!r}, n_steps={self.n_steps})"


def _fields_from_group(g: "h5py.Group") -> list[_Field]:
    fields = []
    for kind, center in ((POINT_DATA, "Node"), (CELL_DATA, "Cell")):
        if kind not in g:
            continue
        for h5name, ds in g[kind].items():
            fields.append(_Field(h5name, center, ds.name, tuple(ds.shape), ds.dtype.kind in "iu"))
    return fields
