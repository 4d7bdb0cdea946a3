"""Assembly: per-element kernels scattered into a CSR pattern built once per mesh.

Free unknowns are numbered by free vertex: unknown ``3 * free[v] + j`` is
coordinate ``j`` of vertex ``v`` (``free[v] = -1`` for a clamped vertex). Every
row of a free vertex has the same column set (three columns per coupled
vertex, in increasing order), so the entry for the pair of stencil slots
``(p, q)`` of element ``f`` sits at ``indptr[3 fv + i] + 3 * block[f, p, q] + j``.
``block`` is computed once, here, and the kernels scatter straight into the
CSR data array: no COO triplets, no conversion per Newton iteration.

**Parallel and reproducible.** The faces are cut once into chunks of nearby
faces (in the Z-order of their centroids) and the chunks are coloured
(:func:`colour_faces`) so that no two chunks of one colour share a vertex of
their bending stencils. The chunks of a colour are split among threads (a
thread pool running the serial numba driver, which holds no GIL): two of them
never write the same gradient or Hessian entry. Every entry therefore receives
its element contributions in the same order, chunk by chunk and colour after
colour, whatever the number of threads, and the element energies are summed in face
order after the parallel loop: the assembly is bitwise identical for 1, 2 or
16 threads.

Stretching (3 vertices) and bending (6 vertices) of a face are evaluated in
the same pass. A term a case does not use is pruned by numba's specialisation
on ``None`` (no reference curvature, no light) and is never compiled.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .._numba import jit
from ..kernels.bending import bending_element, bending_work, spontaneous_curvature_derivative
from ..kernels.midedge_angle import ANGLE0, N_ELEMENT, angle_element, angle_work
from ..kernels.stretching import stretch_element


class Pattern(NamedTuple):
    """The sparsity pattern of the Hessian on the free unknowns."""

    free: np.ndarray     # (n_vertices,) int64: free index of each vertex, -1 if clamped
    block: np.ndarray    # (n_faces, 6, 6) int32: block column offset, -1 if absent
    indptr: np.ndarray   # (n_free_dofs + 1,) int64
    indices: np.ndarray  # (nnz,) int32
    spring_block: np.ndarray  # (n_springs,) int32: offset of the diagonal block
    diagonal: np.ndarray  # (n_free_dofs,) int64: position of each diagonal entry in the CSR data
    face_order: np.ndarray     # (n_faces,) int64: the faces, chunk after chunk (see colour_faces)
    chunk_starts: np.ndarray   # (n_chunks + 1,) int64: chunk k is face_order[chunk_starts[k]:...[k+1]]
    colour_starts: np.ndarray  # (n_colours + 1,) int64: colour c is chunks colour_starts[c]..[c+1]-1
    edge: np.ndarray       # (n_faces, 3) int64: unknown of the angle of the edge opposite a/b/c
                           # (mid-edge angle bending), or (0, 3) for the paper's scheme
    edge_sign: np.ndarray  # (n_faces, 3) float64: +1 where the face runs along the edge's
                           # direction (lower vertex index to higher), else -1; or (0, 3)

    @property
    def n_dofs(self) -> int:
        return len(self.indptr) - 1


#: Faces per chunk of the parallel assembly (a chunk is assembled by one thread, in order).
CHUNK_FACES = 256


@jit
def _greedy_colours(members, member_ptr, vertex_ptr, vertex_items):
    """Smallest-first greedy colouring of items (chunks of faces) whose vertex sets
    are ``members[member_ptr[i]:member_ptr[i+1]]``: items that share a vertex get
    different colours. ``vertex_items`` lists the items of each vertex. Deterministic."""
    n = member_ptr.shape[0] - 1
    colour = np.full(n, -1, dtype=np.int64)
    seen = np.full(n + 1, -1, dtype=np.int64)  # seen[c] == i: colour c is taken next to item i
    for i in range(n):
        for k in range(member_ptr[i], member_ptr[i + 1]):
            v = members[k]
            for j in range(vertex_ptr[v], vertex_ptr[v + 1]):
                c = colour[vertex_items[j]]
                if c >= 0:
                    seen[c] = i
        c = 0
        while seen[c] == i:
            c += 1
        colour[i] = c
    return colour


def _morton_order(points: np.ndarray) -> np.ndarray:
    """Indices of ``points`` (n, 3) along a Z-order curve (10 bits per axis): near in
    the order is near in space, which keeps an assembly's writes in cache."""
    lo = points.min(axis=0)
    span = np.maximum(points.max(axis=0) - lo, 1e-300)
    q = np.minimum((points - lo) / span * 1023.0, 1023.0).astype(np.int64)
    key = np.zeros(len(points), dtype=np.int64)
    for bit in range(10):
        for axis in range(3):
            key |= ((q[:, axis] >> bit) & 1) << (3 * bit + axis)
    return np.argsort(key, kind="stable")


def colour_faces(stencil: np.ndarray, centroids: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(face_order, chunk_starts, colour_starts)`` of the parallel assembly.

    The faces, in Z-order of their ``centroids``, are cut into chunks of
    ``CHUNK_FACES``; chunk ``k`` is ``face_order[chunk_starts[k]:chunk_starts[k+1]]``.
    The chunks are coloured so that two chunks of one colour share no vertex of
    their 6-vertex bending stencils (so neither a gradient row nor a Hessian
    entry), and renumbered colour by colour: colour ``c`` is chunks
    ``colour_starts[c]`` to ``colour_starts[c+1] - 1``. Nothing here depends on
    the number of threads."""
    st = np.asarray(stencil, dtype=np.int64)
    n_faces = len(st)
    if n_faces == 0:
        return np.empty(0, np.int64), np.zeros(1, np.int64), np.zeros(1, np.int64)
    order = _morton_order(np.asarray(centroids, dtype=float))
    n_chunks = -(-n_faces // CHUNK_FACES)
    bounds = (np.arange(n_chunks + 1) * n_faces) // n_chunks
    chunk_of_face = np.empty(n_faces, dtype=np.int64)
    chunk_of_face[order] = np.repeat(np.arange(n_chunks), np.diff(bounds))
    # (chunk, vertex) pairs, unique
    verts = st.ravel()
    chunks = np.repeat(chunk_of_face, 6)
    keep = verts >= 0
    pairs = np.unique(chunks[keep] * (int(verts.max()) + 1) + verts[keep])
    n_v = int(verts.max()) + 1
    p_chunk, p_vert = pairs // n_v, pairs % n_v
    member_ptr = np.zeros(n_chunks + 1, dtype=np.int64)
    np.cumsum(np.bincount(p_chunk, minlength=n_chunks), out=member_ptr[1:])
    by_vertex = np.argsort(p_vert, kind="stable")
    vertex_ptr = np.zeros(n_v + 1, dtype=np.int64)
    np.cumsum(np.bincount(p_vert, minlength=n_v), out=vertex_ptr[1:])
    colour = _greedy_colours(p_vert, member_ptr, vertex_ptr, p_chunk[by_vertex])
    chunk_rank = np.argsort(colour, kind="stable")  # chunks colour by colour
    sizes = np.diff(bounds)[chunk_rank]
    chunk_starts = np.zeros(n_chunks + 1, dtype=np.int64)
    np.cumsum(sizes, out=chunk_starts[1:])
    face_order = np.concatenate([order[bounds[k]:bounds[k + 1]] for k in chunk_rank])
    colour_starts = np.zeros(int(colour.max()) + 2, dtype=np.int64)
    np.cumsum(np.bincount(colour), out=colour_starts[1:])
    return face_order.astype(np.int64), chunk_starts, colour_starts


def build_pattern(stencil: np.ndarray, free: np.ndarray, spring_vertices: np.ndarray,
                  centroids: np.ndarray, face_edges: np.ndarray | None = None) -> Pattern:
    """Compute the CSR pattern coupling the free vertices of every stencil; with
    ``face_edges`` (F, 3) (the edge opposite each corner, :func:`~..mesh.topology.unique_edges`)
    also one angle unknown per edge, numbered after the vertex unknowns (mid-edge angle
    bending). A vertex row lists its vertex columns first, so the vertex blocks sit where
    they sit without angles."""
    n_free = int(free.max()) + 1 if free.size and free.max() >= 0 else 0
    st = np.asarray(stencil, dtype=np.int64)
    fv = np.where(st >= 0, free[np.maximum(st, 0)], -1)  # (F, 6) free index per slot
    rows = np.repeat(fv, 6, axis=1).ravel()
    cols = np.tile(fv, (1, 6)).ravel()
    ok = (rows >= 0) & (cols >= 0)
    sv = free[np.asarray(spring_vertices, dtype=np.int64)] if len(spring_vertices) else np.empty(0, np.int64)
    sv = sv[sv >= 0]
    key = np.concatenate([rows[ok] * n_free + cols[ok], sv * n_free + sv, np.arange(n_free) * (n_free + 1)])
    key = np.unique(key)
    brow = key // n_free
    bcol = key % n_free
    bptr = np.zeros(n_free + 1, dtype=np.int64)
    np.add.at(bptr, brow + 1, 1)
    bptr = np.cumsum(bptr)
    deg = np.diff(bptr)

    def offset(r, c):
        pos = np.searchsorted(key, r * n_free + c)
        return (pos - bptr[r]).astype(np.int32)

    block = np.full((len(st), 6, 6), -1, dtype=np.int32)
    rr = np.repeat(fv, 6, axis=1).reshape(-1, 6, 6)
    cc = np.tile(fv, (1, 6)).reshape(-1, 6, 6)
    m = (rr >= 0) & (cc >= 0)
    block[m] = offset(rr[m], cc[m])
    spring_block = offset(sv, sv) if len(sv) else np.empty(0, np.int32)

    # expand vertex blocks to unknowns
    row_len = np.repeat(3 * deg, 3)
    indptr = np.zeros(3 * n_free + 1, dtype=np.int64)
    indptr[1:] = np.cumsum(row_len)
    indices = np.empty(indptr[-1], dtype=np.int32)
    cols3 = (3 * bcol[:, None] + np.arange(3)[None, :]).ravel()  # per vertex row, all columns
    for j in range(3):
        # rows 3r + j share the column list of vertex row r
        starts = indptr[3 * np.arange(n_free) + j]
        lens = 3 * deg
        idx = np.repeat(starts - 3 * bptr[:-1], lens) + np.arange(3 * bptr[-1])
        indices[idx] = cols3
    edge = np.empty((0, 3), np.int64)
    edge_sign = np.empty((0, 3), np.float64)
    if face_edges is not None:
        indptr, indices, edge, edge_sign = _angle_pattern(st, fv, np.asarray(face_edges, np.int64), 3 * n_free)
    rows = np.repeat(np.arange(len(indptr) - 1), np.diff(indptr))
    diagonal = np.flatnonzero(indices == rows)
    face_order, chunk_starts, colour_starts = colour_faces(st, centroids)
    return Pattern(free.astype(np.int64), block, indptr, indices, spring_block, diagonal, face_order,
                   chunk_starts, colour_starts, edge, edge_sign)


def _angle_pattern(st, fv, face_edges, n_vertex_dofs):
    """``(indptr, indices, edge, edge_sign)`` of the CSR pattern over the vertex unknowns and
    one angle per edge: every pair of unknowns of a 21-unknown element and the full
    diagonal (which holds the springs' entries)."""
    n_edges = int(face_edges.max()) + 1
    n = n_vertex_dofs + n_edges
    dof = np.full((len(st), N_ELEMENT), -1, dtype=np.int64)
    vd = np.where(fv[:, :, None] >= 0, 3 * fv[:, :, None] + np.arange(3), -1)
    dof[:, :ANGLE0] = vd.reshape(len(st), ANGLE0)
    edge = n_vertex_dofs + face_edges
    dof[:, ANGLE0:] = edge
    r = np.repeat(dof, N_ELEMENT, axis=1).ravel()
    c = np.tile(dof, (1, N_ELEMENT)).ravel()
    ok = (r >= 0) & (c >= 0)
    key = np.unique(np.concatenate([r[ok] * n + c[ok], np.arange(n) * (n + 1)]))
    rows = key // n
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(rows, minlength=n), out=indptr[1:])
    indices = (key % n).astype(np.int32)
    p = st[:, [1, 2, 0]]
    q = st[:, [2, 0, 1]]
    edge_sign = np.where(p < q, 1.0, -1.0)
    return indptr, indices, edge, edge_sign


class Rest(NamedTuple):
    """Per-element rest data (reference configuration and coefficients)."""

    E1: np.ndarray        # (F, 3) reference edge R_b - R_a
    E2: np.ndarray        # (F, 3) reference edge R_c - R_a
    P: np.ndarray         # (F, 2, 2) abar^-1
    det_abar: np.ndarray  # (F,)
    K0: np.ndarray        # (F, 2, 2) unit spontaneous curvature, reference frame
    stretch_coef: np.ndarray  # (F,) A t / 4
    bend_coef: np.ndarray     # (F,) A t^3 / 12
    interior: np.ndarray  # (F, 3) uint8: edge opposite a/b/c is interior


class Material(NamedTuple):
    shear: float     # Y / (4 (1 + nu))      stretching, first term
    lame: float      # Y nu / (2 (1 - nu^2)) stretching (second) and bending trace term
    bending: float   # Y / (2 (1 + nu))      bending, tr(Ht^2) term


class Output(NamedTuple):
    """Where an assembly writes (arrays of length 0 are not written)."""

    gradient: np.ndarray     # (n_dofs,)
    force_scale: np.ndarray  # (n_dofs,) sum of |element contributions| per unknown
    hessian: np.ndarray      # (nnz,) CSR data
    stretch_density: np.ndarray  # (F,) stretching energy density per reference area
    bend_density: np.ndarray     # (F,) bending energy density per reference area
    curvature: np.ndarray        # (F, 2, 2) second fundamental form b, or (0, 2, 2)


@jit
def _scatter(f, nslots, stencil, pat_free, block, indptr, coef, g, H, order, out):
    grad = out.gradient
    fabs = out.force_scale
    data = out.hessian
    for p in range(nslots):
        v = stencil[f, p]
        if v < 0:
            continue
        fp = pat_free[v]
        if fp < 0:
            continue
        for i in range(3):
            val = coef * g[3 * p + i]
            grad[3 * fp + i] += val
            fabs[3 * fp + i] += abs(val)
        if order < 2:
            continue
        for q in range(nslots):
            k = block[f, p, q]
            if k < 0:
                continue
            for i in range(3):
                base = indptr[3 * fp + i] + 3 * k
                for j in range(3):
                    data[base + j] += coef * H[3 * p + i, 3 * q + j]


@jit
def _find(indices, lo, hi, col):
    """Position of ``col`` in the sorted ``indices[lo:hi]`` (it is there)."""
    while hi - lo > 1:
        mid = (lo + hi) >> 1
        if indices[mid] <= col:
            lo = mid
        else:
            hi = mid
    return lo


@jit
def _scatter_angle(f, stencil, pat, coef, g, H, order, out, dof):
    """Scatter a 21-unknown element: vertex pairs through the blocks, pairs with an
    angle by a search in the row."""
    grad = out.gradient
    fabs = out.force_scale
    data = out.hessian
    for a in range(N_ELEMENT):
        if a < ANGLE0:
            v = stencil[f, a // 3]
            dof[a] = -1 if v < 0 or pat.free[v] < 0 else 3 * pat.free[v] + a % 3
        else:
            dof[a] = pat.edge[f, a - ANGLE0]
    for a in range(N_ELEMENT):
        ra = dof[a]
        if ra < 0:
            continue
        val = coef * g[a]
        grad[ra] += val
        fabs[ra] += abs(val)
    if order < 2:
        return
    indptr = pat.indptr
    indices = pat.indices
    for p in range(6):
        for q in range(6):
            k = pat.block[f, p, q]
            if k < 0:
                continue
            for i in range(3):
                ra = dof[3 * p + i]
                base = indptr[ra] + 3 * k
                for j in range(3):
                    data[base + j] += coef * H[3 * p + i, 3 * q + j]
    for a in range(N_ELEMENT):
        ra = dof[a]
        if ra < 0:
            continue
        lo = indptr[ra]
        hi = indptr[ra + 1]
        for b in range(ANGLE0 if a < ANGLE0 else 0, N_ELEMENT):
            rb = dof[b]
            if rb < 0:
                continue
            data[_find(indices, lo, hi, rb)] += coef * H[a, b]


#: Which energy terms an assembly evaluates (bit flags).
STRETCHING = 1
BENDING = 2
ALL_TERMS = STRETCHING | BENDING
#: Not a term: the light's curvature ``s = I m . n_f`` is held fixed in the gradient (the force
#: at fixed photo-curvature) and follows the state in the Hessian, which is then the
#: Jacobian of that force and not symmetric (the state coupling, docs/guide/coupling.md).
FROZEN_LIGHT = 4


@jit
def _store_bending(f, W, B, out):
    """Face ``f``'s bending density, and its second fundamental form when asked for."""
    out.bend_density[f] = W
    if out.curvature.shape[0]:
        for i in range(2):
            for j in range(2):
                out.curvature[f, i, j] = B[i, j]


@jit
def _face(f, X, U, theta, stencil, rest, mat, bbar, Im, pat, order, terms, out, wk, x, du1, du2, g9, H9,
          g18, H18, awk, th3, g21, H21, dof):
    """Stretching and bending of face ``f``: densities into ``out``, and (order >= 1)
    the gradient and Hessian scattered. ``terms`` selects them (bit flags); ``theta``
    (n_edges,) are the edge angles of mid-edge angle bending, or None (the paper's)."""
    if terms & STRETCHING:
        a = stencil[f, 0]
        b = stencil[f, 1]
        c = stencil[f, 2]
        for i in range(3):
            du1[i] = U[b, i] - U[a, i]
            du2[i] = U[c, i] - U[a, i]
        out.stretch_density[f] = stretch_element(rest.E1[f], rest.E2[f], du1, du2, rest.P[f], rest.det_abar[f],
                                                 mat.shear, mat.lame, order, g9, H9)
        if order >= 1:
            _scatter(f, 3, stencil, pat.free, pat.block, pat.indptr, rest.stretch_coef[f], g9, H9, order, out)
    else:
        out.stretch_density[f] = 0.0
    if not terms & BENDING:
        out.bend_density[f] = 0.0
        return
    for s in range(6):
        v = stencil[f, s]
        if v >= 0:
            for i in range(3):
                x[s, i] = X[v, i] + U[v, i]
    frozen = (terms & FROZEN_LIGHT) != 0
    if theta is not None:
        _face_angle(f, x, theta, stencil, rest, mat, bbar, Im, pat, order, out, awk, th3, g21, H21, dof, frozen)
        return
    if bbar is not None:
        W = bending_element(x, rest.interior[f], rest.P[f], bbar[f], rest.K0[f],
                            mat.lame, mat.bending, Im, order, g18, H18, wk, frozen)
    else:
        W = bending_element(x, rest.interior[f], rest.P[f], None, rest.K0[f],
                            mat.lame, mat.bending, Im, order, g18, H18, wk, frozen)
    _store_bending(f, W, wk.B, out)
    if order >= 1:
        _scatter(f, 6, stencil, pat.free, pat.block, pat.indptr, rest.bend_coef[f], g18, H18, order, out)


@jit
def _face_angle(f, x, theta, stencil, rest, mat, bbar, Im, pat, order, out, awk, th3, g21, H21, dof, frozen):
    """The bending of face ``f`` under mid-edge angles (its stretching is done)."""
    first_angle = pat.indptr.shape[0] - 1 - theta.shape[0]  # the angles are the last unknowns
    for k in range(3):
        th3[k] = theta[pat.edge[f, k] - first_angle]
    if bbar is not None:
        W = angle_element(x, th3, pat.edge_sign[f], rest.interior[f], rest.P[f], bbar[f], rest.K0[f],
                          mat.lame, mat.bending, Im, order, g21, H21, awk, frozen)
    else:
        W = angle_element(x, th3, pat.edge_sign[f], rest.interior[f], rest.P[f], None, rest.K0[f],
                          mat.lame, mat.bending, Im, order, g21, H21, awk, frozen)
    _store_bending(f, W, awk.B, out)
    if order >= 1:
        _scatter_angle(f, stencil, pat, rest.bend_coef[f], g21, H21, order, out, dof)


@jit
def _face_workspace():
    """The scratch arrays :func:`_face` works in (one set per serial loop over faces)."""
    return (bending_work(), np.zeros((6, 3)), np.empty(3), np.empty(3), np.zeros(9), np.zeros((9, 9)),
            np.zeros(18), np.zeros((18, 18)), angle_work(), np.zeros(3), np.zeros(N_ELEMENT),
            np.zeros((N_ELEMENT, N_ELEMENT)), np.zeros(N_ELEMENT, dtype=np.int64))


@jit
def assemble_faces(X, U, theta, stencil, rest, mat, bbar, Im, pat, order, terms, out, lo, hi):
    """Stretching and bending of the faces of chunks ``lo`` to ``hi - 1`` (serial).

    ``bbar`` (F, 2, 2) reference second fundamental form or None (flat);
    ``Im`` intensity times the light direction (3,) or None (no light).
    Returns nothing: the densities are in ``out`` and the energy is
    :func:`face_energy` of them. Threads may run it at once on ranges of one
    colour (it holds no lock: ``nogil``)."""
    wk, x, du1, du2, g9, H9, g18, H18, awk, th3, g21, H21, dof = _face_workspace()
    for idx in range(pat.chunk_starts[lo], pat.chunk_starts[hi]):
        _face(pat.face_order[idx], X, U, theta, stencil, rest, mat, bbar, Im, pat, order, terms, out,
              wk, x, du1, du2, g9, H9, g18, H18, awk, th3, g21, H21, dof)


@jit
def face_gradients(X, U, theta, stencil, rest, mat, bbar, Im, pat, faces, dofs, result, out):
    """The bending gradient of each face of ``faces`` alone, on its unknowns ``dofs`` (k, m)
    (-1: none), into ``result`` (k, m): each face scattered into ``out.gradient`` (zero on
    entry, zero again on return) and read back (serial)."""
    wk, x, du1, du2, g9, H9, g18, H18, awk, th3, g21, H21, dof = _face_workspace()
    for j in range(faces.shape[0]):
        _face(faces[j], X, U, theta, stencil, rest, mat, bbar, Im, pat, 1, BENDING, out,
              wk, x, du1, du2, g9, H9, g18, H18, awk, th3, g21, H21, dof)
        for s in range(dofs.shape[1]):
            d = dofs[j, s]
            if d >= 0:
                result[j, s] = out.gradient[d]
                out.gradient[d] = 0.0
                out.force_scale[d] = 0.0


@jit
def face_spontaneous_derivatives(X, U, theta, stencil, rest, mat, bbar, Im, pat, frozen, dK, result):
    """The derivative of each face's bending gradient by its unit spontaneous curvature
    ``K0`` (``rest.K0``, as the light scales it) along ``dK[f, k]`` (F, k, 2, 2), at the
    state held, into ``result[f, k]`` (F, k, m) over the face's element unknowns (m = 18, or
    21 with the edge angles ``theta``; ``-1`` slots of the stencil hold nothing useful), times
    its ``bend_coef`` (:func:`~..kernels.bending.spontaneous_curvature_derivative`). ``Im``
    must be a light (without one ``K0`` does not enter the energy); ``frozen``: of the state
    coupling's force. Serial, every face."""
    wk, x, du1, du2, g9, H9, g18, H18, awk, th3, g21, H21, dof = _face_workspace()
    dg = np.zeros(N_ELEMENT)
    first_angle = 0
    if theta is not None:
        first_angle = pat.indptr.shape[0] - 1 - theta.shape[0]
    for f in range(stencil.shape[0]):
        for s in range(6):
            v = stencil[f, s]
            if v >= 0:
                for i in range(3):
                    x[s, i] = X[v, i] + U[v, i]
        if theta is not None:
            for k in range(3):
                th3[k] = theta[pat.edge[f, k] - first_angle]
            if bbar is not None:
                angle_element(x, th3, pat.edge_sign[f], rest.interior[f], rest.P[f], bbar[f], rest.K0[f],
                              mat.lame, mat.bending, Im, 1, g21, H21, awk, frozen)
            else:
                angle_element(x, th3, pat.edge_sign[f], rest.interior[f], rest.P[f], None, rest.K0[f],
                              mat.lame, mat.bending, Im, 1, g21, H21, awk, frozen)
            n = N_ELEMENT
            Ht, T, trT, J, nf = awk.Ht, awk.T, awk.trT, awk.J, awk.nf
        else:
            if bbar is not None:
                bending_element(x, rest.interior[f], rest.P[f], bbar[f], rest.K0[f], mat.lame, mat.bending, Im,
                                1, g18, H18, wk, frozen)
            else:
                bending_element(x, rest.interior[f], rest.P[f], None, rest.K0[f], mat.lame, mat.bending, Im,
                                1, g18, H18, wk, frozen)
            n = ANGLE0
            Ht, T, trT, J, nf = wk.Ht, wk.T, wk.trT, wk.J, wk.nf
        s_f = Im[0] * nf[0] + Im[1] * nf[1] + Im[2] * nf[2]
        coef = rest.bend_coef[f]
        for k in range(dK.shape[1]):
            spontaneous_curvature_derivative(Ht, T, trT, J, s_f, dK[f, k], mat.lame, mat.bending, n, frozen, dg)
            for c in range(n):
                result[f, k, c] = coef * dg[c]


def assemble(X, U, stencil, rest, mat, bbar, Im, pat, order, out, threads: int = 1,
             terms: int = ALL_TERMS, theta=None) -> None:
    """Every face, colour after colour; the chunks of a colour split among ``threads``
    threads (module doc: the result does not depend on ``threads``). ``theta``: the
    edge angles of mid-edge angle bending (None: the paper's scheme)."""
    starts = pat.colour_starts
    if threads <= 1:
        assemble_faces(X, U, theta, stencil, rest, mat, bbar, Im, pat, order, terms, out, 0, int(starts[-1]))
        return
    pool = _pool(threads)
    for c in range(len(starts) - 1):
        lo, n = int(starts[c]), int(starts[c + 1] - starts[c])
        chunks = min(n, threads)
        bounds = [lo + (k * n) // chunks for k in range(chunks + 1)]
        jobs = [pool.submit(assemble_faces, X, U, theta, stencil, rest, mat, bbar, Im, pat, order, terms, out,
                            bounds[k], bounds[k + 1]) for k in range(chunks)]
        for job in jobs:
            job.result()


def thread_count(requested: int = 0) -> int:
    """``requested`` threads, or one per core available to this process when 0."""
    import os

    if requested > 0:
        return int(requested)
    try:
        return max(len(os.sched_getaffinity(0)), 1)
    except AttributeError:  # not on Linux
        return max(os.cpu_count() or 1, 1)


_POOLS: dict[int, object] = {}


def _pool(threads: int):
    """The process's thread pool of ``threads`` workers (made on first use)."""
    pool = _POOLS.get(threads)
    if pool is None:
        from concurrent.futures import ThreadPoolExecutor

        pool = _POOLS[threads] = ThreadPoolExecutor(threads, thread_name_prefix="photoshell-assembly")
    return pool


@jit
def face_energy(rest, out):
    """``(stretching, bending)`` energies: the densities summed in face order."""
    es = 0.0
    eb = 0.0
    for f in range(rest.stretch_coef.shape[0]):
        es += rest.stretch_coef[f] * out.stretch_density[f]
        eb += rest.bend_coef[f] * out.bend_density[f]
    return es, eb


@jit
def assemble_springs(U, vertices, stiffness, pat_free, spring_block, indptr, order, out):
    """Springs ``1/2 k |u_i|^2`` on ``vertices`` (``u = r - R``); returns their energy."""
    total = 0.0
    for s in range(vertices.shape[0]):
        v = vertices[s]
        for i in range(3):
            total += 0.5 * stiffness * U[v, i] * U[v, i]
        fv = pat_free[v]
        if order < 1 or fv < 0:
            continue
        for i in range(3):
            val = stiffness * U[v, i]
            out.gradient[3 * fv + i] += val
            out.force_scale[3 * fv + i] += abs(val)
            if order >= 2:
                out.hessian[indptr[3 * fv + i] + 3 * spring_block[s] + i] += stiffness
    return total
