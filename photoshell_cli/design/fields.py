"""A design's variables as the optimiser sees them: coefficients ``c`` of a basis per field,
the face values ``p = B c`` the shell design (:class:`~..shell.design.ShellDesign`) takes, the
chain rule ``dg/dc = B^T dg/dp``, the bounds, and the smoothness penalty.

**Bases.** ``"face"``: one value per face (``B = I``). ``"polynomial"`` of total degree ``n``:
the products ``P_i(xi) P_j(eta)``, ``i + j <= n``, of Legendre polynomials in the reference
coordinates scaled to ``[-1, 1]`` over the sheet's bounding box, at each face's centroid; the
first coefficient is the field's mean over the box. A field's start ``"base"`` (the base case's
own field) is its area-weighted least-squares fit in the basis.

**Bounds.** On a face basis, and on a polynomial of degree 0, the bounds of the values are
bounds of the coefficients. On a higher polynomial they are the linear constraints
``lo <= B c <= hi`` at every face (SLSQP's inequality constraints: :meth:`Fields.constraints`).

**Smoothness** ``S(p) = s/2 sum_fields sum_e (l_e / d_e) (p_f - p_g)^2`` over the interior edges
``e`` between faces ``f`` and ``g``, ``l_e`` the edge's length and ``d_e`` the distance between
the two centroids: a discrete ``s/2 int |grad p|^2 dA``, the same on every mesh of a sheet.
A director angle's jump counts as ``sin^2(p_f - p_g)`` in place of ``(p_f - p_g)^2`` (the same to
leading order): the director is a line field, and angles a half turn apart are one director.
Its gradient is exact.
"""

from __future__ import annotations

import numpy as np

from ..mesh.topology import unique_edges


def legendre_basis(points: np.ndarray, degree: int) -> tuple[np.ndarray, list[tuple[int, int]]]:
    """``(B, orders)``: the (k, K) products of Legendre polynomials ``P_i(x) P_j(y)``,
    ``i + j <= degree``, at ``points`` (k, 2) in ``[-1, 1]^2``, and their ``(i, j)``."""
    from numpy.polynomial import legendre

    x, y = points[:, 0], points[:, 1]
    px = [legendre.legval(x, np.eye(degree + 1)[i]) for i in range(degree + 1)]
    py = [legendre.legval(y, np.eye(degree + 1)[i]) for i in range(degree + 1)]
    orders = [(i, d - i) for d in range(degree + 1) for i in range(d, -1, -1)]
    return np.stack([px[i] * py[j] for i, j in orders], axis=1), orders


def scaled_centroids(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """The faces' centroids' x and y scaled to ``[-1, 1]`` over the reference's bounding box."""
    lo, hi = vertices[:, :2].min(axis=0), vertices[:, :2].max(axis=0)
    c = vertices[triangles].mean(axis=1)[:, :2]
    return 2.0 * (c - lo) / np.where(hi > lo, hi - lo, 1.0) - 1.0


def face_adjacency(vertices: np.ndarray, triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(pairs, weights)``: the two faces (k, 2) of each interior edge and its weight
    ``l_e / d_e`` (module doc)."""
    edges, face_edges = unique_edges(triangles)
    faces = np.repeat(np.arange(len(triangles)), 3)
    order = np.argsort(face_edges.ravel(), kind="stable")
    e_sorted = face_edges.ravel()[order]
    interior = np.flatnonzero(e_sorted[1:] == e_sorted[:-1])
    pairs = np.stack([faces[order][interior], faces[order][interior + 1]], axis=1)
    e = e_sorted[interior]
    length = np.linalg.norm(vertices[edges[e, 1]] - vertices[edges[e, 0]], axis=1)
    c = vertices[triangles].mean(axis=1)
    dist = np.linalg.norm(c[pairs[:, 0]] - c[pairs[:, 1]], axis=1)
    return pairs, length / dist


class Field:
    """One designed field (a :class:`~.spec.Variable`) on the mesh: its basis matrix ``B``
    (F, K) (None: the face basis) and where its values sit in ``p`` (``target``, a slice)."""

    def __init__(self, variable, vertices, triangles, target: slice):
        self.variable = variable
        self.target = target
        F = len(triangles)
        if variable.basis == "face":
            self.B, self.orders, self.size = None, None, F
        else:
            self.B, self.orders = legendre_basis(scaled_centroids(vertices, triangles), variable.degree)
            self.size = self.B.shape[1]

    def values(self, c: np.ndarray) -> np.ndarray:
        return c if self.B is None else self.B @ c

    def pull(self, g: np.ndarray) -> np.ndarray:
        """``B^T g``: a gradient by the face values as one by the coefficients."""
        return g if self.B is None else self.B.T @ g

    def fit(self, values: np.ndarray, area: np.ndarray) -> np.ndarray:
        """The coefficients nearest ``values`` (F,) (area-weighted least squares)."""
        if self.B is None:
            return np.array(values, float)
        s = np.sqrt(area)
        return np.linalg.lstsq(s[:, None] * self.B, s * values, rcond=None)[0]

    def constant(self, value: float) -> np.ndarray:
        if self.B is None:
            return np.full(self.size, float(value))
        c = np.zeros(self.size)
        c[0] = value   # P_0 P_0 = 1
        return c

    @property
    def constrained(self) -> bool:
        """Are the bounds constraints on the values (not bounds of the coefficients)?"""
        return self.variable.bounds is not None and self.B is not None and self.variable.degree > 0

    def start(self, base: np.ndarray, area: np.ndarray) -> np.ndarray:
        """The start coefficients: the variable's ``initial`` (a number, or "base": the fit of
        the base case's own values ``base`` (F,)), within the bounds where they bound them."""
        v = self.variable
        c = self.fit(base, area) if v.initial == "base" else self.constant(v.initial)
        return np.clip(c, *v.bounds) if v.bounds is not None and not self.constrained else c

    def record(self) -> dict:
        """design.json's entry of the field (an angle's bounds and start in degrees)."""
        v = self.variable
        scale = 180.0 / np.pi if v.kind == "director_angle" else 1.0
        return {"kind": v.kind, "basis": v.basis, "degree": v.degree, "coefficients": self.size,
                "bounds": None if v.bounds is None else [b * scale for b in v.bounds],
                "initial": v.initial if v.initial == "base" else v.initial * scale}


def coefficient_bounds(fields) -> list[tuple[float | None, float | None]]:
    """Per coefficient of ``fields`` (each with ``variable.bounds``, ``constrained`` and
    ``size``) ``(lo, hi)`` for SciPy, None where free (an infinite bound, or one on the values)."""
    out = []
    for f in fields:
        b = f.variable.bounds
        pair = (None, None) if b is None or f.constrained else \
            tuple(float(x) if np.isfinite(x) else None for x in b)
        out += [pair] * f.size
    return out


def value_constraints(fields, offsets, size: int) -> list[dict]:
    """SciPy's linear inequality constraints ``B c - lo >= 0``, ``hi - B c >= 0`` of the
    fields whose bounds are on their values (:attr:`Field.constrained`); ``fields[k]``'s
    coefficients are ``c[offsets[k]:offsets[k + 1]]`` of ``size``."""
    out = []
    for k, f in enumerate(fields):
        if not f.constrained:
            continue
        lo, hi = f.variable.bounds
        a, b = offsets[k], offsets[k + 1]
        J = np.zeros((f.B.shape[0], size))
        J[:, a:b] = f.B
        out.append({"type": "ineq", "fun": (lambda c, a=a, b=b, f=f, lo=lo: f.B @ c[a:b] - lo),
                    "jac": (lambda c, J=J: J)})
        out.append({"type": "ineq", "fun": (lambda c, a=a, b=b, f=f, hi=hi: hi - f.B @ c[a:b]),
                    "jac": (lambda c, J=J: -J)})
    return out


class Fields:
    """Every designed field of a design: ``c`` (the optimiser's vector, each field's
    coefficients in the design file's order) to ``p`` (:class:`~..shell.design.ShellDesign`'s)
    and back, the bounds, the constraints and the smoothness (module doc)."""

    def __init__(self, variables, design, vertices, triangles, smoothness: float = 0.0):
        self.design = design
        self.fields = [Field(v, vertices, triangles, design.slice(v.variable)) for v in variables]
        sizes = [f.size for f in self.fields]
        self.offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(int)
        self.size = int(self.offsets[-1])
        self.smoothness = float(smoothness)
        self.pairs, self.edge_weights = face_adjacency(np.asarray(vertices, float), np.asarray(triangles))

    def blocks(self, c):
        for k, f in enumerate(self.fields):
            yield f, c[self.offsets[k]:self.offsets[k + 1]]

    def values(self, c) -> np.ndarray:
        """``p`` (m,) of the coefficients ``c``."""
        p = np.zeros(self.design.m)
        for f, ck in self.blocks(np.asarray(c, float)):
            p[f.target] = f.values(ck)
        return p

    def pull(self, g_p) -> np.ndarray:
        """``dg/dc`` of ``dg/dp`` (m,)."""
        return np.concatenate([f.pull(np.asarray(g_p)[f.target]) for f in self.fields])

    def initial(self, base_p: np.ndarray, area: np.ndarray) -> np.ndarray:
        """The start ``c``: each field's ``initial`` (a number, or "base": the fit of
        ``base_p``'s values, the base case's own field)."""
        return np.concatenate([f.start(base_p[f.target], area) for f in self.fields])

    def bounds(self) -> list[tuple[float | None, float | None]]:
        """Per coefficient ``(lo, hi)`` (None: free), for SciPy."""
        return coefficient_bounds(self.fields)

    def constraints(self) -> list[dict]:
        """SciPy's linear inequality constraints of the fields whose bounds are on their values
        (:func:`value_constraints`)."""
        return value_constraints(self.fields, self.offsets, self.size)

    def penalty(self, p) -> tuple[float, np.ndarray]:
        """``(S(p), dS/dp)`` (module doc)."""
        grad = np.zeros(self.design.m)
        if self.smoothness == 0.0:
            return 0.0, grad
        value = 0.0
        i, j, w = self.pairs[:, 0], self.pairs[:, 1], self.edge_weights
        for f in self.fields:
            q = np.asarray(p)[f.target]
            jump = q[i] - q[j]
            if f.variable.kind == "director_angle":   # a line field: d and -d are one director
                term, slope = 0.25 * (1.0 - np.cos(2.0 * jump)), 0.5 * np.sin(2.0 * jump)
            else:
                term, slope = 0.5 * jump * jump, jump
            value += self.smoothness * float(w @ term)
            g = np.zeros_like(q)
            np.add.at(g, i, self.smoothness * w * slope)
            np.add.at(g, j, -self.smoothness * w * slope)
            grad[f.target] = g
        return value, grad
