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


class TurningMask:
    """A projector's mask in a kinetic run (:class:`~.kinetics.KineticShellProblem`): the
    weights ``w`` (F,) per reference face, held, or turning with the lamp (``turns``).

    A turning mask is fixed in the lamp's frame: it turns about ``centre`` (the clamp point)
    by the lamp's in-plane turn since the schedule's start, ``theta(t) - theta(start)``. Face
    ``f`` at ``t`` takes the weight of the face whose reference centroid lies nearest its own
    centroid turned back by that angle, ``S(t) w`` with ``S(t)`` a selection of faces (exact for
    any turn that maps the mesh onto itself; on others the nearest face's, piecewise constant in
    time). The weights' derivative is ``S(t)^T``: :meth:`pull`. The selections depend on the
    geometry and the turn only, and are kept per angle."""

    def __init__(self, weight, centroids: np.ndarray, centre, schedule, turns: bool):
        self.weight = np.asarray(weight, float)
        self.centroids = np.asarray(centroids, float)[:, :2]
        self.centre = np.asarray(centre, float)[:2]
        self.schedule, self.turns = schedule, bool(turns)
        self._tree = None
        self._selections: dict[float, np.ndarray] = {}

    def with_weight(self, weight) -> "TurningMask":
        """The same mask's geometry (and its kept selections) with other weights."""
        out = TurningMask(weight, self.centroids, self.centre, self.schedule, self.turns)
        out._tree, out._selections = self._tree, self._selections
        return out

    def angle(self, t: float) -> float:
        """The mask's turn at ``t`` (radians): the lamp's in-plane turn since the start."""
        return float(np.radians(self.schedule.at(t)[2] - self.schedule.at(self.schedule.start)[2]))

    def selection(self, t: float) -> np.ndarray | None:
        """``S(t)`` as face indices (F,), None when the mask does not turn (or has not turned)."""
        a = self.angle(t) if self.turns else 0.0
        if a == 0.0:
            return None
        key = round(a, 12)
        if key not in self._selections:
            from scipy.spatial import cKDTree

            if self._tree is None:
                self._tree = cKDTree(self.centroids)
            c, s = np.cos(a), np.sin(a)
            d = self.centroids - self.centre
            back = self.centre + np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=1)
            self._selections[key] = self._tree.query(back)[1].astype(np.int64)
        return self._selections[key]

    def at(self, t: float) -> np.ndarray:
        """The weights (F,) on the faces at ``t``."""
        sel = self.selection(t)
        return self.weight if sel is None else self.weight[sel]

    def pull(self, t: float, g: np.ndarray) -> np.ndarray:
        """``S(t)^T g``: a derivative by the weights on the faces at ``t`` as one by ``w``."""
        sel = self.selection(t)
        g = np.asarray(g, float)
        return g.copy() if sel is None else np.bincount(sel, weights=g, minlength=len(self.weight))
