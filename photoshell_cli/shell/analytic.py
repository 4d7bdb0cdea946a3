"""The paper's analytic cylinder (section 3.2.1) for a disc under normal light.

Ansatz: the disc of radius ``R`` rolls without stretching onto a cylinder of
radius ``rho`` whose axis is along x; arc length ``y`` across the axis. Then
``h = diag(0, 1/rho)`` and the light-induced curvature is ``-I cos(y / rho) Id``
(``m . n = -cos(y/rho)`` for light straight down), so the relative curvature is

    M = diag(-I cos(y/rho), 1/rho - I cos(y/rho))

and the energy is only bending:

    E(rho) = t^3/12 * int_{-R}^{R} 2 sqrt(R^2 - y^2) W(M(y)) dy,
    W = c1 tr(M)^2 + c2 tr(M^2),  c1 = Y nu / (2 (1 - nu^2)),  c2 = Y / (2 (1 + nu)).

:func:`cylinder_ansatz` minimises ``E`` over the curvature ``1/rho``. For small
``R/rho`` the minimiser tends to ``1/rho = I (1 + nu)``. (The paper writes
``x / rho`` for the axial coordinate, a typo for ``x``; the ansatz is an
isometry only with ``x``.)
"""

from __future__ import annotations

import math


def cylinder_energy(curvature: float, intensity: float, *, thickness: float, poisson: float,
                    young: float = 1.0, radius: float = 1.0) -> float:
    """Bending energy of the cylinder ansatz of curvature ``1/rho`` (Y L^3)."""
    from scipy.integrate import quad

    c1 = young * poisson / (2.0 * (1.0 - poisson**2))
    c2 = young / (2.0 * (1.0 + poisson))

    def density(y):
        c = intensity * math.cos(curvature * y)
        m1, m2 = -c, curvature - c
        return 2.0 * math.sqrt(max(radius**2 - y * y, 0.0)) * (c1 * (m1 + m2) ** 2 + c2 * (m1 * m1 + m2 * m2))

    value, _ = quad(density, -radius, radius, epsabs=0.0, epsrel=1e-12, limit=200)
    return thickness**3 / 12.0 * value


def cylinder_ansatz(intensity: float, *, thickness: float, poisson: float, young: float = 1.0,
                    radius: float = 1.0) -> dict:
    """Minimise the ansatz over its curvature: ``{"curvature", "rho", "energy"}``."""
    from scipy.optimize import minimize_scalar

    if intensity <= 0.0:
        return {"curvature": 0.0, "rho": math.inf, "energy": 0.0}
    guess = intensity * (1.0 + poisson)
    res = minimize_scalar(
        lambda k: cylinder_energy(k, intensity, thickness=thickness, poisson=poisson, young=young,
                                  radius=radius),
        bracket=(0.5 * guess, guess), tol=1e-12,
    )
    k = float(res.x)
    return {"curvature": k, "rho": 1.0 / k, "energy": float(res.fun)}


def cylinder_shape(points_xy, curvature: float):
    """Positions of the ansatz (axis along x) for reference points (n, 2): for cross-sections."""
    import numpy as np

    p = np.asarray(points_xy, dtype=float)
    rho = 1.0 / curvature
    y = p[:, 1]
    return np.stack([p[:, 0], rho * np.sin(y / rho), rho * (1.0 - np.cos(y / rho))], axis=1)
