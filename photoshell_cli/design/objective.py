"""A design's objective: the weighted sum of its terms at an equilibrium, with its exact
gradients (the :class:`~..solvers.problem.Objective` protocol the adjoint takes).

* ``shape``: ``w 1/2 sum_v A_v |x_v - x*_v|^2`` (:class:`~..shell.design.ShapeDistance`), the
  target ``x*`` an analytic surface through the clamp point (:func:`surface_target`), an
  earlier run's last written state, or a mesh file's vertices (the case's connectivity);
* ``observable``: ``w (q - value)^2`` of a summary observable ``q`` with an exact gradient
  (:class:`~..shell.design.RimHeight`, :class:`~..shell.design.MeanMDotN`);
* the smoothness penalty of the fields (:meth:`.fields.Fields.penalty`), which depends on ``p``
  alone.
"""

from __future__ import annotations

import numpy as np

from ..errors import CaseError
from ..shell.design import MeanMDotN, RimHeight, ShapeDistance
from ..solvers.adjoint import ObjectiveValue

OBSERVABLE_CLASSES = {"rim_height": RimHeight, "mean_m_dot_n": MeanMDotN}
#: The penalty's name among the objective's parts.
SMOOTHNESS = "smoothness"


def surface_target(vertices: np.ndarray, clamped: np.ndarray, spec: dict, length: float = 1.0) -> np.ndarray:
    """(N, 3) target positions of the reference ``vertices`` (a flat sheet's) on an analytic
    surface tangent to the sheet at the clamp point ``x0`` (the clamped vertices' centroid):

    * ``sphere`` of signed ``radius`` R (> 0: the rim rises, a bowl; < 0: a dome): a vertex at
      distance ``s`` from ``x0`` goes to arc length ``s`` on the sphere along its azimuth,
      ``x0 + R sin(s/R) e_r + R (1 - cos(s/R)) e_z``;
    * ``cylinder`` of signed ``radius`` R, its axis at ``axis`` degrees from x: rolled onto it
      isometrically across the axis;
    * ``saddle`` ``z = a (x'^2 - y'^2)``, ``x'`` at ``angle`` degrees from x, each vertex lifted
      vertically;
    * ``paraboloid`` ``z = (k1 x'^2 + k2 y'^2) / 2``, its curvatures at the clamp point ``k1``
      along ``angle`` and ``k2`` across it, lifted vertically (an elliptic bowl when both have
      one sign; the saddle is ``k1 = -k2 = 2a``).

    ``length`` divides the radii (multiplies ``a``, ``k1`` and ``k2``): a case with ``[units]``
    gives them in metres."""
    X = np.asarray(vertices, float)
    x0 = X[np.asarray(clamped, bool)].mean(axis=0) if np.any(clamped) else X.mean(axis=0)
    d = X[:, :2] - x0[:2]
    out = X.copy()
    kind = spec["surface"]
    if kind == "sphere":
        R = spec["radius"] / length
        s = np.linalg.norm(d, axis=1)
        e = d / np.where(s > 0, s, 1.0)[:, None]
        out[:, :2] = x0[:2] + (R * np.sin(s / R))[:, None] * e
        out[:, 2] = X[:, 2] + R * (1.0 - np.cos(s / R))
        return out
    angle = np.radians(spec.get("axis", spec.get("angle", 0.0)))
    ea, ep = np.array([np.cos(angle), np.sin(angle)]), np.array([-np.sin(angle), np.cos(angle)])
    along, across = d @ ea, d @ ep
    if kind == "cylinder":
        R = spec["radius"] / length
        out[:, :2] = x0[:2] + along[:, None] * ea + (R * np.sin(across / R))[:, None] * ep
        out[:, 2] = X[:, 2] + R * (1.0 - np.cos(across / R))
        return out
    if kind == "paraboloid":
        k1, k2 = spec["k1"] * length, spec["k2"] * length
        out[:, 2] = X[:, 2] + 0.5 * (k1 * along**2 + k2 * across**2)
        return out
    a = spec["a"] * length
    out[:, 2] = X[:, 2] + a * (along**2 - across**2)
    return out


def _same_connectivity(triangles, other) -> bool:
    a, b = np.sort(np.asarray(triangles), axis=1), np.sort(np.asarray(other), axis=1)
    return a.shape == b.shape and bool(np.all(a == b))


def target_positions(term, model, source: str, length: float = 1.0) -> np.ndarray:
    """The (N, 3) positions a shape term aims at (module doc); a CaseError names the term's
    ``target`` key when a run's or a file's mesh is not the case's."""
    target = term.target
    N, F = len(model.vertices), len(model.triangles)
    if "surface" in target:
        return surface_target(model.vertices, model.clamped, target, length)
    if "run" in target:
        from ..errors import OutputError
        from ..output.reader import Run

        key = f"{term.key}.target.run"
        try:
            run = Run(target["run"])
            X, T = run.positions(), run.triangles
        except OutputError as exc:
            raise CaseError(f"cannot read the target run: {exc}", file=source, key=key) from None
    else:
        from ..mesh.io import read_mesh

        key = f"{term.key}.target.file"
        X, T = read_mesh(target["file"])
    if len(X) != N or not _same_connectivity(model.triangles, T):
        raise CaseError(f"its mesh ({len(X)} vertices, {len(T)} triangles) is not the case's ({N} vertices, "
                        f"{F} triangles, the same connectivity), got {target[next(iter(target))]!r}",
                        file=source, key=key)
    # a run's states are in the model's units already; a mesh file's in the case's
    return np.asarray(X, float) / (1.0 if "run" in target else length)


class DesignObjective:
    """The weighted sum of ``terms`` (:class:`~.spec.Term`, their shape targets resolved in
    ``targets``: label -> (N, 3)) plus the smoothness of ``fields``; :meth:`at` binds it to a
    problem (the objective protocol's ``evaluate(u, t, p)``)."""

    def __init__(self, terms, targets: dict, fields):
        self.terms, self.targets, self.fields = tuple(terms), targets, fields

    def at(self, problem) -> "BoundObjective":
        return BoundObjective(self, problem)


class BoundObjective:
    """:class:`DesignObjective` on one problem; ``parts`` holds the last evaluation's terms."""

    def __init__(self, objective: DesignObjective, problem):
        self.objective, self.problem = objective, problem
        self.parts: dict[str, float] = {}
        self.measures = []
        for i, term in enumerate(objective.terms):
            if term.kind == "shape":
                self.measures.append(ShapeDistance(problem, objective.targets[i]))
            else:
                self.measures.append(OBSERVABLE_CLASSES[term.name](problem))

    def evaluate(self, u, t, p=None) -> ObjectiveValue:
        value, grad = 0.0, np.zeros(self.problem.n)
        parts = {}
        for term, measure in zip(self.objective.terms, self.measures):
            out = measure.evaluate(u, t)
            if term.kind == "shape":
                part, g = term.weight * out.value, term.weight * np.asarray(out.state_gradient)
            else:
                miss = out.value - term.value
                part, g = term.weight * miss * miss, 2.0 * term.weight * miss * np.asarray(out.state_gradient)
                parts[f"{term.label}_value"] = float(out.value)
            parts[term.label] = parts.get(term.label, 0.0) + float(part)
            value += part
            grad += g
        p = self.problem.parameters if p is None else p
        penalty, g_p = self.objective.fields.penalty(p)
        if self.objective.fields.smoothness:
            parts[SMOOTHNESS] = penalty
        self.parts = parts
        return ObjectiveValue(float(value + penalty), grad, g_p)
