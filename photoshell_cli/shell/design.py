"""A shell's design variables, the mixed derivatives of its force by them, and its objectives.

The variables are fields over the faces (``DESIGN_VARIABLES``, in this order in ``p``):

* ``"director"``: each face's director angle ``phi_f`` (radians) in its reference
  triangle's plane, ``d = cos(phi) a_f + sin(phi) (n_f x a_f)``, ``n_f`` the reference
  normal and ``a_f`` the x axis projected onto the triangle (the y axis where x is normal to
  it; :func:`director_frame`). On a sheet in the x-y plane ``phi`` is the angle from x, as
  in a case's ``[director]``;
* ``"weight"``: the light's per-face weight ``w_f``: the face is lit by ``I w_f`` (a
  projector's mask, ``0 <= w <= 1``; :attr:`~.light.Schedule.weight`).

:class:`ShellDesign` turns a shell problem (:class:`~.problem.ShellProblem`, the energy
coupling, or :class:`~.problem.StateShellProblem`, the state coupling) into a
:class:`DesignedProblem` at given values, the :class:`~..solvers.problem.DesignProblem` the
adjoint (:mod:`..solvers.adjoint`) differentiates.

**The mixed derivative** ``F_p``. Both variables act on a face's spontaneous curvature
``kappa_f = c_f K0_f`` only, ``K0_f`` the unit spontaneous curvature as the light's weight
scales it, ``w_f K0_f(phi_f)``:

* ``dK0_f/dphi_f = 3/2 abar^-1 ([E_i . d][E_j . dperp] + [E_i . dperp][E_j . d])``, per face
  in closed form (:func:`~.model.unit_spontaneous_curvature_derivative`), times ``w_f``;
* ``dK0_f/dw_f`` is the unscaled ``K0_f``;
* with smooth shadows (the state coupling) both are times the face's visibility ``v_f``, which
  depends on the state and not on ``p``.

The force's derivative along those ``dK0`` comes from the bending kernels, per face on its
element's unknowns, exactly (:meth:`~.model.ShellModel.spontaneous_force`): in one pass for
both variables, with the energy coupling's torque toward the lamp (its ``w_3 J_3`` term,
which the state coupling's force does not have). ``F_p^T lambda`` is then, per face, the dot
product of that column with ``lambda`` on the face's unknowns: ``O(F)``, no matrix.

A pinned sheet under the state coupling holds its orientation by three unknowns (the
problem's ``gauge``); their residuals are not equations, so their rows of ``F_p`` are zero.

**Objectives** (the protocol of :mod:`..solvers.adjoint`: ``evaluate(u, t, p)`` gives an
:class:`~..solvers.adjoint.ObjectiveValue`): :class:`ShapeDistance`
``1/2 sum_v A_v |x_v - x*_v|^2`` (``A_v`` the lumped reference area), :class:`RimHeight`
(the summary's ``rim_height``, linear in the state) and :class:`MeanMDotN` (its
``mean_m_dot_n``, through the normals).
"""

from __future__ import annotations

import numpy as np

from ..solvers.adjoint import ObjectiveValue
from .model import unit_spontaneous_curvature_derivative
from .names import DESIGN_VARIABLES
from .observables import sheet_orientation
from .problem import ShellProblem, StateShellProblem

DIRECTOR, WEIGHT = DESIGN_VARIABLES


def director_frame(vertices: np.ndarray, triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(a, b)`` (F, 3) each: the unit in-plane axes of each reference triangle, ``a`` the x
    axis projected onto its plane (the y axis where x is within 45 degrees of its normal),
    ``b = n x a``."""
    X, T = np.asarray(vertices, float), np.asarray(triangles, np.int64)
    n = np.cross(X[T[:, 1]] - X[T[:, 0]], X[T[:, 2]] - X[T[:, 0]])
    n /= np.linalg.norm(n, axis=1)[:, None]
    axis = np.where((np.abs(n[:, 0]) > np.sqrt(0.5))[:, None], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0])
    a = axis - np.sum(axis * n, axis=1)[:, None] * n
    a /= np.linalg.norm(a, axis=1)[:, None]
    return a, np.cross(n, a)


def director_from_angles(frame, angles) -> np.ndarray:
    """(F, 3) unit directors at ``angles`` (F,) (radians) in ``frame`` (:func:`director_frame`)."""
    a, b = frame
    phi = np.asarray(angles, float)[:, None]
    return np.cos(phi) * a + np.sin(phi) * b


def director_angles(frame, director) -> np.ndarray:
    """The angles (F,) of ``director`` (F, 3) in ``frame``, in (-pi, pi] (a director given in
    3-D is read by its part in the triangle's plane, as the model reads it)."""
    a, b = frame
    d = np.asarray(director, float)
    return np.arctan2(np.sum(d * b, axis=1), np.sum(d * a, axis=1))


class ShellDesign:
    """The design variables ``variables`` (a subset of ``DESIGN_VARIABLES``) of the shell
    ``problem`` (module doc): ``p`` lists each variable's ``F`` face values in turn.

    A director is designed on a nematic model only (an isotropic one has ``K0 = Id``, which no
    angle turns): its angles start at the model's director. The weight starts at the
    schedule's mask, or 1."""

    def __init__(self, problem, variables=DESIGN_VARIABLES):
        if type(problem) not in (ShellProblem, StateShellProblem):
            raise TypeError("a design needs a static ShellProblem (energy coupling) or StateShellProblem "
                            f"(state coupling), got {type(problem).__name__}")
        variables = tuple(variables)
        unknown = [v for v in variables if v not in DESIGN_VARIABLES]
        if unknown or not variables or len(set(variables)) != len(variables):
            raise ValueError(f"the design variables are distinct names among {DESIGN_VARIABLES}, got {variables}")
        model = problem.model
        if DIRECTOR in variables and model.director is None:
            raise ValueError("a director is designed on a nematic model: give the model a director to start from")
        self.base = problem
        self.variables = tuple(v for v in DESIGN_VARIABLES if v in variables)
        self.n_faces = len(model.triangles)
        self.m = self.n_faces * len(self.variables)
        self.frame = director_frame(model.vertices, model.triangles)

    def slice(self, variable: str) -> slice:
        """Where ``variable``'s face values sit in ``p``."""
        k = self.variables.index(variable)
        return slice(k * self.n_faces, (k + 1) * self.n_faces)

    def initial(self) -> np.ndarray:
        """``p`` of the base problem (class doc)."""
        parts = []
        for v in self.variables:
            if v == DIRECTOR:
                parts.append(director_angles(self.frame, self.base.model.director))
            else:
                w = self.base.schedule.weight
                parts.append(np.ones(self.n_faces) if w is None else np.array(w, float))
        return np.concatenate(parts)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """``(lower, upper)`` of ``p``: the angles free, the weights in [0, 1]."""
        lo, hi = [], []
        for v in self.variables:
            free = v == DIRECTOR
            lo.append(np.full(self.n_faces, -np.inf if free else 0.0))
            hi.append(np.full(self.n_faces, np.inf if free else 1.0))
        return np.concatenate(lo), np.concatenate(hi)

    def problem(self, p) -> "DesignedProblem":
        """The shell problem at ``p`` (the same coupling, supports and light schedule)."""
        p = np.array(p, dtype=float)
        if p.shape != (self.m,):
            raise ValueError(f"p must have {self.m} values ({len(self.variables)} x {self.n_faces} faces), "
                             f"got shape {p.shape}")
        base = self.base
        model, schedule = base.model, base.schedule
        if DIRECTOR in self.variables:
            model = model.with_director(director_from_angles(self.frame, p[self.slice(DIRECTOR)]))
        if WEIGHT in self.variables:
            schedule = schedule.masked(p[self.slice(WEIGHT)])
        if type(base) is StateShellProblem:
            shadows = base.shadows
            if shadows is not None and model is not base.model:
                from .shading import SmoothShadows

                shadows = SmoothShadows(model, shadows.elements)
            inner = StateShellProblem(model, schedule, base.motion, shadows)
        else:
            inner = ShellProblem(model, schedule, base.motion)
        return DesignedProblem(self, inner, p)


class DesignedProblem:
    """A shell problem at design values ``parameters`` (a
    :class:`~..solvers.problem.DesignProblem`): every protocol method is ``inner``'s; this
    adds the mixed derivatives (module doc)."""

    def __init__(self, design: ShellDesign, inner, parameters: np.ndarray):
        self.design = design
        self.inner = inner
        self.parameters = parameters
        self.n = inner.n
        self.pattern = inner.pattern
        self.size = inner.size
        self.potential = inner.potential

    def __getattr__(self, name):
        if name == "inner":   # not set yet (unpickling)
            raise AttributeError(name)
        return getattr(self.inner, name)

    def mixed(self, u, t) -> tuple[np.ndarray, np.ndarray]:
        """``(values, dofs)``: ``dF/dp_f`` of each face ``f`` and variable ``k`` (F, k, m) on
        the face's element unknowns ``dofs`` (F, m) (-1: none), at the state ``u`` and load
        ``t`` (module doc)."""
        inner, design = self.inner, self.design
        model = inner.model
        light, boundary = inner.light(t), inner.boundary(t)
        state = not inner.potential
        lit, v = light, 1.0
        if state and inner.shadows is not None:
            vis = inner.shadows.visibility(u, light, boundary)
            lit, v = inner.shadows.shaded(light, vis), vis.v
        F = design.n_faces
        scale = np.broadcast_to(np.asarray(v, float), (F,))
        rest = model.rest
        directions = []
        for var in design.variables:
            if var == DIRECTOR:
                w = scale if light.weight is None else scale * np.asarray(light.weight, float)
                dK = unit_spontaneous_curvature_derivative(rest.E1, rest.E2, rest.P, model.director)
                directions.append(w[:, None, None] * dK)
            else:
                directions.append(scale[:, None, None] * rest.K0)
        return model.spontaneous_force(u, lit, np.stack(directions, axis=1), frozen=state, boundary=boundary)

    def _gauged(self, x):
        gauge = getattr(self.inner, "gauge", None)
        if gauge is not None:
            x = np.array(x, dtype=float)
            x[gauge] = 0.0
        return x

    def parameter_jacobian_T(self, u, t, lam) -> np.ndarray:
        """``F_p^T lam`` (m,)."""
        values, dofs = self.mixed(u, t)
        lam_ext = np.append(self._gauged(lam), 0.0)   # slot -1 reads the 0 at the end
        per_face = np.einsum("fkc,fc->fk", values, lam_ext[dofs])
        return per_face.T.ravel()

    def parameter_jacobian(self, u, t, dp) -> np.ndarray:
        """``F_p dp`` (n,)."""
        values, dofs = self.mixed(u, t)
        k = len(self.design.variables)
        dpk = np.asarray(dp, float).reshape(k, self.design.n_faces).T
        out = np.zeros(self.n + 1)
        np.add.at(out, dofs.ravel(), np.einsum("fkc,fk->fc", values, dpk).ravel())
        return self._gauged(out[:self.n])


def _state_gradient(problem, per_vertex: np.ndarray) -> np.ndarray:
    """The gradient over ``problem``'s unknowns of a function whose derivative by each vertex's
    position is ``per_vertex`` (N, 3) (the clamped vertices' dropped, the edge angles' 0)."""
    model = problem.model
    g = np.zeros(problem.n)
    g[:model.n_position_dofs] = per_vertex[model.free_vertices].ravel()
    return g


class ShapeDistance:
    """``1/2 sum_v A_v |x_v - x*_v|^2`` over the vertices, ``A_v`` the lumped reference area
    (:attr:`~.model.ShellModel.vertex_area`) and ``target`` (N, 3) the positions ``x*``
    aimed at. ``problem`` maps a state to positions (its clamps where they are at ``t``)."""

    def __init__(self, problem, target):
        self.problem = problem
        self.target = np.array(target, dtype=float)
        if self.target.shape != problem.model.vertices.shape:
            raise ValueError(f"the target must be (N, 3) = {problem.model.vertices.shape}, got {self.target.shape}")

    def evaluate(self, u, t, p=None) -> ObjectiveValue:
        A = self.problem.model.vertex_area
        d = self.problem.positions(u, t) - self.target
        value = 0.5 * float(np.sum(A[:, None] * d * d))
        return ObjectiveValue(value, _state_gradient(self.problem, A[:, None] * d))


class RimHeight:
    """The rim height (:func:`~.observables.sheet_orientation`): the mean z of the boundary
    vertices less that of the clamped ones (linear in the state)."""

    def __init__(self, problem):
        self.problem = problem

    def evaluate(self, u, t, p=None) -> ObjectiveValue:
        model = self.problem.model
        X = self.problem.positions(u, t)
        value = sheet_orientation(model, X, np.array([0.0, 0.0, -1.0]))["rim_height"]
        per_vertex = np.zeros_like(X)
        rim, clamped = model.boundary_vertices, np.flatnonzero(model.clamped)
        if len(rim) and len(clamped):
            np.add.at(per_vertex[:, 2], rim, 1.0 / len(rim))
            np.add.at(per_vertex[:, 2], clamped, -1.0 / len(clamped))
        return ObjectiveValue(value, _state_gradient(self.problem, per_vertex))


class MeanMDotN:
    """The area-weighted mean of ``m . n_f`` over the faces (the summary's ``mean_m_dot_n``,
    :func:`~.observables.step_observables`) under the light at ``t``: how squarely the sheet
    faces the lamp (-1: face on). Its gradient is that of each face's normal
    (:meth:`~.model.ShellModel.photo_factor_derivative` of a unit light)."""

    def __init__(self, problem):
        self.problem = problem

    def evaluate(self, u, t, p=None) -> ObjectiveValue:
        from .light import Light

        model = self.problem.model
        boundary = self.problem.boundary(t)
        m = self.problem.light(t).direction
        weights = model.area / model.area.sum()
        value = float(weights @ (model.face_normals(u, boundary) @ m))
        unit = Light(1.0, m)
        gradient = model.photo_factor_derivative(u, unit, boundary).T @ weights
        return ObjectiveValue(value, np.asarray(gradient).ravel())


#: The deviatoric curvature (per length) below which :class:`AxisAlignment` treats a sheet as
#: having no axis, times the sheet's size: ``|D|`` is read as ``sqrt(|D|^2 + (AXIS_FLOOR /
#: size)^2)``, so a flat sheet's error is 1/2 (no alignment), smoothly.
AXIS_FLOOR = 1e-3


class AxisAlignment:
    """How far the sheet's axis is from the lamp's in-plane direction: ``sin^2`` of the angle
    between them (0 aligned, 1 across, 1/2 on average for a random one, and for a flat sheet).

    The shape's quadric ``z ~ q0 + q1 x + q2 y + (K_xx x^2 + 2 K_xy x y + K_yy y^2) / 2`` is fitted
    to the vertices' heights over their reference ``x, y`` (relative to the clamp point; least
    squares weighted by the vertices' areas): linear in the state. Its larger principal
    curvature's direction is ``phi``, with ``D = (K_xx - K_yy, 2 K_xy) = |D| (cos 2 phi, sin 2 phi)``,
    and the axis is across it, ``phi + 90`` degrees (the summary's ``axis_direction_deg``, which
    reads the mean curvature tensor instead). With ``theta`` the light's in-plane direction,
    ``sin^2(axis - theta) = (1 + D . (cos 2 theta, sin 2 theta) / |D|) / 2``, ``|D|`` floored
    smoothly (:data:`AXIS_FLOOR`). Under vertical light (no in-plane direction) the error is 0
    with no gradient."""

    def __init__(self, problem):
        self.problem = problem
        model = problem.model
        X = model.vertices
        clamped = np.asarray(model.clamped, bool)
        x0 = X[clamped].mean(axis=0) if np.any(clamped) else X.mean(axis=0)
        x, y = (X[:, 0] - x0[0]), (X[:, 1] - x0[1])
        basis = np.stack([np.ones_like(x), x, y, 0.5 * x * x, x * y, 0.5 * y * y], axis=1)
        s = np.sqrt(model.vertex_area)
        #: ``(K_xx, K_xy, K_yy)`` of the heights ``z`` (N,) are ``fit @ z``
        self.fit = np.linalg.pinv(s[:, None] * basis)[3:] * s[None, :]
        self.floor = AXIS_FLOOR / model.size

    def evaluate(self, u, t, p=None) -> ObjectiveValue:
        from .observables import VERTICAL_LIGHT

        m = self.problem.light(t).direction
        horizontal = np.asarray(m, float)[:2]
        if np.linalg.norm(horizontal) <= VERTICAL_LIGHT:
            return ObjectiveValue(0.0, np.zeros(self.problem.n))
        theta = np.arctan2(horizontal[1], horizontal[0])
        z = self.problem.positions(u, t)[:, 2]
        kxx, kxy, kyy = self.fit @ z
        D = np.array([kxx - kyy, 2.0 * kxy])
        size = float(np.sqrt(D @ D + self.floor**2))
        e = np.array([np.cos(2.0 * theta), np.sin(2.0 * theta)])
        value = 0.5 * (1.0 + float(D @ e) / size)
        dD = 0.5 * (e / size - (D @ e) * D / size**3)     # d value / d D
        dk = np.array([dD[0], 2.0 * dD[1], -dD[0]])        # by (K_xx, K_xy, K_yy)
        per_vertex = np.zeros_like(self.problem.model.vertices)
        per_vertex[:, 2] = dk @ self.fit
        return ObjectiveValue(value, _state_gradient(self.problem, per_vertex))
