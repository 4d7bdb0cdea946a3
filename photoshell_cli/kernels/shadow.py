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
