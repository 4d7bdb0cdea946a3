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
def _inside(P, u, v, w, px, py, min_area):
    """``(inside, s, t)``: whether the projected point ``(px, py)`` lies in the projected
    triangle ``(u, v, w)`` (one of area at most ``min_area`` holds nothing), and its barycentric
    coordinates there."""
    x1, y1 = P[v, 0] - P[u, 0], P[v, 1] - P[u, 1]
    x2, y2 = P[w, 0] - P[u, 0], P[w, 1] - P[u, 1]
    det = x1 * y2 - x2 * y1
    if abs(det) <= min_area:
        return False, 0.0, 0.0
    rx, ry = px - P[u, 0], py - P[u, 1]
    s = (rx * y2 - x2 * ry) / det
    t = (x1 * ry - rx * y1) / det
    return not (s < 0.0 or t < 0.0 or s + t > 1.0), s, t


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
            inside, s, t = _inside(P, u, v, w, px, py, min_area)
            if not inside:
                continue
            z = depth[u] + s * (depth[v] - depth[u]) + t * (depth[w] - depth[u])
            if z < pz - tol:
                out[f] = True
                break


def hidden_faces(points: np.ndarray, triangles: np.ndarray, direction: np.ndarray,
                 tolerance: float = 0.0) -> np.ndarray:
    """(F,) bool: the faces a beam along ``direction`` does not reach (module doc).

    ``tolerance`` (a length) is how far upstream a face must be to hide a centroid."""
    b = _Beam(points, triangles, direction)
    out = np.zeros(len(b.tri), dtype=np.bool_)
    _hidden(b.P, np.ascontiguousarray(b.X @ b.m), b.tri, *b.grid, b.min_area, float(tolerance), out)
    return out


class _Beam:
    """The sheet seen along the beam: the unit direction ``m`` and the projection plane's basis
    ``p``, ``q``; the points ``X``, triangles ``tri`` and projected points ``P``; the uniform
    grid of the faces' projected bounding boxes, cells of about an edge's projected length (at
    least the bounding box over sqrt(F)), as ``grid = (start, items, x0, y0, h, nx, ny)``; and
    ``min_area`` below which a projected face is edge-on (:data:`EDGE_ON` of the mean)."""

    def __init__(self, points, triangles, direction):
        self.m, self.p, self.q = _beam_frame(direction)
        self.X = X = np.ascontiguousarray(points, dtype=float)
        self.tri = tri = np.ascontiguousarray(triangles, dtype=np.int64)
        self.P = P = np.ascontiguousarray(np.stack([X @ self.p, X @ self.q], axis=1))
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
        self.grid = (start, items, float(x0), float(y0), h, nx, ny)
        self.min_area = EDGE_ON * mean


# ---------------------------------------------------------------------------------------
# Smooth shadows
#
# The ray from a face's centroid c back toward the lamp, c - s m (s > 0), crosses the
# other faces whose projection along m holds c's projection;
# each crossing g lies at the distance
#
#     d_g = ((c - x_u) . n) / (m . n),     n = (x_v - x_u) x (x_w - x_u)
#
# upstream of c (only d_g > DEPTH_FLOOR w counts: a neighbour's plane through c is no crossing).
# Neighbours count: where the sheet turns edge-on to the beam (a fold's own silhouette) the
# ray from c leaves through a face next to it, at a distance that falls to 0 with the slope. Sorted from c outward, d_1 < d_2 < ... < d_K, they
# pair up from c, (d_1, d_2), (d_3, d_4), ..., and an odd one out, d_K, stands alone. The
# shading depth D is the largest of the pairs' chords d_{2j} - d_{2j-1} (how far the ray
# runs through a fold of the sheet: a hump between the face and the lamp) and the lone
# crossing's depth d_K (how far the face lies below a layer: a flap over it). The
# visibility is v = 1 - S(D / w), w the step's width (a length), S(s) = 6 s^5 - 15 s^4 +
# 10 s^3 on [0, 1] (0 below, 1 above: C^2).
#
# Why the chord: where a ray grazes a fold (the edge of the shadow a hump casts), its two
# crossings meet and vanish together, so the chord falls to 0 continuously and v rises to 1
# smoothly; the depth to the first crossing stays finite up to the grazing ray and would
# make the shadow's edge a jump that no derivative sees. A lone layer's free edge (a flap's)
# is a jump in v in any case: a parallel beam draws it sharp. D is continuous where the
# covering face changes inside one layer (two covering faces' planes share their edge).
# With three or more layers over a face the pairing from c can change where an inner pair
# vanishes: v may jump there. A lone layer's free edge (a flap's) would be a jump too; given
# each vertex's distance delta to the sheet's boundary (a fixed field), a lone layer's shade
# is S(d / w) S(delta_h / w), delta_h interpolated where the ray meets the layer (its
# barycentric coordinates, the same in the beam's projection as on the layer's plane): the
# shade fades to 0 over w toward the flap's edge, and v = 1 - S(d/w) S(delta_h/w).
#
# Derivatives of one crossing's d (a = c - x_u, e1 = x_v - x_u, e2 = x_w - x_u, D = m . n):
#     dd/dc = n / D,  dd/de1 = (e2 x a - d e2 x m) / D,  dd/de2 = (a x e1 - d m x e1) / D,
#     dd/dx_u = -n / D - dd/de1 - dd/de2,  dd/dm = -d n / D,
# and c is the mean of the face's three vertices; a chord's are the difference of its two.

#: Crossings nearer than this times the step's width are round-off (a neighbour whose plane
#: holds c), not a layer.
DEPTH_FLOOR = 1e-9
#: Crossings kept per face (the nearest ones): more layers than this over one face are not seen.
MAX_CROSSINGS = 16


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
def _depth(X, tri, f, g, m):
    """The distance ``d`` along ``-m`` from face ``f``'s centroid to face ``g``'s plane."""
    a, b, c = tri[f, 0], tri[f, 1], tri[f, 2]
    u, vv, w = tri[g, 0], tri[g, 1], tri[g, 2]
    n0, n1, n2 = _cross(X[vv, 0] - X[u, 0], X[vv, 1] - X[u, 1], X[vv, 2] - X[u, 2],
                        X[w, 0] - X[u, 0], X[w, 1] - X[u, 1], X[w, 2] - X[u, 2])
    D = m[0] * n0 + m[1] * n1 + m[2] * n2
    cx = (X[a, 0] + X[b, 0] + X[c, 0]) / 3.0 - X[u, 0]
    cy = (X[a, 1] + X[b, 1] + X[c, 1]) / 3.0 - X[u, 1]
    cz = (X[a, 2] + X[b, 2] + X[c, 2]) / 3.0 - X[u, 2]
    return (cx * n0 + cy * n1 + cz * n2) / D


@jit
def _add_depth_gradient(X, tri, f, g, m, d, scale, slot, dv, dvm):
    """Add ``scale dd/dx`` of face ``f``'s crossing of ``g`` to ``dv[f]`` (the own vertices'
    rows 0-2, ``g``'s rows ``slot``..``slot + 2``) and ``scale dd/dm`` to ``dvm[f]``."""
    a, b, c = tri[f, 0], tri[f, 1], tri[f, 2]
    u, vv, w = tri[g, 0], tri[g, 1], tri[g, 2]
    e10, e11, e12 = X[vv, 0] - X[u, 0], X[vv, 1] - X[u, 1], X[vv, 2] - X[u, 2]
    e20, e21, e22 = X[w, 0] - X[u, 0], X[w, 1] - X[u, 1], X[w, 2] - X[u, 2]
    n0, n1, n2 = _cross(e10, e11, e12, e20, e21, e22)
    D = m[0] * n0 + m[1] * n1 + m[2] * n2
    a0 = (X[a, 0] + X[b, 0] + X[c, 0]) / 3.0 - X[u, 0]
    a1 = (X[a, 1] + X[b, 1] + X[c, 1]) / 3.0 - X[u, 1]
    a2 = (X[a, 2] + X[b, 2] + X[c, 2]) / 3.0 - X[u, 2]
    g1 = _cross(e20, e21, e22, a0, a1, a2)          # e2 x a
    h1 = _cross(e20, e21, e22, m[0], m[1], m[2])    # e2 x m
    g2 = _cross(a0, a1, a2, e10, e11, e12)          # a x e1
    h2 = _cross(m[0], m[1], m[2], e10, e11, e12)    # m x e1
    nn = (n0, n1, n2)
    for q in range(3):
        dc = nn[q] / D
        de1 = (g1[q] - d * h1[q]) / D
        de2 = (g2[q] - d * h2[q]) / D
        for r in range(3):
            dv[f, r, q] += scale * dc / 3.0
        dv[f, slot, q] += scale * (-dc - de1 - de2)
        dv[f, slot + 1, q] += scale * de1
        dv[f, slot + 2, q] += scale * de2
        dvm[f, q] += scale * (-d * nn[q] / D)


@jit
def _add_edge_gradient(X, P, tri, f, g, m, pv, qv, d, edge, scale, dv, dvm):
    """Add ``scale d(delta)/dx`` (rows 0-2 the own vertices, 3-5 ``g``'s) and ``scale
    d(delta)/dm`` of ``delta``, the distance field ``edge`` interpolated at the point where
    face ``f``'s ray meets ``g`` (its barycentric coordinates in the beam's projection, which
    are those of the hit point on ``g``'s plane)."""
    u, vv, w = tri[g, 0], tri[g, 1], tri[g, 2]
    s, t, rx, ry, x1, y1, x2, y2, det = _hit(P, tri, f, g)
    d1, d2 = edge[vv] - edge[u], edge[w] - edge[u]
    # the 2-D gradients of delta = edge_u + s d1 + t d2 by r, e1 and e2 (projected)
    grx = (d1 * y2 - d2 * y1) / det
    gry = (-d1 * x2 + d2 * x1) / det
    g1x = (d1 * (-s * y2) + d2 * (ry - t * y2)) / det
    g1y = (d1 * (s * x2) + d2 * (-rx + t * x2)) / det
    g2x = (d1 * (-ry + s * y1) + d2 * (t * y1)) / det
    g2y = (d1 * (rx - s * x1) + d2 * (-t * x1)) / det
    for q in range(3):
        dr = grx * pv[q] + gry * qv[q]
        de1 = g1x * pv[q] + g1y * qv[q]
        de2 = g2x * pv[q] + g2y * qv[q]
        for r in range(3):
            dv[f, r, q] += scale * dr / 3.0
        dv[f, 3, q] += scale * (-dr - de1 - de2)
        dv[f, 4, q] += scale * de1
        dv[f, 5, q] += scale * de2
    # by m, at fixed vertices: s = (a - d m) . G1, t = (a - d m) . G2 (the dual basis of g's
    # edges), d d/dm = -d n / D
    e10, e11, e12 = X[vv, 0] - X[u, 0], X[vv, 1] - X[u, 1], X[vv, 2] - X[u, 2]
    e20, e21, e22 = X[w, 0] - X[u, 0], X[w, 1] - X[u, 1], X[w, 2] - X[u, 2]
    n0, n1, n2 = _cross(e10, e11, e12, e20, e21, e22)
    N2 = n0 * n0 + n1 * n1 + n2 * n2
    D = m[0] * n0 + m[1] * n1 + m[2] * n2
    G1 = _cross(e20, e21, e22, n0, n1, n2)
    G2 = _cross(n0, n1, n2, e10, e11, e12)
    mG1 = (m[0] * G1[0] + m[1] * G1[1] + m[2] * G1[2]) / N2
    mG2 = (m[0] * G2[0] + m[1] * G2[1] + m[2] * G2[2]) / N2
    nn = (n0, n1, n2)
    for q in range(3):
        dsm = -d * G1[q] / N2 + mG1 * d * nn[q] / D
        dtm = -d * G2[q] / N2 + mG2 * d * nn[q] / D
        dvm[f, q] += scale * (d1 * dsm + d2 * dtm)


@jit
def _hit(P, tri, f, g):
    """Where face ``f``'s ray meets ``g``, in the beam's projection: its barycentric ``(s, t)``
    in ``g``, then ``r`` (the centroid from ``g``'s first vertex), ``g``'s edges ``e1``, ``e2``
    and ``det = e1 x e2`` (all projected)."""
    a, b, c = tri[f, 0], tri[f, 1], tri[f, 2]
    u, vv, w = tri[g, 0], tri[g, 1], tri[g, 2]
    x1, y1 = P[vv, 0] - P[u, 0], P[vv, 1] - P[u, 1]
    x2, y2 = P[w, 0] - P[u, 0], P[w, 1] - P[u, 1]
    det = x1 * y2 - x2 * y1
    rx = (P[a, 0] + P[b, 0] + P[c, 0]) / 3.0 - P[u, 0]
    ry = (P[a, 1] + P[b, 1] + P[c, 1]) / 3.0 - P[u, 1]
    return (rx * y2 - x2 * ry) / det, (x1 * ry - rx * y1) / det, rx, ry, x1, y1, x2, y2, det


@jit
def _edge_value(P, tri, f, g, edge):
    """``delta`` at the point where face ``f``'s ray meets ``g`` (see :func:`_add_edge_gradient`)."""
    u, vv, w = tri[g, 0], tri[g, 1], tri[g, 2]
    s, t = _hit(P, tri, f, g)[:2]
    return edge[u] + s * (edge[vv] - edge[u]) + t * (edge[w] - edge[u])


@jit
def _visible(X, P, tri, start, items, x0, y0, h, nx, ny, min_area, m, pv, qv, width, edge, v, shade, dv, dvm):
    F = tri.shape[0]
    ds = np.empty(MAX_CROSSINGS)
    gs = np.empty(MAX_CROSSINGS, np.int64)
    for f in range(F):
        a, b, c = tri[f, 0], tri[f, 1], tri[f, 2]
        px = (P[a, 0] + P[b, 0] + P[c, 0]) / 3.0
        py = (P[a, 1] + P[b, 1] + P[c, 1]) / 3.0
        i = min(max(int((px - x0) / h), 0), nx - 1)
        j = min(max(int((py - y0) / h), 0), ny - 1)
        cell = i * ny + j
        K = 0
        for k in range(start[cell], start[cell + 1]):
            g = items[k]
            if g == f:
                continue
            if not _inside(P, tri[g, 0], tri[g, 1], tri[g, 2], px, py, min_area)[0]:
                continue
            d = _depth(X, tri, f, g, m)
            if d <= DEPTH_FLOOR * width:
                continue
            # insert in ascending order, keeping the nearest MAX_CROSSINGS
            if K == MAX_CROSSINGS:
                if d >= ds[K - 1]:
                    continue
                K -= 1
            p = K
            while p > 0 and ds[p - 1] > d:
                ds[p] = ds[p - 1]
                gs[p] = gs[p - 1]
                p -= 1
            ds[p] = d
            gs[p] = g
            K += 1
        for r in range(9):
            for q in range(3):
                dv[f, r, q] = 0.0
        for q in range(3):
            dvm[f, q] = 0.0
        shade[f, 0] = -1
        shade[f, 1] = -1
        if K == 0:
            v[f] = 1.0
            continue
        best, near, far = -1.0, -1, -1
        p = 0
        while p + 1 < K:
            if ds[p + 1] - ds[p] > best:
                best, near, far = ds[p + 1] - ds[p], p, p + 1
            p += 2
        if K % 2 == 1 and ds[K - 1] > best:
            best, near, far = ds[K - 1], K - 1, -1
        S, dS = _smooth_step(best / width)
        # a lone layer's free edge: the shade fades over ``width`` of the layer's distance to
        # its boundary where the ray meets it (edge = None: a free edge's shadow is sharp)
        E, dE = 1.0, 0.0
        if far < 0 and edge.shape[0] > 0:
            E, dE = _smooth_step(_edge_value(P, tri, f, gs[near], edge) / width)
        v[f] = 1.0 - S * E
        shade[f, 0] = gs[near]
        if far >= 0:
            shade[f, 1] = gs[far]
        if dS * E == 0.0 and S * dE == 0.0:
            continue
        scale = -dS * E / width   # dv/dD
        if far < 0:
            if dS * E != 0.0:
                _add_depth_gradient(X, tri, f, gs[near], m, ds[near], scale, 3, dv, dvm)
            if S * dE != 0.0:
                _add_edge_gradient(X, P, tri, f, gs[near], m, pv, qv, ds[near], edge, -S * dE / width, dv, dvm)
        else:
            _add_depth_gradient(X, tri, f, gs[near], m, ds[near], -scale, 3, dv, dvm)
            _add_depth_gradient(X, tri, f, gs[far], m, ds[far], scale, 6, dv, dvm)


class Visibility:
    """The smooth visibility of every face (module notes above): ``v`` (F,) in [0, 1];
    ``shade`` (F, 2) the crossings that decide it: the nearer one (or the lone layer's) and
    the farther one of the chord (-1: none); ``vertices`` (F, 9) the face's three vertices,
    then the deciding crossings' (a lone layer's first; the face's own again where there is
    none); ``gradient`` (F, 9, 3) ``dv/dx`` of those vertices (rows 3-5: the lone layer's or
    the chord's near face, rows 6-8: the chord's far face); ``direction_gradient`` (F, 3)
    ``dv/dm`` at fixed crossings. ``penumbra`` are the faces whose ``v`` has a derivative."""

    __slots__ = ("v", "shade", "vertices", "gradient", "direction_gradient")

    def __init__(self, v, shade, vertices, gradient, direction_gradient):
        self.v, self.shade, self.vertices = v, shade, vertices
        self.gradient, self.direction_gradient = gradient, direction_gradient

    @property
    def covered(self) -> np.ndarray:
        """(F,) bool: the faces some crossing shades (``v`` may still be 1 at depth 0)."""
        return self.shade[:, 0] >= 0

    @property
    def penumbra(self) -> np.ndarray:
        """Indices of the faces whose visibility moves with the positions (inside the step)."""
        return np.flatnonzero(np.any(self.gradient != 0.0, axis=(1, 2)))


def boundary_distance(points: np.ndarray, triangles: np.ndarray, samples: int = 8) -> np.ndarray:
    """Each vertex's distance to the mesh's boundary edges (N,), measured in ``points``' own
    configuration (the reference, so the field is fixed), to within an edge over ``samples``."""
    from scipy.spatial import cKDTree

    from ..mesh.quality import boundary_edges

    X = np.asarray(points, float)
    E = boundary_edges(np.asarray(triangles, np.int64))
    if not len(E):
        return np.full(len(X), np.inf)
    s = (np.arange(samples) + 0.5) / samples
    pts = (X[E[:, 0], None, :] * (1.0 - s)[None, :, None] + X[E[:, 1], None, :] * s[None, :, None]).reshape(-1, 3)
    pts = np.concatenate([pts, X[np.unique(E)]])
    d, _ = cKDTree(pts).query(X)
    return d


def _beam_frame(direction):
    m = np.asarray(direction, float)
    m = m / np.linalg.norm(m)
    helper = np.array([1.0, 0.0, 0.0]) if abs(m[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    p = np.cross(m, helper)
    p /= np.linalg.norm(p)
    return m, p, np.cross(m, p)


def smooth_visibility(points: np.ndarray, triangles: np.ndarray, direction: np.ndarray,
                      width: float, edge_distance: np.ndarray | None = None) -> Visibility:
    """The faces' smooth visibility under a beam along ``direction`` (a unit vector is not
    required: it is normalised, and ``direction_gradient`` is with respect to the unit
    vector), the step ``width`` a length (> 0). ``edge_distance`` (N,), optional: each
    vertex's distance to the sheet's boundary (a fixed field, :func:`boundary_distance`), so
    that a lone layer's shade fades over ``width`` toward its free edge (module notes). O(F)
    for a sheet whose projection piles few layers into one cell (the grid of
    :func:`hidden_faces`)."""
    if not width > 0.0:
        raise ValueError(f"width must be > 0, got {width!r}")
    bm = _Beam(points, triangles, direction)
    tri = bm.tri
    F = len(tri)
    v = np.empty(F)
    shade = np.empty((F, 2), np.int64)
    dv = np.empty((F, 9, 3))
    dvm = np.empty((F, 3))
    edge = np.empty(0) if edge_distance is None else np.ascontiguousarray(edge_distance, dtype=float)
    _visible(bm.X, bm.P, tri, *bm.grid, bm.min_area, bm.m, bm.p, bm.q, float(width), edge, v, shade, dv, dvm)
    first = np.where(shade[:, :1] >= 0, tri[np.maximum(shade[:, 0], 0)], tri)
    second = np.where(shade[:, 1:] >= 0, tri[np.maximum(shade[:, 1], 0)], tri)
    return Visibility(v, shade, np.concatenate([tri, first, second], axis=1), dv, dvm)
