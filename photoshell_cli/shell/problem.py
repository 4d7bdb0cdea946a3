"""The shell as a path-following problem: the model under a light schedule.

:class:`ShellProblem` implements :class:`~photoshell_cli.solvers.problem.Problem`
for a :class:`~.model.ShellModel` whose load parameter is the schedule's time:
``evaluate(u, t)`` is the model under the light ``schedule.light(t)`` with its clamped
vertices where the clamps' motion (:class:`~.boundary.ClampMotion`, optional) puts them
at ``t``, and the load derivative ``dg/dt`` is the gradient's derivative as ``I m``
moves at the schedule's rate and the clamps at theirs (exact: the light's part by the
model's exact central difference, the clamps' by the Hessian block that couples the
free unknowns to them). The load is ``(light(t), boundary(t))``; the model never holds
it. What else the solvers need of a shell is answered here:

* **metric**: the lumped area (a third of each triangle's reference area per
  vertex, for each of its three unknowns); an edge angle (mid-edge angle bending)
  carries the rotary inertia of its area, ``t^2/12`` times a third of its
  faces' areas (a Mindlin plate's), so its modes lie far above the bending
  modes and the smallest eigenpairs are those of the positions with the
  angles relaxed (docs/guide/stability.md);
* **null space**: for a sheet held at a single vertex with no springs, the
  three rigid rotations about the pin (the solvers test which are free);
* **global minimum**: the energy is a sum of non-negative terms, so a state
  whose energy is below ``tolerance^2`` of the reference state's under the
  same light (plus a round-off floor) is a global minimiser, whatever its
  residual (a pinned sheet turned edge-on to the light, a shell back at
  rest without light);
* **a better start**: a pinned sheet is first turned rigidly about the pin to
  its best orientation (:mod:`.rigid`).

The caches (the reference energies by load) belong to this object.
"""

from __future__ import annotations

from functools import cached_property

import numpy as np

from . import rigid
from .light import Light, Schedule

#: Round-off floor of the energy of a stress-free state, in units of the stretching energy
#: ``Y t A`` of a strain ``eps L / h`` (the strain round-off in positions of size ``L``
#: gives over edges of length ``h``).
ROUNDOFF_ENERGY = 100.0
#: The cheap bound on the reference energy under light, relative to its bending estimate.
LIGHT_BOUND_FACTOR = 10.0


class ShellProblem:
    """A :class:`~.model.ShellModel` under a :class:`~.light.Schedule` (see module doc)."""

    #: the equilibria are an energy's minima (the energy coupling)
    potential = True

    def __init__(self, model, schedule: Schedule, motion=None):
        self.model = model
        self.schedule = schedule
        #: the clamps' prescribed motion (:class:`~.boundary.ClampMotion`), or None: at rest
        self.motion = motion
        self.n = model.n_dofs
        self.pattern = model.hessian_pattern
        self.size = model.size
        self._reference: dict[tuple, float] = {}

    @cached_property
    def mass(self) -> np.ndarray:
        m = self.model
        va = m.vertex_area[m.free_vertices]
        return np.concatenate([np.repeat(va, 3), m.edge_inertia])

    def light(self, t: float) -> Light:
        return self.schedule.light(t)

    def boundary(self, t: float) -> np.ndarray | None:
        """The clamped vertices' displacement (n_clamped, 3) at ``t``, or None (at rest)."""
        return None if self.motion is None else self.motion.at(t)

    def positions(self, u, t) -> np.ndarray:
        """The vertices' positions (N, 3) of the state ``u`` at ``t`` (the clamps moved)."""
        return self.model.positions(u, self.boundary(t))

    def evaluate(self, u, t, order=2):
        return self.model.evaluate(u, self.light(t), order, boundary=self.boundary(t))

    def load_derivative(self, u, t):
        return self._load_derivative(u, t, frozen=False)

    def _load_derivative(self, u, t, frozen):
        light, boundary = self.light(t), self.boundary(t)
        out = self.model.light_derivative(u, light, self.schedule.vector_rate(t), frozen=frozen, boundary=boundary)
        if self.motion is not None:
            out = out + self.model.boundary_derivative(u, light, boundary, self.motion.rate(t), frozen=frozen)
        return out

    def null_space(self, u, t):
        m = self.model
        pin = rigid.pin_of(m)
        if pin is None or len(m.spring_vertices):
            return None
        X = m.positions(u, self.boundary(t))
        r = X[m.free_vertices] - X[pin]
        out = np.zeros((m.n_dofs, 3))  # edge angles do not move in a rigid rotation
        for a in range(3):
            axis = np.zeros(3)
            axis[a] = 1.0
            out[:m.n_position_dofs, a] = np.cross(axis, r).ravel()
        return out

    @cached_property
    def roundoff_energy(self) -> float:
        """The energy a stress-free state shows through round-off alone."""
        m = self.model
        strain = np.finfo(float).eps * m.size / m.edge_length
        return ROUNDOFF_ENERGY * m.young * m.thickness * float(np.sum(m.area)) * strain**2

    @cached_property
    def _light_weights(self) -> np.ndarray:
        """Per face, the bending energy of a unit spontaneous curvature ``K0`` over the
        moduli: ``bend_coef (K0 : K0 + tr(K0)^2)``."""
        K0 = self.model.rest.K0
        return self.model.rest.bend_coef * (np.einsum("fij,fij->f", K0, K0) + np.einsum("fii->f", K0) ** 2)

    def light_energy_bound(self, light: Light) -> float:
        """An upper bound of the reference state's energy under ``light`` (the bending of
        the largest spontaneous curvature the light can give each face, ``I K0`` at
        ``|m . n| = 1``, or ``(|offset| + |weight| I) K0`` for a kinetic step, times
        ``LIGHT_BOUND_FACTOR``)."""
        mat = self.model.material
        scale = LIGHT_BOUND_FACTOR * (mat.shear + mat.lame + mat.bending)
        if light.weight is None and light.offset is None:
            if light.intensity == 0.0:
                return 0.0
            return scale * light.intensity**2 * float(np.sum(self._light_weights))
        c = light.intensity * (1.0 if light.weight is None else np.abs(light.weight))
        c = c + (0.0 if light.offset is None else np.abs(light.offset))
        return scale * float(np.sum(self._light_weights * c**2))

    def reference_energy(self, light: Light) -> float:
        """Energy of the reference state (``u = 0``) under ``light`` (cached by light)."""
        key = (light.intensity, *np.asarray(light.direction, float).tolist())
        if key not in self._reference:
            self._reference[key] = float(self.model.energy(np.zeros(self.n), light))
        return self._reference[key]

    def is_global_minimum(self, energy, t, tolerance) -> bool:
        light = self.light(t)
        floor = self.roundoff_energy
        if energy > tolerance**2 * self.light_energy_bound(light) + floor:
            return False  # the cheap gate: no state above it can be stress-free to the tolerance
        return energy <= tolerance**2 * self.reference_energy(light) + floor

    # -- what the output needs (the kinetic problem's have a history) ----------------
    def output_light(self, t: float, history=None) -> Light:
        """The light of a written state at ``t``."""
        return self.light(t)

    def cell_fields(self, history=None) -> dict:
        """Per-face fields of the problem's own state (none for the static model)."""
        return {}

    def improve(self, u, t):
        if rigid.pin_of(self.model) is None:
            return u
        moved, angle = rigid.best_rotation(self.model, u, self.light(t), energy_floor=self.roundoff_energy,
                                           boundary=self.boundary(t))
        return moved if angle else u


class StateShellProblem(ShellProblem):
    """The shell under the state coupling (docs/guide/coupling.md): no energy is
    minimised; its equilibria are the zeros of the force at fixed photo-curvature,
    ``F(u) = dE/du (u; kappa)`` with ``kappa = I (m . n_f(u)) K0``.

    ``evaluate`` gives ``F`` in the gradient's place and its exact Jacobian ``dF/du``
    (not symmetric) in the Hessian's (``potential`` is False: the solvers must factorise
    it as a general matrix and cannot minimise); the energy it reports is ``E(u; kappa(u))``,
    which is no potential of ``F``. :meth:`mechanical_hessian` is the energy's Hessian at
    the photo-curvature held, whose inertia is the state's mechanical stability. A rigid
    rotation changes no energy at fixed kappa, so there is no rotation to search for a
    better start (:meth:`improve` is the identity).

    **The gauge of a pinned sheet without springs.** At fixed kappa the energy does not
    change under a rigid rotation about the pin, so the force has no moment about it:
    ``R^T F = 0`` for every state, with ``R`` the three rotations
    (:meth:`~ShellProblem.null_space`). Three of the equations follow from the others,
    ``J^T`` has the rotations as its null space, and the steady states form a family, one
    per orientation: the light sets none. The sheet keeps its orientation: three unknowns
    (:attr:`gauge`, where the rotations are best resolved) are held at their values, their
    rows and columns of ``J`` (and of the mechanical Hessian) become the identity times the
    matrix's mean diagonal, and their residuals are left out (they vanish with the others').
    The system is then square and regular, and the mechanical Hessian's inertia is that of
    the sheet with its orientation held."""

    potential = False

    def __init__(self, model, schedule: Schedule, motion=None, shadows=None):
        super().__init__(model, schedule, motion)
        #: smooth self-shadowing (:class:`~.shading.SmoothShadows`), or None: every face lit
        self.shadows = shadows

    @cached_property
    def gauge(self) -> np.ndarray | None:
        """The unknowns held (class doc), or None: three, chosen by a pivoted QR of the
        rotations at the reference state (the best-conditioned 3 x 3 block)."""
        R = super().null_space(np.zeros(self.n), 0.0)
        if R is None:
            return None
        import scipy.linalg as sla

        _, _, pivots = sla.qr(R.T, mode="economic", pivoting=True)
        return np.sort(pivots[:R.shape[1]])

    @cached_property
    def _gauge_entries(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions in the pattern's data of the gauge's rows and columns, of its diagonal,
        and of every diagonal entry."""
        P = self.pattern
        rows = np.repeat(np.arange(P.shape[0]), np.diff(P.indptr))
        held = np.zeros(self.n, bool)
        held[self.gauge] = True
        on_diagonal = rows == P.indices
        return (np.flatnonzero(held[rows] | held[P.indices]), np.flatnonzero(held[rows] & on_diagonal),
                np.flatnonzero(on_diagonal))

    def _gauged_matrix(self, data: np.ndarray) -> np.ndarray:
        """``data`` with the gauge's rows and columns the identity times its mean diagonal."""
        entries, diagonal, every = self._gauge_entries
        scale = float(np.mean(np.abs(data[every])))
        data[entries] = 0.0
        data[diagonal] = scale
        return data

    def null_space(self, u, t):
        return None if self.gauge is not None else super().null_space(u, t)

    def shaded_light(self, u, t, light: Light | None = None) -> Light:
        """``light`` (the light at ``t``) with each face's weight times its visibility in
        state ``u`` (itself without smooth shadows)."""
        light = self.light(t) if light is None else light
        if self.shadows is None:
            return light
        return self.shadows.shaded(light, self.shadows.visibility(u, light, self.boundary(t)))

    def evaluate(self, u, t, order=2):
        light, boundary = self.light(t), self.boundary(t)
        vis = None
        lit = light
        if self.shadows is not None:
            vis = self.shadows.visibility(u, light, boundary)
            lit = self.shadows.shaded(light, vis)
        ev = self.model.evaluate(u, lit, order, frozen=True, boundary=boundary)
        if vis is not None and order >= 2:
            ev.low_rank = self.shadows.coupling(u, light, vis, boundary)
        if self.gauge is not None and order >= 1:
            ev.gradient[self.gauge] = 0.0
            if ev.hessian is not None:
                self._gauged_matrix(ev.hessian)
            if ev.low_rank is not None:
                for part in ev.low_rank:
                    part[self.gauge] = 0.0
        return ev

    def _load_derivative(self, u, t, frozen):
        if self.shadows is None:
            return super()._load_derivative(u, t, frozen)
        from .light import direction_derivatives

        light, boundary = self.light(t), self.boundary(t)
        vis = self.shadows.visibility(u, light, boundary)
        lit = self.shadows.shaded(light, vis)
        out = self.model.light_derivative(u, lit, self.schedule.vector_rate(t), frozen=frozen, boundary=boundary)
        rate = None
        if self.motion is not None:
            rate = self.motion.rate(t)
            out = out + self.model.boundary_derivative(u, lit, boundary, rate, frozen=frozen)
        _, psi, theta = self.schedule.at(t)
        _, dpsi, dtheta = self.schedule.rates(t)
        m_psi, m_theta = direction_derivatives(psi, theta)
        extra = self.shadows.load(u, light, vis, boundary, dpsi * m_psi + dtheta * m_theta, rate)
        return out if extra is None else out + extra

    def load_derivative(self, u, t):
        out = self._load_derivative(u, t, frozen=True)
        if self.gauge is not None:
            out[self.gauge] = 0.0
        return out

    def held_light(self, u, t) -> Light:
        """The light at ``t`` with the photo-curvature held at its value in state ``u``."""
        light = self.shaded_light(u, t)
        c = self.model.photo_factor(u, light, self.boundary(t))
        return Light(light.intensity, light.direction, weight=np.zeros(len(c)), offset=c)

    def mechanical_hessian(self, u, t):
        """The energy's Hessian at ``u`` with the photo-curvature held (symmetric; a pinned
        sheet's orientation held, class doc)."""
        data = self.model.evaluate(u, self.held_light(u, t), 2, boundary=self.boundary(t)).hessian
        return data if self.gauge is None else self._gauged_matrix(data)

    def relaxation(self, u, t):
        """The relaxation matrix of the protocol (solvers/relaxation.py): the mechanical
        Hessian, ``tau H dr'/dt = -J r'`` (docs/report/derivation.md "Photo-kinetics"), so the growth rates
        are per ``1 / tau``."""
        return self.mechanical_hessian(u, t)

    def coupling(self, u, t):
        """``(P, Q)`` with ``J = B + P Q`` exactly (the protocol's optional factorisation of the
        Jacobian through the state, solvers/relaxation.py): ``P = dF/dc`` (n, F) the force's
        derivative by each face's photo-curvature factor, ``Q = dc/du`` (F, n) the factor's
        derivative by the state (its normals' and, with smooth shadows, its visibility's);
        ``B`` is :meth:`relaxation`. Sparse; a pinned sheet's gauge rows of ``P`` and columns
        of ``Q`` are zero (its rows and columns of ``J`` and ``B`` are the same identity)."""
        light, boundary = self.light(t), self.boundary(t)
        m = self.model
        lit = light
        Q = None
        if self.shadows is not None:
            vis = self.shadows.visibility(u, light, boundary)
            lit = self.shadows.shaded(light, vis)
            Q = self.shadows.factor_derivative(u, light, vis, boundary)
        Qn = m.photo_factor_derivative(u, lit, boundary)
        Q = Qn if Q is None else Qn + Q
        P = m.photo_force(u, np.arange(len(m.triangles)), boundary)
        if self.gauge is not None:
            import scipy.sparse as sp

            keep = np.ones(self.n)
            keep[self.gauge] = 0.0
            P = sp.diags(keep) @ P
            Q = Q @ sp.diags(keep)
        return P.tocsc(), Q.tocsr()

    def held(self, u, t) -> "HeldProblem":
        """The potential problem of the photo-curvature held at its value in ``u`` (what the
        sheet minimises on the mechanical time scale when it snaps)."""
        return HeldProblem(self.model, self.schedule, self.held_light(u, t),
                           None if self.motion is None else HeldMotion(self.boundary(t)))

    def improve(self, u, t):
        return u


class HeldProblem(ShellProblem):
    """The shell under one light whatever ``t`` (a photo-curvature held: ``Light.offset``):
    the energy a mechanically unstable state goes down on the fast time scale."""

    def __init__(self, model, schedule: Schedule, light: Light, motion=None):
        super().__init__(model, schedule, motion)
        self._light = light

    def light(self, t: float) -> Light:
        return self._light

    def load_derivative(self, u, t):
        return np.zeros(self.n)

    def reference_energy(self, light: Light) -> float:
        return float(self.model.energy(np.zeros(self.n), light))

    def improve(self, u, t):
        return u


class HeldMotion:
    """The clamps held where they are (a :class:`~.boundary.ClampMotion`'s protocol: ``at``,
    ``rate``, ``times``): the boundary of a :class:`HeldProblem`."""

    def __init__(self, boundary: np.ndarray):
        self.boundary = np.asarray(boundary, dtype=float)
        self.times = np.empty(0)

    def at(self, t: float) -> np.ndarray:
        return self.boundary

    def rate(self, t: float, ahead: bool = True) -> np.ndarray:
        return np.zeros_like(self.boundary)
