"""Small problems with exact answers, for the solver layer (they speak the problem
protocol of photoshell_cli.solvers.problem, and know nothing of shells).

* :class:`Pitchfork`: ``E = (y - t)^2/2 + (1 - y) x^2/2 + x^4/4``. Primary branch
  ``x = 0, y = t``, stable for ``t < 1``; a supercritical pitchfork at ``t_c = 1``
  onto ``x^2 = 2 (t - 1), y = 2 t - 1`` (stable).
* :class:`DoubleWell`: ``E = p^4/4 - p^2/2 - t p + q^2/2`` in coordinates ``(p, q)``
  rotated by 30 degrees from ``(x, y)``. Equilibria ``t = p^3 - p``: two folds at
  ``p = -+1/sqrt(3)``, ``t = +-2/(3 sqrt(3))``; from the left branch the snap at
  the fold lands on ``p = 2/sqrt(3)`` (``p^3 - p - t_f = (p + 1/sqrt 3)^2 (p - 2/sqrt 3)``).
* :class:`ShallowWell`: ``E = -a x^2/2 + x^4/4 + (y - t)^2/2``: the state ``x = 0, y = t`` is
  an equilibrium for every ``t``, unstable by ``-a`` along ``x``; the minima are
  ``x = +-sqrt(a)``, where the eigenvalue is ``2 a``.
* :class:`DoublePitchfork`: ``E = (z - t)^2/2 + (1 - z) r^2/2 + r^4/4 + delta x^2 y^2``,
  ``r^2 = x^2 + y^2``: a double eigenvalue ``1 - t`` at ``t_c = 1`` on the primary
  branch; for ``delta > 0`` the branches along the axes are the stable ones,
  ``x^2 = 2 (t - 1)`` (or ``y``), ``z = 2 t - 1``.
* :class:`HeldPitchfork`: a non-potential toy with a state: ``E(u; kappa) = (a - kappa) x^2/2
  + x^4/4 + y^2/2`` at fixed ``kappa``, the state ``kappa = t (1 - b x^2)``. Steady states
  ``F = dE/du (u; kappa(u)) = 0``: ``x = 0`` for every ``t``, whose mechanical matrix ``B``
  (``E``'s Hessian at ``kappa`` held) loses definiteness at ``t = a``; past it the stable
  ``x^2 = (t - a) / (1 + t b)``, ``B = 2 (t - a) / (1 + t b)``, growth rates ``-(1 + t b)``
  and ``-1``. Newton on ``F`` from next to ``x = 0`` comes back to ``x = 0``; the held
  energy's minimum from there is ``x^2 = t - a``.
* :class:`TiltedHat`: ``E = k (x^2 + y^2 - 1)^2 / 4 - eps (x cos t + y sin t) + z^2 / 2``: a
  circular valley tilted toward the angle ``t``. Its one minimum is at the angle ``t`` and
  the radius ``rho > 1`` of ``k rho (rho^2 - 1) = eps``; along the valley the stiffness is
  ``eps cos(phi - t) / rho``, a neutral mode for ``eps << k`` (a buckled cone's orientation
  on a nearly isotropic disc, the lamp's azimuth ``t``).
* :class:`DriftingHopf`: a non-potential toy of 8 unknowns with a second parameter ``p`` (a
  problem family): its steady state ``phi(t)`` (closed form) loses stability in a Hopf point
  at ``t_c(p) = a + b p`` of frequency ``omega0 (1 + slope p)``; ``J`` is not normal, ``B`` is
  not the identity, six extra modes are stable; ``low_rank`` hands the Jacobian over as a
  banded part plus ``U V^T``. :class:`FadingHopf`: its frequency is ``omega0 sqrt(1 - p)``, a
  Bogdanov-Takens point at ``p = 1``. :class:`FoldingHopf`: two Hopf points ``t = a -+
  sqrt(p_f - p)`` meet at ``p_f`` (a fold of the Hopf curve in ``p``).
"""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp

from photoshell_cli.solvers.problem import Evaluation


class Toy:
    """The protocol for a dense toy energy: subclasses give ``n``, ``energy``,
    ``gradient``, ``hessian`` and ``load_gradient`` (dg/dt)."""

    size = 1.0

    def __init__(self):
        self.pattern = sp.csr_matrix(np.ones((self.n, self.n)))
        self.mass = np.ones(self.n)

    def evaluate(self, u, t, order=2):
        u = np.asarray(u, float)
        g = self.gradient(u, t) if order >= 1 else None
        return Evaluation(
            energy=float(self.energy(u, t)),
            gradient=g,
            force_scale=None if g is None else np.abs(g) + 1.0,
            hessian=None if order < 2 else np.asarray(self.hessian(u, t), float).ravel(),
        )

    def load_derivative(self, u, t):
        return self.load_gradient(np.asarray(u, float), t)

    def null_space(self, u, t):
        return None

    def is_global_minimum(self, energy, t, tolerance):
        return False

    def improve(self, u, t):
        return u


class Pitchfork(Toy):
    n = 2

    def energy(self, u, t):
        x, y = u
        return 0.5 * (y - t) ** 2 + 0.5 * (1 - y) * x * x + 0.25 * x**4

    def gradient(self, u, t):
        x, y = u
        return np.array([(1 - y) * x + x**3, (y - t) - 0.5 * x * x])

    def hessian(self, u, t):
        x, y = u
        return np.array([[1 - y + 3 * x * x, -x], [-x, 1.0]])

    def load_gradient(self, u, t):
        return np.array([0.0, -1.0])


class UpAndDown(Pitchfork):
    """The pitchfork with its load ``mu`` ramped up to ``top`` at ``t = top`` and down again
    (``mu = top - |t - top|``): up through the pitchfork at ``mu = 1`` and back to the
    symmetric branch on the way down."""

    top = 1.5

    def _mu(self, t):
        return self.top - abs(t - self.top)

    def energy(self, u, t):
        return super().energy(u, self._mu(t))

    def gradient(self, u, t):
        return super().gradient(u, self._mu(t))

    def hessian(self, u, t):
        return super().hessian(u, self._mu(t))

    def load_gradient(self, u, t):
        return (1.0 if t < self.top else -1.0) * super().load_gradient(u, self._mu(t))


class Monitor:
    """Asymmetry of a toy: the size of its symmetry-breaking coordinates; the
    orientation of (x, y) as an angle mod 180."""

    def __init__(self, broken=(0,)):
        self.broken = list(broken)

    def asymmetry(self, u, t=None):
        a = np.linalg.norm(np.asarray(u)[self.broken])
        return float(a / (1.0 + a))

    def orientation(self, u, v=None, t=None):
        w = np.asarray(u if v is None else v)[self.broken]
        if len(w) == 1:
            return (0.0 if w[0] >= 0 else 90.0), 1.0
        return float(np.degrees(np.arctan2(w[1], w[0])) % 180.0), 1.0


ROT = np.radians(30.0)
R = np.array([[np.cos(ROT), -np.sin(ROT)], [np.sin(ROT), np.cos(ROT)]])  # (x, y) = R (p, q)


class DoubleWell(Toy):
    n = 2
    FOLD_T = 2.0 / (3.0 * np.sqrt(3.0))
    FOLD_P = -1.0 / np.sqrt(3.0)
    SNAP_P = 2.0 / np.sqrt(3.0)

    def pq(self, u):
        return R.T @ u

    def energy(self, u, t):
        p, q = self.pq(u)
        return 0.25 * p**4 - 0.5 * p * p - t * p + 0.5 * q * q

    def gradient(self, u, t):
        p, q = self.pq(u)
        return R @ np.array([p**3 - p - t, q])

    def hessian(self, u, t):
        p, q = self.pq(u)
        return R @ np.diag([3 * p * p - 1, 1.0]) @ R.T

    def load_gradient(self, u, t):
        return R @ np.array([-1.0, 0.0])

    def state(self, p):
        return R @ np.array([p, 0.0])


class SpectatorWell(DoubleWell):
    """The double well and a soft third unknown that the load does not move (stiffness
    ``EPS``): near the fold its eigenvalue is below the fold mode's."""

    n = 3
    EPS = 1e-7

    def energy(self, u, t):
        return super().energy(u[:2], t) + 0.5 * self.EPS * u[2] ** 2

    def gradient(self, u, t):
        return np.append(super().gradient(u[:2], t), self.EPS * u[2])

    def hessian(self, u, t):
        H = np.zeros((3, 3))
        H[:2, :2] = super().hessian(u[:2], t)
        H[2, 2] = self.EPS
        return H

    def load_gradient(self, u, t):
        return np.append(super().load_gradient(u[:2], t), 0.0)

    def state(self, p):
        return np.append(super().state(p), 0.0)


class ShallowWell(Toy):
    n = 2

    def __init__(self, a):
        self.a = float(a)
        super().__init__()

    def energy(self, u, t):
        x, y = u
        return -self.a * x**2 / 2 + x**4 / 4 + (y - t) ** 2 / 2

    def gradient(self, u, t):
        x, y = u
        return np.array([-self.a * x + x**3, y - t])

    def hessian(self, u, t):
        x, _ = u
        return np.array([[-self.a + 3 * x**2, 0.0], [0.0, 1.0]])

    def load_gradient(self, u, t):
        return np.array([0.0, -1.0])


class DoublePitchfork(Toy):
    n = 3

    def __init__(self, delta=0.5):
        self.delta = delta
        super().__init__()

    def energy(self, u, t):
        x, y, z = u
        r2 = x * x + y * y
        return 0.5 * (z - t) ** 2 + 0.5 * (1 - z) * r2 + 0.25 * r2 * r2 + self.delta * x * x * y * y

    def gradient(self, u, t):
        x, y, z = u
        r2 = x * x + y * y
        d = self.delta
        return np.array([(1 - z) * x + r2 * x + 2 * d * x * y * y,
                         (1 - z) * y + r2 * y + 2 * d * x * x * y,
                         (z - t) - 0.5 * r2])

    def hessian(self, u, t):
        x, y, z = u
        r2 = x * x + y * y
        d = self.delta
        return np.array([[1 - z + r2 + 2 * x * x + 2 * d * y * y, 2 * x * y + 4 * d * x * y, -x],
                         [2 * x * y + 4 * d * x * y, 1 - z + r2 + 2 * y * y + 2 * d * x * x, -y],
                         [-x, -y, 1.0]])

    def load_gradient(self, u, t):
        return np.array([0.0, 0.0, -1.0])


class Steady(Toy):
    """A non-potential toy (``potential`` False): ``F`` in the gradient's place, ``J = dF/du``
    in the Hessian's, a relaxation ``du/ds = -F`` (``B = I``: ``relaxation``), and a
    reported scalar ``|F|^2 / 2`` for the energy. Subclasses give ``n``, ``residual``,
    ``jacobian`` and ``load_residual`` (dF/dt)."""

    potential = False

    def energy(self, u, t):
        return 0.5 * float(np.sum(self.residual(u, t) ** 2))

    def gradient(self, u, t):
        return self.residual(u, t)

    def hessian(self, u, t):
        return self.jacobian(u, t)

    def load_gradient(self, u, t):
        return self.load_residual(u, t)

    def relaxation(self, u, t):
        return np.eye(self.n).ravel()


class HopfToy(Steady):
    """``du/ds = -F``, ``F = -[a w1 - omega w2 - w1 r^2, omega w1 + a w2 - w2 r^2]`` with
    ``w = u - (t, 0)``, ``a = t - t_h``, ``r^2 = |w|^2``: the steady state ``u = (t, 0)`` has
    the growth rates ``a +- i omega``; a (supercritical) Hopf point at ``t = t_h`` of
    frequency ``omega``."""

    n = 2

    def __init__(self, t_h=0.3, omega=2.0):
        self.t_h, self.omega = float(t_h), float(omega)
        super().__init__()

    def residual(self, u, t):
        w1, w2 = u[0] - t, u[1]
        a, om, r2 = t - self.t_h, self.omega, w1 * w1 + w2 * w2
        return -np.array([a * w1 - om * w2 - w1 * r2, om * w1 + a * w2 - w2 * r2])

    def jacobian(self, u, t):
        w1, w2 = u[0] - t, u[1]
        a, om, r2 = t - self.t_h, self.omega, w1 * w1 + w2 * w2
        return -np.array([[a - r2 - 2 * w1 * w1, -om - 2 * w1 * w2],
                          [om - 2 * w1 * w2, a - r2 - 2 * w2 * w2]])

    def load_residual(self, u, t):
        w1, w2 = u[0] - t, u[1]
        # d/dt at fixed u: w1 moves by -1, a by +1
        return -np.array([w1, w2]) + self.jacobian(u, t) @ np.array([-1.0, 0.0])


class SteadyFold(Steady):
    """``F = [u1^2 + 2 u1 + 1 + t - t_f + beta u2, u2]``: steady states ``u2 = 0``, ``u1 = -1
    +- sqrt(t_f - t)``, growth rates ``-+2 sqrt(t_f - t)`` and ``-1`` (``J`` is not
    symmetric); a fold of the steady states at ``t = t_f``, where the load moves the critical
    mode (the left null vector ``(1, -beta)`` against ``dF/dt = (1, 0)``)."""

    n = 2

    def __init__(self, beta=0.5, t_f=0.93):
        self.beta, self.t_f = float(beta), float(t_f)
        super().__init__()

    def residual(self, u, t):
        return np.array([u[0] ** 2 + 2 * u[0] + 1.0 + t - self.t_f + self.beta * u[1], u[1]])

    def jacobian(self, u, t):
        return np.array([[2 * u[0] + 2.0, self.beta], [0.0, 1.0]])

    def load_residual(self, u, t):
        return np.array([1.0, 0.0])


def options(**overrides):
    """Path options from the case schema's defaults (one owner of every default),
    with ``overrides`` (names of :class:`PathOptions`, ``NewtonOptions`` fields as
    ``newton_<name>``, ``BifurcationOptions`` fields as ``bifurcation_<name>``)."""
    import dataclasses

    from photoshell_cli.case.load import validate
    from photoshell_cli.solvers.bifurcation import BifurcationOptions
    from photoshell_cli.solvers.newton import NewtonOptions
    from photoshell_cli.solvers.continuation.options import PathOptions

    resolved = validate({"light": {"keyframes": [{"time": 0.0, "intensity": 0.0, "psi": 0.0, "theta": 0.0}]}})
    d = {f"{section}.{k}": v for section, table in resolved.items() for k, v in table.items()}
    newton = NewtonOptions(tolerance=d["solver.tolerance"], max_iterations=d["solver.max_iterations"],
                           line_search=d["solver.line_search"], reuse=d["solver.reuse"],
                           valley_walks=d["solver.valley_walks"])
    bif = BifurcationOptions(eigenvalues=d["stability.eigenvalues"], tolerance=d["stability.critical_tolerance"],
                             detect=d["stability.detect"], split=d["stability.split"], sign=d["stability.sign"],
                             switch=d["stability.switch"], refine=d["stability.refine"])
    newton = dataclasses.replace(newton, **{k[7:]: v for k, v in overrides.items() if k.startswith("newton_")})
    bif = dataclasses.replace(bif, **{k[12:]: v for k, v in overrides.items() if k.startswith("bifurcation_")})
    rest = {k: v for k, v in overrides.items() if not k.startswith(("newton_", "bifurcation_"))}
    base = PathOptions(step=d["light.step"], min_step=d["light.min_step"], max_step=d["light.step"],
                       grow=d["solver.grow"], easy_iterations=d["solver.easy_iterations"],
                       max_cuts=d["solver.max_cuts"], path=d["solver.path"], newton=newton,
                       check_stability=d["solver.check_stability"], eigenvalues=d["stability.eigenvalues"],
                       eigensolver=d["solver.eigensolver"], predictor=d["solver.predictor"],
                       stop_after_split=False, bifurcation=bif, every_step=d["stability.every_step"])
    return dataclasses.replace(base, **rest)


def follow(problem, u0, start, end, monitor=None, landings=(), events=(), on_step=None, **overrides):
    """Follow ``problem`` from ``u0`` at ``start`` to ``end`` (watching ``events`` too);
    returns (follower, steps, states). ``on_step(rec, u)`` sees each step as it comes."""
    from photoshell_cli.solvers.linear import make_solver
    from photoshell_cli.solvers.continuation.follower import Follower

    extra = {}
    solver = make_solver("superlu", problem.pattern)
    if not getattr(problem, "potential", True):
        from photoshell_cli.solvers.unsymmetric import make_unsymmetric_solver

        extra["mechanical_solver"], solver = solver, make_unsymmetric_solver("superlu", problem.pattern)
    f = Follower(problem, solver, options(**overrides), start=start, end=end,
                 landings=landings, monitor=monitor, events=events, **extra)
    steps, states = [], []

    seen = on_step

    def on_step(rec, u):
        steps.append(rec)
        states.append(np.array(u))
        if seen is not None:
            seen(rec, u)

    u = f.initial(np.asarray(u0, float), on_step)
    f.run(u, start, 0, on_step)
    return f, steps, states


class TiltedHat(Toy):
    """``E = k (x^2 + y^2 - 1)^2 / 4 - eps (x cos t + y sin t) + z^2 / 2``: a circular valley
    of radius about 1, tilted toward the lamp's angle t. Its forces are measured against
    ``|g| + scale`` (``scale`` = eps unless given): a large ``scale`` makes the valley's
    force a small relative residual, as a shell's orientation force is against its
    stretching forces."""

    n = 3

    def __init__(self, k=1.0, eps=1e-7, scale=None):
        self.k, self.eps = float(k), float(eps)
        self.scale = self.eps if scale is None else float(scale)
        super().__init__()

    def radius(self) -> float:
        """The valley's radius at the minimum: the real root above 1 of k r^3 - k r - eps."""
        roots = np.roots([self.k, 0.0, -self.k, -self.eps])
        return float(max(r.real for r in roots if abs(r.imag) < 1e-12))

    def state(self, phi):
        rho = self.radius()
        return np.array([rho * np.cos(phi), rho * np.sin(phi), 0.0])

    def evaluate(self, u, t, order=2):
        ev = super().evaluate(u, t, order)
        if ev.gradient is not None:  # forces on the scale of the tilt (or of ``scale``), not of 1
            ev.force_scale = np.abs(ev.gradient) + self.scale
        return ev

    def energy(self, u, t):
        x, y, z = u
        return self.k / 4 * (x * x + y * y - 1) ** 2 - self.eps * (x * np.cos(t) + y * np.sin(t)) + z * z / 2

    def gradient(self, u, t):
        x, y, z = u
        a = self.k * (x * x + y * y - 1)
        return np.array([a * x - self.eps * np.cos(t), a * y - self.eps * np.sin(t), z])

    def hessian(self, u, t):
        x, y, _ = u
        k, a = self.k, self.k * (x * x + y * y - 1)
        return np.array([[a + 2 * k * x * x, 2 * k * x * y, 0.0], [2 * k * x * y, a + 2 * k * y * y, 0.0],
                         [0.0, 0.0, 1.0]])

    def load_gradient(self, u, t):
        return np.array([self.eps * np.sin(t), -self.eps * np.cos(t), 0.0])


class HeldPitchfork(Steady):
    """The non-potential toy with a state of the module doc (``a``, ``b``)."""

    n = 2

    def __init__(self, a=1.0, b=0.5):
        self.a, self.b = float(a), float(b)
        super().__init__()

    def kappa(self, u, t):
        return t * (1.0 - self.b * u[0] ** 2)

    def residual(self, u, t):
        x, y = u
        return np.array([(self.a - self.kappa(u, t)) * x + x**3, y])

    def jacobian(self, u, t):
        x = u[0]
        c = 1.0 + t * self.b
        return np.array([[self.a - t + 3 * c * x * x, 0.0], [0.0, 1.0]])

    def load_residual(self, u, t):
        x = u[0]
        return np.array([-x + self.b * x**3, 0.0])

    def relaxation(self, u, t):
        x = u[0]
        return np.array([[self.a - self.kappa(u, t) + 3 * x * x, 0.0], [0.0, 1.0]]).ravel()

    def held(self, u, t):
        return _HeldWell(self.a - self.kappa(u, t))

    def branch(self, t):
        """The stable steady state past ``t = a``."""
        return np.array([np.sqrt((t - self.a) / (1.0 + t * self.b)), 0.0])


class _HeldWell(Toy):
    """``E = c x^2/2 + x^4/4 + y^2/2`` whatever ``t`` (:class:`HeldPitchfork`'s held energy)."""

    n = 2

    def __init__(self, c):
        self.c = float(c)
        super().__init__()

    def energy(self, u, t):
        x, y = u
        return 0.5 * self.c * x * x + 0.25 * x**4 + 0.5 * y * y

    def gradient(self, u, t):
        x, y = u
        return np.array([self.c * x + x**3, y])

    def hessian(self, u, t):
        return np.array([[self.c + 3 * u[0] ** 2, 0.0], [0.0, 1.0]])

    def load_gradient(self, u, t):
        return np.zeros(2)


class DriftingHopf(Steady):
    """A Hopf point that moves with a second parameter ``p``: the problem ``family(p)`` of
    :mod:`photoshell_cli.solvers.continuation.hopf`.

    ``n = 8`` unknowns, ``w = u - phi(t)`` with the steady state ``phi(t) = (t, sin t, t^2/2,
    cos 2t, t^3/3, sin(3t)/3, exp(t/2), 1/(1 + t^2))``, and

        ``F = B (L(u) + C) w + c w^3`` (``w^3`` componentwise),

    ``B`` the relaxation matrix (tridiagonal, symmetric positive definite, not the identity).
    The critical pair lives on the unknowns ``(0, n - 1)`` (:data:`CRITICAL`), the six others
    are stable: ``L(u)`` is ``[[alpha, 1], [-kappa, alpha]]`` on the pair and ``diag(d)`` on the
    others, with ``alpha = a + b p - psi(u)``, ``kappa = omega(p)^2 - gamma alpha`` and ``psi(u)
    = u0 + u1 - sin u0`` (``psi(phi(t)) = t``: the Jacobian at the steady state moves with the
    state, not with ``t`` at fixed ``u``); ``C = X Y^T`` couples the pair's equations to the
    others (``J`` is not normal). At the steady state ``J = B (L + C)``, and ``J v = mu B v``
    has the eigenvalues of ``L + C``, block triangular: ``mu = alpha +- i sqrt(kappa)`` and
    ``d`` (positive: stable). So the state is stable for ``t < t_c(p) = a + b p`` and loses it
    there in a Hopf point of frequency ``omega(p)`` (:meth:`frequency_squared`: ``omega0^2 (1 +
    slope p)^2`` here).

    ``low_rank``: the Jacobian is handed over as its part in a banded pattern (``|i - j| <=
    2``) plus the rest, whose entries lie in the rows :data:`COUPLED` (the pair's and their
    neighbours' through ``B``), as ``low_rank = (U, V)``: ``U`` those rows' unit vectors, ``V``
    their entries outside the band (and a shift, :meth:`split`). The pair's own coupling is
    outside the band: the pattern part alone has no Hopf point there. Else the full dense
    Jacobian in a dense pattern. Both are the same problem."""

    n = 8
    CRITICAL = (0, 7)
    EXTRA = (1, 2, 3, 4, 5, 6)
    COUPLED = (0, 1, 6, 7)
    BAND = 2
    SHIFT = 3.0
    D = np.array([1.5, 1.8, 2.0, 2.4, 3.0, 3.5])
    CUBIC = 0.3
    GAMMA = 0.5

    def __init__(self, p=0.0, *, a=0.4, b=0.5, omega0=0.7, slope=0.3, low_rank=False):
        self.p, self.a, self.b, self.omega0, self.slope = float(p), float(a), float(b), float(omega0), float(slope)
        self.low_rank = bool(low_rank)
        super().__init__()
        n = self.n
        i, j = np.indices((n, n))
        self.band = np.abs(i - j) <= self.BAND
        if self.low_rank:
            self.pattern = sp.csr_matrix(self.band.astype(float))
            self.pattern.sort_indices()
        self.B = np.diag([2.0, 1.5, 2.5, 1.8, 2.2, 1.6, 2.4, 2.0]) + 0.4 * (np.eye(n, k=1) + np.eye(n, k=-1))
        X = np.array([[0.6, -0.3], [0.2, 0.5]])
        Y = np.array([[0.4, 0.1], [-0.2, 0.3], [0.5, -0.4], [0.1, 0.2], [-0.3, 0.6], [0.2, -0.1]])
        self.C = np.zeros((n, n))
        self.C[np.ix_(self.CRITICAL, self.EXTRA)] = X @ Y.T

    # -- the closed forms -----------------------------------------------------------------
    def hopf_time(self) -> float:
        return self.a + self.b * self.p

    def frequency_squared(self) -> float:
        return (self.omega0 * (1.0 + self.slope * self.p)) ** 2

    def frequency(self) -> float:
        return float(np.sqrt(self.frequency_squared()))

    def state(self, t) -> np.ndarray:
        return np.array([t, np.sin(t), t * t / 2, np.cos(2 * t), t**3 / 3, np.sin(3 * t) / 3, np.exp(t / 2),
                         1.0 / (1.0 + t * t)])

    def state_rate(self, t) -> np.ndarray:
        return np.array([1.0, np.cos(t), t, -2 * np.sin(2 * t), t * t, np.cos(3 * t), np.exp(t / 2) / 2,
                         -2 * t / (1.0 + t * t) ** 2])

    # -- the problem ------------------------------------------------------------------------
    def _psi(self, u):
        return u[0] + u[1] - np.sin(u[0]), np.array([1.0 - np.cos(u[0]), 1.0])

    def alpha(self, psi):
        """``alpha`` and ``d alpha / d psi`` (zero at the Hopf point, positive before it)."""
        return self.hopf_time() - psi, -1.0

    def _local(self, u):
        """``L(u)`` and ``dL/dpsi``."""
        psi, _ = self._psi(u)
        alpha, dalpha = self.alpha(psi)
        kappa = self.frequency_squared() - self.GAMMA * alpha
        c0, c1 = self.CRITICAL
        L = np.zeros((self.n, self.n))
        L[self.EXTRA, self.EXTRA] = self.D
        L[c0, c0] = L[c1, c1] = alpha
        L[c0, c1], L[c1, c0] = 1.0, -kappa
        dL = np.zeros((self.n, self.n))
        dL[c0, c0] = dL[c1, c1] = dalpha
        dL[c1, c0] = self.GAMMA * dalpha    # d(-kappa)/dpsi
        return L, dL

    def residual(self, u, t):
        w = u - self.state(t)
        L, _ = self._local(u)
        return self.B @ ((L + self.C) @ w) + self.CUBIC * w**3

    def jacobian(self, u, t):
        w = u - self.state(t)
        L, dL = self._local(u)
        _, dpsi = self._psi(u)
        J = self.B @ (L + self.C) + 3 * self.CUBIC * np.diag(w * w)
        J[:, :2] += np.outer(self.B @ (dL @ w), dpsi)
        return J

    def load_residual(self, u, t):
        w = u - self.state(t)
        L, _ = self._local(u)
        return -(self.B @ (L + self.C) + 3 * self.CUBIC * np.diag(w * w)) @ self.state_rate(t)

    def relaxation(self, u, t):
        return self._in_pattern(self.B)

    def _in_pattern(self, M):
        P = self.pattern
        rows = np.repeat(np.arange(self.n), np.diff(P.indptr))
        return np.asarray(M, float)[rows, P.indices]

    def split(self, J):
        """``(pattern data, (U, V))`` of a dense Jacobian of the low-rank variant: the band, and
        :data:`SHIFT` on the coupled rows' diagonal (without it the band is singular at the Hopf
        point, where the pair's columns hold only ``alpha B``), taken back in ``U V^T``."""
        rows = list(self.COUPLED)
        shift = np.zeros((self.n, self.n))
        shift[rows, rows] = self.SHIFT
        rest = np.where(self.band, 0.0, J) - shift
        others = np.setdiff1d(np.arange(self.n), rows)
        if np.any(rest[others]):
            raise AssertionError("the Jacobian has entries outside the band in rows other than COUPLED")
        return self._in_pattern(J + shift), (np.eye(self.n)[:, rows], rest[rows].T.copy())

    def evaluate(self, u, t, order=2):
        ev = super().evaluate(u, t, min(order, 1))
        if order >= 2:
            J = self.jacobian(np.asarray(u, float), t)
            if self.low_rank:
                ev.hessian, ev.low_rank = self.split(J)
            else:
                ev.hessian = self._in_pattern(J)
        return ev


class FadingHopf(DriftingHopf):
    """:class:`DriftingHopf` whose frequency falls to zero at ``p = 1``: ``omega(p)^2 =
    omega0^2 (1 - p)``. At ``p = 1`` the pair meets at zero in a Jordan block (``L``'s critical
    block ``[[0, 1], [0, 0]]`` at ``t = t_c``): a Bogdanov-Takens point at ``(p, t) = (1, a +
    b)``."""

    def frequency_squared(self) -> float:
        return self.omega0**2 * (1.0 - self.p)


class FoldingHopf(DriftingHopf):
    """:class:`DriftingHopf` whose Hopf curve folds in ``p``: ``alpha = (p_f - p) - (psi -
    a)^2``, so that the steady state is stable for ``|t - a| < sqrt(p_f - p)`` and has a Hopf
    point at either end (frequency ``omega(p)`` at both), ``t = a -+ sqrt(p_f - p)``
    (:meth:`hopf_time`: the lower one); the two meet at ``p = p_f`` and there is none past it."""

    def __init__(self, p=0.0, *, p_f=0.5, **kw):
        self.p_f = float(p_f)
        super().__init__(p, **kw)

    def hopf_time(self) -> float:
        return self.a - np.sqrt(self.p_f - self.p)

    def alpha(self, psi):
        return (self.p_f - self.p) - (psi - self.a) ** 2, -2.0 * (psi - self.a)

class DriftingFold(Steady):
    """A fold of the steady states that moves with a second parameter ``p``: the problem
    ``family(p)`` of :mod:`photoshell_cli.solvers.continuation.fold`.

    ``n = 6`` unknowns, ``w_k = u_k - q_k(p) u_0`` (``k = 1..5``) with ``q(p) = Q (1 + 0.2 p)``, and

        ``F_0 = u_0^2 + t - t_f(p) + beta u_1 + beta3 u_3 + mu w_2 u_0 + kappa w_1^2``,
        ``F_k = (A w)_k + gamma w_k^3``,

    ``A`` lower triangular with a positive diagonal (``J`` is not symmetric). The steady
    states are ``w = 0``, ``u_0^2 + c u_0 + t - t_f = 0`` with ``c = beta q_1 + beta3 q_3``: a
    fold at ``t* = t_f(p) + c^2 / 4``, ``u_0* = -c / 2`` (:meth:`fold_time`, :meth:`fold_state`),
    ``t_f(p) = a + b p + e p^2``, stable below it (growth rates ``-(2 u_0 + c)`` and ``A``'s).
    The ``mu`` and ``kappa`` terms vanish on the steady states but not in ``J`` and its
    derivatives: the fold's ``g_u`` must get them right.

    ``low_rank``: the Jacobian is handed over as its part in a tridiagonal pattern, with
    :data:`SHIFT` on row 0's diagonal, plus the rest as ``low_rank = (U, V)`` (as
    :class:`DriftingHopf`'s)."""

    n = 6
    Q = np.array([0.5, -0.3, 0.8, 0.2, -0.6])
    SHIFT = 3.0

    def __init__(self, p=0.0, *, a=0.9, b=0.4, e=-0.3, beta=0.7, beta3=-0.4, mu=0.6, kappa=0.5, gamma=0.3,
                 low_rank=False):
        self.p, self.a, self.b, self.e = float(p), float(a), float(b), float(e)
        self.beta, self.beta3, self.mu, self.kappa, self.gamma = beta, beta3, mu, kappa, gamma
        self.low_rank = bool(low_rank)
        super().__init__()
        n = self.n
        i, j = np.indices((n, n))
        self.band = np.abs(i - j) <= 1
        if self.low_rank:
            self.pattern = sp.csr_matrix(self.band.astype(float))
            self.pattern.sort_indices()
        self.A = np.diag([1.5, 2.0, 1.2, 2.5, 1.8]) + np.tril(np.full((5, 5), 0.3), -1)
        self.A[4, 1] = -0.5

    # -- the closed forms -----------------------------------------------------------------
    def q(self) -> np.ndarray:
        return self.Q * (1.0 + 0.2 * self.p)

    def c(self) -> float:
        q = self.q()
        return self.beta * q[0] + self.beta3 * q[2]

    def fold_time(self) -> float:
        return self.a + self.b * self.p + self.e * self.p**2 + self.c() ** 2 / 4.0

    def state(self, u0) -> np.ndarray:
        """The steady state (on ``w = 0``) with first unknown ``u0``."""
        return np.concatenate([[u0], self.q() * u0])

    def fold_state(self) -> np.ndarray:
        return self.state(-self.c() / 2.0)

    def stable_state(self, t) -> np.ndarray:
        """The stable steady state at ``t`` below the fold."""
        c = self.c()
        return self.state((-c + np.sqrt(c * c - 4.0 * (t - self.fold_time() + c * c / 4.0))) / 2.0)

    # -- the problem ------------------------------------------------------------------------
    def _w(self, u):
        return u[1:] - self.q() * u[0]

    def residual(self, u, t):
        w = self._w(u)
        tf = self.a + self.b * self.p + self.e * self.p**2
        f0 = u[0] ** 2 + t - tf + self.beta * u[1] + self.beta3 * u[3] + self.mu * w[1] * u[0] \
            + self.kappa * w[0] ** 2
        return np.concatenate([[f0], self.A @ w + self.gamma * w**3])

    def jacobian(self, u, t):
        n, q, w = self.n, self.q(), self._w(u)
        dw = np.zeros((5, n))           # dw/du
        dw[:, 0] = -q
        dw[:, 1:] = np.eye(5)
        J = np.zeros((n, n))
        J[0] = self.mu * u[0] * dw[1] + 2 * self.kappa * w[0] * dw[0]
        J[0, 0] += 2 * u[0] + self.mu * w[1]
        J[0, 1] += self.beta
        J[0, 3] += self.beta3
        J[1:] = (self.A + np.diag(3 * self.gamma * w * w)) @ dw
        return J

    def load_residual(self, u, t):
        return np.eye(self.n)[0]

    def _in_pattern(self, M):
        P = self.pattern
        rows = np.repeat(np.arange(self.n), np.diff(P.indptr))
        return np.asarray(M, float)[rows, P.indices]

    def evaluate(self, u, t, order=2):
        ev = super().evaluate(u, t, min(order, 1))
        if order >= 2:
            J = self.jacobian(np.asarray(u, float), t)
            if self.low_rank:
                shift = np.zeros((self.n, self.n))
                shift[0, 0] = self.SHIFT
                rest = np.where(self.band, 0.0, J) - shift
                rows = np.flatnonzero(np.any(rest != 0.0, axis=1))
                ev.hessian = self._in_pattern(J + shift)
                ev.low_rank = (np.eye(self.n)[:, rows], rest[rows].T.copy())
            else:
                ev.hessian = self._in_pattern(J)
        return ev


class CuspFold(Steady):
    """Two folds that meet in a cusp at ``p = 0``: ``F = [u_0^3 - p u_0 + t + 0.5 u_1, 2 u_1 -
    u_0^2]``. The steady states have ``u_1 = u_0^2 / 2`` and ``t = p u_0 - u_0^3 - u_0^2 / 4``; for
    the folds ``3 u_0^2 + u_0 / 2 - p = 0`` (:meth:`fold_u0`), two of them for ``p > -1/48``, meeting
    at the cusp ``p = -1/48``, ``u_0 = -1/12``."""

    n = 2
    CUSP = -1.0 / 48.0

    def __init__(self, p=0.5):
        self.p = float(p)
        super().__init__()

    def fold_u0(self, sign=1.0) -> float:
        return (-0.5 + sign * np.sqrt(0.25 + 12.0 * self.p)) / 6.0

    def fold_time(self, sign=1.0) -> float:
        u0 = self.fold_u0(sign)
        return self.p * u0 - u0**3 - u0**2 / 4.0

    def fold_state(self, sign=1.0) -> np.ndarray:
        u0 = self.fold_u0(sign)
        return np.array([u0, u0 * u0 / 2.0])

    def residual(self, u, t):
        return np.array([u[0] ** 3 - self.p * u[0] + t + 0.5 * u[1], 2.0 * u[1] - u[0] ** 2])

    def jacobian(self, u, t):
        return np.array([[3 * u[0] ** 2 - self.p, 0.5], [-2.0 * u[0], 2.0]])

    def load_residual(self, u, t):
        return np.array([1.0, 0.0])


class _RelaxationStep(Toy):
    """What the backward-Euler step toys share: ``(A, B) = (1, h) / (1 + h)`` of ``c = A known +
    B s`` (``tau = 1``; ``h`` the step from ``t0`` to the load parameter ``t``, or a stage's fixed
    ``weight``), the residual's half square as the energy, the residual as the gradient."""

    potential = False
    weight = None

    def coefficients(self, t):
        h = (t - self.t0) if self.weight is None else self.weight
        h = max(float(h), 0.0)
        return 1.0 / (1.0 + h), h / (1.0 + h)

    def energy(self, u, t):
        return 0.5 * float(np.sum(self.residual(u, t) ** 2))

    def gradient(self, u, t):
        return self.residual(u, t)

    @property
    def state(self):
        return self.known


class HopfStage(_RelaxationStep):
    """A time step (or an implicit stage) of :class:`HopfKinetic`: the zero ``u`` of the
    force ``F(u) = dE/du (u; c)`` at the differential state ``c = A known + B s(u)`` held,
    ``(A, B) = (1, h) / (1 + h)`` (``tau = 1``): ``c = known + w (s(u) - c)``, backward
    Euler's ``c1 = c0 + dt dc/dt (c1)`` for ``known = c0``, ``w = dt``. As the step from ``c0``
    at ``t0``, ``w = t - t0`` follows the load parameter ``t`` (the step's end time); as a
    stage (``weight``) it is fixed. It speaks the TR-BDF2 protocol and the linearisation
    ``sensitivity`` (solvers/kinetic.py)."""

    def __init__(self, kinetic, known, t0=0.0, weight=None):
        self.kinetic, self.known, self.t0, self.weight = kinetic, np.asarray(known, float), float(t0), weight
        self.n = kinetic.n
        super().__init__()

    def c(self, u, t):
        A, B = self.coefficients(t)
        return A * self.known + B * self.kinetic.s(u[:-1])

    def residual(self, u, t):
        return self.kinetic.force(u, self.c(u, t))

    def hessian(self, u, t):
        _, B = self.coefficients(t)
        J = self.kinetic.mechanical(u, self.c(u, t))
        m = self.kinetic.m
        J[:m, :m] -= B * self.kinetic.ds(u[:-1])   # dF/dc = -I on the first m rows
        return J

    def relaxation(self, u, t):
        return self.kinetic.mechanical(u, self.c(u, t)).ravel()

    def held(self, u, t):
        return _HopfHeld(self.kinetic, self.c(u, t))

    # the TR-BDF2 protocol and the linearisation (solvers/kinetic.py)
    def rate(self, y, u, t):
        return self.kinetic.s(u[:-1]) - y

    def stage(self, known, weight):
        return HopfStage(self.kinetic, known, self.t0, float(weight))

    def value(self, u, t):
        return self.c(u, t)

    def sensitivity(self, u, t):
        A, B = self.coefficients(t)
        m, n = self.kinetic.m, self.kinetic.n
        F_known = np.zeros((n, m))
        F_known[:m] = -A * np.eye(m)
        Y_u = np.zeros((m, n))
        Y_u[:, :m] = B * self.kinetic.ds(u[:-1])
        return F_known, Y_u, A * np.eye(m)

    def parameter_sensitivity(self, u, t):
        """``(F_p, Y_p)`` in the one parameter ``mu`` (solvers/kinetic_adjoint.py): ``ds/dmu``
        is ``q``'s own ``(x, y)``, and ``F`` moves with ``c`` by ``dF/dc = -I``."""
        _, B = self.coefficients(t)
        m, n = self.kinetic.m, self.kinetic.n
        Y_p = np.zeros((m, 1))
        Y_p[:2, 0] = B * u[:2]
        F_p = np.zeros((n, 1))
        F_p[:m] = -Y_p
        return F_p, Y_p


class Charging:
    """A problem with a history of one state and one parameter, for the discrete adjoint
    (solvers/kinetic_adjoint.py): ``dc/dt = p (1 + w) - c`` (``tau = 1``), ``w = c`` the
    equilibrium of ``(w - c)^2 / 2``. Backward Euler's step, ``c_k = A c_{k-1} + B p (1 +
    c_k)`` with ``(A, B) = (1, h) / (1 + h)``, is the closed form ``c_k = (A c_{k-1} + B p) /
    (1 - B p)``, and so is its derivative in ``p`` (:meth:`run`)."""

    potential = False
    size = 1.0
    state_scale = 1.0
    n = m = 1

    def __init__(self, p):
        self.p = float(p)
        self.pattern = sp.csr_matrix(np.ones((1, 1)))
        self.mass = np.ones(1)

    def initial_history(self):
        return np.zeros(1)

    def step(self, history, u0, t0):
        return ChargingStep(self, history, t0)

    def advance(self, step, u1, t1):
        return step.value(u1, t1)

    def run(self, times):
        """``(c_k, dc_k/dp)`` at every time of ``times`` (from ``c_0 = 0``), in closed form."""
        c, dc, out = 0.0, 0.0, [(0.0, 0.0)]
        for t0, t1 in zip(times[:-1], times[1:]):
            h = t1 - t0
            A, B = 1.0 / (1.0 + h), h / (1.0 + h)
            c_new = (A * c + B * self.p) / (1.0 - B * self.p)
            dc = (A * dc + B * (1.0 + c_new)) / (1.0 - B * self.p)
            c = c_new
            out.append((c, dc))
        return np.array(out)


class ChargingStep(_RelaxationStep):
    """A backward-Euler step of :class:`Charging` from ``known`` at ``t0``, to its load
    parameter ``t``: the zero of ``F(w) = w - c(w)``, ``c = A known + B p (1 + w)``."""

    def __init__(self, kinetic, known, t0):
        self.kinetic, self.known, self.t0, self.n = kinetic, np.asarray(known, float), float(t0), 1
        super().__init__()

    def value(self, u, t):
        A, B = self.coefficients(t)
        return A * self.known + B * self.kinetic.p * (1.0 + u)

    def residual(self, u, t):
        return u - self.value(u, t)

    def hessian(self, u, t):
        _, B = self.coefficients(t)
        return np.array([[1.0 - B * self.kinetic.p]])

    def sensitivity(self, u, t):
        A, B = self.coefficients(t)
        return -A * np.eye(1), B * self.kinetic.p * np.eye(1), A * np.eye(1)

    def parameter_sensitivity(self, u, t):
        _, B = self.coefficients(t)
        Y_p = B * (1.0 + u).reshape(1, 1)
        return -Y_p, Y_p


class _HopfHeld(Toy):
    """:class:`HopfKinetic`'s mechanical energy at ``c`` held."""

    def __init__(self, kinetic, c):
        self.kinetic, self.c, self.n = kinetic, c, kinetic.n
        super().__init__()

    def energy(self, u, t):
        return self.kinetic.mechanical_energy(u, self.c)

    def gradient(self, u, t):
        return self.kinetic.force(u, self.c)

    def hessian(self, u, t):
        return self.kinetic.mechanical(u, self.c)

    def load_gradient(self, u, t):
        return np.zeros(self.n)


class HopfKinetic:
    """A problem with a history (solvers/kinetic.py) whose differential state ``c`` in R^m
    (the history; m = 2 + len(decay)) relaxes as ``dc/dt = s(u) - c`` (``tau = 1``), ``u =
    (w, z)`` (n = m + 1) in the mechanical equilibrium of ``E(u; c) = |w - c|^2/2 + (z -
    |w|^2)^2/2`` at ``c`` held, so ``w = c``, ``z = |c|^2``. With ``s`` the complex ``(1 + mu
    + i omega) q - |q|^2 q`` of ``q = w_1 + i w_2`` and ``(1 - lambda_j) w_j`` on the others,
    the motion is the supercritical Hopf normal form

        ``dq/dt = (mu + i omega) q - |q|^2 q``,   ``dc_j/dt = -lambda_j c_j``:

    for ``mu < 0`` a focus (the rates ``mu +- i omega``), for ``mu > 0`` the stable cycle
    ``|q| = sqrt(mu)`` of period ``2 pi / omega``, Floquet multipliers 1, ``exp(-2 mu T)`` and
    ``exp(-lambda_j T)``.

    Backward Euler at a fixed ``dt`` keeps the rotational symmetry, so its answers are closed
    forms too. A run: ``q_k = q_{k+1} (1 - dt (mu - |q_{k+1}|^2 + i omega))`` turns by
    ``arcsin(omega dt)`` a step on the circle ``|q|^2 = mu - (1 - sqrt(1 - omega^2 dt^2)) /
    dt`` (its onset ``mu_dt`` where that is 0), and decays below it by ``|1 - dt (mu + i
    omega)|^-1`` a step. An orbit of N steps a period (shooting): ``1 - dt a = cos(2 pi /
    N)``, ``omega dt = sin(2 pi / N)`` with ``a = mu - |q|^2``, so ``T_N = N sin(2 pi / N) /
    omega``, ``|q|^2 = mu - omega tan(pi / N)``, and the nontrivial multipliers ``(1 + 2 dt
    |q|^2 cos(2 pi / N))^-N`` and ``(1 + lambda_j dt)^-N``."""

    potential = False
    size = 1.0
    state_scale = 1.0

    def __init__(self, mu, omega=2 * np.pi, decay=(), start=(0.1, 0.0)):
        self.mu, self.omega = float(mu), float(omega)
        self.decay = np.asarray(decay, float)
        self.m = 2 + len(self.decay)
        self.n = self.m + 1
        self.start = np.zeros(self.m)
        self.start[:len(start)] = start
        self.pattern = sp.csr_matrix(np.ones((self.n, self.n)))
        self.mass = np.ones(self.n)

    # the model
    def s(self, w):
        x, y = w[0], w[1]
        r2, a = x * x + y * y, 1.0 + self.mu
        return np.concatenate([[a * x - self.omega * y - r2 * x, self.omega * x + a * y - r2 * y],
                               (1.0 - self.decay) * w[2:]])

    def ds(self, w):
        x, y = w[0], w[1]
        a = 1.0 + self.mu
        D = np.diag(np.concatenate([[0.0, 0.0], 1.0 - self.decay]))
        D[:2, :2] = [[a - 3 * x * x - y * y, -self.omega - 2 * x * y],
                     [self.omega - 2 * x * y, a - x * x - 3 * y * y]]
        return D

    def mechanical_energy(self, u, c):
        w, z = u[:-1], u[-1]
        return 0.5 * float(np.sum((w - c) ** 2)) + 0.5 * (z - w @ w) ** 2

    def force(self, u, c):
        w, z = u[:-1], u[-1]
        e = z - w @ w
        return np.append((w - c) - 2.0 * e * w, e)

    def mechanical(self, u, c):
        w, z = u[:-1], u[-1]
        e = z - w @ w
        H = np.zeros((self.n, self.n))
        H[:-1, :-1] = (1.0 - 2.0 * e) * np.eye(self.m) + 4.0 * np.outer(w, w)
        H[:-1, -1] = H[-1, :-1] = -2.0 * w
        H[-1, -1] = 1.0
        return H

    # the history protocol
    def initial_history(self):
        return self.start.copy()

    def step(self, history, u0, t0):
        return HopfStage(self, history, t0)

    def advance(self, step, u1, t1):
        return step.value(u1, t1)

    # closed forms (class doc)
    def run_radius(self, dt):
        """The radius of backward Euler's cycle at the fixed step ``dt`` (NaN below its onset)."""
        r2 = self.mu - self.run_onset(dt)
        return math.sqrt(r2) if r2 > 0 else math.nan

    def run_onset(self, dt):
        return (1.0 - math.sqrt(1.0 - (self.omega * dt) ** 2)) / dt

    def run_period(self, dt):
        return 2 * math.pi * dt / math.asin(self.omega * dt)

    def run_rate(self, dt):
        """The growth rate (per unit time) of the amplitude of backward Euler's focus, its small
        oscillations about ``q = 0``: negative below the onset."""
        return -math.log(abs(1.0 - dt * complex(self.mu, self.omega))) / dt

    def orbit(self, steps):
        """``(T_N, |q|, multiplier)`` of backward Euler's orbit of ``steps`` steps a period."""
        N = steps
        T = N * math.sin(2 * math.pi / N) / self.omega
        r2 = self.mu - self.omega * math.tan(math.pi / N)
        dt = T / N
        return T, math.sqrt(r2), (1.0 + 2.0 * dt * r2 * math.cos(2 * math.pi / N)) ** (-N)
