"""Mid-edge *angle* bending of one element: the consistent alternative to the
paper's mid-edge average (``model.bending = "midedge_angle"``).

Each edge carries one extra unknown, an angle ``theta_e``. The edge's normal is
the paper's bisector ``nb = (n_f + n_g)/|n_f + n_g|`` (``n_f`` on a boundary
edge) turned by ``theta_e`` about the edge's unit vector ``t_e`` (its global
orientation: from the lower vertex index to the higher):

    v_e = cos(theta_e) nb + sin(theta_e) (t_e x nb).

Each face uses it in the "tan" form, scaled to a unit component along its own
normal, ``nt = v_e / (v_e . n_f)``, so that ``nt = n_f + tan(alpha) m`` with
``alpha`` the angle between ``v_e`` and ``n_f`` and ``m`` the face's in-plane
edge normal. The second fundamental form is then the paper's formula with these
normals (``b11 = 2 e1.(nt_b - nt_a)`` ...): with the altitudes ``h_i`` it is
``b = -2 [[q0 + q1, q0], [q0, q0 + q2]]``, ``q_i = h_i tan(alpha_i)`` (Chen et
al. 2018, the "tan" formulation; Grinspun et al. 2006). Minimising over the
angles lets every face reach the curvature the surface asks of it, which the
average (theta = 0) cannot on an irregular mesh.

Unknowns of the element (21): the 18 of the paper's stencil
``x = [x_a, x_b, x_c, x_oa, x_ob, x_oc]`` (``3*slot + j``), then the angles of
the edges opposite a, b, c (18, 19, 20). ``sigma[k]`` is +1 when the face
runs along edge k (from its vertex ``(k+1)%3`` to ``(k+2)%3``) in the edge's
global direction, else -1; the kernel turns about ``sigma[k] t`` with the
face's own edge direction ``t``.

The energy is the paper's ``W = c1 tr(Ht)^2 + c2 tr(Ht Ht)``,
``Ht = P (b - bbar) + s K0``, ``s = I m . n_f``, as in
:mod:`photoshell_cli.kernels.bending`; the gradient and Hessian are exact
(docs/report/derivation.md, "Mid-edge angles").
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .._numba import jit
from .bending import bending_density, curvature_from_normals, curvature_gradient, curvature_hessian
from .geometry import NormalWork, add_normal_hessian, normal_work, normalize_hessian_weight, unit_normal

#: Unknowns of one element: 18 positions and 3 edge angles.
N_ELEMENT = 21
#: The first angle unknown of the element.
ANGLE0 = 18


class AngleWork(NamedTuple):
    """Scratch of :func:`angle_element`, allocated once per assembly."""

    normal: NormalWork
    nf: np.ndarray     # (3,)
    dnf: np.ndarray    # (3, 9)
    ng: np.ndarray     # (3,)
    dng: np.ndarray    # (3, 9)
    nb: np.ndarray     # (3, 3) bisectors
    dnb: np.ndarray    # (3, 3, 21)
    ds: np.ndarray     # (3, 3, 21) d(n_f + n_g)
    snorm: np.ndarray  # (3,)
    t: np.ndarray      # (3, 3) unit edge vectors (sigma applied)
    dt: np.ndarray     # (3, 3, 21)
    tlen: np.ndarray   # (3,)
    v: np.ndarray      # (3, 3) turned normals
    dv: np.ndarray     # (3, 3, 21)
    d: np.ndarray      # (3,) v . n_f
    nt: np.ndarray     # (3, 3)
    dnt: np.ndarray    # (3, 3, 21)
    Nf: np.ndarray     # (3, 21) dn_f over the element's unknowns
    B: np.ndarray      # (2, 2)
    Ht: np.ndarray     # (2, 2)
    T: np.ndarray      # (4, 2, 2)
    w: np.ndarray      # (4,)
    trT: np.ndarray    # (4,)
    J: np.ndarray      # (4, 21)
    Q: np.ndarray      # (4, 4)
    QJ: np.ndarray     # (4, 21)
    adjoint: np.ndarray  # (3, 3)
    mu_f: np.ndarray   # (3,)
    mu_g: np.ndarray   # (3,)
    M: np.ndarray      # (3, 3)


@jit
def angle_work():
    z = np.zeros
    return AngleWork(normal_work(), z(3), z((3, 9)), z(3), z((3, 9)), z((3, 3)), z((3, 3, 21)),
                     z((3, 3, 21)), z(3), z((3, 3)), z((3, 3, 21)), z(3), z((3, 3)), z((3, 3, 21)),
                     z(3), z((3, 3)), z((3, 3, 21)), z((3, 21)), z((2, 2)), z((2, 2)), z((4, 2, 2)),
                     z(4), z(4), z((4, 21)), z((4, 4)), z((4, 21)), z((3, 3)), z(3), z(3), z((3, 3)))


@jit
def _normals(x, theta, sigma, interior, order, wk):
    """Face normal, turned edge normals ``v``, tan-scaled ``nt`` and their Jacobians."""
    nf, dnf, Nf = wk.nf, wk.dnf, wk.Nf
    unit_normal(x[0], x[1], x[2], nf, dnf, order >= 1, wk.normal)
    if order >= 1:
        Nf[:] = 0.0
        for i in range(3):
            for c in range(9):
                Nf[i, c] = dnf[i, c]
    for k in range(3):
        p = (k + 1) % 3
        q = (k + 2) % 3
        nb = wk.nb[k]
        if interior[k]:
            unit_normal(x[q], x[p], x[3 + k], wk.ng, wk.dng, order >= 1, wk.normal)
            s0 = nf[0] + wk.ng[0]
            s1 = nf[1] + wk.ng[1]
            s2 = nf[2] + wk.ng[2]
            sn = math.sqrt(s0 * s0 + s1 * s1 + s2 * s2)
            wk.snorm[k] = sn
            nb[0] = s0 / sn
            nb[1] = s1 / sn
            nb[2] = s2 / sn
        else:
            for i in range(3):
                nb[i] = nf[i]
        y0 = sigma[k] * (x[q, 0] - x[p, 0])
        y1 = sigma[k] * (x[q, 1] - x[p, 1])
        y2 = sigma[k] * (x[q, 2] - x[p, 2])
        r = math.sqrt(y0 * y0 + y1 * y1 + y2 * y2)
        wk.tlen[k] = r
        t = wk.t[k]
        t[0] = y0 / r
        t[1] = y1 / r
        t[2] = y2 / r
        c = math.cos(theta[k])
        s = math.sin(theta[k])
        w0 = t[1] * nb[2] - t[2] * nb[1]
        w1 = t[2] * nb[0] - t[0] * nb[2]
        w2 = t[0] * nb[1] - t[1] * nb[0]
        v = wk.v[k]
        v[0] = c * nb[0] + s * w0
        v[1] = c * nb[1] + s * w1
        v[2] = c * nb[2] + s * w2
        d = v[0] * nf[0] + v[1] * nf[1] + v[2] * nf[2]
        wk.d[k] = d
        for i in range(3):
            wk.nt[k, i] = v[i] / d
        if order == 0:
            continue
        # d nb
        dnb = wk.dnb[k]
        dnb[:] = 0.0
        if interior[k]:
            ds = wk.ds[k]
            ds[:] = 0.0
            for i in range(3):
                for cc in range(9):
                    ds[i, cc] = dnf[i, cc]
            for m in range(3):
                sl = q if m == 0 else (p if m == 1 else 3 + k)
                for i in range(3):
                    for j in range(3):
                        ds[i, 3 * sl + j] += wk.dng[i, 3 * m + j]
            sn = wk.snorm[k]
            for cc in range(ANGLE0):
                vd = nb[0] * ds[0, cc] + nb[1] * ds[1, cc] + nb[2] * ds[2, cc]
                for i in range(3):
                    dnb[i, cc] = (ds[i, cc] - nb[i] * vd) / sn
        else:
            for i in range(3):
                for cc in range(9):
                    dnb[i, cc] = dnf[i, cc]
        # d t: (I - t t^T)/r dy, dy = sigma (dx_q - dx_p)
        dt = wk.dt[k]
        dt[:] = 0.0
        for i in range(3):
            for j in range(3):
                val = ((1.0 if i == j else 0.0) - t[i] * t[j]) / r * sigma[k]
                dt[i, 3 * q + j] = val
                dt[i, 3 * p + j] = -val
        # dv = c dnb + s (dt x nb + t x dnb) + (-s nb + c w) dtheta
        dv = wk.dv[k]
        for cc in range(N_ELEMENT):
            a0 = dnb[0, cc]
            a1 = dnb[1, cc]
            a2 = dnb[2, cc]
            b0 = dt[0, cc]
            b1 = dt[1, cc]
            b2 = dt[2, cc]
            dv[0, cc] = c * a0 + s * ((b1 * nb[2] - b2 * nb[1]) + (t[1] * a2 - t[2] * a1))
            dv[1, cc] = c * a1 + s * ((b2 * nb[0] - b0 * nb[2]) + (t[2] * a0 - t[0] * a2))
            dv[2, cc] = c * a2 + s * ((b0 * nb[1] - b1 * nb[0]) + (t[0] * a1 - t[1] * a0))
        dv[0, ANGLE0 + k] += -s * nb[0] + c * w0
        dv[1, ANGLE0 + k] += -s * nb[1] + c * w1
        dv[2, ANGLE0 + k] += -s * nb[2] + c * w2
        # dnt = (dv - nt dd) / d, dd = nf . dv + v . dnf
        dnt = wk.dnt[k]
        for cc in range(N_ELEMENT):
            dd = nf[0] * dv[0, cc] + nf[1] * dv[1, cc] + nf[2] * dv[2, cc]
            if cc < 9:
                dd += v[0] * dnf[0, cc] + v[1] * dnf[1, cc] + v[2] * dnf[2, cc]
            for i in range(3):
                dnt[i, cc] = (dv[i, cc] - wk.nt[k, i] * dd) / d


@jit
def _curvature(x, P, bbar, K0, Im, wk):
    """``B`` and ``Ht`` into ``wk`` from the tan-scaled normals; returns ``s = I m . n_f``."""
    return curvature_from_normals(x, wk.nt, wk.nf, P, bbar, K0, Im, wk.B, wk.Ht)


@jit
def angle_curvatures(x, theta, sigma, interior, P, bbar, K0, Im, wk):
    """Second fundamental form ``wk.B`` and relative curvature ``wk.Ht``; returns ``s``."""
    _normals(x, theta, sigma, interior, 0, wk)
    return _curvature(x, P, bbar, K0, Im, wk)


@jit
def _add_rows(H, Ra, M, Rb, scale, symmetric):
    """``H += scale * Ra^T M Rb`` (and its transpose when ``symmetric`` is False) for
    (3, 21) rows ``Ra``, ``Rb`` and a 3x3 ``M``."""
    for a in range(N_ELEMENT):
        m0 = Ra[0, a] * M[0, 0] + Ra[1, a] * M[1, 0] + Ra[2, a] * M[2, 0]
        m1 = Ra[0, a] * M[0, 1] + Ra[1, a] * M[1, 1] + Ra[2, a] * M[2, 1]
        m2 = Ra[0, a] * M[0, 2] + Ra[1, a] * M[1, 2] + Ra[2, a] * M[2, 2]
        if m0 == 0.0 and m1 == 0.0 and m2 == 0.0:
            continue
        for b in range(N_ELEMENT):
            val = scale * (m0 * Rb[0, b] + m1 * Rb[1, b] + m2 * Rb[2, b])
            H[a, b] += val
            if not symmetric:
                H[b, a] += val


@jit
def angle_element(x, theta, sigma, interior, P, bbar, K0, c1, c2, Im, order, g, H, wk, frozen=False):
    """Bending density ``W`` of one element under mid-edge angles; gradient ``g`` (21,)
    and Hessian ``H`` (21, 21) for ``order`` 1 and 2 (overwritten, not scaled by area
    or thickness). Arguments as :func:`photoshell_cli.kernels.bending.bending_element`,
    plus the three edge angles ``theta`` and orientations ``sigma`` (``frozen`` as there)."""
    _normals(x, theta, sigma, interior, order, wk)
    _curvature(x, P, bbar, K0, Im, wk)
    Ht = wk.Ht
    W = bending_density(Ht, c1, c2)
    if order == 0:
        return W
    dnt = wk.dnt
    w = wk.w
    nz = curvature_gradient(x, wk.nt, dnt, wk.Nf, P, K0, Im, c1, c2, Ht, wk.T, w, wk.trT, wk.J, g, N_ELEMENT,
                            frozen)
    if order == 1:
        return W
    adjoint = wk.adjoint
    curvature_hessian(x, dnt, c1, c2, wk.T, wk.trT, w, wk.J, wk.Q, wk.QJ, nz, H, N_ELEMENT, adjoint, frozen)

    # the adjoint weights on each nt_k through its second derivatives
    mu_f = wk.mu_f
    for i in range(3):
        mu_f[i] = w[3] * Im[i] if Im is not None and not frozen else 0.0  # s's second derivative
    for k in range(3):
        _add_tan_normal_hessian(x, sigma, interior, k, adjoint[k], H, wk)
    add_normal_hessian(x[0], x[1], x[2], mu_f, H, 0, 1, 2, wk.normal)
    return W


@jit
def _add_tan_normal_hessian(x, sigma, interior, k, a, H, wk):
    """``H += a . d^2 nt_k`` for ``nt_k = v_k / (v_k . n_f)``; the weights on the
    second derivatives of ``n_f`` go to ``wk.mu_f`` (added by the caller)."""
    nf, Nf = wk.nf, wk.Nf
    v = wk.v[k]
    d = wk.d[k]
    dv = wk.dv[k]
    nb = wk.nb[k]
    t = wk.t[k]
    M = wk.M
    F = (a[0] * v[0] + a[1] * v[1] + a[2] * v[2]) / d
    ap0 = a[0] - F * nf[0]
    ap1 = a[1] - F * nf[1]
    ap2 = a[2] - F * nf[2]
    inv_d2 = 1.0 / (d * d)
    # (v, v): -(n a'^T + a' n^T) / d^2
    M[0, 0] = -2.0 * nf[0] * ap0 * inv_d2
    M[1, 1] = -2.0 * nf[1] * ap1 * inv_d2
    M[2, 2] = -2.0 * nf[2] * ap2 * inv_d2
    M[0, 1] = M[1, 0] = -(nf[0] * ap1 + ap0 * nf[1]) * inv_d2
    M[0, 2] = M[2, 0] = -(nf[0] * ap2 + ap0 * nf[2]) * inv_d2
    M[1, 2] = M[2, 1] = -(nf[1] * ap2 + ap1 * nf[2]) * inv_d2
    _add_rows(H, dv, M, dv, 1.0, True)
    # (n, n): 2 F v v^T / d^2
    for i in range(3):
        for j in range(3):
            M[i, j] = 2.0 * F * v[i] * v[j] * inv_d2
    _add_rows(H, Nf, M, Nf, 1.0, True)
    # (v, n): -F I / d + (2 F n - a) v^T / d^2, and its transpose
    for i in range(3):
        u_i = 2.0 * F * nf[i] - a[i]
        for j in range(3):
            M[i, j] = u_i * v[j] * inv_d2 - (F / d if i == j else 0.0)
    _add_rows(H, dv, M, Nf, 1.0, False)
    # first-order weights: on v, alpha = (a - F n) / d; on n_f, -F v / d
    al0 = ap0 / d
    al1 = ap1 / d
    al2 = ap2 / d
    for i in range(3):
        wk.mu_f[i] -= F * v[i] / d
    # alpha . d^2 v, v = c nb + s (t x nb): second order in (nb, t, theta) ...
    th = ANGLE0 + k
    cth = v[0] * nb[0] + v[1] * nb[1] + v[2] * nb[2]  # = cos(theta): nb . (t x nb) = 0
    w0 = t[1] * nb[2] - t[2] * nb[1]
    w1 = t[2] * nb[0] - t[0] * nb[2]
    w2 = t[0] * nb[1] - t[1] * nb[0]
    sth = v[0] * w0 + v[1] * w1 + v[2] * w2          # = sin(theta)
    dnb = wk.dnb[k]
    dt = wk.dt[k]
    # (nb, t): s [alpha]x, plus its transpose
    M[:] = 0.0
    M[0, 1] = -sth * al2
    M[0, 2] = sth * al1
    M[1, 0] = sth * al2
    M[1, 2] = -sth * al0
    M[2, 0] = -sth * al1
    M[2, 1] = sth * al0
    _add_rows(H, dnb, M, dt, 1.0, False)
    # (theta, theta): alpha . d^2 v / d theta^2 = -alpha . v = 0 (alpha is orthogonal to
    # v: alpha . v = (a . v - F v . n_f) / d = 0), so there is no such term
    # (theta, nb): -s alpha + c (alpha x t); (theta, t): c (nb x alpha)
    g0 = -sth * al0 + cth * (al1 * t[2] - al2 * t[1])
    g1 = -sth * al1 + cth * (al2 * t[0] - al0 * t[2])
    g2 = -sth * al2 + cth * (al0 * t[1] - al1 * t[0])
    h0 = cth * (nb[1] * al2 - nb[2] * al1)
    h1 = cth * (nb[2] * al0 - nb[0] * al2)
    h2 = cth * (nb[0] * al1 - nb[1] * al0)
    for c in range(N_ELEMENT):
        val = g0 * dnb[0, c] + g1 * dnb[1, c] + g2 * dnb[2, c] + h0 * dt[0, c] + h1 * dt[1, c] + h2 * dt[2, c]
        H[th, c] += val
        H[c, th] += val
    # ... and first order through nb and t: G_nb = c alpha + s (alpha x t), G_t = s (nb x alpha)
    gn0 = cth * al0 + sth * (al1 * t[2] - al2 * t[1])
    gn1 = cth * al1 + sth * (al2 * t[0] - al0 * t[2])
    gn2 = cth * al2 + sth * (al0 * t[1] - al1 * t[0])
    gt0 = sth * (nb[1] * al2 - nb[2] * al1)
    gt1 = sth * (nb[2] * al0 - nb[0] * al2)
    gt2 = sth * (nb[0] * al1 - nb[1] * al0)
    # t = sigma (x_q - x_p) / r: linear in x, so only the normalisation's Hessian
    p = (k + 1) % 3
    q = (k + 2) % 3
    mu = wk.mu_g
    mu[0] = gt0
    mu[1] = gt1
    mu[2] = gt2
    normalize_hessian_weight(mu, t, wk.tlen[k], M)
    for i in range(3):
        for j in range(3):
            val = M[i, j]  # sigma^2 = 1
            H[3 * q + i, 3 * q + j] += val
            H[3 * p + i, 3 * p + j] += val
            H[3 * q + i, 3 * p + j] -= val
            H[3 * p + i, 3 * q + j] -= val
    mu[0] = gn0
    mu[1] = gn1
    mu[2] = gn2
    if interior[k]:
        # nb = s / |s|, s = n_f + n_g
        normalize_hessian_weight(mu, nb, wk.snorm[k], M)
        ds = wk.ds[k]
        _add_rows(H, ds, M, ds, 1.0, True)
        lv = gn0 * nb[0] + gn1 * nb[1] + gn2 * nb[2]
        sn = wk.snorm[k]
        for i in range(3):
            mu[i] = (mu[i] - lv * nb[i]) / sn
            wk.mu_f[i] += mu[i]
        add_normal_hessian(x[q], x[p], x[3 + k], mu, H, q, p, 3 + k, wk.normal)
    else:
        for i in range(3):
            wk.mu_f[i] += mu[i]
