"""Geometric building blocks with exact first and second derivatives.

Everything here is a small numba function on fixed-size arrays. The
derivation of each formula is in ``docs/derivation.md`` (sections named in
each docstring).

Conventions: a triangle ``(x0, x1, x2)`` has ``e1 = x1 - x0``, ``e2 = x2 - x0``
and unnormalised normal ``c = e1 x e2``; its unknowns are ordered
``[x0 (3), x1 (3), x2 (3)]``.
"""

from __future__ import annotations

import math

import numpy as np

from .._numba import jit


@jit
def cross(a, b, out):
    """``out = a x b`` for 3-vectors."""
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@jit
def add_skew(M, r0, c0, v, scale):
    """``M[r0:r0+3, c0:c0+3] += scale * [v]_x`` (the cross-product matrix)."""
    M[r0 + 0, c0 + 1] -= scale * v[2]
    M[r0 + 0, c0 + 2] += scale * v[1]
    M[r0 + 1, c0 + 0] += scale * v[2]
    M[r0 + 1, c0 + 2] -= scale * v[0]
    M[r0 + 2, c0 + 0] -= scale * v[1]
    M[r0 + 2, c0 + 1] += scale * v[0]


@jit
def unit_normal(x0, x1, x2, n, dn):
    """Unit normal of triangle ``(x0, x1, x2)`` and its Jacobian.

    Writes ``n`` (3,) and ``dn`` (3, 9), ``dn[i, 3*v + j] = d n_i / d (x_v)_j``;
    returns ``|c|`` (twice the triangle's area). docs/derivation.md, "Unit
    normals".
    """
    e1 = x1 - x0
    e2 = x2 - x0
    c = np.empty(3)
    cross(e1, e2, c)
    norm = math.sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2])
    for i in range(3):
        n[i] = c[i] / norm
    # dn/dc = (I - n n^T) / |c|
    dndc = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            dndc[i, j] = ((1.0 if i == j else 0.0) - n[i] * n[j]) / norm
    # dc/dx: dc/dx1 = -[e2]x, dc/dx2 = [e1]x, dc/dx0 = [e2]x - [e1]x
    dc = np.zeros((3, 9))
    add_skew(dc, 0, 3, e2, -1.0)
    add_skew(dc, 0, 6, e1, 1.0)
    add_skew(dc, 0, 0, e2, 1.0)
    add_skew(dc, 0, 0, e1, -1.0)
    for i in range(3):
        for k in range(9):
            s = 0.0
            for j in range(3):
                s += dndc[i, j] * dc[j, k]
            dn[i, k] = s
    return norm


@jit
def normalize_hessian_weight(mu, v, norm, M):
    """``M = mu . d^2 v / ds^2`` for ``v = s / |s|`` (3 x 3), given ``v`` and ``|s|``.

    ``d^2 v_i / ds_j ds_k = -(d_ij v_k + d_ik v_j + d_jk v_i - 3 v_i v_j v_k) / |s|^2``.
    """
    mv = mu[0] * v[0] + mu[1] * v[1] + mu[2] * v[2]
    inv2 = 1.0 / (norm * norm)
    for j in range(3):
        for k in range(3):
            M[j, k] = -(
                mu[j] * v[k] + mu[k] * v[j] + (mv if j == k else 0.0) - 3.0 * mv * v[j] * v[k]
            ) * inv2


@jit
def add_normal_hessian(x0, x1, x2, mu, H, slots):
    """``H += mu . d^2 n / dx^2`` for the unit normal of ``(x0, x1, x2)``.

    ``H`` is a square matrix over a stencil; ``slots`` gives the stencil slot
    of ``x0, x1, x2`` (unknowns ``3*slot .. 3*slot+2``). docs/derivation.md,
    "Unit normals".
    """
    e1 = x1 - x0
    e2 = x2 - x0
    c = np.empty(3)
    cross(e1, e2, c)
    norm = math.sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2])
    n = c / norm
    M = np.empty((3, 3))
    normalize_hessian_weight(mu, n, norm, M)
    mn = mu[0] * n[0] + mu[1] * n[1] + mu[2] * n[2]
    nu = (mu - mn * n) / norm
    dc = np.zeros((3, 9))
    add_skew(dc, 0, 3, e2, -1.0)
    add_skew(dc, 0, 6, e1, 1.0)
    add_skew(dc, 0, 0, e2, 1.0)
    add_skew(dc, 0, 0, e1, -1.0)
    # dc^T M dc
    Mdc = np.zeros((3, 9))
    for i in range(3):
        for k in range(9):
            s = 0.0
            for j in range(3):
                s += M[i, j] * dc[j, k]
            Mdc[i, k] = s
    local = np.zeros((9, 9))
    for a in range(9):
        for b in range(9):
            s = 0.0
            for i in range(3):
                s += dc[i, a] * Mdc[i, b]
            local[a, b] = s
    # nu . d^2 c: blocks (x1,x2) = -[nu]x, (x2,x1) = [nu]x, (x0,x1) = -[nu]x,
    # (x1,x0) = [nu]x, (x0,x2) = [nu]x, (x2,x0) = -[nu]x
    add_skew(local, 3, 6, nu, -1.0)
    add_skew(local, 6, 3, nu, 1.0)
    add_skew(local, 0, 3, nu, -1.0)
    add_skew(local, 3, 0, nu, 1.0)
    add_skew(local, 0, 6, nu, 1.0)
    add_skew(local, 6, 0, nu, -1.0)
    for p in range(3):
        sp = slots[p]
        for q in range(3):
            sq = slots[q]
            for i in range(3):
                for j in range(3):
                    H[3 * sp + i, 3 * sq + j] += local[3 * p + i, 3 * q + j]
