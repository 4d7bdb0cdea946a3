"""Director fields: the in-plane nematic director per reference triangle.

Patterns (``[director]`` in a case), evaluated at each triangle's centroid
``(x, y)`` with ``phi = atan2(y - cy, x - cx)`` the polar angle about
``center``:

* ``uniform``: the director at ``angle`` degrees from x;
* ``defect``: a point defect of charge ``charge = k/2``, director angle
  ``charge * phi + angle`` (``charge = 1``: ``angle = 0`` is radial, ``90``
  azimuthal; ``+-1/2`` the comet and trefoil of nematic films);
* ``azimuthal`` (``d = e_phi``) and ``radial`` (``d = e_r``): the two +1
  defects, the same as ``defect`` with ``charge = 1`` and ``angle = 90`` or ``0``;
* ``file``: one director per triangle from a ``.npy`` or ``.csv`` file, as
  (F, 2) or (F, 3) vectors or (F,) angles in degrees from x.

The director is a line field (``d`` and ``-d`` are the same state:
``kappa0 = d d - 1/2 dperp dperp`` is even in ``d``), so a half-integer
charge is continuous everywhere except at its centre. A triangle whose
centroid is exactly the centre takes ``phi = 0``. Every pattern returns
(F, 3) unit vectors; a 3-vector from a file is projected by the model onto
its reference triangle's plane, and must not be normal to it.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..errors import CaseError
from .names import PATTERNS

#: A 3-vector from a file whose component in its triangle's plane is below this
#: fraction of its length counts as normal to the sheet (no in-plane direction).
IN_PLANE_TOLERANCE = 1e-6

#: The pattern the two named +1 defects stand for: (charge, angle offset in degrees).
_PLUS_ONE = {"radial": (1.0, 0.0), "azimuthal": (1.0, 90.0)}


def director_field(vertices: np.ndarray, triangles: np.ndarray, spec: dict, source: str) -> np.ndarray:
    """(F, 3) unit directors for a resolved ``[director]`` table (``source``: the case file,
    for messages).

    :func:`~photoshell_cli.case.load_case` has already checked the keys each pattern needs,
    made ``file`` absolute and checked that it can be read; the checks below repeat that
    for a table built by hand, and add those that need the mesh (the file's rows)."""
    pattern = spec.get("pattern")
    F = len(triangles)
    if pattern == "uniform":
        a = math.radians(float(spec.get("angle", 0.0)))
        return np.tile([math.cos(a), math.sin(a), 0.0], (F, 1))
    if pattern in _PLUS_ONE or pattern == "defect":
        if pattern == "defect":
            if "charge" not in spec:
                raise CaseError("required when pattern = 'defect' (the charge k/2: 0.5, -0.5, 1, ...)",
                                file=source, key="director.charge")
            charge, offset = float(spec["charge"]), float(spec.get("angle", 0.0))
        else:
            charge, offset = _PLUS_ONE[pattern]
        centroid = vertices[triangles].mean(axis=1)
        return defect_director(centroid, charge, spec.get("center", [0.0, 0.0]), offset)
    if pattern == "file":
        return file_director(vertices, triangles, spec, source)
    raise CaseError(f"unknown pattern, got {pattern!r}; available: {', '.join(PATTERNS)}",
                    file=source, key="director.pattern")


def defect_director(points: np.ndarray, charge: float, center=(0.0, 0.0), angle_deg: float = 0.0) -> np.ndarray:
    """(n, 3) unit directors of a defect of ``charge`` at ``center``: angle
    ``charge * atan2(y - cy, x - cx) + angle`` at each point (n, 2 or 3)."""
    c = np.asarray(center, dtype=float)
    rel = np.asarray(points, dtype=float)[:, :2] - c[None, :2]
    a = charge * np.arctan2(rel[:, 1], rel[:, 0]) + math.radians(angle_deg)
    return np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], axis=1)


def _file_error(message: str, spec: dict, source: str) -> CaseError:
    return CaseError(f"{message}, got {str(spec.get('file', ''))!r}", file=source, key="director.file")


def read_director_file(path: Path) -> np.ndarray:
    """The raw array of a ``.npy`` or ``.csv`` director file (``#`` comments allowed in CSV).

    Raises ``ValueError`` with a short reason when the file cannot be read."""
    suffix = path.suffix.lower()
    if suffix == ".npy":
        try:
            data = np.load(path, allow_pickle=False)
        except OSError as exc:
            raise ValueError(f"cannot read it ({exc.strerror or exc})") from None
        except ValueError as exc:
            raise ValueError(f"not a numeric .npy file ({exc})") from None
    elif suffix == ".csv":
        try:
            data = np.loadtxt(path, delimiter=",", comments="#", ndmin=1, dtype=float)
        except OSError as exc:
            raise ValueError(f"cannot read it ({exc.strerror or exc})") from None
        except ValueError as exc:
            raise ValueError(f"not a CSV of numbers ({str(exc).splitlines()[0]})") from None
    else:
        raise ValueError("must be a .npy or .csv file")
    if not np.issubdtype(np.asarray(data).dtype, np.number) or np.iscomplexobj(data):
        raise ValueError(f"holds {np.asarray(data).dtype} values, not real numbers")
    return np.asarray(data, dtype=float)


def read_face_file(path: Path, fail) -> np.ndarray:
    """The array of a per-face file ``path`` (:func:`read_director_file`; one column read as
    ``(F,)``); ``fail(reason)`` makes the error raised when it is missing or unreadable."""
    if not path.is_file():
        raise fail(f"no such file {str(path)!r}")
    try:
        data = read_director_file(path)
    except ValueError as exc:
        raise fail(str(exc)) from None
    return data[:, 0] if data.ndim == 2 and data.shape[1] == 1 else data


def file_director(vertices: np.ndarray, triangles: np.ndarray, spec: dict, source: str) -> np.ndarray:
    """(F, 3) unit directors read from ``director.file`` (one row per triangle, in mesh order)."""
    if not spec.get("file"):
        raise CaseError("required when pattern = 'file' (a .npy or .csv of one director per triangle)",
                        file=source, key="director.file")
    path = Path(spec["file"])  # absolute in a loaded case (case/load.py resolves it)
    F = len(triangles)
    data = read_face_file(path, lambda reason: _file_error(reason, spec, source))
    if data.ndim not in (1, 2) or (data.ndim == 2 and data.shape[1] not in (2, 3)):
        raise _file_error(f"must hold (F,) angles or (F, 2) or (F, 3) vectors, F = {F} triangles; "
                          f"it holds an array of shape {data.shape}", spec, source)
    if len(data) != F:
        raise _file_error(f"has {len(data)} rows, the mesh has {F} triangles (one row per triangle, "
                          "in mesh order)", spec, source)
    bad = np.flatnonzero(~np.all(np.isfinite(data.reshape(F, -1)), axis=1))
    if len(bad):
        raise _file_error(f"row {int(bad[0])} is not finite ({len(bad)} such rows)", spec, source)
    if data.ndim == 1:
        a = np.radians(data)
        return np.stack([np.cos(a), np.sin(a), np.zeros(F)], axis=1)
    d = np.zeros((F, 3))
    d[:, : data.shape[1]] = data
    E1 = vertices[triangles[:, 1]] - vertices[triangles[:, 0]]
    E2 = vertices[triangles[:, 2]] - vertices[triangles[:, 0]]
    n = np.cross(E1, E2)
    n /= np.linalg.norm(n, axis=1)[:, None]
    length = np.linalg.norm(d, axis=1)
    in_plane = np.linalg.norm(d - np.sum(d * n, axis=1)[:, None] * n, axis=1)
    zero = np.flatnonzero(length == 0.0)
    if len(zero):
        raise _file_error(f"row {int(zero[0])} is a zero vector ({len(zero)} such rows)", spec, source)
    normal = np.flatnonzero(in_plane <= IN_PLANE_TOLERANCE * length)
    if len(normal):
        raise _file_error(f"row {int(normal[0])} is normal to its triangle (no in-plane direction; "
                          f"{len(normal)} such rows)", spec, source)
    return d / length[:, None]
