"""Neo-Hookean stretching energy of one triangle, without cancellation near g = I.

Stencil (9 unknowns): the displacements ``[u_a, u_b, u_c]``; the reference
edges ``E1 = R_b - R_a``, ``E2 = R_c - R_a`` are rest data. Working with
displacements is what keeps thin shells accurate: the strain
``delta = a - abar`` is formed from ``E_i . du_j`` products directly, never as
the difference of two nearly equal first fundamental forms, and

    W = mu (tr g - 2 - ln det g) + lame (sqrt(det g) - 1)^2
      = mu [ (x - log1p(x)) - det(delta) / det(abar) ] + lame [x / (sqrt(1 + x) + 1)]^2

with ``x = det g - 1 = (det a - det abar) / det abar`` evaluated from
``delta`` (docs/report/derivation.md, "Stretching"). ``mu = Y / (4 (1 + nu))``,
``lame = Y nu / (2 (1 - nu^2))``. Its gradient in ``a``,
``G = a^-1 [mu delta P + lame (sqrt(J) - 1) sqrt(J) I]`` (``P = abar^-1``), is
again free of cancellation.
"""

from __future__ import annotations

import math

import numpy as np

from .._numba import jit

#: Below this |x| the series of x - log1p(x) is used (truncation < 1e-26 relative);
#: above it the direct formula loses at most ~2e-16 / |x| relative.
_SERIES_BELOW = 5e-2


@jit
def x_minus_log1p(x):
    """``x - log(1 + x)`` accurate for small ``|x|``."""
    if abs(x) < _SERIES_BELOW:
        # x^2/2 - x^3/3 + x^4/4 - ...
        term = x * x
        s = 0.0
        sign = 1.0
        for k in range(2, 24):
            s += sign * term / k
            term *= x
            sign = -sign
        return s
    return x - math.log1p(x)


@jit
def stretch_element(E1, E2, du1, du2, P, det_abar, mu, lame, order, g, H):
    """Stretching density ``W`` (per reference area) of one triangle.

    ``E1, E2`` reference edges (3,), ``du1 = u_b - u_a``, ``du2 = u_c - u_a``,
    ``P = abar^-1`` (2, 2). ``order`` 0: value; 1: also ``g`` (9,); 2: also
    ``H`` (9, 9) over ``[u_a, u_b, u_c]``. Returns ``inf`` for an inverted or
    degenerate triangle (``det g <= 0``), which the line search rejects.
    """
    e1 = E1 + du1
    e2 = E2 + du2
    d11 = 2.0 * np.dot(E1, du1) + np.dot(du1, du1)
    d22 = 2.0 * np.dot(E2, du2) + np.dot(du2, du2)
    d12 = np.dot(E1, du2) + np.dot(du1, E2) + np.dot(du1, du2)
    A11 = np.dot(E1, E1)
    A22 = np.dot(E2, E2)
    A12 = np.dot(E1, E2)
    det_delta = d11 * d22 - d12 * d12
    ddet = A11 * d22 + A22 * d11 - 2.0 * A12 * d12 + det_delta  # det a - det abar
    x = ddet / det_abar
    if not (x > -1.0):
        return np.inf
    J = 1.0 + x
    sJ = math.sqrt(J)
    sJm1 = x / (sJ + 1.0)
    W = mu * (x_minus_log1p(x) - det_delta / det_abar) + lame * sJm1 * sJm1
    if order == 0:
        return W

    a11 = A11 + d11
    a22 = A22 + d22
    a12 = A12 + d12
    det_a = det_abar * J
    ai = np.empty((2, 2))
    ai[0, 0] = a22 / det_a
    ai[1, 1] = a11 / det_a
    ai[0, 1] = -a12 / det_a
    ai[1, 0] = ai[0, 1]
    delta = np.empty((2, 2))
    delta[0, 0] = d11
    delta[1, 1] = d22
    delta[0, 1] = d12
    delta[1, 0] = d12
    phi = lame * sJm1 * sJ
    inner = mu * (delta @ P)
    inner[0, 0] += phi
    inner[1, 1] += phi
    G = ai @ inner
    G12 = 0.5 * (G[0, 1] + G[1, 0])
    G[0, 1] = G12
    G[1, 0] = G12

    # dW/de_i = 2 sum_j G_ij e_j; e1 = x_b - x_a, e2 = x_c - x_a
    ge = np.empty((2, 3))
    for i in range(3):
        ge[0, i] = 2.0 * (G[0, 0] * e1[i] + G[0, 1] * e2[i])
        ge[1, i] = 2.0 * (G[1, 0] * e1[i] + G[1, 1] * e2[i])
    for i in range(3):
        g[3 + i] = ge[0, i]
        g[6 + i] = ge[1, i]
        g[i] = -ge[0, i] - ge[1, i]
    if order == 1:
        return W

    # C_ijkl = -(phi - mu) ai_ik ai_lj + lame (1 - 1/(2 sqrt J)) J ai_ij ai_kl
    cA = -(phi - mu)
    cB = lame * (1.0 - 0.5 / sJ) * J
    # A_ij = d a_ij / d e (6,): d a_ij / d e_m = delta_im e_j + delta_jm e_i
    Avec = np.zeros((2, 2, 6))
    for i in range(2):
        for j in range(2):
            ej = e1 if j == 0 else e2
            ei = e1 if i == 0 else e2
            for c in range(3):
                Avec[i, j, 3 * i + c] += ej[c]
                Avec[i, j, 3 * j + c] += ei[c]
    He = np.zeros((6, 6))
    for i in range(2):
        for j in range(2):
            for k in range(2):
                for l in range(2):
                    C = cA * ai[i, k] * ai[l, j] + cB * ai[i, j] * ai[k, l]
                    if C != 0.0:
                        for p in range(6):
                            for q in range(6):
                                He[p, q] += C * Avec[i, j, p] * Avec[k, l, q]
    for i in range(2):
        for j in range(2):
            for c in range(3):
                He[3 * i + c, 3 * j + c] += 2.0 * G[i, j]
    # expand e -> x: e1 = x1 - x0, e2 = x2 - x0
    for p in range(3):
        for q in range(3):
            v11 = He[p, q]
            v12 = He[p, 3 + q]
            v21 = He[3 + p, q]
            v22 = He[3 + p, 3 + q]
            H[3 + p, 3 + q] = v11
            H[3 + p, 6 + q] = v12
            H[6 + p, 3 + q] = v21
            H[6 + p, 6 + q] = v22
            H[p, 3 + q] = -(v11 + v21)
            H[p, 6 + q] = -(v12 + v22)
            H[3 + p, q] = -(v11 + v12)
            H[6 + p, q] = -(v21 + v22)
            H[p, q] = v11 + v12 + v21 + v22
    return W
