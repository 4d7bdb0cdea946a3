"""Photo-kinetics: the shell whose photo-curvature lags the light (docs/guide/model.md).

Each face's spontaneous curvature is ``kappa = c K0`` with a scalar state
``c`` per face (``kappa`` starts at 0, and every update adds multiples of the
same ``K0``, so one number per face holds it). The rate law, with ``s = I v
(m . n_f)`` (``v`` the face's visibility):

* ``"relax"``:      ``tau dc/dt = s - c``;
* ``"accumulate"``: ``tau dc/dt = s`` (the paper's equation as written).

A backward-Euler time step from ``t0`` to ``t1``, with ``h = (t1 - t0) / tau``, is
``c1 = A c0 + B s(r1)`` with ``(A, B) = (1 / (1 + h), h / (1 + h))`` or ``(1, h)``,
together with the mechanical equilibrium ``dE/dr (r1; kappa1) = 0`` at the
photo-curvature ``kappa1 = c1 K0`` held (docs/report/derivation.md "Photo-kinetics"). ``c1`` is
eliminated: the step is the zero of the force ``F(r1) = dE/dr (r1; kappa1(r1))``
taken at fixed ``kappa1``, which is the state coupling's force
(:class:`~.problem.StateShellProblem`) under a light whose per-face ``offset`` is
``A c0`` and ``weight`` is ``B v`` (:class:`~.light.Light`): the same kernels, the
Jacobian exact and not symmetric. Under constant light its fixed point ``c = s(r)``,
``F = 0`` is the state-coupled static equilibrium whatever ``dt``. (An earlier
version substituted ``c1(r1)`` into the energy and minimised it: that kept the
energy coupling's torque scaled by ``B``, and the steady state moved with ``dt``;
it is withdrawn.) ``tau -> 0`` gives ``A -> 0``, ``B -> 1``: the static
state-coupled model. Shadows (``v``), ``shadows = "lagged"``, are evaluated on the state at
the start of the step along the light's direction there: binary, and fixed through the
step. ``"smooth"`` evaluates a smooth visibility on the state itself (:mod:`.shading`), with
its derivatives in the Jacobian: the history's row 1 is then the visibility at the step's end,
for the output only.

A stage of a higher-order scheme (TR-BDF2, :mod:`..solvers.kinetic`) is the same
problem with another known part: ``c = K + w dc/dt (c, r)`` at the stage's end, with
``K`` and ``w`` (seconds) given by the integrator, is ``c = A K + B s(r)`` with the
backward-Euler ``(A, B)`` of ``h = w / tau`` (:meth:`StepProblem.stage`).

:class:`KineticShellProblem` is the history protocol the time integrator
(:mod:`..solvers.kinetic`) knows: ``initial_history()``, ``step(history, u0,
t0)`` (a :class:`~..solvers.problem.Problem` whose load parameter is the
step's end time, which also offers the differential state ``c`` as ``state``,
its ``rate``, ``stage`` and ``value``), ``advance(step, u1, t1)`` and
``state_scale``. The history is a (2, F) array: row 0 the state ``c``, row 1
the visibility the step that made it used.

A clamp's prescribed motion (:class:`~.boundary.ClampMotion`) is part of every step's
load as it is of the static problem's: a step (and each stage) puts the clamped vertices
where the motion says at its own time, and the visibility, the rate and the new state are
measured with them there.
"""

from __future__ import annotations

import numpy as np

from .light import Light, Schedule
from .problem import ShellProblem, StateShellProblem
from .names import DEFAULT_SHADOW_WIDTH, KINETIC_LAWS, SHADOW_MODES
from .shading import SmoothShadows

RELAX, ACCUMULATE = KINETIC_LAWS
NO_SHADOWS, LAGGED, SMOOTH = SHADOW_MODES


def euler_coefficients(h: float, law: str) -> tuple[float, float]:
    """``(A, B)`` of the backward-Euler step ``c1 = A c0 + B s`` over ``h = dt / tau``."""
    if law == RELAX:
        return 1.0 / (1.0 + h), h / (1.0 + h)
    if law == ACCUMULATE:
        return 1.0, h
    raise ValueError(f"law must be one of {KINETIC_LAWS}, not {law!r}")


class StepProblem(StateShellProblem):
    """One backward-Euler step from ``(history, t0)`` (module doc): its load parameter ``t``
    is the step's end time (any ``t >= t0``). A non-potential problem (``potential`` False):
    ``evaluate`` gives the force at the step's photo-curvature held and its Jacobian;
    :meth:`relaxation` the mechanical Hessian there (the state's stability at each instant);
    :meth:`held` the potential problem of that photo-curvature held (what the sheet
    minimises on the mechanical time scale when it snaps)."""

    def __init__(self, model, schedule: Schedule, tau: float, law: str, history: np.ndarray, t0: float,
                 known: np.ndarray | None = None, weight: float | None = None, motion=None, shadows=None,
                 mask=None):
        super().__init__(model, schedule, motion, shadows)
        self.tau, self.law, self.t0 = float(tau), law, float(t0)
        self.history = history
        #: the projector's mask (:class:`~.mask.TurningMask`) or None; its weights at ``t0``
        #: light the step (held through it, as a lagged shade is)
        self.mask = mask
        self._lit = history[1] if mask is None else history[1] * mask.at(self.t0)
        #: a stage's ``c = known + weight dc/dt`` (:meth:`stage`); None: backward Euler from t0
        self.known, self.weight = known, weight

    def coefficients(self, t: float) -> tuple[float, float]:
        """``(A, B)`` of this step (or stage) ending at ``t``: ``c = A known + B s``."""
        h = max(t - self.t0, 0.0) if self.weight is None else self.weight
        return euler_coefficients(h / self.tau, self.law)

    def light(self, t: float) -> Light:
        I, psi, theta = self.schedule.at(t)
        A, B = self.coefficients(t)
        known = self.history[0] if self.weight is None else self.known
        base = Light.of(I, psi, theta)
        # the lagged visibility is the history's (times a mask's weights); a smooth one is the
        # state's (evaluate)
        return Light(base.intensity, base.direction, weight=B * self._lit, offset=A * known)

    # -- the stages of a higher-order scheme (module doc) ---------------------------------
    @property
    def state(self) -> np.ndarray:
        """The differential state ``c`` at the step's start (F,)."""
        return self.history[0]

    def rate(self, c: np.ndarray, u: np.ndarray, t: float) -> np.ndarray:
        """``dc/dt`` (per second) at the photo-curvature ``c``, the state ``u`` and time ``t``,
        with the step's visibility: ``(s - c) / tau`` or ``s / tau``."""
        base = self.schedule.light(t)
        lit = self.shaded_light(u, t, Light(base.intensity, base.direction, weight=self._lit))
        s = self.model.photo_factor(u, lit, self.boundary(t))
        return (s - c) / self.tau if self.law == RELAX else s / self.tau

    def stage(self, known: np.ndarray, weight: float) -> "StepProblem":
        """The implicit stage ``c = known + weight dc/dt (c, r)`` at its end (``weight`` in
        seconds, >= 0), with this step's visibility: the same problem, another offset."""
        return StepProblem(self.model, self.schedule, self.tau, self.law, self.history, self.t0,
                           known=known, weight=float(weight), motion=self.motion, shadows=self.shadows,
                           mask=self.mask)

    def sensitivity(self, u: np.ndarray, t: float):
        """``(F_known, Y_u, Y_known)`` of the stage at its zero ``u`` (solvers/kinetic.py, the
        shooting protocol): ``dF/dknown = (dF/dc) A``, ``dvalue/du = dc/du`` (its normals' and a
        smooth shade's part, ``B`` in the light's weight) and ``dvalue/dknown = A I``, from
        :meth:`~.problem.StateShellProblem.coupling`."""
        import scipy.sparse as sp

        P, Q = self.coupling(u, t)
        A, _ = self.coefficients(t)
        return P * A, Q, sp.identity(P.shape[1], format="csr") * A

    def parameter_sensitivity(self, u: np.ndarray, t: float):
        """``(F_p, Y_p)`` in the schedule's keyframe intensities (K of them) at the stage's zero
        ``u`` (solvers/kinetic_adjoint.py): the photo-curvature ``c = A known + B I v (m . n_f)``
        moves with the intensity at ``t`` by ``B v (m . n_f)`` (the value at a unit intensity
        without the offset; a smooth shade depends on the geometry only), the intensity with
        each keyframe's by the schedule's interpolation weight
        (:meth:`~.light.Schedule.intensity_weights`), and the force with ``c`` by ``P = dF/dc``:
        ``Y_p = y_I phi^T`` (F, K), ``F_p = P Y_p`` (n, K), dense."""
        light = self.light(t)
        unit = self.shaded_light(u, t, Light(1.0, light.direction, weight=light.weight))
        y_I = np.asarray(self.model.photo_factor(u, unit, self.boundary(t)), float)
        phi = self.schedule.intensity_weights(t)
        Y_p = np.outer(y_I, phi)
        P, _ = self.coupling(u, t)
        return np.asarray(P @ Y_p), Y_p

    def parameter_vjp(self, u: np.ndarray, t: float, ybar: np.ndarray, lam: np.ndarray) -> np.ndarray:
        """``Y_p^T ybar - F_p^T lam`` (solvers/kinetic_adjoint.py) in the parameters ``p`` =
        the keyframe intensities (K), then the mask's weights (F) when the step has a mask,
        without forming ``F_p``: with ``z = ybar - P^T lam`` (``F_p = P Y_p``), the intensities'
        part is ``phi (y_I . z)`` (:meth:`parameter_sensitivity`) and the weights'
        ``S(t0)^T (I y_w z)``, ``y_w`` the unit photo-curvature without the mask (the weights
        act at the step's start, :class:`~.mask.TurningMask`)."""
        P, _ = self.coupling(u, t)
        z = np.asarray(ybar, float) - np.asarray(P.T @ lam, float).ravel()
        light = self.light(t)
        unit = self.shaded_light(u, t, Light(1.0, light.direction, weight=light.weight))
        y_I = np.asarray(self.model.photo_factor(u, unit, self.boundary(t)), float)
        out = [self.schedule.intensity_weights(t) * float(y_I @ z)]
        if self.mask is not None:
            A, B = self.coefficients(t)
            bare = self.shaded_light(u, t, Light(light.intensity, light.direction, weight=B * self.history[1]))
            y_w = np.asarray(self.model.photo_factor(u, bare, self.boundary(t)), float)
            out.append(self.mask.pull(self.t0, y_w * z))
        return np.concatenate(out)

    def value(self, u: np.ndarray, t: float) -> np.ndarray:
        """The photo-curvature ``c`` of the solution ``u`` at ``t`` (F,)."""
        return self.model.photo_factor(u, self.shaded_light(u, t), self.boundary(t))

    def load_derivative(self, u, t):
        raise NotImplementedError("a kinetic step has no load tangent (the history changes with the step)")

    def reference_energy(self, light: Light) -> float:
        return float(self.model.energy(np.zeros(self.n), light))  # the offset makes every light new


class KineticShellProblem:
    """A :class:`~.model.ShellModel` under a schedule in seconds, with photo-kinetics of
    relaxation time ``tau`` (s) and ``law``, optional shadows (module doc), and optionally
    the clamps' prescribed motion (:class:`~.boundary.ClampMotion`, in seconds): every
    step's problem puts the clamped vertices where it says at the step's time."""

    #: each step is a non-potential problem (:class:`StepProblem`)
    potential = False

    def __init__(self, model, schedule: Schedule, tau: float, law: str = RELAX, shadows: str = NO_SHADOWS,
                 motion=None, shadow_width: float = DEFAULT_SHADOW_WIDTH, mask=None):
        euler_coefficients(0.0, law)  # checks the law
        if not tau > 0.0:
            raise ValueError(f"tau must be > 0, got {tau!r}")
        if shadows not in SHADOW_MODES:
            raise ValueError(f"shadows must be one of {SHADOW_MODES}, not {shadows!r}")
        if getattr(schedule, "weight", None) is not None:
            raise ValueError("a kinetic run's mask is its own (mask=, a shell.mask.TurningMask), not the "
                             "schedule's: the kinetic steps set the light's weight themselves")
        #: the projector's mask (:class:`~.mask.TurningMask`), or None
        self.mask = mask
        self.model, self.schedule = model, schedule
        self.tau, self.law, self.shadows = float(tau), law, shadows
        #: the smooth shade every step evaluates at its own state (None: lagged or none)
        self.smooth = SmoothShadows(model, shadow_width) if shadows == SMOOTH else None
        self.motion = motion
        base = ShellProblem(model, schedule, motion)
        self.boundary = base.boundary  # the clamped vertices' displacement at t (None: at rest)
        self.n, self.pattern, self.size, self.mass = base.n, base.pattern, base.size, base.mass

    @property
    def state_scale(self) -> float:
        """The scale of ``c``: the schedule's largest intensity (``c = I (m . n)`` at rest)."""
        return float(np.max(np.abs(self.schedule.intensity)))

    def initial_history(self) -> np.ndarray:
        F = len(self.model.triangles)
        return np.stack([np.zeros(F), np.ones(F)])

    def visibility(self, u: np.ndarray, t: float) -> np.ndarray:
        """1 on the faces the light at ``t`` reaches in state ``u``, 0 on the hidden ones
        (a face must lie a thickness upstream of a centroid to hide it)."""
        from ..kernels.shadow import hidden_faces

        m = self.model
        return 1.0 - hidden_faces(m.positions(u, self.boundary(t)), m.triangles, self.schedule.light(t).direction,
                                  m.thickness).astype(float)

    def step(self, history: np.ndarray, u0: np.ndarray, t0: float) -> StepProblem:
        """The problem of the step from the state ``u0`` with ``history`` at ``t0``."""
        h = history
        if self.shadows == LAGGED:
            h = np.stack([history[0], self.visibility(u0, t0)])
        elif self.smooth is not None:
            h = np.stack([history[0], np.ones(len(history[0]))])   # the state's visibility instead
        return StepProblem(self.model, self.schedule, self.tau, self.law, h, t0, motion=self.motion,
                           shadows=self.smooth, mask=self.mask)

    def advance(self, step: StepProblem, u1: np.ndarray, t1: float) -> np.ndarray:
        """The history at ``t1`` after the step ``step`` ended in the state ``u1`` (row 1:
        the visibility the step used, a smooth one at ``u1``)."""
        light = step.light(t1)
        if self.smooth is None:
            return np.stack([self.model.photo_factor(u1, light, self.boundary(t1)), step.history[1]])
        vis = self.smooth.visibility(u1, light, self.boundary(t1))
        c1 = self.model.photo_factor(u1, self.smooth.shaded(light, vis), self.boundary(t1))
        return np.stack([c1, vis.v])

    # -- what the output needs -------------------------------------------------------
    def output_light(self, t: float, history: np.ndarray) -> Light:
        """The light of a written state: its spontaneous curvature is ``c K0`` exactly."""
        base = self.schedule.light(t)
        return Light(base.intensity, base.direction, weight=np.zeros(len(history[0])), offset=history[0])

    def cell_fields(self, history: np.ndarray) -> dict:
        out = {"photo_curvature": np.array(history[0])}
        if self.shadows != NO_SHADOWS:
            out["lit"] = np.array(history[1])
        return out
