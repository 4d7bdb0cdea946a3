"""Triangle meshes of a disc and a rectangle (flat), and of a spherical cap
and a cylindrical shell (the disc mapped onto a sphere or a cylinder).

Both flat meshes are a regular triangular lattice (equilateral triangles, one
edge direction along x, a vertex at the origin) in the interior, and a
smoothed band along the boundary. The lattice has no seam: on it the paper's
mid-edge bending scheme gives a uniformly bent sheet the same curvature on
every triangle, where the concentric-ring layout of photoshell 0.1 left a
radial seam wherever two rings' point counts changed (docs/guide/meshes.md). Its
second-moment tensor of unit edge vectors is exactly I/2 (no preferred
direction to second order). The points are triangulated by
:class:`scipy.spatial.Delaunay`.

* :func:`disc` -- the lattice points more than 0.4 h inside the circle, then
  the boundary: equally spaced points exactly on the circle, as many as make
  the vertex count exact. The points within 2.5 spacings of the circle get
  five ODT (optimal Delaunay triangulation) sweeps with re-triangulation.
* :func:`rectangle` -- the lattice (its rows up to 5 % closer or further apart,
  to hit the vertex count) clipped 0.6 h inside the rectangle, the sides
  divided into equal segments of length about ``h`` (corners included), and
  the points within two spacings of the boundary smoothed the same way.

Both then pass through a local optimiser that moves the free vertices of the
few triangles with an angle under 40 degrees to the position maximising the
smallest angle of their star (a move never lowers the mesh's minimum angle;
the final Delaunay re-triangulation can only raise it further).

Guarantee: every triangle of a mesh returned by :func:`disc` or
:func:`rectangle` has all its angles >= ``MIN_ANGLE_DEG`` = 30 degrees. This
is checked on every mesh built (a :class:`~photoshell_cli.errors.MeshError`
is raised rather than a worse mesh returned); the measured minima over a dense
sweep of node counts are in ``docs/guide/meshes.md`` (``studies/mesh_quality.py``).

**Rim grading** (``rim_grading = q < 1``, the disc and the shells made from it): the
finished disc is mapped radially by ``r = F(rho) = (1 + a) rho - a rho^(m + 1)`` (``m`` =
``RIM_GRADING_POWER``, ``a = (1 - q) / (m + q)``), so that the radial spacing at the rim
is ``q`` times the centre's and the tangential one ``1 / (1 + a)`` times. A free edge's
boundary layer (width about ``sqrt(t / kappa)``) is then resolved with fewer vertices.
``F`` is increasing, so every triangle keeps its orientation; the rim's triangles are
flattened radially, so the 30-degree guarantee holds only for ``q = 1`` (measured minima in
docs/guide/meshes.md). The lattice's symmetry and the absence of seams are kept (a smooth map).

The curved shells are the disc mesh mapped onto the surface, so they keep
its vertex count, numbering (vertex 0 is the centre, now the pole or a point
on the crest line) and isotropy:

* :func:`spherical_cap` -- inverse stereographic projection of a disc
  (conformal: triangle angles are kept up to the triangles' own size over the
  curvature radius); the rim lies at horizontal radius ``radius``.
* :func:`cylindrical_shell` -- the disc of ``radius`` rolled isometrically
  onto the cylinder (arc length across the axis preserved), so edge lengths
  and angles change only by the chord error, ``(h / Rc)^2 / 24``.

The curvature radius is signed: ``Rc > 0`` bulges toward +z (the centre is
the highest point, the sphere's centre or the cylinder's axis lies at
``z = -Rc``), ``Rc < 0`` the other way. The centre vertex stays at the origin.
Every generated mesh passes the same angle check (3D angles for the curved
ones).

Arrays: vertices ``(n, 3)`` float64 (z = 0 for the flat meshes), triangles
``(m, 3)`` int64, counter-clockwise seen from +z (every normal has a positive
z component). The output is a deterministic function of the arguments (no
randomness at all): bit-identical on a given machine and numpy/scipy build.
"""

from __future__ import annotations

import math
import numbers

import numpy as np

from photoshell_cli.errors import MeshError

__all__ = ["MIN_ANGLE_DEG", "cylindrical_shell", "disc", "rectangle", "spherical_cap"]

#: The generated planforms and shells (``geometry.shape``): each a function of this module.
SHAPES = ("disc", "rectangle", "spherical_cap", "cylindrical_shell")
#: the shapes whose reference surface is curved (a reference curvature term in the energy)
CURVED_SHAPES = ("spherical_cap", "cylindrical_shell")
#: The smallest ``mesh.rim_grading`` (the rim's radial spacing relative to the centre's).
MIN_RIM_GRADING = 0.25
#: Smallest triangle angle (degrees) every generator guarantees (ungraded: ``rim_grading = 1``).
MIN_ANGLE_DEG = 30.0
#: The power ``m`` of the rim grading's radial map (its compression acts in the outer third).
RIM_GRADING_POWER = 4.0

# Angles below this trigger the local optimiser.
_OPT_TARGET_DEG = 40.0
_MAX_NODES = 5_000_000
#: A triangle whose doubled area is below this fraction of its longest edge squared
#: is flat (Qhull may leave such slivers on the boundary) and is dropped.
_FLAT_TRIANGLE = 1e-10


# ----------------------------------------------------------------- validation
def _positive_length(value, name: str, func: str) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise MeshError(f"{func}: {name} must be a positive number, got {value!r}")
    v = float(value)
    if not math.isfinite(v) or v <= 0.0:
        raise MeshError(f"{func}: {name} must be a positive finite number, got {value!r}")
    return v


def _signed_length(value, name: str, func: str) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise MeshError(f"{func}: {name} must be a nonzero number, got {value!r}")
    v = float(value)
    if not math.isfinite(v) or v == 0.0:
        raise MeshError(f"{func}: {name} must be a nonzero finite number, got {value!r}")
    return v


def _angle(value, name: str, func: str) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise MeshError(f"{func}: {name} must be a finite number (degrees), got {value!r}")
    return float(value)


def _node_count(value, func: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        if isinstance(value, numbers.Real) and float(value).is_integer():
            value = int(value)
        else:
            raise MeshError(f"{func}: nodes must be an integer, got {value!r}")
    n = int(value)
    if n < minimum or n > _MAX_NODES:
        raise MeshError(
            f"{func}: nodes must be between {minimum} and {_MAX_NODES}, got {n}"
        )
    return n


# ------------------------------------------------------------ ring layout
def _lattice_points(spacing: float, half_width: float, half_height: float,
                    stretch: float = 1.0, ordered: bool = True) -> np.ndarray:
    """The triangular lattice of ``spacing`` (one edge direction along x, a
    point at the origin; rows ``stretch`` times sqrt(3)/2 spacing apart) in
    the box |x| <= half_width, |y| <= half_height, nearest the origin first
    (ties by angle, so the order is deterministic; in no order unless
    ``ordered``)."""
    row = spacing * stretch * math.sqrt(3.0) / 2.0
    rows = np.arange(-int(half_height / row) - 1, int(half_height / row) + 2)
    cols = np.arange(-int(half_width / spacing) - int(rows.max()) - 2, int(half_width / spacing) + int(rows.max()) + 3)
    j, i = np.meshgrid(rows, cols, indexing="ij")
    x = spacing * (i + 0.5 * j).ravel()
    y = row * j.ravel()
    keep = (np.abs(x) <= half_width) & (np.abs(y) <= half_height)
    x, y = x[keep], y[keep]
    if not ordered:
        return np.column_stack((x, y))
    order = np.lexsort((np.arctan2(y, x), np.round(np.hypot(x, y) / spacing, 9)))
    return np.column_stack((x[order], y[order]))


# -------------------------------------------------------- triangulation tools
def _triangulate(points: np.ndarray) -> np.ndarray:
    """Delaunay triangles, counter-clockwise, zero-area ones removed."""
    from scipy.spatial import Delaunay

    tri = np.ascontiguousarray(Delaunay(points).simplices, dtype=np.int64)
    p = points[tri]
    cross = (p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1]) - (
        p[:, 1, 1] - p[:, 0, 1]
    ) * (p[:, 2, 0] - p[:, 0, 0])
    neg = cross < 0.0
    tri[neg] = tri[neg][:, [0, 2, 1]]
    e2 = np.max(
        [np.sum((p[:, i] - p[:, (i + 1) % 3]) ** 2, axis=1) for i in range(3)], axis=0
    )
    keep = np.abs(cross) > _FLAT_TRIANGLE * e2
    return tri[keep]


def _corner_min_angle(p0, p1, p2):
    """Smallest angle (degrees) of triangles (p0, p1, p2); -1 if not CCW.

    Arrays broadcast over leading axes, last axis holds (x, y).
    """
    e0 = p2 - p1
    e1 = p0 - p2
    e2 = p1 - p0
    cross = e2[..., 0] * (-e1[..., 1]) - e2[..., 1] * (-e1[..., 0])
    a0 = np.arctan2(cross, -np.sum(e1 * e2, axis=-1))
    a1 = np.arctan2(cross, -np.sum(e2 * e0, axis=-1))
    a2 = np.arctan2(cross, -np.sum(e0 * e1, axis=-1))
    m = np.minimum(np.minimum(a0, a1), a2)
    return np.where(cross > 0.0, np.degrees(m), -1.0)


def _triangle_min_angles(points: np.ndarray, tri: np.ndarray) -> np.ndarray:
    p = points[tri]
    return _corner_min_angle(p[:, 0], p[:, 1], p[:, 2])


def _triangulate_subset(points: np.ndarray, subset: np.ndarray) -> np.ndarray:
    """Delaunay triangles of ``points[subset]`` in global numbering.

    Delaunay triangulations are local: the star of a point lying a few
    spacings inside the subset is the same as in the triangulation of all
    points, which is all the smoothing sweeps use.
    """
    idx = np.flatnonzero(subset)
    if len(idx) == len(points):
        return _triangulate(points)
    return idx[_triangulate(points[idx])]


def _odt_smooth(points, movable, region, clamp, iterations: int) -> np.ndarray:
    """ODT sweeps: a movable point goes to the area-weighted mean of the
    circumcentres of its triangles, then the points are re-triangulated.

    Only the points in ``region`` (the movable ones and at least three
    spacings around them) are triangulated.
    """
    p = points.copy()
    n = len(p)
    for _ in range(iterations):
        tri = _triangulate_subset(p, region)
        a = p[tri]
        ax, ay = a[:, 0, 0], a[:, 0, 1]
        bx, by = a[:, 1, 0] - ax, a[:, 1, 1] - ay
        cx, cy = a[:, 2, 0] - ax, a[:, 2, 1] - ay
        d = 2.0 * (bx * cy - by * cx)
        b2 = bx * bx + by * by
        c2 = cx * cx + cy * cy
        ccx = ax + (cy * b2 - by * c2) / d
        ccy = ay + (bx * c2 - cx * b2) / d
        area = 0.25 * d
        flat = tri.ravel()
        w = np.bincount(flat, np.repeat(area, 3), n)
        qx = np.bincount(flat, np.repeat(area * ccx, 3), n)
        qy = np.bincount(flat, np.repeat(area * ccy, 3), n)
        ok = movable & (w > 0.0)
        q = np.column_stack((qx[ok] / w[ok], qy[ok] / w[ok]))
        p[ok] = clamp(q)
    return p


_DIRECTIONS = np.column_stack(
    (np.cos(np.arange(16) * (math.pi / 8.0)), np.sin(np.arange(16) * (math.pi / 8.0)))
)


def _optimise_angles(points, movable, inside, target: float, passes: int = 6):
    """Raise the minimum angle: move each free vertex of a triangle with an
    angle below ``target`` to the best position for its star (pattern
    search, 16 directions, halving step). Returns (points, triangles)."""
    p = points.copy()
    n = len(p)
    tri = _triangulate(p)
    for _ in range(passes):
        tmin = _triangle_min_angles(p, tri)
        bad = np.unique(tri[tmin < target])
        bad = bad[movable[bad]]
        if len(bad) == 0:
            break
        flat = tri.ravel()
        order = np.argsort(flat, kind="stable")
        start = np.searchsorted(flat[order], np.arange(n + 1))
        for v in bad:
            star = tri[order[start[v] : start[v + 1]] // 3]
            k = np.argmax(star == v, axis=1)
            rows = np.arange(len(star))
            a = p[star[rows, (k + 1) % 3]]
            b = p[star[rows, (k + 2) % 3]]
            x = p[v].copy()
            best = _corner_min_angle(x[None, :], a, b).min()
            step = 0.3 * math.sqrt(float(np.mean(np.sum((a - x) ** 2, axis=1))))
            for _level in range(10):
                cand = x + step * _DIRECTIONS
                f = _corner_min_angle(cand[:, None, :], a[None], b[None]).min(axis=1)
                f[~inside(cand)] = -2.0
                j = int(np.argmax(f))
                if f[j] > best:
                    x = cand[j]
                    best = f[j]
                else:
                    step *= 0.5
            p[v] = x
        tri = _triangulate(p)
    return p, tri


def _finish(points2d: np.ndarray, tri: np.ndarray, func: str):
    """Check the guarantee, renumber nothing (all points are used), add z."""
    used = np.zeros(len(points2d), dtype=bool)
    used[tri.ravel()] = True
    if not used.all():  # pragma: no cover - would be a generator bug
        raise MeshError(f"{func}: internal error, {int((~used).sum())} points left out")
    worst = float(_triangle_min_angles(points2d, tri).min())
    if worst < MIN_ANGLE_DEG:  # pragma: no cover - never seen, see docs/guide/meshes.md
        raise MeshError(
            f"{func}: internal error, minimum angle {worst:.2f} deg is below the "
            f"guaranteed {MIN_ANGLE_DEG} deg; please report the arguments"
        )
    vertices = np.zeros((len(points2d), 3), dtype=np.float64)
    vertices[:, :2] = points2d
    return vertices, np.ascontiguousarray(tri, dtype=np.int64)


# ----------------------------------------------------------------------- disc
#: Lattice points closer than this many spacings to the circle are dropped.
_DISC_CLIP = 0.4
#: Points within this many spacings of the circle are smoothed (ODT sweeps).
_DISC_BAND = 2.5
_DISC_ODT_SWEEPS = 5
#: Relative spacings tried around the nominal one when matching the node count.
_RECTANGLE_SPACINGS = np.exp(np.linspace(-0.15, 0.15, 31))
#: Row spacings tried, relative to the equilateral lattice's.
_RECTANGLE_STRETCHES = np.exp(np.linspace(-0.05, 0.05, 21))
#: A stretched interior costs this many times a boundary spacing change of the
#: same fraction: it is anisotropic everywhere, the boundary only along the sides.
_STRETCH_WEIGHT = 5.0
#: A rectangle's vertex count may miss ``nodes`` by this fraction.
_RECTANGLE_COUNT_RTOL = 0.005
#: Relative spacings tried around the nominal one when matching the node count.
_DISC_SPACINGS = np.exp(np.linspace(-0.12, 0.12, 97))


def _disc_interior(r: float, h: float, ordered: bool = True) -> np.ndarray:
    """Lattice points strictly inside the clipped circle, centre first (in no order
    unless ``ordered``)."""
    p = _lattice_points(h, r, r, ordered=ordered)
    return p[np.hypot(p[:, 0], p[:, 1]) < r - _DISC_CLIP * h]


def _disc_layout(r: float, nodes: int) -> tuple[float, int]:
    """(spacing h, boundary count) with interior + boundary = ``nodes`` exactly
    where possible, the boundary spacing 2 pi r / count nearest h."""
    h0 = r * math.sqrt(math.pi / (nodes * math.sqrt(3.0) / 2.0))
    best = None
    for h in h0 * _DISC_SPACINGS:
        nb = nodes - len(_disc_interior(r, h, ordered=False))
        if nb < 6:
            continue
        key = abs(math.log(nb * h / (2.0 * math.pi * r)))
        if best is None or key < best[0]:
            best = (key, float(h), nb)
    if best is None:  # a handful of nodes: the centre and a polygon
        return r, max(6, nodes - 1)
    return best[1], best[2]


def _rim_grading(value, func: str) -> float:
    try:
        q = float(value)
    except (TypeError, ValueError):
        q = math.nan
    if not MIN_RIM_GRADING <= q <= 1.0:
        raise MeshError(f"{func}: rim_grading must be between {MIN_RIM_GRADING:g} and 1, got {value!r}")
    return q


def _grade_radially(vertices: np.ndarray, radius: float, q: float) -> np.ndarray:
    """The disc's vertices moved radially by the rim grading's map (module docstring):
    the centre and the rim stay, the radial spacing at the rim becomes ``q`` times the
    centre's. ``q = 1`` returns the vertices unchanged."""
    if q == 1.0:
        return vertices
    m = RIM_GRADING_POWER
    a = (1.0 - q) / (m + q)
    rho = np.hypot(vertices[:, 0], vertices[:, 1]) / radius
    scale = (1.0 + a) - a * rho**m  # F(rho) / rho
    out = vertices.copy()
    out[:, :2] *= scale[:, None]
    on_rim = np.abs(rho - 1.0) <= 1e-12
    out[on_rim, :2] = vertices[on_rim, :2]  # exactly where they were: on the circle
    return out


def disc(radius: float, nodes: int, rim_grading: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Isotropic Delaunay mesh of the disc of ``radius`` centred at the origin.

    Parameters
    ----------
    radius : positive float.
    nodes : wanted number of vertices (>= 7); the mesh has exactly ``nodes``
        vertices (the boundary's point count absorbs the difference).
    rim_grading : the radial spacing at the rim relative to the centre's, in
        [0.25, 1] (module docstring); 1 (the default) is the uniform lattice.

    Returns
    -------
    vertices : (n, 3) float64, z = 0. Vertex 0 is the centre (0, 0, 0),
        vertices 1..6 the hexagon around it; the boundary ring is last and
        lies exactly on the circle.
    triangles : (m, 3) int64, counter-clockwise seen from +z.

    The interior is a regular triangular lattice (equilateral triangles, no
    seam: the mid-edge bending scheme is exact on it for any uniform
    curvature); only the band within ``_DISC_BAND`` spacings of the circle is
    smoothed and optimised. Every angle is >= ``MIN_ANGLE_DEG``.
    Deterministic.
    """
    r = _positive_length(radius, "radius", "disc")
    n = _node_count(nodes, "disc", 7)
    q = _rim_grading(rim_grading, "disc")
    h, nb = _disc_layout(r, n)
    interior = _disc_interior(r, h)
    theta = (2.0 * math.pi / nb) * np.arange(nb, dtype=np.float64)
    points = np.vstack((interior, np.column_stack((r * np.cos(theta), r * np.sin(theta)))))
    # The boundary ring exactly on the circle (cos^2+sin^2 is 1 to rounding).
    depth = r - np.hypot(points[:, 0], points[:, 1])
    movable = depth < _DISC_BAND * h
    movable[0] = False
    movable[-nb:] = False
    region = depth < (_DISC_BAND + 3.0) * h
    limit = r - 0.25 * h

    def inside(c):
        return np.hypot(c[:, 0], c[:, 1]) < limit

    def clamp(q):
        rq = np.hypot(q[:, 0], q[:, 1])
        return q * np.minimum(1.0, limit / np.maximum(rq, 1e-300))[:, None]

    points = _odt_smooth(points, movable, region, clamp, _DISC_ODT_SWEEPS)
    points, tri = _optimise_angles(points, movable, inside, _OPT_TARGET_DEG)
    vertices, tri = _finish(points, tri, "disc")
    return _grade_radially(vertices, r, q), tri


# ------------------------------------------------------------------ rectangle
_CLIP = 0.6  # lattice points closer than this many spacings to a side are dropped
_BAND = 2.0  # points within this many spacings of a side are smoothed
_ODT_SWEEPS = 5


def _rectangle_interior(w: float, hgt: float, h: float, stretch: float = 1.0,
                        ordered: bool = True) -> np.ndarray:
    """The lattice points of spacing h more than ``_CLIP`` spacings inside the
    rectangle, the centre first (in no order unless ``ordered``)."""
    pts = _lattice_points(h, 0.5 * w, 0.5 * hgt, stretch, ordered)
    dist = np.minimum(0.5 * w - np.abs(pts[:, 0]), 0.5 * hgt - np.abs(pts[:, 1]))
    keep = dist > _CLIP * h
    keep |= ~pts.any(axis=1)  # the origin (a lattice point) always
    return pts[keep]


def _rectangle_sides(w: float, hgt: float, h: float, extra: int = 0) -> tuple[int, int]:
    """Segments ``(nx, ny)`` of the horizontal and vertical sides for spacing h, with
    ``extra`` boundary points (about; even counts) added or taken, shared between the
    sides by their lengths; the boundary has ``2 (nx + ny)`` points."""
    ex = int(round(0.5 * extra * w / (w + hgt)))
    ey = int(round(0.5 * extra)) - ex
    return max(2, int(round(w / h)) + ex), max(2, int(round(hgt / h)) + ey)


def _rectangle_boundary(w: float, hgt: float, nx: int, ny: int) -> np.ndarray:
    """Boundary points, counter-clockwise from the corner (-w/2, -hgt/2), every side
    divided into equal segments (``nx`` along x, ``ny`` along y)."""
    xs = np.linspace(-0.5 * w, 0.5 * w, nx + 1)
    ys = np.linspace(-0.5 * hgt, 0.5 * hgt, ny + 1)
    xs[[0, -1]] = [-0.5 * w, 0.5 * w]
    ys[[0, -1]] = [-0.5 * hgt, 0.5 * hgt]
    return np.vstack(
        (
            np.column_stack((xs[:-1], np.full(nx, -0.5 * hgt))),  # bottom, left to right
            np.column_stack((np.full(ny, 0.5 * w), ys[:-1])),  # right, upwards
            np.column_stack((xs[:0:-1], np.full(nx, 0.5 * hgt))),  # top, right to left
            np.column_stack((np.full(ny, -0.5 * w), ys[:0:-1])),  # left, downwards
        )
    )


def rectangle(width: float, height: float, nodes: int) -> tuple[np.ndarray, np.ndarray]:
    """Isotropic Delaunay mesh of [-width/2, width/2] x [-height/2, height/2].

    Parameters
    ----------
    width, height : positive floats.
    nodes : wanted number of vertices (>= 9); the result is within 1 % of it
        for nodes >= about 300 (within a few vertices below that). The short
        side must get at least two edges, so thin strips need enough nodes.

    Returns
    -------
    vertices : (n, 3) float64, z = 0. Vertex 0 is the origin; the boundary
        vertices come last, counter-clockwise from the corner
        (-width/2, -height/2), and lie exactly on the sides (all four corners
        are vertices).
    triangles : (m, 3) int64, counter-clockwise seen from +z.

    Every angle is >= ``MIN_ANGLE_DEG`` (30 degrees; 37+ measured). The edge
    directions are isotropic away from the sides. Deterministic.
    """
    w = _positive_length(width, "width", "rectangle")
    hgt = _positive_length(height, "height", "rectangle")
    n = _node_count(nodes, "rectangle", 9)

    def count(h):
        return len(_rectangle_interior(w, hgt, h, ordered=False)) + 2 * sum(_rectangle_sides(w, hgt, h))

    short = min(w, hgt)
    h_max = 0.5 * short
    if count(h_max) > n:
        # Too few nodes for two edges across the short side.
        raise MeshError(
            f"rectangle: nodes = {n} is too few for a {w:g} x {hgt:g} rectangle "
            f"(at least {count(h_max)} needed for two edges across the short side)"
        )
    # Spacings around the lattice's for this density, and rows up to 5 % closer
    # or further apart: the lattice's count moves in whole rows and columns,
    # and the sides take up the rest (their spacing within 15 % of the
    # lattice's). Of the layouts within 0.5 % of n (or else the nearest), the
    # least distorted wins: a stretched lattice has a preferred direction.
    def layout(h, stretch):
        ni = len(_rectangle_interior(w, hgt, h, stretch, ordered=False))
        nb = 2 * sum(_rectangle_sides(w, hgt, h))
        extra = int(np.clip(n - ni - nb, -0.15 * nb, 0.15 * nb))
        miss = abs(ni + 2 * sum(_rectangle_sides(w, hgt, h, extra)) - n)
        key = (max(miss - _RECTANGLE_COUNT_RTOL * n, 0.0),
               _STRETCH_WEIGHT * abs(math.log(stretch)) + abs(extra) / nb, miss)
        return key, h, stretch, extra

    h0 = min(h_max, math.sqrt(2.0 * w * hgt / (math.sqrt(3.0) * n)))
    candidates = [(h, st) for h in h0 * _RECTANGLE_SPACINGS if h <= h_max for st in _RECTANGLE_STRETCHES]
    _, h, stretch, extra = min((layout(h, st) for h, st in candidates), key=lambda c: c[0])
    interior = _rectangle_interior(w, hgt, h, stretch)
    boundary = _rectangle_boundary(w, hgt, *_rectangle_sides(w, hgt, h, extra))
    points = np.vstack((interior, boundary))
    ni = len(interior)
    dist = np.minimum(0.5 * w - np.abs(points[:, 0]), 0.5 * hgt - np.abs(points[:, 1]))
    fixed = np.zeros(len(points), dtype=bool)
    fixed[0] = True
    fixed[ni:] = True
    margin = 0.25 * h

    def clamp(q):
        q = q.copy()
        np.clip(q[:, 0], -0.5 * w + margin, 0.5 * w - margin, out=q[:, 0])
        np.clip(q[:, 1], -0.5 * hgt + margin, 0.5 * hgt - margin, out=q[:, 1])
        return q

    def inside(c):
        return (np.abs(c[:, 0]) < 0.5 * w - margin) & (np.abs(c[:, 1]) < 0.5 * hgt - margin)

    band = (~fixed) & (dist < _BAND * h)
    region = dist < (_BAND + 3.0) * h
    points = _odt_smooth(points, band, region, clamp, _ODT_SWEEPS)
    points, tri = _optimise_angles(points, ~fixed, inside, _OPT_TARGET_DEG)
    return _finish(points, tri, "rectangle")


# ------------------------------------------------------------- curved shells
def _angle_floor(flat: np.ndarray, tri: np.ndarray, rim_grading: float) -> float:
    """The angle a curved shell mapped from the disc ``flat`` must keep: the guarantee, or for a
    graded disc (which has none) its own minimum less a degree (the maps are conformal up to
    the triangles' size over the curvature radius)."""
    if rim_grading == 1.0:
        return MIN_ANGLE_DEG
    return min(MIN_ANGLE_DEG, float(_triangle_min_angles(flat[:, :2], tri).min()) - 1.0)


def _check_angles_3d(vertices: np.ndarray, tri: np.ndarray, func: str, floor: float = MIN_ANGLE_DEG) -> None:
    """The generators' angle guarantee (``floor``), on the 3D triangles."""
    p = vertices[tri]
    worst = 180.0
    for i in range(3):
        u = p[:, (i + 1) % 3] - p[:, i]
        w = p[:, (i + 2) % 3] - p[:, i]
        a = np.degrees(np.arctan2(np.linalg.norm(np.cross(u, w), axis=1), np.sum(u * w, axis=1)))
        worst = min(worst, float(a.min()))
    if worst < floor:  # pragma: no cover - never seen, see docs/guide/meshes.md
        raise MeshError(
            f"{func}: internal error, minimum angle {worst:.2f} deg is below the "
            f"guaranteed {floor:.4g} deg; please report the arguments"
        )


def spherical_cap(radius: float, curvature_radius: float, nodes: int,
                  rim_grading: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Isotropic mesh of a spherical cap whose rim is a circle of horizontal
    ``radius`` on a sphere of signed radius ``curvature_radius`` (``Rc``).

    The map is the inverse stereographic projection (from the antipode of the
    pole) of the disc mesh of radius ``q = 2 R / (1 + sqrt(1 - (R/Rc)^2))``:
    a planar point at distance ``s`` from the centre goes to horizontal
    distance ``s / (1 + w^2)`` and height ``z = -2 Rc w^2 / (1 + w^2)``,
    ``w = s / (2 Rc)``. The projection is conformal, so a triangle keeps its
    angles up to (edge / Rc)^2 terms, whatever the depth; its size shrinks
    smoothly from the pole to the rim by ``1 - w_rim^2 / (1 + w_rim^2)``
    (0.25 % for Rc = 10.025 R, 6.7 % for Rc = 2 R). An azimuthal
    equidistant or a vertical projection would instead stretch the rim
    triangles in one direction (by 4.7 % and 15 % at Rc = 2 R, changing
    angles by up to 2.5 and 7.3 degrees; this map: 0.08; docs/guide/meshes.md).

    Parameters
    ----------
    radius : positive float, the horizontal radius R of the rim (the
        planform; the cap's diameter seen from above is 2 R).
    curvature_radius : nonzero float with ``|Rc| > R`` (a cap shallower than
        a hemisphere). ``Rc > 0``: the cap bulges toward +z (a dome, rim
        below the centre); ``Rc < 0``: toward -z (a bowl).
    nodes : wanted number of vertices, exactly as for :func:`disc`.

    Returns
    -------
    vertices : (n, 3) float64. Vertex 0 is the pole (0, 0, 0); the sphere's
        centre is (0, 0, -Rc); the boundary ring is last and lies on the rim
        (horizontal radius R, z = -R^2 / (Rc (1 + sqrt(1 - (R/Rc)^2)))).
    triangles : (m, 3) int64, counter-clockwise seen from +z (normals point
        away from the sphere's centre for Rc > 0, toward it for Rc < 0).

    Every angle is >= ``MIN_ANGLE_DEG`` (30 degrees; 39 measured for
    nodes >= 300 down to Rc = 1.01 R). Deterministic; ``spherical_cap(R, -Rc, n)`` is the mirror
    image of ``spherical_cap(R, Rc, n)`` in the x-y plane.
    """
    func = "spherical_cap"
    r = _positive_length(radius, "radius", func)
    rc = _signed_length(curvature_radius, "curvature_radius", func)
    n = _node_count(nodes, func, 7)
    if not abs(rc) > r:
        raise MeshError(
            f"{func}: |curvature_radius| must be > radius (a cap shallower than a hemisphere), "
            f"got curvature_radius = {curvature_radius!r} with radius = {radius!r}"
        )
    q = 2.0 * r / (1.0 + math.sqrt(1.0 - (r / rc) ** 2))
    v, tri = disc(q, n, rim_grading)
    floor = _angle_floor(v, tri, rim_grading)
    w2 = (v[:, 0] ** 2 + v[:, 1] ** 2) / (4.0 * rc * rc)
    shrink = 1.0 / (1.0 + w2)
    v[:, 0] *= shrink
    v[:, 1] *= shrink
    v[:, 2] = -2.0 * rc * w2 * shrink + 0.0  # (+ 0.0: the pole's z is +0.0, not -0.0)
    _check_angles_3d(v, tri, func, floor)
    return v, tri


def cylindrical_shell(
    radius: float, curvature_radius: float, axis_deg: float, nodes: int, rim_grading: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """The disc mesh of ``radius`` rolled onto a cylinder of signed radius
    ``curvature_radius`` (``Rc``) whose axis lies in the x-y plane at
    ``axis_deg`` from the x axis.

    The roll is an isometry: a point at distance ``a`` along the axis
    direction ``t`` and ``s`` across it (direction ``p``, ``t`` turned by
    +90 degrees) goes to ``a t + Rc sin(s/Rc) p - 2 Rc sin^2(s/(2 Rc)) z``.
    Arc lengths on the surface equal the flat disc's distances, so the
    developed shape is exactly the disc (seen from above it is an ellipse of
    semi-axes R along the axis and |Rc| sin(R/|Rc|) across it), and the
    triangles keep their shapes up to the chord error (h/Rc)^2 / 24.

    Parameters
    ----------
    radius : positive float, the disc's radius R (arc length).
    curvature_radius : nonzero float with ``|Rc| > R / pi`` (the roll covers
        less than the whole circumference, so the sheet never meets itself).
        ``Rc > 0``: bulges toward +z (a ridge: the axis is at z = -Rc below
        the centre line); ``Rc < 0``: toward -z (a trough).
    axis_deg : the axis direction in degrees; any finite value (180 degrees
        gives the same cylinder).
    nodes : wanted number of vertices, exactly as for :func:`disc`.

    Returns
    -------
    vertices : (n, 3) float64, vertex 0 is the centre (0, 0, 0) on the crest
        line, the boundary ring last.
    triangles : (m, 3) int64, counter-clockwise seen from +z (every normal
        has a positive z component when |Rc| > 2 R / pi).

    Every angle is >= ``MIN_ANGLE_DEG`` (30 degrees; 38.6 measured, 39.5 for nodes >= 300).
    Deterministic.
    """
    func = "cylindrical_shell"
    r = _positive_length(radius, "radius", func)
    rc = _signed_length(curvature_radius, "curvature_radius", func)
    axis = _angle(axis_deg, "axis_deg", func)
    n = _node_count(nodes, func, 7)
    if not abs(rc) > r / math.pi:
        raise MeshError(
            f"{func}: |curvature_radius| must be > radius / pi = {r / math.pi:.6g} (the rolled "
            f"disc would meet itself), got curvature_radius = {curvature_radius!r} with "
            f"radius = {radius!r}"
        )
    v, tri = disc(r, n, rim_grading)
    floor = _angle_floor(v, tri, rim_grading)
    a = math.radians(axis % 360.0)
    c, s = math.cos(a), math.sin(a)
    along = c * v[:, 0] + s * v[:, 1]
    phi = (-s * v[:, 0] + c * v[:, 1]) / rc  # across / Rc
    across = rc * np.sin(phi)
    out = np.empty_like(v)
    out[:, 0] = c * along - s * across
    out[:, 1] = s * along + c * across
    out[:, 2] = -2.0 * rc * np.sin(0.5 * phi) ** 2 + 0.0
    _check_angles_3d(out, tri, func, floor)
    return out, tri
