"""Vertex selections for clamps and springs (docs/guide/cases.md "Boundary"), and the
prescribed motion of the clamped regions.

Ties in distance are broken deterministically: distances are compared after
rounding to 1e-9 of the mesh's size, then by vertex index (lower first). The
clamp's own shape breaks the in-plane symmetry and can pick the cylinder's
axis, so this rule is part of the model and documented in docs/guide/cases.md.

``boundary.clamp`` is one region (a table) or several (an array of tables): the
clamped vertices are their union; two regions may not share a vertex, and a
region must select at least one vertex and the regions together not every one.
A region's ``motion`` (keyframes of a rigid translation in schedule time) makes
:class:`ClampMotion`: the clamped vertices' displacement at time ``t`` and its
rate, which the problem hands to the model with the light (the model stays
immutable: its clamped vertices' positions are an argument of every evaluation).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..errors import CaseError

#: Distances equal to within this fraction of the mesh size are ties.
TIE_TOLERANCE = 1e-9
#: A vertex this far (relative) outside a clamp radius is still inside it.
RADIUS_SLACK = 1e-12


def _point(p) -> np.ndarray:
    p = np.asarray(p, dtype=float)
    return np.append(p, 0.0) if p.size == 2 else p


def nearest(vertices: np.ndarray, point, count: int, exclude: np.ndarray | None = None) -> np.ndarray:
    """Indices of the ``count`` vertices nearest ``point`` (ties: lower index first)."""
    d = np.linalg.norm(vertices - _point(point)[None, :], axis=1)
    size = float(np.ptp(vertices, axis=0).max()) or 1.0
    key = np.round(d / (TIE_TOLERANCE * size))
    if exclude is not None:
        key = np.where(exclude, np.inf, key)
    order = np.lexsort((np.arange(len(vertices)), key))
    available = int(np.sum(np.isfinite(key)))
    return np.sort(order[: min(count, available)])


def _region_mask(vertices: np.ndarray, clamp: dict, source: str, key: str) -> tuple[np.ndarray, str]:
    """The mask of one clamp region and its form as the messages spell it."""
    n = len(vertices)
    mask = np.zeros(n, dtype=bool)
    if "nearest" in clamp:
        mask[nearest(vertices, clamp.get("point", [0.0, 0.0]), int(clamp["nearest"]))] = True
        form = f"nearest = {clamp['nearest']}"
    elif "radius" in clamp:
        c = _point(clamp.get("center", [0.0, 0.0]))
        r = float(clamp["radius"])
        d = np.linalg.norm(vertices - c[None, :], axis=1)
        mask = d <= r * (1.0 + RADIUS_SLACK)
        form = f"radius = {r:g}"
    elif "box" in clamp:
        x0, y0, x1, y1 = (float(v) for v in clamp["box"])
        x, y = vertices[:, 0], vertices[:, 1]
        mask = (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)
        form = f"box = {list(clamp['box'])}"
    else:  # the schema guarantees one form
        raise CaseError(f"no clamp form given, got {clamp}", file=source, key=key)
    if not mask.any():
        raise CaseError(f"selects no vertex ({form}); enlarge it or move it onto the mesh",
                        file=source, key=key)
    return mask, form


def _regions(clamp) -> list[tuple[dict, str]]:
    """``(region, key)`` for a ``boundary.clamp`` value (a table or an array of tables)."""
    if isinstance(clamp, dict):
        return [(clamp, "boundary.clamp")]
    return [(region, f"boundary.clamp[{i}]") for i, region in enumerate(clamp)]


def clamp_regions(vertices: np.ndarray, clamp, source: str) -> list[np.ndarray]:
    """Boolean masks (N,) of the clamp regions of ``boundary.clamp`` (a table: one region;
    an array of tables: one each). A CaseError names the region that selects nothing, the
    later of two regions that share vertices, or ``boundary.clamp`` when together they
    select every vertex."""
    masks, forms = [], []
    for region, key in _regions(clamp):
        mask, form = _region_mask(vertices, region, source, key)
        for j, other in enumerate(masks):
            shared = int(np.sum(mask & other))
            if shared:
                raise CaseError(f"overlaps boundary.clamp[{j}] ({forms[j]}) in {shared} vertices ({form}); "
                                "regions may not share a vertex", file=source, key=key)
        masks.append(mask)
        forms.append(form)
    union = np.logical_or.reduce(masks)
    if union.all():
        what = forms[0] if len(forms) == 1 else f"{len(forms)} regions: {'; '.join(forms)}"
        raise CaseError(f"selects every vertex ({what}); nothing would be left to deform",
                        file=source, key="boundary.clamp")
    return masks


def clamp_mask(vertices: np.ndarray, clamp, source: str) -> np.ndarray:
    """Boolean mask of the clamped vertices for ``boundary.clamp`` (the union of its regions)."""
    return np.logical_or.reduce(clamp_regions(vertices, clamp, source))


def spring_vertices(vertices: np.ndarray, springs: dict, clamped: np.ndarray, source: str) -> np.ndarray:
    """The vertices carrying springs: the ``nearest`` unclamped ones to ``point``."""
    sel = nearest(vertices, springs.get("point", [0.0, 0.0]), int(springs.get("nearest", 4)), exclude=clamped)
    if len(sel) == 0:
        raise CaseError("selects no vertex (every vertex is clamped)", file=source, key="boundary.springs")
    return sel


# ------------------------------------------------------------------------ motion
class Keyframes(NamedTuple):
    """A region's rigid translation: ``displacement[k]`` (3,) at ``times[k]``, linear
    between keyframes, constant before the first and after the last."""

    times: np.ndarray         # (k,) strictly increasing
    displacement: np.ndarray  # (k, 3)


class ClampMotion:
    """The prescribed displacement of the clamped vertices along the schedule.

    ``region`` (n_clamped,) is the region of each clamped vertex (in the order of
    ``np.flatnonzero(clamped)``, the order the model takes the displacement in), and
    ``keyframes[i]`` region ``i``'s :class:`Keyframes` (a region without motion: one
    keyframe of zero displacement). :meth:`at` is the (n_clamped, 3) displacement at
    schedule time ``t``, :meth:`rate` its derivative on the segment ahead of ``t`` (or
    behind it), :attr:`times` the keyframe times (landing points of the step control)."""

    def __init__(self, region: np.ndarray, keyframes: list[Keyframes]):
        self.region = np.asarray(region, dtype=np.int64)
        self.keyframes = list(keyframes)

    @classmethod
    def of_case(cls, clamp, masks: list[np.ndarray]) -> "ClampMotion | None":
        """The motion of ``boundary.clamp`` on its region ``masks``, or None when no region
        moves (the model then keeps its clamped vertices at rest, as it always did)."""
        regions = [r for r, _ in _regions(clamp)]
        if not any("motion" in r for r in regions):
            return None
        clamped = np.logical_or.reduce(masks)
        label = np.full(len(clamped), -1, dtype=np.int64)
        for i, m in enumerate(masks):
            label[m] = i
        keyframes = []
        for r in regions:
            frames = r.get("motion", [{"time": 0.0, "displacement": [0.0, 0.0, 0.0]}])
            keyframes.append(Keyframes(np.array([f["time"] for f in frames], float),
                                       np.array([_point(f["displacement"]) for f in frames], float)))
        return cls(label[clamped], keyframes)

    @property
    def times(self) -> np.ndarray:
        """Every keyframe time of every region (sorted, unique)."""
        return np.unique(np.concatenate([k.times for k in self.keyframes]))

    def _region_at(self, k: Keyframes, t: float) -> np.ndarray:
        if len(k.times) == 1:
            return k.displacement[0]
        return np.array([np.interp(t, k.times, k.displacement[:, j]) for j in range(3)])

    def _region_rate(self, k: Keyframes, t: float, ahead: bool) -> np.ndarray:
        n = len(k.times)
        if n < 2:
            return np.zeros(3)
        i = int(np.searchsorted(k.times, t, side="right" if ahead else "left")) - 1
        if i < 0 or i >= n - 1:
            return np.zeros(3)  # before the first keyframe or after the last: at rest
        return (k.displacement[i + 1] - k.displacement[i]) / (k.times[i + 1] - k.times[i])

    def at(self, t: float) -> np.ndarray:
        """The clamped vertices' displacement (n_clamped, 3) at schedule time ``t``."""
        per_region = np.array([self._region_at(k, t) for k in self.keyframes])
        return per_region[self.region]

    def rate(self, t: float, ahead: bool = True) -> np.ndarray:
        """``d(at)/dt`` (n_clamped, 3) on the segment ahead of ``t`` (behind it when
        ``ahead`` is False); zero outside every region's keyframes."""
        per_region = np.array([self._region_rate(k, t, ahead) for k in self.keyframes])
        return per_region[self.region]
