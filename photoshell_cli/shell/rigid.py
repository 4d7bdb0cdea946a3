"""A rigid rotation about the pin before Newton, for sheets held at one vertex.

A sheet pinned at one vertex (soft or no springs) turns toward the light as a
rigid body: with free rotations its energy is lowest when it stands edge-on
(``m . n = 0``: no light, no curvature). In Cartesian unknowns a large
rotation is a poor Newton direction (its linearisation stretches the sheet to
second order, so the line search keeps cutting it), and Newton would creep
there over many iterations. So before Newton the current state is rotated
rigidly about the pin by the rotation ``R(omega)`` (Rodrigues) that minimises
the energy over the three angles, by BFGS with the exact gradient
``dE/domega_a = sum_i g_i . (e_a x (x_i - p))`` of the rotated state
(the derivative of ``R(omega)`` at ``omega`` is taken through the rotated
positions, which is exact for the infinitesimal increment composed on the
left). Newton then only has to settle the shape.
"""

from __future__ import annotations

import numpy as np

#: Rotation angles below this (radians) are not worth applying.
MIN_ANGLE = 1e-10
#: Gradient tolerance of the three-parameter rotation search (energy relative to its start).
ROTATION_GTOL = 1e-10


def pin_of(model) -> int | None:
    """The single clamped vertex of a pinned sheet, or None."""
    clamped = np.flatnonzero(model.clamped)
    return int(clamped[0]) if len(clamped) == 1 else None


def rotation_matrix(omega) -> np.ndarray:
    """Rodrigues' formula for the rotation by ``|omega|`` about ``omega``."""
    theta = float(np.linalg.norm(omega))
    if theta < 1e-300:
        return np.eye(3)
    k = np.asarray(omega) / theta
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + np.sin(theta) * K + (1.0 - np.cos(theta)) * (K @ K)


def rotated(model, u_free, omega, pin, boundary=None) -> np.ndarray:
    """Free unknowns of the state ``u_free`` rotated rigidly by ``omega`` about the pin (at
    its rest position plus ``boundary``, the clamped vertices' displacement, if given)."""
    X = model.vertices
    cur = X + model.displacement(u_free, boundary)
    p = cur[pin]
    R = rotation_matrix(omega)
    new = p + (cur[model.free_vertices] - p) @ R.T
    # edge angles are measured from the faces' own normals: a rigid motion keeps them
    return np.concatenate([(new - X[model.free_vertices]).ravel(), u_free[model.n_position_dofs:]])


class _AtFloor(Exception):
    """The search reached the round-off floor of the energy at ``omega``: nothing is lower."""

    def __init__(self, omega):
        super().__init__()
        self.omega = np.array(omega, dtype=float)


def best_rotation(model, u_free, light, *, energy_floor=0.0, max_iterations=50, boundary=None):
    """The state rotated about the pin to the lowest energy (or ``u_free`` itself).

    The energy is a sum of non-negative terms, so a rotation whose energy is at
    or below ``energy_floor`` (the round-off of a stress-free state) is a best
    one: a state already there is returned as it is after one evaluation, and
    the search stops at the first rotation that gets there. (Without the floor a
    pinned sheet standing edge-on, step after step of a swivel, cost a full
    search on its round-off torque: up to 50 evaluations a step.) Returns
    ``(u, angle)``, ``angle`` the rotation applied in radians."""
    from scipy.optimize import minimize as scipy_minimize

    pin = pin_of(model)
    if pin is None:
        return u_free, 0.0
    X = model.vertices

    def fun(omega):
        u = rotated(model, u_free, omega, pin, boundary)
        ev = model.evaluate(u, light, 1, boundary=boundary)
        if not np.isfinite(ev.energy):
            return np.inf, np.zeros(3)
        cur = (X + model.displacement(u, boundary))
        r = cur[model.free_vertices] - cur[pin]
        g = ev.gradient[:model.n_position_dofs].reshape(-1, 3)
        return ev.energy, np.sum(np.cross(r, g), axis=0)  # sum_i r_i x g_i = dE/domega

    e0, g0 = fun(np.zeros(3))
    if not np.isfinite(e0) or e0 <= energy_floor or not np.any(g0):
        return u_free, 0.0
    scale = abs(e0) or 1.0

    def scaled(omega):
        if not np.any(omega):
            return 1.0, g0 / scale  # the start, evaluated above
        e, g = fun(omega)
        if e <= energy_floor:
            raise _AtFloor(omega)
        return e / scale, g / scale

    try:
        res = scipy_minimize(scaled, np.zeros(3), jac=True, method="BFGS",
                             options={"maxiter": max_iterations, "gtol": ROTATION_GTOL})
        omega, best = res.x, res.fun
    except _AtFloor as stop:
        omega, best = stop.omega, 0.0
    angle = float(np.linalg.norm(omega))
    if not np.isfinite(best) or best >= 1.0 or angle < MIN_ANGLE:
        return u_free, 0.0
    return rotated(model, u_free, omega, pin, boundary), angle
