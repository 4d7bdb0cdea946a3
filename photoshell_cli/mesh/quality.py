"""Mesh quality figures and the validity check every mesh goes through.

* :func:`mesh_quality` -- counts, angles, edge lengths, area, boundary length
  and Euler characteristic, as plain Python numbers (JSON-serialisable).
* :func:`boundary_edges` -- the edges used by exactly one triangle;
  :func:`boundary_loops` -- how many closed loops they form.
* :func:`check_mesh` -- validates a triangle mesh read from anywhere, repairs
  what can be repaired without guessing (unreferenced vertices, inconsistent
  orientation) and raises :class:`~photoshell_cli.errors.MeshError` naming the
  source and the defect otherwise.
"""

from __future__ import annotations

import numpy as np

from photoshell_cli.errors import MeshError

__all__ = ["boundary_edges", "boundary_loops", "check_mesh", "mesh_quality"]

# A triangle is degenerate when twice its area is below this fraction of its
# longest edge squared (i.e. its smallest height is below ~1e-10 of its size).
_DEGENERATE_RTOL = 1e-10
# The mesh is turned over when the z component of its vector area is below
# -this fraction of its total area (a closed surface's is 0 to rounding).
_VECTOR_AREA_RTOL = 1e-9


# ------------------------------------------------------------------- helpers
def _directed_edges(triangles: np.ndarray) -> np.ndarray:
    """(3m, 2) directed edges; edge 3f+i goes from corner i to corner i+1."""
    return triangles[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)


def _edge_keys(directed: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unique undirected edges, inverse index and use counts."""
    und = np.sort(directed, axis=1)
    edges, inverse, counts = np.unique(und, axis=0, return_inverse=True, return_counts=True)
    return edges, inverse.reshape(-1), counts


def _corner_angles(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """(m, 3) interior angles in degrees (3D-safe, atan2 form)."""
    p = vertices[triangles]
    out = np.empty((len(triangles), 3))
    for i in range(3):
        u = p[:, (i + 1) % 3] - p[:, i]
        w = p[:, (i + 2) % 3] - p[:, i]
        out[:, i] = np.degrees(
            np.arctan2(np.linalg.norm(np.cross(u, w), axis=1), np.sum(u * w, axis=1))
        )
    return out


def _as_3d(vertices) -> np.ndarray:
    v = np.asarray(vertices, dtype=np.float64)
    if v.ndim == 2 and v.shape[1] == 2:
        v = np.column_stack((v, np.zeros(len(v))))
    return v


# --------------------------------------------------------------- public API
def boundary_edges(triangles) -> np.ndarray:
    """Edges used by exactly one triangle, as ``(n, 2)`` int64.

    Each edge keeps the direction in which its triangle traverses it, so for
    a counter-clockwise mesh the boundary runs counter-clockwise (holes
    clockwise). Rows are in triangle order.
    """
    tri = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    if len(tri) == 0:
        return np.zeros((0, 2), dtype=np.int64)
    directed = _directed_edges(tri)
    _, inverse, counts = _edge_keys(directed)
    return np.ascontiguousarray(directed[counts[inverse] == 1], dtype=np.int64)


def boundary_loops(triangles) -> int:
    """Number of boundary loops (1 for a disc, 0 for a closed surface, 2 for
    an annulus): connected groups of boundary edges. On a mesh that passed
    :func:`check_mesh` every boundary vertex has two boundary edges, so each
    group is one closed loop."""
    b = boundary_edges(triangles)
    if len(b) == 0:
        return 0
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    ids, local = np.unique(b, return_inverse=True)
    local = local.reshape(-1, 2)
    graph = coo_matrix((np.ones(len(local)), (local[:, 0], local[:, 1])),
                       shape=(len(ids), len(ids)))
    return int(connected_components(graph, directed=False)[0])


def neighbour_departure(triangles, values) -> tuple[np.ndarray, np.ndarray]:
    """``(departure, inner)``: for each triangle with three edge neighbours (``inner``,
    (F,) bool), its value minus the mean of its neighbours' (the local roughness of a
    per-triangle field; docs/report/accuracy.md)."""
    T = np.asarray(triangles, dtype=np.int64)
    f = np.asarray(values, dtype=float)
    e = np.sort(T[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    key = e[:, 0] * (int(T.max()) + 1) + e[:, 1]
    order = np.argsort(key, kind="stable")
    same = np.flatnonzero(key[order][1:] == key[order][:-1])
    a, b = order[same] // 3, order[same + 1] // 3
    count = np.bincount(np.concatenate((a, b)), minlength=len(T))
    total = np.bincount(a, f[b], len(T)) + np.bincount(b, f[a], len(T))
    inner = count == 3
    return (f - total / np.maximum(count, 1))[inner], inner


def mesh_quality(vertices, triangles) -> dict:
    """Quality figures of a triangle mesh, as plain Python ints and floats.

    Keys: ``vertices``, ``triangles``, ``min_angle_deg``, ``max_angle_deg``,
    ``boundary_length``, ``euler_characteristic`` (V - E + F, 1 for a disc),
    ``area`` (total), ``edge_length_min``, ``edge_length_max``,
    ``edge_length_mean`` (over distinct edges).
    """
    v = _as_3d(vertices)
    tri = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    directed = _directed_edges(tri)
    edges, inverse, counts = _edge_keys(directed)
    lengths = np.linalg.norm(v[edges[:, 1]] - v[edges[:, 0]], axis=1)
    ang = _corner_angles(v, tri)
    p = v[tri]
    area = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
    empty = len(tri) == 0
    return {
        "vertices": int(len(v)),
        "triangles": int(len(tri)),
        "min_angle_deg": float("nan") if empty else float(ang.min()),
        "max_angle_deg": float("nan") if empty else float(ang.max()),
        "boundary_length": float(lengths[counts == 1].sum()),
        "euler_characteristic": int(len(v) - len(edges) + len(tri)),
        "area": float(area.sum()),
        "edge_length_min": float("nan") if empty else float(lengths.min()),
        "edge_length_max": float("nan") if empty else float(lengths.max()),
        "edge_length_mean": float("nan") if empty else float(lengths.mean()),
    }


def _list(items, limit: int = 5) -> str:
    items = [str(int(i)) for i in items]
    more = f" and {len(items) - limit} more" if len(items) > limit else ""
    return ", ".join(items[:limit]) + more


def _which(noun: str, items) -> str:
    """'triangle 4 is' / 'triangles 4, 7 are'."""
    items = list(items)
    if len(items) == 1:
        return f"{noun} {int(items[0])} is"
    return f"{noun}s {_list(items)} are"


def check_mesh(vertices, triangles, source: str) -> tuple[np.ndarray, np.ndarray]:
    """Validate (and where unambiguous, repair) a triangle mesh.

    Checks, in order: array shapes, finite coordinates, indices in range,
    no degenerate (repeated corner or zero-area) triangle, no duplicate
    triangle, edge-manifold (no edge in more than two triangles),
    vertex-manifold (the triangles around each vertex form one fan, joined
    through edges at that vertex: no two sheets touching at a point), one
    connected piece (through shared edges), orientable.

    Repairs: unreferenced vertices are dropped (the others renumbered in
    their original order); an inconsistent orientation is fixed by flipping
    the triangles that disagree with triangle 0 (what a breadth-first walk
    from triangle 0 would do, done as a graph 2-colouring); the whole mesh is
    then flipped if its vector area ``sum (e1 x e2) / 2`` points to -z, so a
    flat mesh, a cap or a cylindrical shell has its normals toward +z (a
    closed or vertical surface, whose vector area has no z component, keeps
    triangle 0's orientation).

    Returns ``(vertices (n, 3) float64, triangles (m, 3) int64)``; raises
    :class:`MeshError` whose message starts with ``source`` and says what is
    wrong otherwise.
    """
    # -- shapes and values
    try:
        v = np.asarray(vertices, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise MeshError(f"{source}: vertex coordinates are not numbers ({exc})") from None
    if v.ndim != 2 or v.shape[1] not in (2, 3):
        raise MeshError(f"{source}: vertices must be an (n, 2) or (n, 3) array, got shape {v.shape}")
    v = _as_3d(v)
    if not np.isfinite(v).all():
        bad = np.flatnonzero(~np.isfinite(v).all(axis=1))
        raise MeshError(f"{source}: {_which('vertex', bad)} not finite (NaN or inf coordinates)")
    t_in = np.asarray(triangles)
    if t_in.ndim != 2 or (t_in.size and t_in.shape[1] != 3):
        raise MeshError(
            f"{source}: cells must be triangles, an (m, 3) index array; got shape {t_in.shape}"
        )
    if t_in.size == 0:
        raise MeshError(f"{source}: the mesh has no triangles")
    if not np.issubdtype(t_in.dtype, np.integer):
        if not np.issubdtype(t_in.dtype, np.floating) or not np.all(np.mod(t_in, 1) == 0):
            raise MeshError(f"{source}: triangle vertex indices must be integers")
    tri = t_in.astype(np.int64)
    n = len(v)
    out = (tri < 0) | (tri >= n)
    if out.any():
        f = int(np.flatnonzero(out.any(axis=1))[0])
        raise MeshError(
            f"{source}: triangle {f} refers to vertex {int(tri[f][out[f]][0])}, "
            f"but there are only {n} vertices (indices 0..{n - 1})"
        )

    # -- unreferenced vertices: drop, renumber
    used = np.zeros(n, dtype=bool)
    used[tri.ravel()] = True
    if not used.all():
        new_index = np.cumsum(used) - 1
        v = v[used]
        tri = new_index[tri]

    # -- degenerate triangles
    repeated = (tri[:, 0] == tri[:, 1]) | (tri[:, 1] == tri[:, 2]) | (tri[:, 2] == tri[:, 0])
    if repeated.any():
        bad = np.flatnonzero(repeated)
        raise MeshError(
            f"{source}: {_which('triangle', bad)} degenerate (a vertex repeated, e.g. "
            f"triangle {int(bad[0])} = {tri[bad[0]].tolist()})"
        )
    p = v[tri]
    twice_area = np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
    longest2 = np.max([np.sum((p[:, (i + 1) % 3] - p[:, i]) ** 2, axis=1) for i in range(3)], axis=0)
    flat = twice_area <= _DEGENERATE_RTOL * longest2
    if flat.any():
        raise MeshError(
            f"{source}: {_which('triangle', np.flatnonzero(flat))} degenerate (zero area)"
        )

    # -- duplicate triangles (same three vertices, either orientation)
    key = np.sort(tri, axis=1)
    _, first, inv, counts = np.unique(
        key, axis=0, return_index=True, return_inverse=True, return_counts=True
    )
    inv = inv.reshape(-1)
    if (counts > 1).any():
        dup = np.flatnonzero(counts[inv] > 1)
        f2 = int(next(f for f in dup if first[inv[f]] != f))
        raise MeshError(
            f"{source}: triangles {int(first[inv[f2]])} and {f2} are duplicates "
            f"(both use vertices {key[f2].tolist()})"
        )

    # -- edge-manifold
    m = len(tri)
    directed = _directed_edges(tri)
    edges, einv, ecount = _edge_keys(directed)
    if (ecount > 2).any():
        e = int(np.flatnonzero(ecount > 2)[0])
        faces = np.flatnonzero(einv == e) // 3
        raise MeshError(
            f"{source}: not edge-manifold: edge ({int(edges[e, 0])}, {int(edges[e, 1])}) "
            f"is shared by {int(ecount[e])} triangles ({_list(faces)})"
        )

    # -- face adjacency through interior edges
    order = np.argsort(einv, kind="stable")
    se = einv[order]
    pair = np.flatnonzero(se[1:] == se[:-1])  # positions of the 2-use edges
    h0 = order[pair]
    h1 = order[pair + 1]  # half-edges 3f+i
    f0, f1 = h0 // 3, h1 // 3
    same_dir = np.all(directed[h0] == directed[h1], axis=1)  # needs one flipped

    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    adj = coo_matrix(
        (np.ones(2 * len(f0)), (np.concatenate((f0, f1)), np.concatenate((f1, f0)))),
        shape=(m, m),
    ).tocsr()
    _check_vertex_fans(tri, directed, h0, h1, same_dir, len(v), source)
    n_comp, labels = connected_components(adj, directed=False)
    if n_comp > 1:
        sizes = np.bincount(labels)
        raise MeshError(
            f"{source}: the mesh is in {n_comp} separate pieces (not joined by an edge; "
            f"{_list(sizes, 4)} triangles); photoshell needs one connected piece"
        )

    # -- orientation: 2-colour the triangles (keep / flip) so that every
    # interior edge is traversed in opposite directions. On the double cover
    # (triangle, state) an edge joins (f0, a) to (f1, a ^ same_dir); the mesh
    # is orientable iff (0, keep) and (0, flip) are not connected, and then
    # triangle f is flipped iff (f, flip) is connected to (0, keep).
    if same_dir.any():
        s = same_dir.astype(np.int64)
        a = np.concatenate((f0, f0 + m))
        b = np.concatenate((f1 + s * m, f1 + (1 - s) * m))
        cover = coo_matrix((np.ones(len(a)), (a, b)), shape=(2 * m, 2 * m)).tocsr()
        _, lab = connected_components(cover, directed=False)
        if lab[0] == lab[m]:
            raise MeshError(
                f"{source}: the mesh is not orientable (like a Moebius strip): its "
                "triangles cannot be given consistent normals"
            )
        flip = lab[m:] == lab[0]
        tri = tri.copy()
        tri[flip] = tri[flip][:, [0, 2, 1]]

    # -- normals toward +z on average (flat meshes: every normal)
    p = v[tri]
    cross = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    if cross[:, 2].sum() < -_VECTOR_AREA_RTOL * float(np.linalg.norm(cross, axis=1).sum()):
        tri = tri[:, [0, 2, 1]]
    return np.ascontiguousarray(v), np.ascontiguousarray(tri, dtype=np.int64)


def _check_vertex_fans(tri, directed, h0, h1, same_dir, n_vertices, source) -> None:
    """Raise unless the triangles around every vertex form a single fan.

    The corners (3f + i: vertex tri[f, i] in triangle f) of two triangles
    sharing an edge are joined at both ends of the edge; a vertex is manifold
    iff its corners form one connected group. Two fans sharing only the
    vertex (a bow tie, two cones tip to tip) make it non-manifold.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    m3 = 3 * len(tri)
    start0, end0 = h0, 3 * (h0 // 3) + (h0 % 3 + 1) % 3
    start1, end1 = h1, 3 * (h1 // 3) + (h1 % 3 + 1) % 3
    a = np.concatenate((start0, end0))
    b = np.concatenate((np.where(same_dir, start1, end1), np.where(same_dir, end1, start1)))
    graph = coo_matrix((np.ones(len(a)), (a, b)), shape=(m3, m3)).tocsr()
    _, group = connected_components(graph, directed=False)
    corner_vertex = tri.ravel()
    pairs = np.unique(np.column_stack((corner_vertex, group)), axis=0)
    fans = np.bincount(pairs[:, 0], minlength=n_vertices)
    if (fans <= 1).all():
        return
    vertex = int(np.flatnonzero(fans > 1)[0])
    corners = np.flatnonzero(corner_vertex == vertex)
    groups = np.unique(group[corners])
    fan_text = "; ".join(
        f"triangles {_list(corners[group[corners] == g] // 3, 4)}" for g in groups[:2]
    )
    more = f"; and {len(groups) - 2} more fans" if len(groups) > 2 else ""
    raise MeshError(
        f"{source}: not vertex-manifold: {len(groups)} fans of triangles touch only at "
        f"vertex {vertex} ({fan_text}{more})"
    )
