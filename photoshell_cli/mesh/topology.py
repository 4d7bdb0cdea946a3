"""Mesh topology: edges, face adjacency and the bending stencils.

The bending energy of a triangle (a, b, c) depends on the triangle and on the
three vertices across its edges. Edge ``i`` of a triangle is the edge opposite
its vertex ``i`` (docs/report/derivation.md), so the stencil of face ``f`` is

    stencil[f] = [a, b, c, o_a, o_b, o_c]

where ``o_i`` is the vertex of the neighbouring face across edge ``i`` that is
not on that edge, or ``-1`` when edge ``i`` is on the boundary. This ordering
(18 unknowns: x_a, x_b, x_c, x_oa, x_ob, x_oc, three coordinates each) is the
one every bending kernel uses.
"""

from __future__ import annotations

import numpy as np

from ..errors import MeshError


def unique_edges(triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(edges, face_edges)``.

    ``edges`` is ``(n_edges, 2)`` int64 with ``edges[:, 0] < edges[:, 1]``;
    ``face_edges[f, i]`` is the index of the edge opposite vertex ``i`` of
    face ``f``.
    """
    tri = np.asarray(triangles, dtype=np.int64)
    # edge opposite vertex i joins the other two vertices
    half = np.stack([tri[:, [1, 2]], tri[:, [2, 0]], tri[:, [0, 1]]], axis=1)  # (F, 3, 2)
    flat = np.sort(half.reshape(-1, 2), axis=1)
    edges, inverse = np.unique(flat, axis=0, return_inverse=True)
    return edges, inverse.reshape(-1, 3).astype(np.int64)


def bending_stencils(triangles: np.ndarray) -> np.ndarray:
    """The ``(n_faces, 6)`` int64 stencil ``[a, b, c, o_a, o_b, o_c]`` (see module doc).

    Raises :class:`MeshError` if an edge is shared by more than two faces.
    """
    tri = np.asarray(triangles, dtype=np.int64)
    n_faces = len(tri)
    edges, face_edges = unique_edges(tri)
    n_edges = len(edges)
    counts = np.bincount(face_edges.ravel(), minlength=n_edges)
    if np.any(counts > 2):
        bad = int(np.flatnonzero(counts > 2)[0])
        raise MeshError(
            f"edge {tuple(int(v) for v in edges[bad])} is shared by {counts[bad]} triangles; "
            "a shell mesh must be edge-manifold"
        )
    # for each edge, the (face, local index) pairs that use it
    owner = np.full((n_edges, 2), -1, dtype=np.int64)
    slot = np.full((n_edges, 2), -1, dtype=np.int64)
    flat_e = face_edges.ravel()
    order = np.argsort(flat_e, kind="stable")
    sorted_e = flat_e[order]
    first = np.ones(len(order), dtype=bool)
    first[1:] = sorted_e[1:] != sorted_e[:-1]
    col = np.where(first, 0, 1)
    owner[sorted_e, col] = order // 3
    slot[sorted_e, col] = order % 3

    stencil = np.full((n_faces, 6), -1, dtype=np.int64)
    stencil[:, :3] = tri
    faces = np.arange(n_faces)
    for i in range(3):
        e = face_edges[:, i]
        mine_first = owner[e, 0] == faces
        other_face = np.where(mine_first, owner[e, 1], owner[e, 0])
        other_slot = np.where(mine_first, slot[e, 1], slot[e, 0])
        interior = other_face >= 0
        stencil[interior, 3 + i] = tri[other_face[interior], other_slot[interior]]
    return stencil

