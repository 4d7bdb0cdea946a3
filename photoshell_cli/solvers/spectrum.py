"""Stability of an equilibrium: the inertia and the smallest eigenvalues of its Hessian.

The Hessian ``H`` is never projected or shifted for the answer (only, by a
round-off-sized ``delta M``, to keep null modes out of the count). The
eigenproblem is the generalised ``H v = lambda M v`` with the problem's
diagonal metric ``M`` (a shell's lumped area: ``lambda`` is then an energy per
area per squared displacement, and does not scale with the mesh).
:func:`smallest_eigenpairs` is the one routine that solves it, for the
analysis at every step, the critical-point refinement and the
negative-curvature steps alike.

* **Inertia** from the ``L D L^T`` factorisation the caller already made
  (PARDISO and SuperLU report it): the number of negative eigenvalues, i.e.
  the state's stability, at no extra cost.
* **Smallest eigenpairs**, warm-started from the previous step's vectors.
  ``method = "lobpcg"``: LOBPCG (Knyazev 2001; ``scipy.sparse.linalg.lobpcg``)
  preconditioned by the factorisation of ``H`` itself, which makes it a
  block inverse iteration with an optimal three-term recurrence; a handful of
  block solves when the start is good. ``"lanczos"``: shift-invert Lanczos
  (ARPACK through ``eigsh``) on the same factorisation, restarted from the
  sum of the previous vectors. LOBPCG falls back on Lanczos when it does not
  converge. docs/report/performance.md measures both.
* **Null modes** (:func:`null_modes`): directions the problem offers as free
  (``problem.null_space``: a pinned sheet's rotations) whose Rayleigh
  quotient is at round-off are the null space; the eigenpairs are computed
  in its M-orthogonal complement, and the inertia is that of ``H + delta M``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from .problem import hessian_matrix

#: Rayleigh quotient of a candidate null direction, relative to the mean M-scaled diagonal
#: of H, below which it is a null mode (round-off is ~1e-17; the softest physical rotation
#: of a shell, resisted by light of intensity 1e-4 on a sheet 0.01 thick, is ~2e-14).
NULL_TOLERANCE = 1e-13
#: Shift, relative to the mean M-scaled diagonal, of the inertia count when null modes exist.
NULL_SHIFT = 1e-9
#: Directions of a Gram matrix below this fraction of its largest eigenvalue are
#: linearly dependent and dropped from the Rayleigh-Ritz basis.
GRAM_DROP = 1e-12
#: Eigenpairs are computed until each eigenvalue is certainly within this fraction of the
#: largest wanted one's magnitude; its actual error is about the square of that over the
#: relative gap (a few 1e-9 here: tests/ compare with dense eigensolvers to 1e-7).
EIGEN_TOLERANCE = 1e-4
#: Round-off floor of that bound, relative to the largest M-scaled diagonal entry of H.
EIGEN_ROUNDOFF = 1e-13
#: An eigenvalue within ``NEUTRAL`` times the largest magnitude among the computed smallest
#: ones of zero belongs to a *neutral* mode: the state is unstable (or stable) along it by
#: less than a thousandth of the stiffness of the other soft modes (a buckled cylinder's
#: orientation on a nearly isotropic disc). A negative one stays in the inertia
#: (``negative``), but the path does not leave the state along it (``unstable``); Newton
#: counts a state converged when only such modes hold its residual (:func:`.newton.minimize`).
NEUTRAL = 1e-3


def neutral_mask(eigenvalues) -> np.ndarray:
    """Which of the computed smallest eigenvalues are neutral (``NEUTRAL``); none of fewer than two."""
    vals = np.asarray(eigenvalues, float)
    if len(vals) < 2:
        return np.zeros(len(vals), bool)
    return np.abs(vals) <= NEUTRAL * float(np.max(np.abs(vals)))


#: LOBPCG iterations before it hands over to Lanczos.
LOBPCG_ITERATIONS = 30
#: Extra vectors in the LOBPCG block (they speed up the convergence of the wanted ones).
LOBPCG_GUARD = 2
METHODS = ("lobpcg", "lanczos")
#: Problems up to this many unknowns are solved densely (the toy problems of the tests).
DENSE_SIZE = 64


@dataclass
class Spectrum:
    """The smallest eigenvalues at a state and what came with them."""

    eigenvalues: np.ndarray           # ascending, generalised (H v = lambda M v)
    vectors: np.ndarray | None        # (n, k) M-orthonormal
    negative: int | None              # negative eigenvalue count (inertia), null modes excluded
    null_modes: int = 0
    shift: float = 0.0                # the delta of H + delta M that was factorised
    info: dict = field(default_factory=dict)
    null: np.ndarray | None = None    # (n, null_modes) M-orthonormal basis of the null modes
    #: per eigenpair, the share (of its M-norm squared) that lies in the problem's candidate
    #: null space (``problem.null_space``: a pinned sheet's rigid rotations); None without one
    rigid: np.ndarray | None = None
    #: the eigenpairs were left out by choice, the inertia alone computed (no crossing was
    #: within reach: :meth:`..continuation.steps.StepControl.quiet`); not a failure
    inertia_only: bool = False
    #: a non-potential problem's steady state: the growth rates of its relaxation
    #: (:class:`.relaxation.Rates`); ``negative`` then counts its unstable directions
    #: (the mechanical inertia's negatives and the growing rates), and there are no
    #: ``eigenvalues``
    rates: object = None

    @property
    def smallest(self) -> float | None:
        return float(self.eigenvalues[0]) if len(self.eigenvalues) else None

    @property
    def neutral(self) -> int:
        """How many of the negative eigenvalues are neutral (``neutral_mask``): 0 unless every
        negative eigenvalue the inertia counts was computed."""
        vals = np.asarray(self.eigenvalues, float)
        if not self.negative or not len(vals) or int(np.sum(vals < 0.0)) != self.negative:
            return 0
        return int(np.sum(neutral_mask(vals) & (vals < 0.0)))

    @property
    def unstable(self) -> int | None:
        """The negative eigenvalues that are not neutral (None when the inertia is unknown)."""
        if self.rates is not None:
            return self.rates.unstable
        return None if self.negative is None else self.negative - self.neutral


def null_modes(problem, u, t, H) -> np.ndarray | None:
    """M-orthonormal basis (n, k) of the problem's candidate null directions that
    ``H`` does not resist (k = 0..m), or None."""
    R = problem.null_space(u, t)
    if R is None or not R.shape[1]:
        return None
    mass = problem.mass
    G = R.T @ (mass[:, None] * R)  # M-Gram matrix
    C = R.T @ (H @ R)
    C = 0.5 * (C + C.T)
    L = np.linalg.cholesky(G)
    Li = np.linalg.inv(L)
    mu, W = np.linalg.eigh(Li @ C @ Li.T)
    scale = float(np.mean(np.abs(H.diagonal()) / mass))
    keep = np.abs(mu) <= NULL_TOLERANCE * scale
    if not keep.any():
        return None
    return R @ (Li.T @ W[:, keep])  # M-orthonormal columns


def rigid_shares(problem, u, t, vecs) -> np.ndarray | None:
    """For each column of ``vecs``, the share of its M-norm squared inside the span of the
    problem's candidate null directions (``problem.null_space``), or None without any."""
    if vecs is None or not vecs.shape[1]:
        return None
    R = problem.null_space(u, t)
    if R is None or not R.shape[1]:
        return None
    mass = problem.mass
    G = R.T @ (mass[:, None] * R)
    C = R.T @ (mass[:, None] * vecs)
    inside = np.sum(np.linalg.solve(G, C) * C, axis=0)
    return inside / np.sum(vecs * vecs * mass[:, None], axis=0)


def _fix_signs(vecs):
    for j in range(vecs.shape[1]):  # largest component positive: the same state gives the same modes
        if vecs[np.argmax(np.abs(vecs[:, j])), j] < 0:
            vecs[:, j] = -vecs[:, j]
    return vecs


def smallest_eigenpairs(H, mass, factor, k, *, shift=0.0, null=None, start=None, method="lobpcg",
                        tol=EIGEN_TOLERANCE, info=None):
    """The ``k`` smallest eigenpairs of ``H v = lambda M v`` (ascending), M-orthonormal.

    ``H`` is the sparse Hessian, ``mass`` the diagonal of ``M``; ``factor``
    holds the factorisation of ``H + shift M`` (shift 0: of ``H``). ``null`` (n,
    m) M-orthonormal columns are kept out of the eigenvectors; ``start`` (n, j)
    vectors start the iteration (the previous step's). ``info`` (a dict) gets
    the method used and its count of block solves.
    """
    import scipy.sparse.linalg as sla

    n = H.shape[0]
    info = {} if info is None else info
    m = 0 if null is None else null.shape[1]
    if n <= DENSE_SIZE:
        return _dense(H, mass, k, null, info)
    k = int(min(k, n - 2 - m))
    if k <= 0:
        return np.empty(0), np.empty((n, 0))
    if null is not None and m:
        MN = null * mass[:, None]

        def project(x):  # M-orthogonal projector on displacements: x - N N^T M x
            return x - null @ (MN.T @ x)
    else:
        def project(x):
            return x

    solves = [0]

    def inverse(b):  # (H + shift M)^-1, on blocks
        b = np.asarray(b, dtype=float)
        solves[0] += 1
        return project(factor.solve(b))

    rng = np.random.default_rng(0)  # a fixed start: the same state gives the same modes
    if method == "lobpcg" and n > 5 * (k + LOBPCG_GUARD):
        width = k + LOBPCG_GUARD
        X = np.empty((n, width))
        j0 = 0
        if start is not None and start.shape[1]:
            j0 = min(start.shape[1], width)
            X[:, :j0] = start[:, :j0]
        X[:, j0:] = rng.standard_normal((n, width - j0))
        result = lobpcg(H, mass, inverse, project(X), k, tol=tol)
        if result is not None:
            vals, vecs, iterations = result
            info.update(method="lobpcg", solves=solves[0], iterations=iterations)
            return vals, _fix_signs(vecs)
    # shift-invert Lanczos around -shift on the same factorisation
    op = sla.LinearOperator((n, n), matvec=lambda b: inverse(np.asarray(b).ravel()), dtype=float)
    v0 = project(start.sum(axis=1) if start is not None and start.shape[1] else rng.standard_normal(n))
    vals, vecs = sla.eigsh(H, k=k, M=_diag(mass), sigma=-shift, OPinv=op, which="LM", v0=v0,
                           tol=tol * 1e-2, maxiter=max(1000, 20 * n // max(k, 1)))
    order = np.argsort(vals)
    info.update(method="lanczos", solves=solves[0])
    return vals[order], _fix_signs(vecs[:, order])


def _dense(H, mass, k, null, info):
    """The same eigenproblem by dense linear algebra (small problems: the toys of the tests)."""
    import scipy.linalg as la

    A = H.toarray() if hasattr(H, "toarray") else np.asarray(H)
    s = 1.0 / np.sqrt(mass)
    B = s[:, None] * A * s[None, :]   # M^-1/2 H M^-1/2
    if null is not None and null.shape[1]:
        Q = la.null_space(((null * mass[:, None]) * s[:, None]).T)  # complement of M^1/2 N
        w, V = la.eigh(Q.T @ B @ Q)
        V = Q @ V
    else:
        w, V = la.eigh(B)
    k = min(k, len(w))
    info.update(method="dense", solves=0)
    return w[:k], _fix_signs(s[:, None] * V[:, :k])


def _orthonormal(S, mass):
    """``(Q, T)``: an M-orthonormal basis ``Q = S T`` of the span of the columns of ``S``
    (rank-revealing: directions whose M-Gram eigenvalue is at round-off are dropped).
    The columns are scaled to unit M-norm first: a preconditioned residual is many
    orders of magnitude longer than a Ritz vector."""
    norms = np.sqrt(np.sum(S * S * mass[:, None], axis=0))
    D = 1.0 / np.where(norms > 0, norms, 1.0)
    Sn = S * D
    G = Sn.T @ (mass[:, None] * Sn)
    G = 0.5 * (G + G.T)
    w, V = np.linalg.eigh(G)
    keep = w > GRAM_DROP * w[-1]
    T = D[:, None] * (V[:, keep] / np.sqrt(w[keep]))
    return S @ T, T


def lobpcg(H, mass, inverse, X, k, *, tol, max_iterations=LOBPCG_ITERATIONS):
    """Locally optimal block preconditioned conjugate gradients (Knyazev 2001) for the
    ``k`` smallest eigenpairs of ``H v = lambda M v``, preconditioned by ``inverse``
    (a block solve with the factorised Hessian) from the block ``X`` (n, p >= k).

    Each iteration: residuals ``R = H X - M X Lambda``, search directions
    ``W = inverse(R)``, and Rayleigh-Ritz on span{X, W, P} made M-orthonormal
    (rank-revealing), ``P`` the last update of ``X``; ``H X`` is carried along, so two
    block products (``H W``, ``H P``) per iteration. An M-normalised Ritz vector's
    eigenvalue is within ``||r||_{M^-1}`` of a true one (and within its square over
    the gap); converged when that is below ``tol`` times the largest wanted
    eigenvalue's magnitude for every wanted pair, or at the round-off floor
    ``EIGEN_ROUNDOFF`` times the largest M-scaled diagonal entry of ``H``.
    Returns ``(values, vectors, iterations)`` or None when it did not converge."""
    floor = EIGEN_ROUNDOFF * float(np.max(np.abs(H.diagonal()) / mass))
    X, T = _orthonormal(X, mass)
    HX = H @ X
    A = X.T @ HX
    theta, C = np.linalg.eigh(0.5 * (A + A.T))
    X, HX = X @ C, HX @ C
    P = HP = None
    p = X.shape[1]
    for it in range(max_iterations + 1):
        MX = mass[:, None] * X
        R = HX - MX * theta
        bound = np.sqrt(np.sum(R * R / mass[:, None], axis=0))  # ||r||_{M^-1}
        if np.all(bound[:k] <= max(tol * float(np.max(np.abs(theta[:k]))), floor)):
            return theta[:k], X[:, :k], it
        if it == max_iterations:
            return None
        W = inverse(R)
        HW = H @ W
        S = np.hstack([X, W] if P is None else [X, W, P])
        HS = np.hstack([HX, HW] if P is None else [HX, HW, HP])
        Q, T = _orthonormal(S, mass)
        if Q.shape[1] < p:
            return None
        HQ = HS @ T
        A = Q.T @ HQ
        w, V = np.linalg.eigh(0.5 * (A + A.T))
        V = V[:, :p]
        X_new, HX_new = Q @ V, HQ @ V
        # P: the part of the update outside the old X (M-orthogonal to it); it is small
        # and made by cancellation, so its product with H is taken afresh
        P = X_new - X @ (MX.T @ X_new)
        HP = H @ P
        X, HX, theta = X_new, HX_new, w[:p]
    return None


def _diag(d):
    import scipy.sparse as sp

    return sp.diags(d)


def analyse(problem, u, t, hessian, factor, k, *, start=None, method="lobpcg", key=None,
            enough=None) -> Spectrum:
    """The inertia and ``k`` smallest eigenpairs at ``(u, t)`` from one factorisation.

    ``factor`` is left holding the factorisation of ``H`` itself (or of ``H +
    delta M`` when null modes exist, ``Spectrum.shift = delta``), which the
    caller may reuse for its tangent and its next step, labelled ``key``
    (:class:`.linear.Factor`). ``enough(negative)``, when given and true of the
    inertia, leaves the eigenpairs out (``Spectrum.inertia_only``)."""
    t0 = time.perf_counter()
    H = hessian_matrix(problem, hessian)
    null = null_modes(problem, u, t, H)
    m = 0 if null is None else null.shape[1]
    shift = NULL_SHIFT * float(np.mean(np.abs(H.diagonal()) / problem.mass)) if m else 0.0
    data = hessian
    if shift:
        data = hessian.copy()
        data[factor.diagonal] += shift * problem.mass
    negative = factor.exact(data, key=key)
    factor.shift = shift
    info = {}
    vals, vecs = np.empty(0), None
    quiet = k > 0 and negative is not None and enough is not None and bool(enough(negative))
    if quiet:
        k = 0
    if k > 0:
        vals, vecs = smallest_eigenpairs(H, problem.mass, factor, k, shift=shift, null=null, start=start,
                                         method=method, info=info)
        if negative is None:
            negative = int(np.sum(vals < -shift))
    rigid = rigid_shares(problem, u, t, vecs)
    info["seconds"] = time.perf_counter() - t0
    return Spectrum(vals, vecs, negative, m, shift, info, null, rigid, inertia_only=quiet)


def analyse_or_inertia(problem, u, t, hessian, factor, k, *, start=None, method="lobpcg",
                       key=None, enough=None) -> Spectrum | None:
    """:func:`analyse`, or the inertia alone when the eigensolver fails, or None when the
    factorisation fails too (``factor`` then holds none)."""
    try:
        return analyse(problem, u, t, hessian, factor, k, start=start, method=method, key=key, enough=enough)
    except Exception:  # noqa: BLE001 - an eigensolver or factorisation failure: inertia only
        try:
            return Spectrum(np.empty(0), None, factor.exact(hessian, key=key))
        except (FloatingPointError, RuntimeError):
            return None


def eigensolver_for(problem, method="lobpcg"):
    """``solve(hessian, factor, k) -> (vals, vecs)`` for :func:`.newton.minimize`'s
    negative-curvature steps: the same eigenproblem, on the factorisation the
    caller just made of the exact Hessian."""
    def solve(hessian, factor, k):
        return smallest_eigenpairs(hessian_matrix(problem, hessian), problem.mass, factor, k, method=method)
    return solve


def mode_matching(previous: np.ndarray, current: np.ndarray, mass: np.ndarray) -> np.ndarray:
    """For each current mode, the index of the previous mode it overlaps most (M-inner product)."""
    ov = np.abs(previous.T @ (mass[:, None] * current))
    return np.argmax(ov, axis=0)


#: An eigenvalue that changed by less than this fraction of itself over a step is not falling:
#: a nearly neutral state's smallest eigenvalue drifts by up to 0.07 % a step with the
#: lattice as a pinned sheet turns under the lamp (the swivel at 500 vertices), and a
#: critical point the path must not step over approaches by several percent a step (the
#: flat disc: 8 % a schedule step at I_c - 12 steps).
FALL_NOISE = 0.005


def zero_reach(t0: float, lam0: np.ndarray, t1: float, lam1: np.ndarray, *, noise: float = FALL_NOISE,
               ignore: np.ndarray | None = None) -> float:
    """The load step beyond ``t1`` in which the smallest eigenvalues, extrapolated
    linearly from ``t0`` (matched by order), first reach zero (inf if none falls by more
    than ``noise`` of itself); ``ignore`` masks eigenvalues of ``lam1`` that do not count."""
    if t1 == t0 or len(lam0) != len(lam1) or not len(lam1):
        return math.inf
    slope = (lam1 - lam0) / (t1 - t0)
    falling = (slope * math.copysign(1.0, t1 - t0) < 0.0) & (lam1 > 0.0) \
        & (np.abs(lam1 - lam0) > noise * np.maximum(np.abs(lam0), np.abs(lam1)))
    if ignore is not None:
        falling &= ~np.asarray(ignore, bool)
    if not falling.any():
        return math.inf
    return float(np.min(lam1[falling] / np.abs(slope[falling])))
