"""Vertex selections for clamps and springs (MODEL.md, "Boundary conditions").

Ties in distance are broken deterministically: distances are compared after
rounding to 1e-9 of the mesh's size, then by vertex index (lower first). The
clamp's own shape breaks the in-plane symmetry and can pick the cylinder's
axis, so this rule is part of the model and documented in docs/cases.md.
"""

from __future__ import annotations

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


def clamp_mask(vertices: np.ndarray, clamp: dict, source: str) -> np.ndarray:
    """Boolean mask of the clamped vertices for a ``boundary.clamp`` table."""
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
        raise CaseError(f"no clamp form given, got {clamp}", file=source, key="boundary.clamp")
    if not mask.any():
        raise CaseError(f"selects no vertex ({form}); enlarge it or move it onto the mesh",
                        file=source, key="boundary.clamp")
    if mask.all():
        raise CaseError(f"selects every vertex ({form}); nothing would be left to deform",
                        file=source, key="boundary.clamp")
    return mask


def spring_vertices(vertices: np.ndarray, springs: dict, clamped: np.ndarray, source: str) -> np.ndarray:
    """The vertices carrying springs: the ``nearest`` unclamped ones to ``point``."""
    sel = nearest(vertices, springs.get("point", [0.0, 0.0]), int(springs.get("nearest", 4)), exclude=clamped)
    if len(sel) == 0:
        raise CaseError("selects no vertex (every vertex is clamped)", file=source, key="boundary.springs")
    return sel
