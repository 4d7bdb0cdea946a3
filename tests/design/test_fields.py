"""The design's fields (photoshell_cli/design/fields.py): the Legendre basis, the pull-back
of a gradient through it (its transpose), the least-squares start, the smoothness penalty's
gradient against central differences, and the face adjacency of a mesh."""

from __future__ import annotations

import numpy as np
import pytest

from photoshell_cli.design.fields import Fields, face_adjacency, legendre_basis
from photoshell_cli.design.spec import Variable
from photoshell_cli.mesh.generate import disc


class _Design:
    """The slice of a ShellDesign the fields need: F faces per variable, in p's order."""

    def __init__(self, F, variables):
        self.n_faces, self.variables, self.m = F, variables, F * len(variables)

    def slice(self, v):
        k = self.variables.index(v)
        return slice(k * self.n_faces, (k + 1) * self.n_faces)


@pytest.fixture(scope="module")
def mesh():
    return disc(1.0, 200)


def _fields(mesh, smoothness=0.3):
    X, T = mesh
    variables = (Variable("director_angle", "face", None, None, "base", "variables[0]"),
                 Variable("light_weight", "polynomial", 3, (0.0, 1.0), 0.5, "variables[1]"))
    return Fields(variables, _Design(len(T), ["director", "weight"]), X, T, smoothness)


def test_the_legendre_products_up_to_a_total_degree():
    rng = np.random.default_rng(1)
    pts = rng.uniform(-1, 1, size=(50, 2))
    B, orders = legendre_basis(pts, 3)
    assert B.shape == (50, 10) and len(set(orders)) == 10 and max(i + j for i, j in orders) == 3
    np.testing.assert_array_equal(B[:, 0], 1.0)
    x, y = pts[:, 0], pts[:, 1]
    np.testing.assert_allclose(B[:, orders.index((1, 1))], x * y, atol=1e-15)
    np.testing.assert_allclose(B[:, orders.index((2, 0))], 1.5 * x**2 - 0.5, atol=1e-15)


def test_the_pull_back_is_the_transpose_and_the_fit_recovers_a_field_of_the_basis(mesh):
    f = _fields(mesh)
    rng = np.random.default_rng(2)
    c, g = rng.normal(size=f.size), rng.normal(size=f.design.m)
    assert abs(g @ f.values(c) - f.pull(g) @ c) < 1e-12 * np.abs(g).sum() * np.abs(f.values(c)).max()
    poly = f.fields[1]
    coeffs = rng.normal(size=poly.size)
    np.testing.assert_allclose(poly.fit(poly.values(coeffs), np.ones(f.design.n_faces)), coeffs, atol=1e-10)
    # the start: the angle's base field as it is, the weight uniform at its initial value
    start = f.initial(np.concatenate([np.full(f.design.n_faces, 0.3), np.zeros(f.design.n_faces)]),
                      np.ones(f.design.n_faces))
    np.testing.assert_allclose(f.values(start)[f.design.slice("weight")], 0.5, atol=1e-14)
    assert f.bounds()[0] == (None, None) and len(f.constraints()) == 2


def test_the_smoothness_gradient_is_its_central_difference(mesh):
    f = _fields(mesh)
    rng = np.random.default_rng(3)
    p = rng.normal(size=f.design.m)
    value, grad = f.penalty(p)
    assert value > 0
    v = rng.normal(size=f.design.m)
    h = 1e-5
    fd = (f.penalty(p + h * v)[0] - f.penalty(p - h * v)[0]) / (2 * h)
    assert abs(fd - grad @ v) < 1e-8 * abs(grad @ v)
    # a uniform field, and an angle turned by a half turn on some faces (the same director), cost nothing
    flat = np.zeros(f.design.m)
    flat[f.design.slice("director")] = np.pi * rng.integers(0, 2, f.design.n_faces)
    assert f.penalty(flat)[0] < 1e-25


def test_every_interior_edge_joins_two_faces(mesh):
    X, T = mesh
    pairs, weights = face_adjacency(X, T)
    from collections import Counter

    uses = Counter(tuple(sorted(e)) for t in T.tolist() for e in ((t[0], t[1]), (t[1], t[2]), (t[2], t[0])))
    assert len(pairs) == sum(1 for n in uses.values() if n == 2) and set(uses.values()) == {1, 2}
    assert np.all(weights > 0) and np.all(pairs[:, 0] != pairs[:, 1])
