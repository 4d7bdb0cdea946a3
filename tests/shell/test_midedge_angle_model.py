"""The mid-edge angle scheme assembled (``model.bending = "midedge_angle"``): exact
derivatives of the whole model, rigid invariance, the patch tests, and what it
does to the unknowns and the metric."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.sparse.linalg as spla

from photoshell_cli.mesh.generate import disc
from photoshell_cli.mesh.quality import boundary_edges
from photoshell_cli.shell.light import Light
from photoshell_cli.shell.model import ShellModel

from helpers import observed_order
from test_patch import _cylinder


def _model(v, t, clamped=None, **kw):
    c = np.zeros(len(v), bool) if clamped is None else clamped
    return ShellModel(v, t, 0.01, 1.0, 0.4, c, bending="midedge_angle", threads=1, **kw)


def _jittered(n, amplitude=0.3, seed=0):
    """The built-in disc with every interior vertex moved by up to ``amplitude`` spacings:
    a mesh whose irregularity does not shrink with refinement."""
    v, t = disc(1.0, n)
    h = math.sqrt(2 * math.pi / (math.sqrt(3) * n))
    inner = np.ones(len(v), bool)
    inner[np.unique(boundary_edges(t))] = False
    w = v.copy()
    w[inner, :2] += amplitude * h * np.random.default_rng(seed).uniform(-1, 1, (inner.sum(), 2))
    return w, t


def _relax_angles(m, u, light=None):
    """Newton on the edge angles alone, the positions held."""
    k = m.n_position_dofs
    u = u.copy()
    for _ in range(10):
        ev = m.evaluate(u, light) if light else m.evaluate(u)
        if np.linalg.norm(ev.gradient[k:]) < 1e-14:
            break
        H = m.hessian_matrix(ev.hessian).tocsc()
        u[k:] -= spla.spsolve(H[k:, k:], ev.gradient[k:])
    return u


def test_unknowns_and_metric():
    v, t = disc(1.0, 200)
    avg = ShellModel(v, t, 0.01, 1.0, 0.4, np.zeros(len(v), bool), threads=1)
    ang = _model(v, t)
    n_edges = len(np.unique(np.sort(t[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1), axis=0))
    assert ang.n_dofs == avg.n_dofs + n_edges and ang.n_position_dofs == avg.n_dofs
    assert avg.pattern.edge.shape == (0, 3)  # the paper's scheme carries no angle data
    # rotary inertia t^2/12 per unit area: each face's area once over its three edges
    assert ang.edge_inertia.sum() == pytest.approx(0.01**2 / 12 * ang.area.sum(), rel=1e-12)
    # at theta = 0 on a flat sheet: no bending, no force on the angles
    ev = ang.evaluate(np.zeros(ang.n_dofs))
    assert ev.energy == 0.0 and not np.any(ev.gradient)


def test_whole_model_derivatives_fall_like_h2():
    v, t = disc(1.0, 120)
    clamped = np.zeros(len(v), bool)
    clamped[:3] = True
    m = _model(v, t, clamped)
    rng = np.random.default_rng(0)
    u = 0.02 * rng.normal(size=m.n_dofs)
    u[2:m.n_position_dofs:3] += 0.1 * np.sum(v[~clamped][:, :2] ** 2, axis=1)
    light = Light(0.5, np.array([0.2996257, 0.09987523, -0.94881472]))
    ev = m.evaluate(u, light)
    H = m.hessian_matrix(ev.hessian)
    assert abs(H - H.T).max() <= 1e-14 * abs(H).max()
    d = rng.normal(size=m.n_dofs)
    d /= np.linalg.norm(d)
    steps = np.array([1e-3, 5e-4, 2.5e-4])
    eg = [abs((m.energy(u + h * d, light) - m.energy(u - h * d, light)) / (2 * h) - ev.gradient @ d)
          for h in steps]
    eh = [np.linalg.norm((m.evaluate(u + h * d, light, 1).gradient - m.evaluate(u - h * d, light, 1).gradient)
                         / (2 * h) - H @ d) for h in steps]
    assert 1.8 < observed_order(steps, eg) < 2.3 and 1.8 < observed_order(steps, eh) < 2.3
    assert eh[-1] < 1e-6 * np.linalg.norm(H @ d)


def test_rigid_motion_changes_nothing():
    v, t = disc(1.0, 150)
    m = _model(v, t)
    rng = np.random.default_rng(1)
    u = 0.05 * rng.normal(size=m.n_dofs)
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    Q *= np.sign(np.linalg.det(Q))
    moved = m.positions(u) @ Q.T + np.array([0.2, -0.4, 1.0])
    u2 = np.concatenate([(moved - v).ravel(), u[m.n_position_dofs:]])
    assert m.energy(u2) == pytest.approx(m.energy(u), rel=1e-12)


@pytest.mark.parametrize("axis_deg", [0.0, 35.0])
def test_cylinder_patch_on_an_irregular_mesh(axis_deg):
    """The disc rolled onto a cylinder (an isometry), positions held, angles relaxed:
    every face away from the rim has the mean curvature 1/(2 rho), on a mesh jittered by
    0.3 spacings where the paper's scheme scatters by tens of per cent."""
    v, t = _jittered(2000)
    rho = 2.0
    m = _model(v, t)
    u = np.zeros(m.n_dofs)
    u[:m.n_position_dofs] = (_cylinder(v, rho, axis_deg) - v).ravel()
    H = m.fields(_relax_angles(m, u))["mean_curvature"]
    c = v[t].mean(axis=1)
    deep = np.hypot(c[:, 0], c[:, 1]) < 0.8
    assert np.abs(H[deep] * 2 * rho - 1).max() < 1e-3
    paper = ShellModel(v, t, 0.01, 1.0, 0.4, np.zeros(len(v), bool), threads=1)
    Hp = paper.fields((_cylinder(v, rho, axis_deg) - v).ravel())["mean_curvature"]
    assert np.sqrt(np.mean((Hp[deep] * 2 * rho - 1) ** 2)) > 0.1  # the paper's scheme on this mesh


def test_uniform_stretch_patch():
    """A uniform in-plane stretch bends nothing: zero bending energy, no force on the angles."""
    v, t = _jittered(400)
    m = _model(v, t)
    u = np.zeros(m.n_dofs)
    u[:m.n_position_dofs] = (v @ np.diag([1.1, 0.95, 1.0]) - v).ravel()
    ev = m.evaluate(u)
    assert ev.parts["bending"] < 1e-28
    assert np.abs(ev.gradient[m.n_position_dofs:]).max() < 1e-14


def test_angle_block_is_positive_and_inertia_is_the_positions():
    """With the angles relaxed, H's angle block is positive definite, so H has as many
    negative eigenvalues as its Schur complement on the positions (Haynsworth): the
    factorisation's inertia counts the unstable modes of the positions."""
    v, t = disc(1.0, 150)
    clamped = np.zeros(len(v), bool)
    clamped[0] = True
    m = _model(v, t, clamped)
    u = np.zeros(m.n_dofs)  # compressed in plane by 5 %, slightly bent: it buckles
    free = v[~clamped]
    u[:m.n_position_dofs] = (np.column_stack([-0.05 * free[:, :2], 0.02 * free[:, 0] ** 2])).ravel()
    light = Light(0.5, np.array([0.0, 0.0, -1.0]))
    u = _relax_angles(m, u, light)
    H = m.hessian_matrix(m.evaluate(u, light).hessian).toarray()
    k = m.n_position_dofs
    Haa = H[k:, k:]
    assert np.linalg.eigvalsh(Haa).min() > 0
    S = H[:k, :k] - H[:k, k:] @ np.linalg.solve(Haa, H[k:, :k])
    assert (np.linalg.eigvalsh(H) < 0).sum() == (np.linalg.eigvalsh(S) < 0).sum() > 0
