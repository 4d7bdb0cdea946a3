"""Bending energy of one element with light-induced spontaneous curvature.

Stencil (18 unknowns): ``x = [x_a, x_b, x_c, x_oa, x_ob, x_oc]`` as rows of a
``(6, 3)`` array, ``o_i`` the vertex across the edge opposite ``i`` (see
:mod:`photoshell_cli.mesh.topology`); unknown ``3*slot + j`` is coordinate
``j`` of stencil slot ``slot``. Rows of missing (boundary) neighbours are
ignored.

The model (docs/guide/model.md, "The energy"; derived in docs/report/derivation.md, "Bending"):

    b11 = 2 e1.(nt_b - nt_a),  b22 = 2 e2.(nt_c - nt_a),  b12 = -(e1 + e2).nt_a
    Ht  = P (b - bbar) + s K0,  s = I (m . n_f),  P = abar^-1
    W   = c1 tr(Ht)^2 + c2 tr(Ht Ht)

(``b12`` is the paper's ``2 e1.(nt_c - nt_a)`` written with the identities
``e1.nt_c = 0`` and ``e1.nt_a = e2.nt_a``, exact because every edge normal is
orthogonal to its edge.) ``W`` is quadratic in ``z = (b11, b12, b22, s)``, so
the Hessian is ``J^T Q J + sum_m (dW/dz_m) d^2 z_m``; the second term is
assembled by pushing weights back to each unit normal (a second-order adjoint)
instead of forming third-order tensors.

``bbar`` (reference curvature) and ``Im`` (``I m``, the light) may be ``None``:
numba then compiles a specialisation with those terms pruned.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .._numba import jit
from .geometry import NormalWork, add_normal_hessian, normal_work, normalize_hessian_weight, unit_normal


class BendWork(NamedTuple):
    """Scratch of :func:`bending_element`, allocated once per assembly."""

    normal: NormalWork
    nf: np.ndarray     # (3,) face normal
    dnf: np.ndarray    # (3, 9)
    nt: np.ndarray     # (3, 3) edge normals
    ds: np.ndarray     # (3, 3, 18) d(n_f + n_g)/dx per edge
    dnt: np.ndarray    # (3, 3, 18) d nt / dx per edge
    snorm: np.ndarray  # (3,) |n_f + n_g|
    ng: np.ndarray     # (3,)
    dng: np.ndarray    # (3, 9)
    B: np.ndarray      # (2, 2)
    Ht: np.ndarray     # (2, 2)
    T: np.ndarray      # (4, 2, 2)
    w: np.ndarray      # (4,)
    trT: np.ndarray    # (4,)
    J: np.ndarray      # (4, 18)
    Q: np.ndarray      # (4, 4)
    QJ: np.ndarray     # (4, 18)
    adjoint: np.ndarray    # (3, 3)
    mu_f: np.ndarray   # (3,)
    mu_g: np.ndarray   # (3,)
    M: np.ndarray      # (3, 3)
    Mds: np.ndarray    # (3, 18)
    cols: np.ndarray   # (3, 12) int64: unknowns an edge normal depends on


@jit
def bending_work():
    cols = np.empty((3, 12), dtype=np.int64)
    for k in range(3):
        for c in range(9):
            cols[k, c] = c
        for j in range(3):
            cols[k, 9 + j] = 3 * (3 + k) + j
    return BendWork(normal_work(), np.zeros(3), np.zeros((3, 9)), np.zeros((3, 3)), np.zeros((3, 3, 18)),
                    np.zeros((3, 3, 18)), np.zeros(3), np.zeros(3), np.zeros((3, 9)), np.zeros((2, 2)),
                    np.zeros((2, 2)), np.zeros((4, 2, 2)), np.zeros(4), np.zeros(4), np.zeros((4, 18)),
                    np.zeros((4, 4)), np.zeros((4, 18)), np.zeros((3, 3)), np.zeros(3), np.zeros(3),
                    np.zeros((3, 3)), np.zeros((3, 18)), cols)


@jit
def curvature_basis(P, K0, T):
    """Fill ``T`` (4, 2, 2) with ``dHt/dz_m``: ``P E11``, ``P (E12 + E21)``, ``P E22``, ``K0``."""
    T[:] = 0.0
    T[0, 0, 0] = P[0, 0]
    T[0, 1, 0] = P[1, 0]
    T[1, 0, 0] = P[0, 1]
    T[1, 0, 1] = P[0, 0]
    T[1, 1, 0] = P[1, 1]
    T[1, 1, 1] = P[1, 0]
    T[2, 0, 1] = P[0, 1]
    T[2, 1, 1] = P[1, 1]
    T[3] = K0


@jit
def bending_density(Ht, c1, c2):
    """``W(Ht) = c1 tr(Ht)^2 + c2 tr(Ht Ht)``."""
    tr = Ht[0, 0] + Ht[1, 1]
    tr2 = Ht[0, 0] * Ht[0, 0] + 2.0 * Ht[0, 1] * Ht[1, 0] + Ht[1, 1] * Ht[1, 1]
    return c1 * tr * tr + c2 * tr2


@jit
def _edge_normals(x, interior, order, wk):
    """Face normal, edge normals and (order >= 1) their Jacobians into ``wk``."""
    nf = wk.nf
    dnf = wk.dnf
    unit_normal(x[0], x[1], x[2], nf, dnf, order >= 1, wk.normal)
    nt = wk.nt
    ds = wk.ds
    dnt = wk.dnt
    ng = wk.ng
    dng = wk.dng
    for k in range(3):
        if interior[k]:
            p = (k + 1) % 3
            q = (k + 2) % 3
            unit_normal(x[q], x[p], x[3 + k], ng, dng, order >= 1, wk.normal)
            s0 = nf[0] + ng[0]
            s1 = nf[1] + ng[1]
            s2 = nf[2] + ng[2]
            sn = math.sqrt(s0 * s0 + s1 * s1 + s2 * s2)
            wk.snorm[k] = sn
            nt[k, 0] = s0 / sn
            nt[k, 1] = s1 / sn
            nt[k, 2] = s2 / sn
            if order >= 1:
                dsk = ds[k]
                dsk[:] = 0.0
                for i in range(3):
                    for c in range(9):
                        dsk[i, c] = dnf[i, c]
                for m in range(3):
                    sl = q if m == 0 else (p if m == 1 else 3 + k)
                    for i in range(3):
                        for j in range(3):
                            dsk[i, 3 * sl + j] += dng[i, 3 * m + j]
                for cc in range(12):
                    c = wk.cols[k, cc]
                    vd = nt[k, 0] * dsk[0, c] + nt[k, 1] * dsk[1, c] + nt[k, 2] * dsk[2, c]
                    for i in range(3):
                        dnt[k, i, c] = (dsk[i, c] - nt[k, i] * vd) / sn
                for c in range(9, 18):
                    if c < 9 + 3 * k or c >= 12 + 3 * k:
                        for i in range(3):
                            dnt[k, i, c] = 0.0
        else:
            for i in range(3):
                nt[k, i] = nf[i]
            if order >= 1:
                for i in range(3):
                    for c in range(9):
                        dnt[k, i, c] = dnf[i, c]
                    for c in range(9, 18):
                        dnt[k, i, c] = 0.0


@jit
def curvature_from_normals(x, nt, nf, P, bbar, K0, Im, B, Ht):
    """``B`` (second fundamental form, from the edge normals ``nt`` (3, 3)) and ``Ht`` of the
    element ``x``; returns ``s = I m . n_f`` (0 without light). Shared by both schemes."""
    b11 = 0.0
    b22 = 0.0
    b12 = 0.0
    for i in range(3):
        e1 = x[1, i] - x[0, i]
        e2 = x[2, i] - x[0, i]
        b11 += 2.0 * e1 * (nt[1, i] - nt[0, i])
        b22 += 2.0 * e2 * (nt[2, i] - nt[0, i])
        b12 -= (e1 + e2) * nt[0, i]
    B[0, 0] = b11
    B[1, 1] = b22
    B[0, 1] = b12
    B[1, 0] = b12
    d00 = b11
    d11 = b22
    d01 = b12
    if bbar is not None:
        d00 -= bbar[0, 0]
        d11 -= bbar[1, 1]
        d01 -= bbar[0, 1]
    light = 0.0
    if Im is not None:
        light = Im[0] * nf[0] + Im[1] * nf[1] + Im[2] * nf[2]
    for i in range(2):
        Ht[i, 0] = P[i, 0] * d00 + P[i, 1] * d01 + light * K0[i, 0]
        Ht[i, 1] = P[i, 0] * d01 + P[i, 1] * d11 + light * K0[i, 1]
    return light


@jit
def _curvature(x, P, bbar, K0, Im, wk):
    """``B`` and ``Ht`` into ``wk`` from its normals; returns ``s``."""
    return curvature_from_normals(x, wk.nt, wk.nf, P, bbar, K0, Im, wk.B, wk.Ht)


@jit
def curvature_gradient(x, nt, dnt, dnf, P, K0, Im, c1, c2, Ht, T, w, trT, J, g, n, frozen):
    """The first derivatives shared by both schemes, over ``n`` element unknowns: the
    weights ``w = dW/dz`` (z = b11, b12, b22, s), ``J = dz/dx`` (4, n) from the edge
    normals' Jacobians ``dnt`` (3, 3, n) and the face normal's ``dnf`` (3, >= 9), and the
    gradient ``g`` (n,); ``frozen``: the force at fixed ``s`` (the light's curvature a
    state: ``g = sum_{m < 3} w_m J_m``, no torque ``w_s J_s``). Returns the number of z
    components in use (3 or 4)."""
    nz = 4 if Im is not None else 3
    curvature_basis(P, K0, T)
    trH = Ht[0, 0] + Ht[1, 1]
    for m in range(4):
        trT[m] = T[m, 0, 0] + T[m, 1, 1]
        w[m] = 0.0
    for m in range(nz):
        tHT = Ht[0, 0] * T[m, 0, 0] + Ht[0, 1] * T[m, 1, 0] + Ht[1, 0] * T[m, 0, 1] + Ht[1, 1] * T[m, 1, 1]
        w[m] = 2.0 * c1 * trH * trT[m] + 2.0 * c2 * tHT

    # J = dz/dx (4, n)
    J[:] = 0.0
    for i in range(3):
        d_ba = nt[1, i] - nt[0, i]
        d_ca = nt[2, i] - nt[0, i]
        # b11 = 2 e1.(nt_b - nt_a); e1 = x_b - x_a
        J[0, 3 + i] += 2.0 * d_ba
        J[0, i] -= 2.0 * d_ba
        # b22 = 2 e2.(nt_c - nt_a); e2 = x_c - x_a
        J[2, 6 + i] += 2.0 * d_ca
        J[2, i] -= 2.0 * d_ca
        # b12 = -(e1 + e2).nt_a
        J[1, 3 + i] -= nt[0, i]
        J[1, 6 + i] -= nt[0, i]
        J[1, i] += 2.0 * nt[0, i]
    for i in range(3):
        e1 = x[1, i] - x[0, i]
        e2 = x[2, i] - x[0, i]
        for c in range(n):
            J[0, c] += 2.0 * e1 * (dnt[1, i, c] - dnt[0, i, c])
            J[2, c] += 2.0 * e2 * (dnt[2, i, c] - dnt[0, i, c])
            J[1, c] -= (e1 + e2) * dnt[0, i, c]
    if Im is not None:
        for c in range(9):
            J[3, c] = Im[0] * dnf[0, c] + Im[1] * dnf[1, c] + Im[2] * dnf[2, c]

    nf = 3 if frozen else nz
    for c in range(n):
        acc = 0.0
        for m in range(nf):
            acc += w[m] * J[m, c]
        g[c] = acc
    return nz


@jit
def spontaneous_curvature_derivative(Ht, T, trT, J, s, dK, c1, c2, n, frozen, dg):
    """``dg`` (n,): the derivative of the gradient ``g`` of :func:`curvature_gradient` (left
    in ``Ht``, ``T``, ``trT``, ``J`` by a call with light) by the element's unit spontaneous
    curvature ``K0`` along ``dK`` (2, 2), at the unknowns held (a mixed second derivative,
    for the adjoint of a design; the derivation is this docstring).

    ``K0`` enters twice: ``Ht = P (b - bbar) + s K0`` moves by ``s dK`` and the basis
    ``T_3 = dHt/ds = K0`` by ``dK``; ``J = dz/dx`` does not move. So the weights move by
    ``dw_m = 2 c1 tr(s dK) tr(T_m) + 2 c2 (s dK) : T_m^T``, and ``w_3`` also by
    ``2 c1 tr(Ht) tr(dK) + 2 c2 Ht : dK^T``; ``dg = sum_m dw_m J_m`` over ``m < 4`` (``m < 3``
    when ``frozen``: the state coupling's force, which has no ``w_3 J_3``). Exact: ``g`` is
    affine in ``w`` and ``w`` is bilinear in ``(Ht, T)``."""
    d00 = s * dK[0, 0]
    d01 = s * dK[0, 1]
    d10 = s * dK[1, 0]
    d11 = s * dK[1, 1]
    trd = d00 + d11
    nr = 3 if frozen else 4
    for c in range(n):
        dg[c] = 0.0
    for m in range(nr):
        dw = 2.0 * c1 * trd * trT[m] + 2.0 * c2 * (d00 * T[m, 0, 0] + d01 * T[m, 1, 0] + d10 * T[m, 0, 1]
                                                   + d11 * T[m, 1, 1])
        if m == 3:
            trH = Ht[0, 0] + Ht[1, 1]
            dw += 2.0 * c1 * trH * (dK[0, 0] + dK[1, 1]) + 2.0 * c2 * (
                Ht[0, 0] * dK[0, 0] + Ht[0, 1] * dK[1, 0] + Ht[1, 0] * dK[0, 1] + Ht[1, 1] * dK[1, 1])
        for c in range(n):
            dg[c] += dw * J[m, c]


@jit
def curvature_hessian(x, dnt, c1, c2, T, trT, w, J, Q, QJ, nz, H, n, adjoint, frozen):
    """The second derivatives shared by both schemes, over ``n`` element unknowns:
    ``H = J^T Q J`` plus the cross terms between the edge vectors and the edge normals
    (``b`` is bilinear in them); and the adjoint weights ``adjoint[k] = dW/d nt_k`` (3, 3)
    that each scheme pushes through its normals' second derivatives. ``frozen``: the
    Jacobian of the force at fixed ``s`` with ``s`` then following the state, row ``a``
    of ``J^T Q J`` summed over ``b``'s components only (``m < 3``; the columns keep ``s``'s
    dependence on ``x``): not symmetric."""
    for m in range(4):
        for k in range(4):
            tTT = T[m, 0, 0] * T[k, 0, 0] + T[m, 0, 1] * T[k, 1, 0] + T[m, 1, 0] * T[k, 0, 1] \
                + T[m, 1, 1] * T[k, 1, 1]
            Q[m, k] = 2.0 * c1 * trT[m] * trT[k] + 2.0 * c2 * tTT
    for m in range(nz):
        for c in range(n):
            acc = 0.0
            for k in range(nz):
                acc += Q[m, k] * J[k, c]
            QJ[m, c] = acc
    # rows over b's components only when frozen (then every entry: not symmetric), else the
    # upper triangle mirrored
    nr = (3 if nz > 3 else nz) if frozen else nz
    for a in range(n):
        for b in range(0 if frozen else a, n):
            acc = 0.0
            for m in range(nr):
                acc += J[m, a] * QJ[m, b]
            H[a, b] = acc
            if not frozen:
                H[b, a] = acc

    # cross terms e <-> nt: X = de1^T R1 + de2^T R2, H += X + X^T
    for i in range(3):
        for c in range(n):
            r1 = 2.0 * w[0] * (dnt[1, i, c] - dnt[0, i, c]) - w[1] * dnt[0, i, c]
            r2 = 2.0 * w[2] * (dnt[2, i, c] - dnt[0, i, c]) - w[1] * dnt[0, i, c]
            H[3 + i, c] += r1
            H[i, c] -= r1 + r2
            H[6 + i, c] += r2
            H[c, 3 + i] += r1
            H[c, i] -= r1 + r2
            H[c, 6 + i] += r2

    for i in range(3):
        e1 = x[1, i] - x[0, i]
        e2 = x[2, i] - x[0, i]
        adjoint[0, i] = -2.0 * w[0] * e1 - 2.0 * w[2] * e2 - w[1] * (e1 + e2)
        adjoint[1, i] = 2.0 * w[0] * e1
        adjoint[2, i] = 2.0 * w[2] * e2


@jit
def element_curvatures(x, interior, P, bbar, K0, Im, wk):
    """Second fundamental form ``wk.B`` and relative curvature ``wk.Ht``; returns ``s = I m . n_f``."""
    _edge_normals(x, interior, 0, wk)
    return _curvature(x, P, bbar, K0, Im, wk)


@jit
def bending_element(x, interior, P, bbar, K0, c1, c2, Im, order, g, H, wk, frozen=False):
    """Bending density ``W`` of one element; its gradient and Hessian.

    ``x`` (6, 3) stencil positions; ``interior`` (3,) flags of the edges
    opposite a, b, c; ``P`` = abar^-1, ``bbar`` (2, 2) or None, ``K0`` (2, 2)
    unit spontaneous curvature in the reference frame, ``c1 = Y nu / (2 (1 -
    nu^2))``, ``c2 = Y / (2 (1 + nu))``, ``Im`` = intensity * m (3,) or None.
    ``order`` 0: value only; 1: also ``g`` (18,); 2: also ``H`` (18, 18).
    ``g`` and ``H`` are overwritten (not scaled by area or thickness); ``wk``
    is the scratch from :func:`bending_work`. ``frozen``: ``g`` is the force at fixed
    ``s`` and ``H`` its Jacobian with ``s = I m . n_f`` following the state (the state
    coupling, docs/guide/coupling.md; not symmetric).
    """
    _edge_normals(x, interior, order, wk)
    _curvature(x, P, bbar, K0, Im, wk)
    Ht = wk.Ht
    W = bending_density(Ht, c1, c2)
    if order == 0:
        return W
    nt = wk.nt
    dnt = wk.dnt
    ds = wk.ds
    w = wk.w
    nz = curvature_gradient(x, nt, dnt, wk.dnf, P, K0, Im, c1, c2, Ht, wk.T, w, wk.trT, wk.J, g, 18, frozen)
    if order == 1:
        return W
    adjoint = wk.adjoint
    curvature_hessian(x, dnt, c1, c2, wk.T, wk.trT, w, wk.J, wk.Q, wk.QJ, nz, H, 18, adjoint, frozen)

    # second derivatives of the edge normals, weighted by the adjoint weights
    mu_f = wk.mu_f
    mu_g = wk.mu_g
    for i in range(3):
        mu_f[i] = w[3] * Im[i] if Im is not None and not frozen else 0.0  # s's second derivative
    M = wk.M
    Mds = wk.Mds
    cols = wk.cols
    for k in range(3):
        if interior[k]:
            normalize_hessian_weight(adjoint[k], nt[k], wk.snorm[k], M)
            dsk = ds[k]
            for i in range(3):
                for cc in range(12):
                    c = cols[k, cc]
                    Mds[i, c] = M[i, 0] * dsk[0, c] + M[i, 1] * dsk[1, c] + M[i, 2] * dsk[2, c]
            for aa in range(12):
                a = cols[k, aa]
                for bb in range(aa, 12):
                    b = cols[k, bb]
                    val = dsk[0, a] * Mds[0, b] + dsk[1, a] * Mds[1, b] + dsk[2, a] * Mds[2, b]
                    H[a, b] += val
                    if b != a:
                        H[b, a] += val
            lv = adjoint[k, 0] * nt[k, 0] + adjoint[k, 1] * nt[k, 1] + adjoint[k, 2] * nt[k, 2]
            for i in range(3):
                mu_g[i] = (adjoint[k, i] - lv * nt[k, i]) / wk.snorm[k]
                mu_f[i] += mu_g[i]
            p = (k + 1) % 3
            q = (k + 2) % 3
            add_normal_hessian(x[q], x[p], x[3 + k], mu_g, H, q, p, 3 + k, wk.normal)
        else:
            for i in range(3):
                mu_f[i] += adjoint[k, i]
    add_normal_hessian(x[0], x[1], x[2], mu_f, H, 0, 1, 2, wk.normal)
    return W
