"""The problem protocol: everything path following, stability and bifurcation
know of the problem they solve.

A problem is an energy ``E(u; t)`` of ``n`` unknowns ``u`` and one load
parameter ``t`` (for a shell, the schedule's time; the problem maps it to
the light). The solvers seek equilibria ``g(u; t) = dE/du = 0`` along ``t``,
their stability (the inertia and smallest eigenvalues of the Hessian ``H``
against the metric ``M``) and the points where it changes. They never see
what the unknowns are. The shape follows pacopy's small problem interface
(Schlömer, nschloe/pacopy) and G+Smo's arclength solvers.

A :class:`Problem` provides

``n``                 number of unknowns;
``pattern``           the Hessian's sparsity: a full symmetric canonical CSR matrix
                      whose ``data`` order every Hessian follows;
``mass``              (n,) diagonal metric ``M`` of the eigenproblem ``H v = lambda M v``
                      and of every norm of a displacement (an area, for a shell);
``size``              a length: the size of a perturbation that is "small";
``evaluate(u, t, order)``  an :class:`Evaluation` (order 0: energy; 1: and the
                      gradient; 2: and the Hessian);
``load_derivative(u, t)``  ``dg/dt`` (n,) at fixed ``u``, on the side of ``t``
                      toward larger ``t``;
``null_space(u, t)``  (n, k) directions that may cost no energy (a rigid motion a
                      support does not stop), or None; the solver tests which
                      really are null;
``is_global_minimum(energy, t, tolerance)``  True when ``energy`` certifies a global
                      minimum (the problem knows a lower bound of its energy);
``improve(u, t)``     a cheap better start before Newton (or ``u`` itself).

A :class:`DesignProblem` is a problem at ``m`` parameters ``p`` (a design's variables), for
the adjoint gradient (:mod:`.adjoint`); besides the above it provides

``parameters``        (m,) the values ``p`` it is at;
``parameter_jacobian_T(u, t, lam)``  ``F_p^T lam`` (m,): the mixed derivative of the gradient
                      (of the residual, for a non-potential problem) by the parameters at
                      fixed ``u``, applied to ``lam`` (n,) so that ``F_p`` (n, m) is never formed;
``parameter_jacobian(u, t, dp)``  ``F_p dp`` (n,): the same derivative along ``dp`` (m,)
                      (a forward sensitivity, and a check of the above).

A problem whose equilibria are no energy's minima says so with ``potential = False``: its
"Hessian" is the Jacobian ``J = dF/du``, not symmetric, and the adjoint solves with ``J^T``.

An :class:`Objective` is what a design measures at an equilibrium: ``evaluate(u, t, p)``
gives an :class:`~.adjoint.ObjectiveValue` (the value, ``g_u`` (n,) and ``g_p`` (m,) or None).

A :class:`Monitor` tells the bifurcation analysis how far a state is from
the symmetric branch: ``asymmetry(u, t)`` (0 on it, growing off it) and
``orientation(u, v, t)``, the direction (degrees, mod 180) in which the
direction ``v`` breaks the symmetry at ``u`` and how anisotropic that is
(``t``, the load of the state ``u``, optional: a problem whose load moves its
supports measures the state under it).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np


@dataclass
class Evaluation:
    """Energy and derivatives at one state.

    ``force_scale`` is the sum of the magnitudes of the contributions to each
    component of the gradient (the "internal force" scale): the residual
    ``||g|| / ||force_scale||`` is free of the problem's units. ``hessian`` is
    the CSR data in the problem's ``pattern``. ``parts`` names the energy's
    parts (for records only).

    ``low_rank`` (a non-potential problem's, optional): a pair ``(U, V)`` of (n, k)
    arrays, the part of the Jacobian outside the pattern, ``J = hessian + U V^T`` (a
    coupling between unknowns no stencil shares: a shadow's). The solvers factorise the
    pattern's part and apply the rest by the Woodbury identity
    (:meth:`.linear.Factor.exact`); None costs nothing.
    """

    energy: float
    gradient: np.ndarray | None = None
    force_scale: np.ndarray | None = None
    hessian: np.ndarray | None = None
    parts: dict = field(default_factory=dict)
    low_rank: tuple | None = None

    @property
    def residual(self) -> float:
        """``||g|| / ||force_scale||`` (0 when no force acts at all)."""
        gn = float(np.linalg.norm(self.gradient))
        fn = float(np.linalg.norm(self.force_scale))
        if fn == 0.0:
            return 0.0 if gn == 0.0 else np.inf
        return gn / fn


class Problem(Protocol):
    n: int
    pattern: object
    mass: np.ndarray
    size: float

    def evaluate(self, u: np.ndarray, t: float, order: int = 2) -> Evaluation: ...

    def load_derivative(self, u: np.ndarray, t: float) -> np.ndarray: ...

    def null_space(self, u: np.ndarray, t: float) -> np.ndarray | None: ...

    def is_global_minimum(self, energy: float, t: float, tolerance: float) -> bool: ...

    def improve(self, u: np.ndarray, t: float) -> np.ndarray: ...


class DesignProblem(Problem, Protocol):
    parameters: np.ndarray

    def parameter_jacobian_T(self, u: np.ndarray, t: float, lam: np.ndarray) -> np.ndarray: ...

    def parameter_jacobian(self, u: np.ndarray, t: float, dp: np.ndarray) -> np.ndarray: ...


class Objective(Protocol):
    def evaluate(self, u: np.ndarray, t: float, p: np.ndarray | None = None): ...


class Monitor(Protocol):
    def asymmetry(self, u: np.ndarray, t: float | None = None) -> float: ...

    def orientation(self, u: np.ndarray, v: np.ndarray | None = None,
                    t: float | None = None) -> tuple[float, float]: ...


def hessian_matrix(problem, data: np.ndarray):
    """The CSR matrix of Hessian ``data`` in ``problem.pattern``."""
    import scipy.sparse as sp

    p = problem.pattern
    return sp.csr_matrix((data, p.indices, p.indptr), shape=p.shape)


def jacobian_dense(problem, data: np.ndarray, low_rank=None) -> np.ndarray:
    """The dense Jacobian (small problems only)."""
    J = hessian_matrix(problem, data).toarray()
    if low_rank is not None:
        U, V = low_rank
        J = J + np.asarray(U) @ np.asarray(V).T
    return J


def diagonal_positions(pattern) -> np.ndarray:
    """Positions of the diagonal entries in the CSR data of ``pattern``."""
    rows = np.repeat(np.arange(pattern.shape[0]), np.diff(pattern.indptr))
    pos = np.flatnonzero(pattern.indices == rows)
    if len(pos) != pattern.shape[0]:
        raise ValueError("the Hessian pattern must hold every diagonal entry")
    return pos
