"""The generic adjoint (solvers/adjoint.py) on toy problems whose equilibria and gradients
have closed forms: it knows nothing of shells.

The toys: ``n = 12`` unknowns, ``m = 3`` parameters, a mixing ``Q`` (invertible) and ``M``
(n, m). The potential one is ``E(u; p) = 1/2 |sinh(Q u) - M p|^2``; the non-potential one
has the residual ``F(u, p) = R (sinh(Q u) - M p)`` with ``R`` not symmetric, its Jacobian
handed over as a pattern part plus a low-rank ``U V^T`` (the shape of a shaded shell's: rank
2, solved by the Woodbury identity, or 10, by GMRES on the factorisation). Both
have the equilibrium ``u*(p) = Q^-1 asinh(M p)``, so ``du*/dp = Q^-1 diag(1/sqrt(1 + (M p)^2))
M``, and the objective ``g = 1/2 |u - u_t|^2 + c . p`` has ``dg/dp = (du*/dp)^T (u* - u_t) + c``.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from photoshell_cli.solvers.adjoint import ObjectiveValue, adjoint_gradient
from photoshell_cli.solvers.linear import Factor, make_solver
from photoshell_cli.solvers.problem import Evaluation
from photoshell_cli.solvers.unsymmetric import make_unsymmetric_solver

N, M_PARAMS = 12, 3
RNG = np.random.default_rng(7)
Q = np.eye(N) + 0.2 * RNG.normal(size=(N, N))
MIX = 0.5 * RNG.normal(size=(N, M_PARAMS))
R = np.eye(N) + 0.25 * RNG.normal(size=(N, N))
#: The low-rank parts of the non-potential toy's Jacobian, by rank.
LOW = {k: (0.1 * RNG.normal(size=(N, k)), 0.1 * RNG.normal(size=(N, k))) for k in (2, 10)}
TARGET = RNG.normal(size=N)
LINEAR = np.array([0.3, -0.2, 0.5])
P0 = np.array([0.4, -0.7, 0.2])


class SinhToy:
    """The toy problem at ``p`` (module doc); ``potential`` picks the kind."""

    size = 1.0

    def __init__(self, p, potential=True, rank=2):
        self.parameters = np.asarray(p, float)
        self.potential = potential
        self.rank = rank
        self.n = N
        self.pattern = sp.csr_matrix(np.ones((N, N)))
        self.mass = np.ones(N)

    def equilibrium(self):
        return np.linalg.solve(Q, np.arcsinh(MIX @ self.parameters))

    def _parts(self, u):
        z = Q @ u
        return np.sinh(z) - MIX @ self.parameters, np.cosh(z), np.sinh(z)

    def jacobian(self, u):
        r, c, s = self._parts(u)
        if self.potential:
            return Q.T @ np.diag(c * c + s * r) @ Q
        return R @ np.diag(c) @ Q

    def evaluate(self, u, t, order=2):
        r, c, _ = self._parts(u)
        g = Q.T @ (c * r) if self.potential else R @ r
        J = self.jacobian(u)
        low = None
        if not self.potential:   # the pattern's part and a low-rank rest
            U, V = LOW[self.rank]
            J, low = J - U @ V.T, (U.copy(), V.copy())
        return Evaluation(energy=0.5 * float(r @ r), gradient=g, force_scale=np.abs(g) + 1.0,
                          hessian=J.ravel() if order >= 2 else None, low_rank=low if order >= 2 else None)

    def parameter_matrix(self, u):
        """``F_p`` (n, m), for the closed forms only (the adjoint never forms it)."""
        _, c, _ = self._parts(u)
        return -(Q.T @ np.diag(c) @ MIX) if self.potential else -(R @ MIX)

    def parameter_jacobian_T(self, u, t, lam):
        return self.parameter_matrix(u).T @ lam

    def parameter_jacobian(self, u, t, dp):
        return self.parameter_matrix(u) @ dp

    def load_derivative(self, u, t):
        return np.zeros(N)

    def null_space(self, u, t):
        return None

    def is_global_minimum(self, energy, t, tolerance):
        return False

    def improve(self, u, t):
        return u


class Distance:
    """``g = 1/2 |u - u_t|^2 + c . p``."""

    def evaluate(self, u, t, p):
        d = u - TARGET
        return ObjectiveValue(0.5 * float(d @ d) + float(LINEAR @ p), d, LINEAR.copy())


def closed_form(p):
    u = np.linalg.solve(Q, np.arcsinh(MIX @ p))
    du_dp = np.linalg.solve(Q, np.diag(1.0 / np.sqrt(1.0 + (MIX @ p) ** 2)) @ MIX)
    return du_dp.T @ (u - TARGET) + LINEAR


def factor_for(problem):
    make = make_solver if problem.potential else make_unsymmetric_solver
    return Factor(make("superlu", problem.pattern), problem.pattern)


@pytest.mark.parametrize("potential, rank", [(True, 0), (False, 2), (False, 10)],
                         ids=["potential", "non-potential-woodbury", "non-potential-gmres"])
def test_the_gradient_on_the_equilibriums_factorisation_is_the_closed_form_in_one_solve(potential, rank):
    problem = SinhToy(P0, potential, rank or 2)
    u = problem.equilibrium()
    assert np.abs(problem.evaluate(u, 0.0, 1).gradient).max() < 1e-13
    factor = factor_for(problem)
    ev = problem.evaluate(u, 0.0, 2)
    factor.exact(ev.hessian, key=("state", 0.0), low_rank=ev.low_rank)
    before = factor.count
    out = adjoint_gradient(problem, u, 0.0, Distance(), factor, key=("state", 0.0), evaluation=ev)
    np.testing.assert_allclose(out.gradient, closed_form(P0), rtol=1e-12, atol=1e-13)
    assert out.solves == 1 and out.factorizations == 0 and factor.count == before
    assert out.residual < 1e-11
    # the adjoint solves the transposed system: J^T lambda = g_u
    J = problem.jacobian(u)
    np.testing.assert_allclose(J.T @ out.adjoint, u - TARGET, rtol=0, atol=1e-12)


@pytest.mark.parametrize("potential", [True, False], ids=["potential", "non-potential"])
def test_a_near_factorisation_preconditions_refinement_and_nothing_is_factorised(potential):
    """Newton's last factorisation is of the iterate before the converged state: the sweeps
    against the exact Jacobian make the answer exact, on that factorisation."""
    problem = SinhToy(P0, potential)
    u = problem.equilibrium()
    factor = factor_for(problem)
    near = problem.evaluate(u + 1e-3 * RNG.normal(size=N), 0.0, 2)
    factor.exact(near.hessian, low_rank=near.low_rank)
    before = factor.count
    out = adjoint_gradient(problem, u, 0.0, Distance(), factor)
    np.testing.assert_allclose(out.gradient, closed_form(P0), rtol=1e-9, atol=1e-10)
    assert out.factorizations == 0 and factor.count == before
    assert 2 <= out.solves <= 6


@pytest.mark.parametrize("potential", [True, False], ids=["potential", "non-potential"])
def test_without_a_usable_factorisation_the_jacobian_is_factorised_once(potential):
    problem = SinhToy(P0, potential)
    u = problem.equilibrium()
    fresh = factor_for(problem)
    out = adjoint_gradient(problem, u, 0.0, Distance(), fresh)
    np.testing.assert_allclose(out.gradient, closed_form(P0), rtol=1e-12, atol=1e-13)
    assert out.factorizations == 1 and fresh.count == 1
    # a factorisation of a matrix far from J (another state's) is given up for J's own
    far = factor_for(problem)
    other = problem.evaluate(u + 2.0, 0.0, 2)
    far.exact(other.hessian, low_rank=other.low_rank)
    out = adjoint_gradient(problem, u, 0.0, Distance(), far)
    np.testing.assert_allclose(out.gradient, closed_form(P0), rtol=1e-12, atol=1e-13)
    assert out.factorizations == 1


@pytest.mark.parametrize("potential", [True, False], ids=["potential", "non-potential"])
def test_the_gradient_agrees_with_central_differences_of_the_closed_form_equilibrium(potential):
    """The adjoint of the protocol against the total derivative of ``g(u*(p), p)``, whose
    central difference error falls like h^2."""
    problem = SinhToy(P0, potential)
    u = problem.equilibrium()
    out = adjoint_gradient(problem, u, 0.0, Distance(), factor_for(problem))
    steps = np.array([1e-2, 5e-3, 2.5e-3])
    for i in range(M_PARAMS):
        errors = []
        for h in steps:
            e = np.zeros(M_PARAMS)
            e[i] = h
            gp = Distance().evaluate(SinhToy(P0 + e).equilibrium(), 0.0, P0 + e).value
            gm = Distance().evaluate(SinhToy(P0 - e).equilibrium(), 0.0, P0 - e).value
            errors.append(abs((gp - gm) / (2 * h) - out.gradient[i]))
        slope = np.polyfit(np.log(steps), np.log(errors), 1)[0]
        assert 1.8 < slope < 2.2, (i, errors)


def test_a_zero_objective_gradient_needs_no_solve():
    problem = SinhToy(P0)
    u = problem.equilibrium()

    class Flat:
        def evaluate(self, u, t, p):
            return ObjectiveValue(1.0, np.zeros(N), None)

    out = adjoint_gradient(problem, u, 0.0, Flat(), factor_for(problem))
    assert out.solves == 0 and out.factorizations == 0 and not np.any(out.gradient)
