"""Bending energy of one element with light-induced spontaneous curvature.

Stencil (18 unknowns): ``x = [x_a, x_b, x_c, x_oa, x_ob, x_oc]`` as rows of a
``(6, 3)`` array, ``o_i`` the vertex across the edge opposite ``i`` (see
:mod:`photoshell_cli.mesh.topology`); unknown ``3*slot + j`` is coordinate
``j`` of stencil slot ``slot``. Rows of missing (boundary) neighbours are
ignored.

The model (MODEL.md, docs/derivation.md "Bending"):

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

import numpy as np

from .._numba import jit
from .geometry import add_normal_hessian, normalize_hessian_weight, unit_normal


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
def element_curvatures(x, interior, P, bbar, K0, Im, B, Ht):
    """Second fundamental form ``B`` and relative curvature ``Ht`` (both 2 x 2).

    Returns ``s = I m . n_f`` (0 without light).
    """
    nf = np.empty(3)
    dnf = np.empty((3, 9))
    unit_normal(x[0], x[1], x[2], nf, dnf)
    nt = np.empty((3, 3))
    ng = np.empty(3)
    dng = np.empty((3, 9))
    for k in range(3):
        if interior[k]:
            p = (k + 1) % 3
            q = (k + 2) % 3
            unit_normal(x[q], x[p], x[3 + k], ng, dng)
            s = nf + ng
            sn = math.sqrt(s[0] * s[0] + s[1] * s[1] + s[2] * s[2])
            for i in range(3):
                nt[k, i] = s[i] / sn
        else:
            for i in range(3):
                nt[k, i] = nf[i]
    e1 = x[1] - x[0]
    e2 = x[2] - x[0]
    B[0, 0] = 2.0 * np.dot(e1, nt[1] - nt[0])
    B[1, 1] = 2.0 * np.dot(e2, nt[2] - nt[0])
    B[0, 1] = -np.dot(e1 + e2, nt[0])
    B[1, 0] = B[0, 1]
    Bt = B.copy()
    if bbar is not None:
        Bt -= bbar
    light = 0.0
    if Im is not None:
        light = Im[0] * nf[0] + Im[1] * nf[1] + Im[2] * nf[2]
    for i in range(2):
        for j in range(2):
            Ht[i, j] = P[i, 0] * Bt[0, j] + P[i, 1] * Bt[1, j] + light * K0[i, j]
    return light


@jit
def bending_element(x, interior, P, bbar, K0, c1, c2, Im, order, g, H):
    """Bending density ``W`` of one element; its gradient and Hessian.

    ``x`` (6, 3) stencil positions; ``interior`` (3,) flags of the edges
    opposite a, b, c; ``P`` = abar^-1, ``bbar`` (2, 2) or None, ``K0`` (2, 2)
    unit spontaneous curvature in the reference frame, ``c1 = Y nu / (2 (1 -
    nu^2))``, ``c2 = Y / (2 (1 + nu))``, ``Im`` = intensity * m (3,) or None.
    ``order`` 0: value only; 1: also ``g`` (18,); 2: also ``H`` (18, 18).
    ``g`` and ``H`` are overwritten (not scaled by area or thickness).
    """
    xa = x[0]
    xb = x[1]
    xc = x[2]
    e1 = xb - xa
    e2 = xc - xa
    nf = np.empty(3)
    dnf = np.empty((3, 9))
    unit_normal(xa, xb, xc, nf, dnf)
    nt = np.empty((3, 3))
    ds = np.zeros((3, 3, 18))   # d s_k / dx (interior edges) or d n_f / dx (boundary)
    dnt = np.zeros((3, 3, 18))  # d nt_k / dx
    snorm = np.zeros(3)
    ng = np.empty(3)
    dng = np.empty((3, 9))
    for k in range(3):
        for i in range(3):
            for c in range(9):
                ds[k, i, c] = dnf[i, c]
        if interior[k]:
            p = (k + 1) % 3
            q = (k + 2) % 3
            unit_normal(x[q], x[p], x[3 + k], ng, dng)
            s = nf + ng
            sn = math.sqrt(s[0] * s[0] + s[1] * s[1] + s[2] * s[2])
            snorm[k] = sn
            for i in range(3):
                nt[k, i] = s[i] / sn
            if order >= 1:
                slots = (q, p, 3 + k)
                for m in range(3):
                    sl = slots[m]
                    for i in range(3):
                        for j in range(3):
                            ds[k, i, 3 * sl + j] += dng[i, 3 * m + j]
                for i in range(3):
                    for c in range(18):
                        acc = 0.0
                        for j in range(3):
                            dv = ((1.0 if i == j else 0.0) - nt[k, i] * nt[k, j]) / sn
                            acc += dv * ds[k, j, c]
                        dnt[k, i, c] = acc
        else:
            for i in range(3):
                nt[k, i] = nf[i]
            if order >= 1:
                for i in range(3):
                    for c in range(9):
                        dnt[k, i, c] = dnf[i, c]

    B = np.empty((2, 2))
    B[0, 0] = 2.0 * np.dot(e1, nt[1] - nt[0])
    B[1, 1] = 2.0 * np.dot(e2, nt[2] - nt[0])
    B[0, 1] = -np.dot(e1 + e2, nt[0])
    B[1, 0] = B[0, 1]
    if bbar is not None:
        B -= bbar
    light = 0.0
    if Im is not None:
        light = Im[0] * nf[0] + Im[1] * nf[1] + Im[2] * nf[2]
    Ht = np.empty((2, 2))
    for i in range(2):
        for j in range(2):
            Ht[i, j] = P[i, 0] * B[0, j] + P[i, 1] * B[1, j] + light * K0[i, j]
    W = bending_density(Ht, c1, c2)
    if order == 0:
        return W

    # dW/dz and Q = d^2 W / dz^2
    nz = 4 if Im is not None else 3
    T = np.empty((4, 2, 2))
    curvature_basis(P, K0, T)
    trH = Ht[0, 0] + Ht[1, 1]
    w = np.zeros(4)
    trT = np.empty(4)
    for m in range(4):
        trT[m] = T[m, 0, 0] + T[m, 1, 1]
    for m in range(nz):
        tHT = 0.0
        for i in range(2):
            for j in range(2):
                tHT += Ht[i, j] * T[m, j, i]
        w[m] = 2.0 * c1 * trH * trT[m] + 2.0 * c2 * tHT

    # J = dz/dx (4, 18)
    J = np.zeros((4, 18))
    d_ba = nt[1] - nt[0]
    d_ca = nt[2] - nt[0]
    e12 = e1 + e2
    for i in range(3):
        # b11 = 2 e1.(nt_b - nt_a); e1 = x_b - x_a
        J[0, 3 + i] += 2.0 * d_ba[i]
        J[0, i] -= 2.0 * d_ba[i]
        # b22 = 2 e2.(nt_c - nt_a); e2 = x_c - x_a
        J[2, 6 + i] += 2.0 * d_ca[i]
        J[2, i] -= 2.0 * d_ca[i]
        # b12 = -(e1 + e2).nt_a
        J[1, 3 + i] -= nt[0, i]
        J[1, 6 + i] -= nt[0, i]
        J[1, i] += 2.0 * nt[0, i]
    for c in range(18):
        a0 = 0.0
        a2 = 0.0
        a1 = 0.0
        for i in range(3):
            a0 += e1[i] * (dnt[1, i, c] - dnt[0, i, c])
            a2 += e2[i] * (dnt[2, i, c] - dnt[0, i, c])
            a1 += e12[i] * dnt[0, i, c]
        J[0, c] += 2.0 * a0
        J[2, c] += 2.0 * a2
        J[1, c] -= a1
    if Im is not None:
        for c in range(9):
            J[3, c] = Im[0] * dnf[0, c] + Im[1] * dnf[1, c] + Im[2] * dnf[2, c]

    for c in range(18):
        acc = 0.0
        for m in range(nz):
            acc += w[m] * J[m, c]
        g[c] = acc
    if order == 1:
        return W

    # J^T Q J
    Q = np.empty((4, 4))
    for m in range(4):
        for n in range(4):
            tTT = 0.0
            for i in range(2):
                for j in range(2):
                    tTT += T[m, i, j] * T[n, j, i]
            Q[m, n] = 2.0 * c1 * trT[m] * trT[n] + 2.0 * c2 * tTT
    QJ = np.zeros((4, 18))
    for m in range(nz):
        for c in range(18):
            acc = 0.0
            for n in range(nz):
                acc += Q[m, n] * J[n, c]
            QJ[m, c] = acc
    for a in range(18):
        for b in range(18):
            acc = 0.0
            for m in range(nz):
                acc += J[m, a] * QJ[m, b]
            H[a, b] = acc

    # cross terms e <-> nt: X = de1^T R1 + de2^T R2, H += X + X^T
    for i in range(3):
        for c in range(18):
            r1 = 2.0 * w[0] * (dnt[1, i, c] - dnt[0, i, c]) - w[1] * dnt[0, i, c]
            r2 = 2.0 * w[2] * (dnt[2, i, c] - dnt[0, i, c]) - w[1] * dnt[0, i, c]
            H[3 + i, c] += r1
            H[i, c] -= r1 + r2
            H[6 + i, c] += r2
            H[c, 3 + i] += r1
            H[c, i] -= r1 + r2
            H[c, 6 + i] += r2

    # second derivatives of the edge normals, weighted by lambda_k
    lam = np.empty((3, 3))
    for i in range(3):
        lam[0, i] = -2.0 * w[0] * e1[i] - 2.0 * w[2] * e2[i] - w[1] * e12[i]
        lam[1, i] = 2.0 * w[0] * e1[i]
        lam[2, i] = 2.0 * w[2] * e2[i]
    mu_f = np.zeros(3)
    if Im is not None:
        for i in range(3):
            mu_f[i] += w[3] * Im[i]
    M = np.empty((3, 3))
    Mds = np.empty((3, 18))
    mu_g = np.empty(3)
    for k in range(3):
        if interior[k]:
            normalize_hessian_weight(lam[k], nt[k], snorm[k], M)
            for i in range(3):
                for c in range(18):
                    acc = 0.0
                    for j in range(3):
                        acc += M[i, j] * ds[k, j, c]
                    Mds[i, c] = acc
            for a in range(18):
                for b in range(18):
                    acc = 0.0
                    for i in range(3):
                        acc += ds[k, i, a] * Mds[i, b]
                    H[a, b] += acc
            lv = lam[k, 0] * nt[k, 0] + lam[k, 1] * nt[k, 1] + lam[k, 2] * nt[k, 2]
            for i in range(3):
                mu_g[i] = (lam[k, i] - lv * nt[k, i]) / snorm[k]
                mu_f[i] += mu_g[i]
            p = (k + 1) % 3
            q = (k + 2) % 3
            add_normal_hessian(x[q], x[p], x[3 + k], mu_g, H, (q, p, 3 + k))
        else:
            for i in range(3):
                mu_f[i] += lam[k, i]
    add_normal_hessian(xa, xb, xc, mu_f, H, (0, 1, 2))
    return W
