"""A projector's mask read from a case's ``light.mask``: one weight ``w_f`` per reference
triangle, each face lit by ``I w_f`` (:attr:`~.light.Schedule.weight`).

The file is a ``.npy`` or ``.csv`` of ``(F,)`` numbers in mesh order (the reader is the
director file's, :func:`~.director.read_face_file`). The loader has made the path absolute
and checked that it can be read; the checks that need the mesh (one finite weight in [0, 1]
per triangle) are made here, each a :class:`~..errors.CaseError` naming ``light.mask``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import CaseError
from .director import read_face_file

KEY = "light.mask"


def _error(message: str, file: str, source: str) -> CaseError:
    return CaseError(f"{message}, got {file!r}", file=source, key=KEY)


def read_mask(file: str, n_faces: int, source: str) -> np.ndarray:
    """The (F,) weights of the mask ``file`` for a mesh of ``n_faces`` triangles."""
    data = read_face_file(Path(file), lambda reason: _error(reason, file, source))
    if data.ndim != 1:
        raise _error(f"must hold (F,) weights, one per triangle (F = {n_faces}); it holds an array of "
                     f"shape {data.shape}", file, source)
    bad = np.flatnonzero(~np.isfinite(data))
    if len(bad):
        raise _error(f"weight {int(bad[0])} is not finite ({len(bad)} such weights)", file, source)
    out = np.flatnonzero((data < 0.0) | (data > 1.0))
    if len(out):
        raise _error(f"weight {int(out[0])} is {float(data[out[0]])!r}, outside [0, 1] ({len(out)} such weights)",
                     file, source)
    if len(data) != n_faces:
        raise _error(f"has {len(data)} weights, the mesh has {n_faces} triangles (one weight per triangle, "
                     "in mesh order)", file, source)
    return data
