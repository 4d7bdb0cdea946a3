"""Shape observables of a shell state, and the monitor the bifurcation analysis reads.

The solvers know a state only as a vector; what "symmetric" means for a
shell lives here. A bowl has equal principal values of its area-averaged
curvature tensor, a cylinder or cone one large and one small:
:class:`ShapeMonitor` reports the anisotropy ``(k1 - k2) / (|k1| + |k2|)`` as
the state's asymmetry, and the direction across which a state or a mode
curls the sheet as its orientation.
"""

from __future__ import annotations

import numpy as np

#: Curvatures below this (times the sheet's size) count as flat: their anisotropy is 0.
FLAT_CURVATURE = 1e-9
#: Anisotropy below which a shape counts as isotropic: it has no axis to track the light.
TRACKING_ANISOTROPY = 0.05
#: Horizontal part |sin psi| of the light below which it has no in-plane direction.
VERTICAL_LIGHT = 1e-9
#: Length of the finite difference of a mode's orientation, relative to the sheet's size.
MODE_DIFFERENCE = 1e-4


def principal(c) -> tuple[float, float, float]:
    """Principal values (larger first) and the direction (deg, mod 180) of the
    larger one, of a tensor given as (xx, yy, xy)."""
    K = np.array([[c[0], c[2]], [c[2], c[1]]])
    w, V = np.linalg.eigh(K)
    direction = float(np.degrees(np.arctan2(V[1, 1], V[0, 1])) % 180.0)
    return float(w[1]), float(w[0]), direction


def anisotropy(k1: float, k2: float, size: float = 1.0) -> float:
    """``(k1 - k2) / (|k1| + |k2|)``: 0 for a bowl, 1 for a cylinder, 0 when flat
    (``|k1| + |k2|`` below ``FLAT_CURVATURE / size``)."""
    s = abs(k1) + abs(k2)
    return 0.0 if s * size <= FLAT_CURVATURE else float(abs(k1 - k2) / s)


def shape_of(model, u, boundary=None) -> dict:
    """``k1, k2`` (mean principal curvatures), the direction of ``k1`` and the anisotropy."""
    k1, k2, d = principal(model.mean_curvature_tensor(u, boundary))
    return {"k1": k1, "k2": k2, "direction": d, "anisotropy": anisotropy(k1, k2, model.size)}


def mode_orientation(model, u, v, boundary=None) -> tuple[float, float]:
    """Dominant in-plane direction of the change ``v`` at state ``u``, in degrees
    (mod 180), and its anisotropy in [0, 1].

    The direction is that of the algebraically larger principal value of the
    change of the area-averaged curvature tensor along ``+v`` (central
    difference): the direction across which ``+v`` curls the sheet up (a
    cylinder's axis is perpendicular to it). A bowl's critical mode is a
    saddle (anisotropy 1), so ``-v`` curls across the perpendicular direction."""
    eps = MODE_DIFFERENCE * model.size / max(float(np.max(np.abs(v))), 1e-300)
    d = (model.mean_curvature_tensor(u + eps * v, boundary)
         - model.mean_curvature_tensor(u - eps * v, boundary)) / (2 * eps)
    K = np.array([[d[0], d[2]], [d[2], d[1]]])
    w, V = np.linalg.eigh(K)
    direction = float(np.degrees(np.arctan2(V[1, 1], V[0, 1])) % 180.0)
    aniso = float(abs(w[1] - w[0]) / max(abs(w[0]) + abs(w[1]), 1e-300))
    return direction, aniso


class ShapeMonitor:
    """The :class:`~photoshell_cli.solvers.problem.Monitor` of a shell.

    The asymmetry is ``|k1 - k2| / max(|k1| + |k2|, |kbar1| + |kbar2|)``, ``kbar`` the
    reference shape's mean principal curvatures: the anisotropy of a flat sheet's
    curvature, and for a curved shell one that stays small while the shell passes
    through flat on its symmetric branch (a dome flattening under the light), where
    the plain anisotropy is 0 / 0.

    ``boundary`` (optional): the clamped vertices' displacement at a load ``t``
    (``ShellProblem.boundary``, a clamp's motion), so a state at ``t`` is measured with its
    clamps where they are; without it (or with ``t`` None) they are at rest."""

    def __init__(self, model, boundary=None):
        self.model = model
        self._boundary = boundary
        k1, k2, _ = principal(model.mean_curvature_tensor(np.zeros(model.n_dofs)))
        self.reference = abs(k1) + abs(k2)

    def boundary(self, t):
        return None if self._boundary is None or t is None else self._boundary(t)

    def asymmetry(self, u, t=None) -> float:
        k1, k2, _ = principal(self.model.mean_curvature_tensor(u, self.boundary(t)))
        s = max(abs(k1) + abs(k2), self.reference)
        return 0.0 if s * self.model.size <= FLAT_CURVATURE else float(abs(k1 - k2) / s)

    def orientation(self, u, v=None, t=None) -> tuple[float, float]:
        if v is None:
            s = shape_of(self.model, u, self.boundary(t))
            return s["direction"], s["anisotropy"]
        return mode_orientation(self.model, u, v, self.boundary(t))


def axis_offset_deg(axis_deg: float, theta_deg: float) -> float:
    """Signed angle in (-90, 90] from the direction ``theta`` to the axis ``axis``
    (both lines, mod 180): positive when the axis lies counter-clockwise of theta."""
    x = (axis_deg - theta_deg) % 180.0
    return float(x - 180.0 if x > 90.0 else x)


def sheet_orientation(model, positions: np.ndarray, m: np.ndarray) -> dict:
    """Tilt and rim height of the sheet at ``positions`` (N, 3) under light along ``m``.

    * ``normal_tilt_deg``: angle between +z and the area-weighted mean unit
      normal ``sum_f A_f n_f / |sum_f A_f n_f|`` of the deformed triangles (the
      sheet's vector area; it depends only on the boundary curve);
    * ``normal_tilt_toward_light_deg``: its component in the vertical plane of
      the light, ``atan2(N . l, N_z)`` with ``l = -(cos theta, sin theta)`` the
      horizontal direction toward the lamp (light propagates along ``m``, so it
      comes from ``-m``): positive when the sheet turns to face the lamp, and
      ``None`` under vertical light;
    * ``rim_height``: mean z of the boundary vertices minus mean z of the
      clamped vertices;
    * ``light_theta_deg``: the in-plane direction of ``m`` (``None`` when vertical).
    """
    tri = model.triangles
    r = positions
    vector_area = 0.5 * np.cross(r[tri[:, 1]] - r[tri[:, 0]], r[tri[:, 2]] - r[tri[:, 0]]).sum(axis=0)
    N = vector_area / (np.linalg.norm(vector_area) or 1.0)
    tilt = float(np.degrees(np.arccos(np.clip(N[2], -1.0, 1.0))))
    horizontal = np.asarray(m, dtype=float)[:2]
    toward = None
    theta = None
    if np.linalg.norm(horizontal) > VERTICAL_LIGHT:
        lamp = -horizontal / np.linalg.norm(horizontal)
        toward = float(np.degrees(np.arctan2(N[:2] @ lamp, N[2])))
        theta = float(np.degrees(np.arctan2(horizontal[1], horizontal[0])))
    rim = model.boundary_vertices
    clamped = np.flatnonzero(model.clamped)
    rim_height = float(r[rim, 2].mean() - r[clamped, 2].mean()) if len(rim) and len(clamped) else 0.0
    return {"normal_tilt_deg": tilt, "normal_tilt_toward_light_deg": toward, "rim_height": rim_height,
            "light_theta_deg": theta}


#: The numbers :func:`step_observables` gives (a user's event may watch them), and its
#: lists with their lengths (watched as ``name[i]``).
STEP_SCALARS = ("anisotropy", "curvature_direction_deg", "axis_direction_deg", "tracking_error_deg",
                "max_displacement", "mean_m_dot_n", "normal_tilt_deg", "normal_tilt_toward_light_deg",
                "rim_height")
STEP_LISTS = {"mean_principal_curvatures": 2, "raised_centroid": 3}


def raised_centroid(model, positions: np.ndarray) -> list[float]:
    """The mean position of the sheet weighed by each face's area times its height above
    the lowest vertex: where the sheet is raised (a buckled strip's crest moves with it, a
    smooth function of the state, unlike the highest vertex). The reference centroid when
    flat."""
    c = positions[model.triangles].mean(axis=1)
    w = model.area * (c[:, 2] - positions[:, 2].min())
    if not np.any(w > 0.0):
        w = model.area
    return [float(x) for x in (w @ c) / w.sum()]


def step_observables(model, u, fields, light, boundary=None) -> dict:
    """Per-step scalars of the summary (docs/guide/output.md, docs/report/scenes.md).

    ``mean_principal_curvatures`` are the principal values of the area-averaged
    curvature tensor (in the reference x-y frame), larger first, and
    ``curvature_direction_deg`` the in-plane direction of the larger one (mod
    180). Averaging the tensor, not the per-triangle principal curvatures,
    keeps the mid-edge scheme's per-triangle scatter out of the measure (a
    bowl has equal values). ``axis_direction_deg`` is the perpendicular
    direction, the axis of the cylinder or cone, and ``tracking_error_deg``
    the signed angle from the light's in-plane direction to it; the tilts and
    ``rim_height`` are of the deformed sheet (:func:`sheet_orientation`), its clamped
    vertices displaced by ``boundary`` (a clamp's motion) if given; ``raised_centroid``
    (:func:`raised_centroid`) is where it is raised."""
    A = model.area
    c = A @ fields["curvature_tensor"] / A.sum()
    k1, k2, direction = principal(c)
    U = model.displacement(u, boundary)
    aniso = anisotropy(k1, k2, model.size)
    axis = (direction + 90.0) % 180.0
    out = {
        "mean_principal_curvatures": [k1, k2],
        "anisotropy": aniso,
        "curvature_direction_deg": direction,
        "axis_direction_deg": axis,
        "tracking_error_deg": None,
        "max_displacement": float(np.max(np.linalg.norm(U, axis=1))),
        "mean_m_dot_n": float(A @ fields["m_dot_n"] / A.sum()),
    }
    orientation = sheet_orientation(model, model.vertices + U, light.direction)
    theta = orientation.pop("light_theta_deg")
    if theta is not None and aniso >= TRACKING_ANISOTROPY:
        out["tracking_error_deg"] = axis_offset_deg(axis, theta)
    out.update(orientation)
    out["raised_centroid"] = raised_centroid(model, model.vertices + U)
    return out
