"""Geometric building blocks with exact first and second derivatives.

Everything here is a small numba function on fixed-size arrays that writes
into caller-provided scratch (no allocation per element). The derivation of
each formula is in ``docs/report/derivation.md`` (section "Unit normals").

Conventions: a triangle ``(x0, x1, x2)`` has ``e1 = x1 - x0``, ``e2 = x2 - x0``
and unnormalised normal ``c = e1 x e2``; its unknowns are ordered
``[x0 (3), x1 (3), x2 (3)]``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .._numba import jit


class NormalWork(NamedTuple):
    """Scratch of the unit-normal routines."""

    dc: np.ndarray     # (3, 9) dc/dx
    M: np.ndarray      # (3, 3)
    Mdc: np.ndarray    # (3, 9)
    local: np.ndarray  # (9, 9)
    nu: np.ndarray     # (3,)


@jit
def normal_work():
    return NormalWork(np.zeros((3, 9)), np.zeros((3, 3)), np.zeros((3, 9)), np.zeros((9, 9)), np.zeros(3))


@jit
def add_skew(M, r0, c0, v0, v1, v2, scale):
    """``M[r0:r0+3, c0:c0+3] += scale * [v]_x`` (the cross-product matrix of v)."""
    M[r0 + 0, c0 + 1] -= scale * v2
    M[r0 + 0, c0 + 2] += scale * v1
    M[r0 + 1, c0 + 0] += scale * v2
    M[r0 + 1, c0 + 2] -= scale * v0
    M[r0 + 2, c0 + 0] -= scale * v1
    M[r0 + 2, c0 + 1] += scale * v0


@jit
def edge_vectors(x0, x1, x2):
    """``e1 = x1 - x0`` and ``e2 = x2 - x0`` as six scalars."""
    return (x1[0] - x0[0], x1[1] - x0[1], x1[2] - x0[2],
            x2[0] - x0[0], x2[1] - x0[1], x2[2] - x0[2])


@jit
def _cross_jacobian(x0, x1, x2, dc):
    """``dc = d(e1 x e2)/dx`` (3, 9): dc/dx1 = -[e2]x, dc/dx2 = [e1]x, dc/dx0 = [e2]x - [e1]x."""
    a0, a1, a2, b0, b1, b2 = edge_vectors(x0, x1, x2)
    dc[:] = 0.0
    add_skew(dc, 0, 3, b0, b1, b2, -1.0)
    add_skew(dc, 0, 6, a0, a1, a2, 1.0)
    add_skew(dc, 0, 0, b0 - a0, b1 - a1, b2 - a2, 1.0)


@jit
def unit_normal(x0, x1, x2, n, dn, with_jacobian, work):
    """Unit normal of triangle ``(x0, x1, x2)``; with ``with_jacobian`` also its Jacobian.

    Writes ``n`` (3,) and ``dn`` (3, 9), ``dn[i, 3*v + j] = d n_i / d (x_v)_j``;
    returns ``|c|`` (twice the triangle's area).
    """
    a0, a1, a2, b0, b1, b2 = edge_vectors(x0, x1, x2)
    c0 = a1 * b2 - a2 * b1
    c1 = a2 * b0 - a0 * b2
    c2 = a0 * b1 - a1 * b0
    norm = math.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
    n[0] = c0 / norm
    n[1] = c1 / norm
    n[2] = c2 / norm
    if not with_jacobian:
        return norm
    dc = work.dc
    _cross_jacobian(x0, x1, x2, dc)
    # dn = (I - n n^T) / |c| . dc
    for k in range(9):
        nd = n[0] * dc[0, k] + n[1] * dc[1, k] + n[2] * dc[2, k]
        for i in range(3):
            dn[i, k] = (dc[i, k] - n[i] * nd) / norm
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
def add_normal_hessian(x0, x1, x2, mu, H, s0, s1, s2, work):
    """``H += mu . d^2 n / dx^2`` for the unit normal of ``(x0, x1, x2)``.

    ``H`` is a square matrix over a stencil; ``s0, s1, s2`` are the stencil
    slots of ``x0, x1, x2`` (unknowns ``3*slot .. 3*slot+2``).
    """
    n = work.nu  # holds the normal
    norm = unit_normal(x0, x1, x2, n, work.Mdc, False, work)
    M = work.M
    normalize_hessian_weight(mu, n, norm, M)
    mn = mu[0] * n[0] + mu[1] * n[1] + mu[2] * n[2]
    v0 = (mu[0] - mn * n[0]) / norm
    v1 = (mu[1] - mn * n[1]) / norm
    v2 = (mu[2] - mn * n[2]) / norm
    dc = work.dc
    _cross_jacobian(x0, x1, x2, dc)
    Mdc = work.Mdc
    for i in range(3):
        for k in range(9):
            Mdc[i, k] = M[i, 0] * dc[0, k] + M[i, 1] * dc[1, k] + M[i, 2] * dc[2, k]
    local = work.local
    for a in range(9):
        for b in range(a, 9):
            val = dc[0, a] * Mdc[0, b] + dc[1, a] * Mdc[1, b] + dc[2, a] * Mdc[2, b]
            local[a, b] = val
            local[b, a] = val
    # nu . d^2 c: blocks (x1,x2) = -[nu]x, (x2,x1) = [nu]x, (x0,x1) = -[nu]x,
    # (x1,x0) = [nu]x, (x0,x2) = [nu]x, (x2,x0) = -[nu]x
    add_skew(local, 3, 6, v0, v1, v2, -1.0)
    add_skew(local, 6, 3, v0, v1, v2, 1.0)
    add_skew(local, 0, 3, v0, v1, v2, -1.0)
    add_skew(local, 3, 0, v0, v1, v2, 1.0)
    add_skew(local, 0, 6, v0, v1, v2, 1.0)
    add_skew(local, 6, 0, v0, v1, v2, -1.0)
    for p in range(3):
        sp = s0 if p == 0 else (s1 if p == 1 else s2)
        for q in range(3):
            sq = s0 if q == 0 else (s1 if q == 1 else s2)
            for i in range(3):
                for j in range(3):
                    H[3 * sp + i, 3 * sq + j] += local[3 * p + i, 3 * q + j]
