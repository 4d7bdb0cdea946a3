"""Assembly: per-element kernels scattered into a CSR pattern built once per mesh.

Free unknowns are numbered by free vertex: unknown ``3 * free[v] + j`` is
coordinate ``j`` of vertex ``v`` (``free[v] = -1`` for a clamped vertex). Every
row of a free vertex has the same column set (three columns per coupled
vertex, in increasing order), so the entry for the pair of stencil slots
``(p, q)`` of element ``f`` sits at ``indptr[3 fv + i] + 3 * block[f, p, q] + j``.
``block`` is computed once, here, and the kernels scatter straight into the
CSR data array: no COO triplets, no conversion per Newton iteration.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ._numba import jit
from .kernels.bending import bending_element, bending_work, element_curvatures
from .kernels.stretching import stretch_element


class Pattern(NamedTuple):
    """The sparsity pattern of the Hessian on the free unknowns."""

    free: np.ndarray     # (n_vertices,) int64: free index of each vertex, -1 if clamped
    block: np.ndarray    # (n_faces, 6, 6) int32: block column offset, -1 if absent
    indptr: np.ndarray   # (n_free_dofs + 1,) int64
    indices: np.ndarray  # (nnz,) int32
    spring_block: np.ndarray  # (n_springs,) int32: offset of the diagonal block
    diagonal: np.ndarray  # (n_free_dofs,) int64: position of each diagonal entry in the CSR data

    @property
    def n_dofs(self) -> int:
        return len(self.indptr) - 1


def build_pattern(stencil: np.ndarray, free: np.ndarray, spring_vertices: np.ndarray) -> Pattern:
    """Compute the CSR pattern coupling the free vertices of every stencil."""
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
    rows = np.repeat(np.arange(3 * n_free), np.diff(indptr))
    diagonal = np.flatnonzero(indices == rows)
    return Pattern(free.astype(np.int64), block, indptr, indices, spring_block, diagonal)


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
    mu: float   # Y / (4 (1 + nu))      stretching, first term
    lam: float  # Y nu / (2 (1 - nu^2)) stretching (second) and bending trace term
    c2: float   # Y / (2 (1 + nu))      bending, tr(Ht^2) term


@jit
def _gather(X, U, stencil, f, x):
    """Current positions ``x`` (6, 3) of the stencil of face ``f`` (missing slots untouched)."""
    for s in range(6):
        v = stencil[f, s]
        if v >= 0:
            for i in range(3):
                x[s, i] = X[v, i] + U[v, i]


@jit
def _scatter(f, nslots, stencil, pat_free, block, indptr, coef, g, H, order, grad, fabs, data):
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
def assemble_stretching(X, U, stencil, rest, mat, pat_free, block, indptr, order, grad, fabs, data, dens):
    """Add the stretching energy (returned), gradient and Hessian of every face.

    ``dens[f]`` receives the energy density (per reference area).
    """
    g = np.zeros(9)
    H = np.zeros((9, 9))
    du1 = np.empty(3)
    du2 = np.empty(3)
    total = 0.0
    for f in range(stencil.shape[0]):
        a = stencil[f, 0]
        b = stencil[f, 1]
        c = stencil[f, 2]
        for i in range(3):
            du1[i] = U[b, i] - U[a, i]
            du2[i] = U[c, i] - U[a, i]
        W = stretch_element(rest.E1[f], rest.E2[f], du1, du2, rest.P[f], rest.det_abar[f],
                            mat.mu, mat.lam, order, g, H)
        dens[f] = W
        total += rest.stretch_coef[f] * W
        if order >= 1:
            _scatter(f, 3, stencil, pat_free, block, indptr, rest.stretch_coef[f], g, H,
                     order, grad, fabs, data)
    return total


@jit
def assemble_bending(X, U, stencil, rest, mat, bbar, Im, pat_free, block, indptr, order,
                     grad, fabs, data, dens):
    """Add the bending energy (returned), gradient and Hessian of every face.

    ``bbar`` (F, 2, 2) reference second fundamental form or None (flat);
    ``Im`` intensity times the light direction (3,) or None (no light).
    """
    g = np.zeros(18)
    H = np.zeros((18, 18))
    x = np.zeros((6, 3))
    wk = bending_work()
    total = 0.0
    for f in range(stencil.shape[0]):
        _gather(X, U, stencil, f, x)
        if bbar is not None:
            W = bending_element(x, rest.interior[f], rest.P[f], bbar[f], rest.K0[f],
                                mat.lam, mat.c2, Im, order, g, H, wk)
        else:
            W = bending_element(x, rest.interior[f], rest.P[f], None, rest.K0[f],
                                mat.lam, mat.c2, Im, order, g, H, wk)
        dens[f] = W
        total += rest.bend_coef[f] * W
        if order >= 1:
            _scatter(f, 6, stencil, pat_free, block, indptr, rest.bend_coef[f], g, H,
                     order, grad, fabs, data)
    return total


@jit
def assemble_springs(U, vertices, stiffness, pat_free, spring_block, indptr, order, grad, fabs, data):
    """Springs ``1/2 k |u_i|^2`` on ``vertices`` (``u = r - R``)."""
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
            grad[3 * fv + i] += val
            fabs[3 * fv + i] += abs(val)
            if order >= 2:
                data[indptr[3 * fv + i] + 3 * spring_block[s] + i] += stiffness
    return total


@jit
def curvature_fields(X, U, stencil, rest, B_out):
    """Per-face second fundamental form ``B`` (F, 2, 2) of the state ``X + U``, for output
    and for the reference curvature."""
    x = np.zeros((6, 3))
    wk = bending_work()
    for f in range(stencil.shape[0]):
        _gather(X, U, stencil, f, x)
        element_curvatures(x, rest.interior[f], rest.P[f], None, rest.K0[f], None, wk)
        B_out[f] = wk.B
