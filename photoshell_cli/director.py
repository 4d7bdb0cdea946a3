"""Director fields: the in-plane nematic director per reference triangle.

Patterns (``[director]`` in a case): ``uniform`` at ``angle`` degrees from x,
``azimuthal`` (a +1 defect: ``d = e_phi`` about ``center``) and ``radial``
(``d = e_r``). Evaluated at each triangle's centroid.
"""

from __future__ import annotations

import math

import numpy as np

from .errors import CaseError


def director_field(vertices: np.ndarray, triangles: np.ndarray, spec: dict, source: str) -> np.ndarray:
    """(F, 3) unit directors for a ``[director]`` table."""
    centroid = vertices[triangles].mean(axis=1)
    pattern = spec.get("pattern")
    F = len(triangles)
    if pattern == "uniform":
        a = math.radians(float(spec.get("angle", 0.0)))
        return np.tile([math.cos(a), math.sin(a), 0.0], (F, 1))
    c = np.asarray(spec.get("center", [0.0, 0.0]), dtype=float)
    rel = centroid[:, :2] - c[None, :2]
    r = np.linalg.norm(rel, axis=1)
    safe = np.where(r > 0, r, 1.0)
    er = np.where(r[:, None] > 0, rel / safe[:, None], np.array([1.0, 0.0]))
    if pattern == "radial":
        d2 = er
    elif pattern == "azimuthal":
        d2 = np.stack([-er[:, 1], er[:, 0]], axis=1)
    else:
        raise CaseError(f"unknown pattern, got {pattern!r}; available: uniform, azimuthal, radial",
                        file=source, key="director.pattern")
    return np.concatenate([d2, np.zeros((F, 1))], axis=1)
