"""Stability of an equilibrium: the smallest eigenvalues of the exact Hessian.

The Hessian ``H`` on the free unknowns is never projected or shifted here.
Eigenvalues are those of the generalised problem ``H v = lam M v`` with ``M``
the lumped mass (one third of the reference area of the triangles around a
vertex, for each of its three unknowns): ``lam`` is then an energy per area
per squared displacement and does not scale with the mesh, so values from
meshes of different resolution compare directly. They come from shift-invert
Lanczos (``scipy.sparse.linalg.eigsh``) around ``sigma`` on a factorisation of
``H - sigma M``; with ``sigma = 0`` that is the factorisation the stability
check already made.

**Null modes.** A sheet held at a single vertex (the pinned sheet, springs of
stiffness 0) may rotate freely about that vertex: rigid rotations about the
pin are eigenvectors of ``H`` with eigenvalue 0: about every axis at zero
light; with light, about the light's direction (which leaves every ``m . n``
unchanged), and, once the sheet has turned edge-on to the light
(``m . n = 0``, its equilibrium), also about its own normal. They are not instabilities.
:func:`null_modes` finds them numerically, as the rotations about the pin
whose Rayleigh quotient is zero to round-off, and :func:`smallest_eigenpairs`
works in their M-orthogonal complement; the inertia count is then taken of
``H + delta M`` with ``delta`` a round-off-sized shift, which leaves the null
modes out of the negative count.

**Critical points** are found on the symmetric branch, followed past its
critical point by Newton with the critical modes' amplitudes held
(:func:`newton_constrained`; a minimiser would slide off the saddle), by a
bracketing root finder on the smallest eigenvalue (:func:`refine_critical`);
see :mod:`.bifurcation`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

#: Rayleigh quotient of a rigid rotation, relative to the mean M-scaled diagonal of H,
#: below which it is a null mode (round-off is ~1e-17; the softest physical
#: rotation, resisted by light of intensity 1e-4 on a sheet 0.01 thick, is ~2e-14).
NULL_TOLERANCE = 1e-13
#: Shift, relative to the mean M-scaled diagonal, of the inertia count when null modes exist.
NULL_SHIFT = 1e-9


def lumped_mass(model) -> np.ndarray:
    """Diagonal lumped mass per free unknown (n_dofs,): vertex area, repeated x3."""
    va = np.zeros(len(model.vertices))
    np.add.at(va, model.triangles.ravel(), np.repeat(model.area / 3.0, 3))
    return np.repeat(va[model.free_vertices], 3)


def rotation_generators(model, u_free) -> np.ndarray | None:
    """Infinitesimal rigid rotations about the single clamped vertex, (n_dofs, 3),
    or None when the clamp holds more than one vertex or springs act."""
    clamped = np.flatnonzero(model.clamped)
    if len(clamped) != 1 or len(model.spring_vertices):
        return None
    X = model.vertices + model.displacement(u_free)
    p = X[clamped[0]]
    r = X[model.free_vertices] - p
    out = np.empty((model.n_dofs, 3))
    for a in range(3):
        axis = np.zeros(3)
        axis[a] = 1.0
        out[:, a] = np.cross(axis, r).ravel()
    return out


def null_modes(model, u_free, H, mass) -> np.ndarray | None:
    """M-orthonormal basis (n_dofs, k) of the rigid rotations that ``H`` does not
    resist (k = 0..3), or None."""
    R = rotation_generators(model, u_free)
    if R is None:
        return None
    G = R.T @ (mass[:, None] * R)  # M-Gram matrix
    C = R.T @ (H @ R)
    C = 0.5 * (C + C.T)
    # generalised 3x3 problem C a = mu G a
    L = np.linalg.cholesky(G)
    Li = np.linalg.inv(L)
    mu, W = np.linalg.eigh(Li @ C @ Li.T)
    scale = float(np.mean(np.abs(H.diagonal()) / mass))
    keep = np.abs(mu) <= NULL_TOLERANCE * scale
    if not keep.any():
        return None
    A = Li.T @ W[:, keep]
    return R @ A  # M-orthonormal columns


@dataclass
class Spectrum:
    """The smallest eigenvalues at a state and what came with them."""

    eigenvalues: np.ndarray           # ascending, generalised (H v = lam M v)
    vectors: np.ndarray | None        # (n_dofs, k) M-orthonormal
    negative: int | None              # negative eigenvalue count (inertia), null modes excluded
    null_modes: int = 0
    info: dict = field(default_factory=dict)


def factorize_shifted(model, hessian_data, solver, *, mass, shift=0.0):
    """Factorise ``H + shift M``; returns its negative eigenvalue count (inertia) or None."""
    data = hessian_data
    if shift:
        data = hessian_data.copy()
        data[model.pattern.diagonal] += shift * mass
    solver.factorize(data)
    inertia = solver.inertia()
    return None if inertia is None else int(inertia[1])


def smallest_eigenpairs(model, hessian_data, solver, k=4, *, null=None, mass, shift=0.0, tol=1e-8):
    """The ``k`` eigenpairs of ``H v = lam M v`` nearest ``-shift`` (ascending).

    ``solver`` must hold the factorisation of ``H + shift M``
    (:func:`factorize_shifted`). ``null`` (n_dofs, m) M-orthonormal columns are
    projected out of the Lanczos space.
    """
    import scipy.sparse as sp
    import scipy.sparse.linalg as sla

    H = model.hessian_matrix(hessian_data)
    n = H.shape[0]
    M = sp.diags(mass)
    if null is not None and null.shape[1]:
        NtM = (null * mass[:, None]).T
        MN = null * mass[:, None]

        def project(x):  # M-orthogonal projector on displacements: x - N N^T M x
            return x - null @ (NtM @ x)

        def project_force(b):  # its transpose, on forces: b - M N N^T b
            return b - MN @ (null.T @ b)
    else:
        def project(x):
            return x

        project_force = project

    def opinv(b):  # eigsh's shift-invert mode passes b = M x
        return project(solver.solve(project_force(np.asarray(b, dtype=float).ravel())))

    op = sla.LinearOperator((n, n), matvec=opinv, dtype=float)
    k = int(min(k, n - 2 - (0 if null is None else null.shape[1])))
    rng = np.random.default_rng(0)  # a fixed start: the same state gives the same modes
    v0 = project(rng.standard_normal(n))
    vals, vecs = sla.eigsh(H, k=k, M=M, sigma=-shift, OPinv=op, which="LM", v0=v0, tol=tol,
                           maxiter=max(1000, 20 * n // max(k, 1)))
    order = np.argsort(vals)
    vals, vecs = vals[order], vecs[:, order]
    for j in range(vecs.shape[1]):  # fix signs: largest component positive
        if vecs[np.argmax(np.abs(vecs[:, j])), j] < 0:
            vecs[:, j] = -vecs[:, j]
    return vals, vecs


def spectrum(model, u_free, hessian_data, solver, k=4, *, mass=None) -> Spectrum:
    """Smallest eigenvalues and the negative count at a state, from one factorisation.

    The solver is left holding the factorisation of ``H`` itself unless null
    modes forced a round-off shift (``Spectrum.info["shift"]``)."""
    if mass is None:
        mass = lumped_mass(model)
    H = model.hessian_matrix(hessian_data)
    null = null_modes(model, u_free, H, mass)
    m = 0 if null is None else null.shape[1]
    shift = NULL_SHIFT * float(np.mean(np.abs(H.diagonal()) / mass)) if m else 0.0
    negative = factorize_shifted(model, hessian_data, solver, mass=mass, shift=shift)
    vals = np.empty(0)
    vecs = None
    if k > 0:
        vals, vecs = smallest_eigenpairs(model, hessian_data, solver, k, null=null, mass=mass, shift=shift)
        if negative is None:
            negative = int(np.sum(vals < -shift))
    return Spectrum(vals, vecs, negative, m, {"shift": shift})


def mode_direction_deg(model, u_free, v, eps=None) -> tuple[float, float]:
    """Dominant in-plane direction of mode ``v`` at state ``u_free``, in degrees
    (mod 180), and its anisotropy in [0, 1].

    The direction is that of the algebraically larger principal value of the
    change of the area-averaged curvature tensor along ``+v``: the direction
    across which ``+v`` curls the sheet up (a cylinder's axis is perpendicular
    to it). A bowl's critical mode is a saddle (anisotropy 1), so ``-v`` curls
    across the perpendicular direction."""
    from .. import assembly

    if eps is None:
        size = float(np.ptp(model.vertices, axis=0).max()) or 1.0
        eps = 1e-4 * size / max(float(np.max(np.abs(v))), 1e-300)
    tensors = []
    for s in (eps, -eps):
        U = model.displacement(u_free + s * v)
        B = np.empty((len(model.triangles), 2, 2))
        assembly.curvature_fields(model.vertices, U, model.stencil, model.rest, B)
        Hc = np.einsum("fij,fjk->fik", model.rest.P, B)
        c = model.area @ model.tensor_xy(Hc) / model.area.sum()
        tensors.append(c)
    d = (tensors[0] - tensors[1]) / (2 * eps)
    K = np.array([[d[0], d[2]], [d[2], d[1]]])
    w, V = np.linalg.eigh(K)
    direction = float(np.degrees(np.arctan2(V[1, 1], V[0, 1])) % 180.0)
    aniso = float(abs(w[1] - w[0]) / max(abs(w[0]) + abs(w[1]), 1e-300))
    return direction, aniso


@dataclass
class RootResult:
    u: np.ndarray
    converged: bool
    iterations: int
    residual: float
    evaluation: object
    hessian_data: np.ndarray | None
    reason: str = ""
    factorizations: int = 0


def newton_constrained(model, u0, solver, C, c, *, tolerance=1e-9, max_iterations=30):
    """Newton on the stationarity of ``E`` subject to the linear constraints ``C u = c``.

    ``C`` (m, n_dofs) holds the amplitudes that are held fixed, typically
    ``Phi^T M`` for the critical modes ``Phi`` of the symmetric branch: with
    them held, the branch can be followed past its critical point, where an
    imperfect sheet's own path leaves it. The KKT system ``[H C^T; C 0]`` is
    solved by a Schur complement on a factorisation of ``H`` (indefinite
    allowed). Converged when ``||g + C^T mu|| / ||f||`` is below ``tolerance``;
    ``mu`` (the constraint forces) measures how far the sheet is from being on
    the constrained branch by itself, and is returned in ``evaluation.multipliers``.
    """
    u = np.array(u0, dtype=float, copy=True)
    C = np.atleast_2d(C)
    m = C.shape[0]
    mu = np.zeros(m)
    nfact = 0
    ev = model.evaluate(u, 2)

    def kkt_residual(ev, mu):
        fn = float(np.linalg.norm(ev.force_scale)) or 1.0
        return float(np.linalg.norm(ev.gradient + C.T @ mu)) / fn

    res = kkt_residual(ev, mu)
    for it in range(max_iterations + 1):
        feasible = float(np.max(np.abs(C @ u - c))) <= 1e-10 * (1.0 + float(np.max(np.abs(c))))
        if it > 0 and res <= tolerance and feasible:
            ev.multipliers = mu
            return RootResult(u, True, it, res, ev, ev.hessian_data, factorizations=nfact)
        if it == max_iterations:
            break
        try:
            solver.factorize(ev.hessian_data)
        except Exception as exc:  # noqa: BLE001
            return RootResult(u, False, it, res, ev, None, f"factorisation failed: {exc}", nfact)
        nfact += 1
        X = np.column_stack([solver.solve(C[i]) for i in range(m)])  # H^-1 C^T
        y = -solver.solve(ev.gradient)  # step without the constraints (H y = -g)
        S = C @ X
        # H du + C^T mu = -g ; C du = c - C u   =>   mu = S^-1 (C y - (c - C u))
        mu_new = np.linalg.solve(S, C @ y - (c - C @ u))
        du = y - X @ mu_new
        if not np.all(np.isfinite(du)):
            return RootResult(u, False, it, res, ev, None, "non-finite Newton step", nfact)
        alpha = 1.0
        for _ in range(12):
            trial = u + alpha * du
            ev_t = model.evaluate(trial, 2)
            if np.isfinite(ev_t.energy):
                res_t = kkt_residual(ev_t, mu_new)
                if res_t < res or res_t <= tolerance or alpha == 1.0 and it == 0:
                    break
            alpha *= 0.5
        else:
            return RootResult(u, False, it, res, ev, ev.hessian_data, "no damped step lowers the residual",
                              nfact)
        u, ev, res, mu = trial, ev_t, res_t, mu_new
    ev.multipliers = mu
    return RootResult(u, False, max_iterations, res, ev, ev.hessian_data,
                      f"no convergence in {max_iterations} iterations (residual {res:.3g})", nfact)


def refine_critical(lam_of, t_lo, lam_lo, t_hi, lam_hi, *, tol, intensity_of, max_evaluations=40):
    """A zero of the smallest eigenvalue in ``[t_lo, t_hi]`` (``lam_lo > 0 > lam_hi``).

    ``lam_of(t)`` returns the smallest eigenvalue on the branch at time ``t``
    (or None when the branch cannot be followed there). Illinois regula falsi
    (Dowell & Jarratt 1971), each trial kept a quarter of the target width
    away from the bracket's ends so that the bracket closes from both sides,
    until the intensity bracket is below ``tol`` or a trial cannot be solved
    (then the last bracket is kept, both of its ends solved). Returns
    ``(t_lo, lam_lo, t_hi, lam_hi, evaluations)``; the returned eigenvalues are
    the true ones at the ends."""
    side = 0
    n = 0
    f_lo, f_hi = lam_lo, lam_hi  # Illinois-weighted values
    while abs(intensity_of(t_hi) - intensity_of(t_lo)) > tol and n < max_evaluations:
        w = t_hi - t_lo
        dI = abs(intensity_of(t_hi) - intensity_of(t_lo))
        eps = 0.25 * tol * w / dI  # a quarter of the tolerance, in schedule time
        t = t_lo + f_lo / (f_lo - f_hi) * w
        t = min(max(t, t_lo + eps), t_hi - eps)
        if not t_lo < t < t_hi:
            t = 0.5 * (t_lo + t_hi)
        lam = lam_of(t)
        n += 1
        if lam is None:
            # the branch cannot be followed there: keep the last bracket whose ends
            # were both solved (its width is what the record reports as tolerance)
            break
        if lam > 0.0:
            t_lo, lam_lo, f_lo = t, lam, lam
            if side == 1:
                f_hi *= 0.5
            side = 1
        else:
            t_hi, lam_hi, f_hi = t, lam, lam
            if side == -1:
                f_lo *= 0.5
            side = -1
    return t_lo, lam_lo, t_hi, lam_hi, n