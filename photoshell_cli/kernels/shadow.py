"""Self-shadowing: which faces of a triangulated sheet a parallel beam reaches.

The beam propagates along the unit vector ``m``. A face is *hidden* when the
ray from its centroid back toward the lamp (along ``-m``) passes through
another face that shares none of its vertices. Every point is projected onto
the plane normal to ``m`` (coordinates ``(x . p, x . q)``, depth ``x . m``,
growing downstream); the faces are binned by their projected bounding boxes
into a uniform grid of about one face per cell, and each centroid is tested
only against the faces of its own cell: point in triangle (barycentric), and
the face's depth there upstream of the centroid's. Building the grid is O(F),
a query is O(faces per cell), so the whole is O(F) for a sheet whose
projection does not pile many layers into one cell.
"""

from __future__ import annotations

import math

import numpy as np

from .._numba import jit

#: A face whose projected area is below this fraction of the mean is edge-on to the
#: beam: it hides nothing.
EDGE_ON = 1e-12


@jit
def _grid(P, tri, x0, y0, h, nx, ny):
    """CSR ``(start, items)`` of the faces whose projected bounding box meets each cell."""
    F = tri.shape[0]
    count = np.zeros(nx * ny + 1, np.int64)
    lo = np.empty((F, 2), np.int64)
    hi = np.empty((F, 2), np.int64)
    for f in range(F):
        xmin = min(P[tri[f, 0], 0], P[tri[f, 1], 0], P[tri[f, 2], 0])
        xmax = max(P[tri[f, 0], 0], P[tri[f, 1], 0], P[tri[f, 2], 0])
        ymin = min(P[tri[f, 0], 1], P[tri[f, 1], 1], P[tri[f, 2], 1])
        ymax = max(P[tri[f, 0], 1], P[tri[f, 1], 1], P[tri[f, 2], 1])
        lo[f, 0] = min(max(int((xmin - x0) / h), 0), nx - 1)
        hi[f, 0] = min(max(int((xmax - x0) / h), 0), nx - 1)
        lo[f, 1] = min(max(int((ymin - y0) / h), 0), ny - 1)
        hi[f, 1] = min(max(int((ymax - y0) / h), 0), ny - 1)
        for i in range(lo[f, 0], hi[f, 0] + 1):
            for j in range(lo[f, 1], hi[f, 1] + 1):
                count[i * ny + j + 1] += 1
    for c in range(nx * ny):
        count[c + 1] += count[c]
    items = np.empty(count[nx * ny], np.int64)
    fill = count[:-1].copy()
    for f in range(F):
        for i in range(lo[f, 0], hi[f, 0] + 1):
            for j in range(lo[f, 1], hi[f, 1] + 1):
                c = i * ny + j
                items[fill[c]] = f
                fill[c] += 1
    return count, items


@jit
def _hidden(P, depth, tri, start, items, x0, y0, h, nx, ny, min_area, tol, out):
    F = tri.shape[0]
    for f in range(F):
        a, b, c = tri[f, 0], tri[f, 1], tri[f, 2]
        px = (P[a, 0] + P[b, 0] + P[c, 0]) / 3.0
        py = (P[a, 1] + P[b, 1] + P[c, 1]) / 3.0
        pz = (depth[a] + depth[b] + depth[c]) / 3.0
        i = min(max(int((px - x0) / h), 0), nx - 1)
        j = min(max(int((py - y0) / h), 0), ny - 1)
        cell = i * ny + j
        out[f] = False
        for k in range(start[cell], start[cell + 1]):
            g = items[k]
            u, v, w = tri[g, 0], tri[g, 1], tri[g, 2]
            if u == a or u == b or u == c or v == a or v == b or v == c or w == a or w == b or w == c:
                continue
            x1, y1 = P[v, 0] - P[u, 0], P[v, 1] - P[u, 1]
            x2, y2 = P[w, 0] - P[u, 0], P[w, 1] - P[u, 1]
            det = x1 * y2 - x2 * y1
            if abs(det) <= min_area:
                continue
            rx, ry = px - P[u, 0], py - P[u, 1]
            s = (rx * y2 - x2 * ry) / det
            t = (x1 * ry - rx * y1) / det
            if s < 0.0 or t < 0.0 or s + t > 1.0:
                continue
            z = depth[u] + s * (depth[v] - depth[u]) + t * (depth[w] - depth[u])
            if z < pz - tol:
                out[f] = True
                break


def hidden_faces(points: np.ndarray, triangles: np.ndarray, direction: np.ndarray,
                 tolerance: float = 0.0) -> np.ndarray:
    """(F,) bool: the faces a beam along ``direction`` does not reach (module doc).

    ``tolerance`` (a length) is how far upstream a face must be to hide a centroid."""
    m = np.asarray(direction, float)
    m = m / np.linalg.norm(m)
    helper = np.array([1.0, 0.0, 0.0]) if abs(m[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    p = np.cross(m, helper)
    p /= np.linalg.norm(p)
    q = np.cross(m, p)
    X = np.asarray(points, float)
    tri = np.ascontiguousarray(triangles, dtype=np.int64)
    P = np.ascontiguousarray(np.stack([X @ p, X @ q], axis=1))
    depth = np.ascontiguousarray(X @ m)
    x0, y0 = P.min(axis=0)
    x1, y1 = P.max(axis=0)
    F = len(tri)
    e1, e2 = P[tri[:, 1]] - P[tri[:, 0]], P[tri[:, 2]] - P[tri[:, 0]]
    area2 = np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
    mean = float(area2.mean()) if F else 0.0
    # cells of about an edge's projected length (at least the bounding box over sqrt(F))
    side = max(x1 - x0, y1 - y0, 1e-300)
    h = max(math.sqrt(mean), side / max(math.sqrt(F), 1.0), 1e-300)
    nx = max(int((x1 - x0) / h) + 1, 1)
    ny = max(int((y1 - y0) / h) + 1, 1)
    start, items = _grid(P, tri, float(x0), float(y0), h, nx, ny)
    out = np.zeros(F, dtype=np.bool_)
    _hidden(P, depth, tri, start, items, float(x0), float(y0), h, nx, ny, EDGE_ON * mean, float(tolerance), out)
    return out


# ---------------------------------------------------------------------------------------
# Smooth shadows
#
# A face's visibility is v = 1 - S(d / w): d is the depth by which its centroid c lies
# below the shading sheet along the beam, measured on the covering face g (one that
# shares no vertex with it and whose projection along m holds c's) as the distance along
# -m from c to g's plane,
#
#     d = ((c - x_u) . n) / (m . n),     n = (x_v - x_u) x (x_w - x_u),
#
# (positive when g is upstream), w the width of the step (a length), and
# S(s) = 6 s^5 - 15 s^4 + 10 s^3 on [0, 1] (0 below, 1 above: C^2). Of several
# covering faces the one shading most decides. d is continuous across an edge two
# covering faces share (both planes hold it), so v is continuous where the covering
# face changes inside one layer; it is not smoothed across the free edge of the
# shading layer, where the covering face ends (the shadow of an edge).
#
# Derivatives (a = c - x_u, e1 = x_v - x_u, e2 = x_w - x_u, N = a . n, D = m . n):
#     dd/dc = n / D,  dd/de1 = (e2 x a - d e2 x m) / D,  dd/de2 = (a x e1 - d m x e1) / D,
#     dd/dx_u = -n / D - dd/de1 - dd/de2,  dd/dm = -d n / D,
# and c is the mean of the face's three vertices.


@jit
def _smooth_step(s):
    """``(S(s), S'(s))`` of the quintic step on [0, 1]."""
    if s <= 0.0:
        return 0.0, 0.0
    if s >= 1.0:
        return 1.0, 0.0
    return s * s * s * (10.0 + s * (-15.0 + 6.0 * s)), 30.0 * s * s * (1.0 - s) * (1.0 - s)


@jit
def _cross(a0, a1, a2, b0, b1, b2):
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@jit
def _visible(X, P, tri, start, items, x0, y0, h, nx, ny, min_area, m, width, v, shade, dv, dvm):
    F = tri.shape[0]
    for f in range(F):
        a, b, c = tri[f, 0], tri[f, 1], tri[f, 2]
        px = (P[a, 0] + P[b, 0] + P[c, 0]) / 3.0
        py = (P[a, 1] + P[b, 1] + P[c, 1]) / 3.0
        i = min(max(int((px - x0) / h), 0), nx - 1)
        j = min(max(int((py - y0) / h), 0), ny - 1)
        cell = i * ny + j
        best, best_g, best_d = 0.0, -1, 0.0
        for k in range(start[cell], start[cell + 1]):
            g = items[k]
            u, vv, w = tri[g, 0], tri[g, 1], tri[g, 2]
            if u == a or u == b or u == c or vv == a or vv == b or vv == c or w == a or w == b or w == c:
                continue
            x1, y1 = P[vv, 0] - P[u, 0], P[vv, 1] - P[u, 1]
            x2, y2 = P[w, 0] - P[u, 0], P[w, 1] - P[u, 1]
            det = x1 * y2 - x2 * y1
            if abs(det) <= min_area:
                continue
            rx, ry = px - P[u, 0], py - P[u, 1]
            s = (rx * y2 - x2 * ry) / det
            t = (x1 * ry - rx * y1) / det
            if s < 0.0 or t < 0.0 or s + t > 1.0:
                continue
            n0, n1, n2 = _cross(X[vv, 0] - X[u, 0], X[vv, 1] - X[u, 1], X[vv, 2] - X[u, 2],
                                X[w, 0] - X[u, 0], X[w, 1] - X[u, 1], X[w, 2] - X[u, 2])
            D = m[0] * n0 + m[1] * n1 + m[2] * n2
            cx = (X[a, 0] + X[b, 0] + X[c, 0]) / 3.0 - X[u, 0]
            cy = (X[a, 1] + X[b, 1] + X[c, 1]) / 3.0 - X[u, 1]
            cz = (X[a, 2] + X[b, 2] + X[c, 2]) / 3.0 - X[u, 2]
            d = (cx * n0 + cy * n1 + cz * n2) / D
            S, _ = _smooth_step(d / width)
            if S > best:
                best, best_g, best_d = S, g, d
        v[f] = 1.0 - best
        shade[f] = best_g
        for r in range(6):
            for q in range(3):
                dv[f, r, q] = 0.0
        for q in range(3):
            dvm[f, q] = 0.0
        if best_g < 0:
            continue
        _, dS = _smooth_step(best_d / width)
        if dS == 0.0:
            continue
        g = best_g
        u, vv, w = tri[g, 0], tri[g, 1], tri[g, 2]
        e10, e11, e12 = X[vv, 0] - X[u, 0], X[vv, 1] - X[u, 1], X[vv, 2] - X[u, 2]
        e20, e21, e22 = X[w, 0] - X[u, 0], X[w, 1] - X[u, 1], X[w, 2] - X[u, 2]
        n0, n1, n2 = _cross(e10, e11, e12, e20, e21, e22)
        D = m[0] * n0 + m[1] * n1 + m[2] * n2
        a0 = (X[a, 0] + X[b, 0] + X[c, 0]) / 3.0 - X[u, 0]
        a1 = (X[a, 1] + X[b, 1] + X[c, 1]) / 3.0 - X[u, 1]
        a2 = (X[a, 2] + X[b, 2] + X[c, 2]) / 3.0 - X[u, 2]
        d = best_d
        g1 = _cross(e20, e21, e22, a0, a1, a2)          # e2 x a
        h1 = _cross(e20, e21, e22, m[0], m[1], m[2])    # e2 x m
        g2 = _cross(a0, a1, a2, e10, e11, e12)          # a x e1
        h2 = _cross(m[0], m[1], m[2], e10, e11, e12)    # m x e1
        scale = -dS / width   # dv/dd
        nn = (n0, n1, n2)
        for q in range(3):
            dc = nn[q] / D
            de1 = (g1[q] - d * h1[q]) / D
            de2 = (g2[q] - d * h2[q]) / D
            for r in range(3):
                dv[f, r, q] = scale * dc / 3.0
            dv[f, 3, q] = scale * (-dc - de1 - de2)
            dv[f, 4, q] = scale * de1
            dv[f, 5, q] = scale * de2
            dvm[f, q] = scale * (-d * nn[q] / D)


class Visibility:
    """The smooth visibility of every face (module notes above): ``v`` (F,) in [0, 1];
    ``shade`` (F,) the covering face that decides it (-1: none); ``vertices`` (F, 6) the
    face's three vertices then the covering face's (the face's own again where there is
    none); ``gradient`` (F, 6, 3) ``dv/dx`` of those vertices; ``direction_gradient``
    (F, 3) ``dv/dm`` at a fixed covering face."""

    __slots__ = ("v", "shade", "vertices", "gradient", "direction_gradient")

    def __init__(self, v, shade, vertices, gradient, direction_gradient):
        self.v, self.shade, self.vertices = v, shade, vertices
        self.gradient, self.direction_gradient = gradient, direction_gradient


def _beam_frame(direction):
    m = np.asarray(direction, float)
    m = m / np.linalg.norm(m)
    helper = np.array([1.0, 0.0, 0.0]) if abs(m[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    p = np.cross(m, helper)
    p /= np.linalg.norm(p)
    return m, p, np.cross(m, p)


def smooth_visibility(points: np.ndarray, triangles: np.ndarray, direction: np.ndarray,
                      width: float) -> Visibility:
    """The faces' smooth visibility under a beam along ``direction`` (a unit vector is not
    required: it is normalised, and ``direction_gradient`` is with respect to the unit
    vector), the step ``width`` a length (> 0)."""
    if not width > 0.0:
        raise ValueError(f"width must be > 0, got {width!r}")
    m, p, q = _beam_frame(direction)
    X = np.ascontiguousarray(points, dtype=float)
    tri = np.ascontiguousarray(triangles, dtype=np.int64)
    P = np.ascontiguousarray(np.stack([X @ p, X @ q], axis=1))
    x0, y0 = P.min(axis=0)
    x1, y1 = P.max(axis=0)
    F = len(tri)
    e1, e2 = P[tri[:, 1]] - P[tri[:, 0]], P[tri[:, 2]] - P[tri[:, 0]]
    area2 = np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
    mean = float(area2.mean()) if F else 0.0
    side = max(x1 - x0, y1 - y0, 1e-300)
    h = max(math.sqrt(mean), side / max(math.sqrt(F), 1.0), 1e-300)
    nx = max(int((x1 - x0) / h) + 1, 1)
    ny = max(int((y1 - y0) / h) + 1, 1)
    start, items = _grid(P, tri, float(x0), float(y0), h, nx, ny)
    v = np.empty(F)
    shade = np.empty(F, np.int64)
    dv = np.empty((F, 6, 3))
    dvm = np.empty((F, 3))
    _visible(X, P, tri, start, items, float(x0), float(y0), h, nx, ny, EDGE_ON * mean, m, float(width),
             v, shade, dv, dvm)
    cover = np.where(shade[:, None] >= 0, tri[np.maximum(shade, 0)], tri)
    return Visibility(v, shade, np.concatenate([tri, cover], axis=1), dv, dvm)
