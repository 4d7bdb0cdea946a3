"""Stability of a steady state of a non-potential problem: the growth rates of its relaxation.

A non-potential problem (``problem.potential`` False, :mod:`.problem`) has no
energy whose Hessian judges its equilibria. Its steady states ``F(u; t) = 0``
are the rest points of a relaxation the problem names by a symmetric matrix
``B`` (``problem.relaxation(u, t)``, CSR data in the problem's pattern): near a
steady state ``u*`` the linearised motion is

    ``B du/ds = -J du``,  ``J = dF/du`` (not symmetric),

in the problem's own time ``s``. For the state-coupled shell (docs/report/derivation.md
"Photo-kinetics") ``B`` is the mechanical Hessian ``H`` at the photo-curvature
held, ``J = H + (d^2E/dr dkappa)(dkappa_eq/dr)`` and ``s = t / tau``: the
relaxation ``tau dkappa' = -kappa' + C r'`` with ``H r' = -(d^2E/dr dkappa) kappa'``
gives ``tau H dr'/dt = -J r'`` (every mode of ``kappa'`` that moves no vertex decays
at the rate ``1/tau`` and is stable).

So a mode ``exp(lambda s) v`` solves the pencil ``J v = mu B v`` with ``lambda =
-mu``; the steady state is stable when ``B`` is positive definite (the
mechanical part: its inertia, from a factorisation) and every ``lambda`` has a
negative real part. A real ``lambda`` crossing zero is a fold or a branch point
of the steady states; a complex pair crossing is a Hopf point, with frequency
``|Im lambda|`` (``omega tau`` for the shell).

The ``k`` rates of smallest ``|mu|`` are computed by shift-invert Arnoldi
(ARPACK, ``scipy.sparse.linalg.eigs``) on the operator ``J^-1 B``, whose
eigenvalues are ``1 / mu``: one solve with the factorisation of ``J`` already
made (for Newton and the tangent) and one product with ``B`` per Arnoldi
vector. The pencil's eigenvalues gather at ``mu = 1`` (``lambda = -1``, the
modes the coupling hardly moves); the critical ones leave that cluster toward
zero, so those nearest zero are the ones that can cross. A crossing at ``|mu|``
beyond the ``k``-th computed (``Rates.radius``) is not seen: a Hopf point of
frequency ``|Im lambda| > radius``. Small problems (the toys of the tests) are
solved densely.

**Through the state.** Where the coupling is a state of ``m`` components (the shell's
photo-curvature factor, one per face), the Jacobian is ``J = B + P Q`` exactly, with ``P``
(n, m) the force's derivative by the state and ``Q`` (m, n) the state's by the unknowns
(``problem.coupling(u, t)``, optional). Then ``J v = mu B v`` is ``(I + B^-1 P Q) v = mu v``:
``n - m`` of its eigenvalues are exactly ``mu = 1`` (``lambda = -1``, the modes the state does
not move), and the others are ``mu = 1 + nu`` with ``nu`` those of the ``m x m`` operator
``Q B^-1 P`` (``v = B^-1 P y`` for its eigenvector ``y``). The leading rates are its
eigenvalues of smallest real part (ARPACK ``which = "SR"``), one solve with ``B``'s
factorisation per Arnoldi vector: no cluster at ``lambda = -1`` to crawl through (the
shift-invert operator ``J^-1 B`` has the ``n - m`` eigenvalues 1 there, which stalled ARPACK on
a lit strip), and the rates come largest real part first, so a rate beyond the ``k``
computed is more stable than all of them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .problem import hessian_matrix, jacobian_dense

#: Problems up to this many unknowns are solved densely.
DENSE_SIZE = 64
#: Relative accuracy of the Arnoldi eigenvalues (of ``1 / mu``).
ARNOLDI_TOLERANCE = 1e-6
#: Restarts of the Arnoldi iteration at most (ARPACK's ``maxiter``; its default, ten times
#: the unknowns, let a clustered spectrum take tens of thousands of solves): a state whose
#: rates have not all converged by then keeps those that have, and says so (``converged``).
ARNOLDI_RESTARTS = 30
#: A rate whose imaginary part is below this times its modulus is real.
REAL_RATE = 1e-6


@dataclass
class Rates:
    """The leading growth rates of a steady state's relaxation (module doc)."""

    #: complex growth rates ``lambda`` (per unit of the problem's time), largest real part first
    rates: np.ndarray
    #: (n, k) complex modes, unit 2-norm, or None
    vectors: np.ndarray | None
    #: the ``|mu| = |lambda|`` of the farthest rate computed: a crossing farther out is not seen
    radius: float
    #: negative eigenvalues of ``B`` (the mechanical inertia), or None when unknown
    mechanical_negative: int | None
    #: the smallest eigenvalues of ``B v = beta M v`` (ascending), or None when not computed
    mechanical: np.ndarray | None = None
    #: their (n, k) modes, M-normalised (where a mechanically unstable state is left along)
    mechanical_vectors: np.ndarray | None = None
    #: every rate asked for converged (False: ``rates`` holds the converged ones, maybe none)
    converged: bool = True

    @property
    def leading(self) -> complex | None:
        return complex(self.rates[0]) if len(self.rates) else None

    @property
    def growing(self) -> int:
        """How many computed rates have a positive real part."""
        return int(np.sum(np.real(self.rates) > 0.0))

    @property
    def unstable(self) -> int | None:
        """Unstable directions: the mechanical inertia's negatives plus the growing rates."""
        if self.mechanical_negative is None:
            return None
        return self.mechanical_negative + self.growing


def is_real(rate: complex) -> bool:
    return abs(rate.imag) <= REAL_RATE * max(abs(rate), 1e-300)


def growth_rates(problem, jacobian, relaxation, factor, k, *, start=None, mechanical_negative=None,
                 low_rank=None, coupling=None, relaxation_factor=None) -> Rates:
    """The ``k`` growth rates of ``problem``'s relaxation nearest zero at a steady state.

    ``jacobian`` and ``relaxation`` are the CSR data of ``J`` and ``B`` in
    ``problem.pattern`` (``J`` plus its ``low_rank`` part, :class:`~.problem.Evaluation`);
    ``factor`` holds the factorisation of ``J`` (any object whose ``solve(b)`` is ``J^-1 b``).
    With ``coupling = (P, Q)`` (``J = B + P Q``, the problem's ``coupling(u, t)``) and
    ``relaxation_factor`` holding ``B``'s factorisation, the rates come from the reduced
    operator ``Q B^-1 P`` instead (module doc, "Through the state"). ``start`` (n,) starts the Arnoldi iteration (the last
    state's leading mode: the same modes come back in the same order)."""
    n = problem.n
    converged = True
    B = hessian_matrix(problem, relaxation)
    if n <= DENSE_SIZE:
        import scipy.linalg as la

        mu, V = la.eig(jacobian_dense(problem, jacobian, low_rank), B.toarray())
        keep = np.isfinite(mu)
        mu, V = mu[keep], V[:, keep]
        order = np.argsort(np.abs(mu))[:k]
        mu, V = mu[order], V[:, order]
    elif coupling is not None:
        return _reduced_rates(coupling, relaxation_factor, k, start, mechanical_negative)
    else:
        import scipy.sparse.linalg as sla

        k = int(min(k, n - 2))
        op = sla.LinearOperator((n, n), matvec=lambda x: factor.solve(B @ np.asarray(x).ravel()), dtype=float)
        v0 = None
        if start is not None:
            v0 = np.real(np.asarray(start)).astype(float)
            if not np.any(v0):
                v0 = None
        if v0 is None:
            v0 = np.random.default_rng(0).standard_normal(n)  # a fixed start: the same state, the same modes
        try:
            nu, V = sla.eigs(op, k=k, which="LM", v0=v0, tol=ARNOLDI_TOLERANCE, ncv=min(n, max(2 * k + 1, 20)),
                             maxiter=ARNOLDI_RESTARTS)
        except sla.ArpackNoConvergence as exc:
            nu, V, converged = exc.eigenvalues, exc.eigenvectors, False
            if not len(nu):
                return Rates(np.empty(0, complex), None, 0.0, mechanical_negative, converged=False)
        mu = 1.0 / nu
    rates = -mu
    order = np.lexsort((np.imag(rates), -np.real(rates)))  # largest real part first, then by frequency
    rates, V = rates[order], V[:, order]
    V = V / np.linalg.norm(V, axis=0)
    radius = float(np.max(np.abs(mu))) if len(mu) else math.inf
    return Rates(rates, V, radius, mechanical_negative, converged=converged)


def _reduced_rates(coupling, factor, k, start, mechanical_negative) -> Rates:
    """The ``k`` leading rates from the reduced operator ``Q B^-1 P`` (module doc)."""
    import scipy.sparse.linalg as sla

    P, Q = coupling
    m = P.shape[1]
    k = int(min(k, m - 2))
    if not np.any(Q.data) or not np.any(P.data):   # no coupling (no light): every rate is exactly -1
        return Rates(-np.ones(max(k, 0), complex), None, 1.0, mechanical_negative)

    def apply(y):
        y = np.asarray(y).ravel()
        return Q @ factor.solve(P @ y)

    op = sla.LinearOperator((m, m), matvec=apply, dtype=float)
    v0 = None
    if start is not None:
        v0 = Q @ np.real(np.asarray(start)).astype(float)
        if not np.any(v0):
            v0 = None
    if v0 is None:
        v0 = np.random.default_rng(0).standard_normal(m)
    converged = True
    try:
        nu, Y = sla.eigs(op, k=k, which="SR", v0=v0, tol=ARNOLDI_TOLERANCE, ncv=min(m, max(2 * k + 1, 20)),
                         maxiter=ARNOLDI_RESTARTS)
    except sla.ArpackNoConvergence as exc:
        nu, Y, converged = exc.eigenvalues, exc.eigenvectors, False
        if not len(nu):
            return Rates(np.empty(0, complex), None, 0.0, mechanical_negative, converged=False)
    PY = P @ Y
    V = factor.solve(np.real(PY)) + 1j * factor.solve(np.imag(PY))   # the modes v = B^-1 P y
    V = np.asarray(V).reshape(PY.shape)
    mu = 1.0 + nu
    rates = -mu
    order = np.lexsort((np.imag(rates), -np.real(rates)))
    rates, V = rates[order], V[:, order]
    V = V / np.linalg.norm(V, axis=0)
    return Rates(rates, V, float(np.max(np.abs(mu))) if len(mu) else math.inf, mechanical_negative,
                 converged=converged)


def leading_mode_start(rates: Rates | None):
    """A real start for the next Arnoldi iteration from ``rates``' modes (their sum), or None."""
    if rates is None or rates.vectors is None or not rates.vectors.shape[1]:
        return None
    return np.real(rates.vectors).sum(axis=1) + np.imag(rates.vectors).sum(axis=1)
