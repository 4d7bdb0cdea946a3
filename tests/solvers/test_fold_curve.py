"""A fold of the steady states located at a fixed second parameter and followed in it
(photoshell_cli/solvers/continuation/fold.py), on toys whose folds are known in closed form
(toys.py: DriftingFold, CuspFold)."""

from __future__ import annotations

import numpy as np
import pytest
from toys import CuspFold, DriftingFold, Steady, options

from photoshell_cli.errors import ConvergenceError
from photoshell_cli.solvers import records
from photoshell_cli.solvers.continuation import fold as fd
from photoshell_cli.solvers.continuation.curves import CurveOptions
from photoshell_cli.solvers.problem import hessian_matrix

#: What the tests ask of every point of a curve, in load and in state.
CURVE_TOL = 1e-6


def _options(**kw):
    return fd.FoldOptions(newton=options().newton, **kw)


def _curve(**kw):
    o = dict(step=0.05, min_step=1e-6, max_step=0.2)
    o.update(kw)
    return CurveOptions(**o)


def _jacobian(toy, u, t):
    ev = toy.evaluate(u, t, 2)
    J = hessian_matrix(toy, ev.hessian).toarray()
    if ev.low_rank is not None:
        J = J + ev.low_rank[0] @ ev.low_rank[1].T
    return J


def test_the_toys_jacobians_are_their_residuals_derivatives():
    """The closed forms the fold's tests rest on: DriftingFold's and CuspFold's J against
    central differences of F (error falling like h^2), the low-rank split the same J."""
    rng = np.random.default_rng(3)
    for toy, n in ((DriftingFold(0.3), 6), (CuspFold(0.2), 2)):
        u, t = 0.4 * rng.standard_normal(n), 0.7
        errs = []
        for h in (1e-2, 5e-3):
            Jn = np.column_stack([(toy.residual(u + h * e, t) - toy.residual(u - h * e, t)) / (2 * h)
                                  for e in np.eye(n)])
            errs.append(abs(Jn - toy.jacobian(u, t)).max())
        assert errs[1] < 1e-6 or errs[0] / errs[1] == pytest.approx(4.0, rel=0.05)
    a, b = DriftingFold(0.3), DriftingFold(0.3, low_rank=True)
    u = 0.4 * rng.standard_normal(6)
    np.testing.assert_allclose(_jacobian(b, u, 0.5), _jacobian(a, u, 0.5), atol=1e-14)
    assert b.evaluate(u, 0.5, 2).low_rank[0].shape[1] > 0


@pytest.mark.parametrize("low_rank", [False, True])
def test_a_fold_is_located_quadratically_with_its_modes(low_rank):
    """From a stable state 0.01 below the fold: the exact fold (load and state), the bordered
    system's value squared at each iteration (g_u and g_t are right), the mode and adjoint null
    vectors of J and J^T, the load's alignment with the adjoint nonzero, one factorisation per
    iteration."""
    toy = DriftingFold(0.2, low_rank=low_rank)
    ts = toy.fold_time()
    pt = fd.locate_fold(toy, fd.FoldStart(ts - 0.01, toy.stable_state(ts - 0.01)), _options())
    assert pt.time == pytest.approx(ts, abs=1e-12)
    np.testing.assert_allclose(pt.state, toy.fold_state(), atol=1e-12)
    g = [h[1] for h in pt.history]
    assert len(g) <= 5
    for a, b in zip(g[:-2], g[1:-1]):   # quadratic: each value at most a few times the last squared
        assert b <= 50.0 * a * a
    J = _jacobian(toy, pt.state, pt.time)
    assert np.linalg.norm(J @ pt.mode) <= 1e-10 and np.linalg.norm(J.T @ pt.adjoint) <= 1e-10
    assert abs(np.linalg.norm(pt.mode) - 1.0) < 1e-12
    assert pt.load_alignment > 0.1
    assert pt.factorizations == pt.iterations
    assert pt.evaluations == 5 * pt.iterations


@pytest.mark.parametrize("direction", [1, -1])
def test_a_fold_curve_of_a_fold_moving_with_p(direction):
    """DriftingFold: t*(p) = a + b p + e p^2 + c(p)^2 / 4, followed over [0, 1] either way, to
    1e-6 at every point in load and state; at most four iterations a point from the secant."""
    p_range = (0.0, 1.0)[::direction]
    toy = DriftingFold(p_range[0])
    ts = toy.fold_time()
    res = fd.follow_fold(DriftingFold, p_range, fd.FoldStart(ts - 0.01, toy.stable_state(ts - 0.01)),
                         _options(), _curve())
    assert res.stop == "end", res.note
    p = res.parameters
    assert p[0] == p_range[0] and p[-1] == pytest.approx(p_range[1], abs=1e-12)
    assert np.all(direction * np.diff(p) > 0) and len(p) >= 6
    for q in res.points:
        f = DriftingFold(q.parameter)
        assert abs(q.time - f.fold_time()) <= CURVE_TOL
        np.testing.assert_allclose(q.state, f.fold_state(), atol=CURVE_TOL)
    assert all(q.iterations <= 4 and q.cuts == 0 for q in res.points[1:])
    steps = np.abs(np.diff(p))
    assert steps.max() <= 1.25 * 0.2 and steps[1] > steps[0]
    rec = res.record()
    assert rec.kind == "fold_curve" and rec.stops == ["end"] and rec.toward == [p_range[1]]
    assert rec.total_factorizations == sum(q.factorizations for q in res.points)


def test_a_fold_curve_ends_at_a_cusp():
    """CuspFold: the upper fold followed from p = 0.5 down toward -0.5 meets the other at the
    cusp p = -1/48 and the curve stops there (the correction fails past it), every point on
    the closed form."""
    toy = CuspFold(0.5)
    res = fd.follow_fold(CuspFold, (0.5, -0.5), fd.FoldStart(toy.fold_time() - 0.01, toy.fold_state() + 0.01),
                         _options(), _curve(min_step=1e-7))
    assert res.stop == "correction_failed"
    assert "cusp" in res.note
    p = res.parameters
    assert np.all(np.diff(p) < 0)
    assert CuspFold.CUSP < p[-1] < CuspFold.CUSP + 1e-5
    assert max(abs(q.time - CuspFold(q.parameter).fold_time()) for q in res.points) <= CURVE_TOL


def test_a_curve_taken_up_from_the_path_followers_fold_record():
    """Integration: the steady path follower runs DriftingFold(0) up to its fold, records it
    with its state kept; the curve in p continues from that record."""
    from photoshell_cli.solvers.continuation.follower import Follower
    from photoshell_cli.solvers.linear import make_solver
    from photoshell_cli.solvers.unsymmetric import make_unsymmetric_solver

    toy = DriftingFold(0.0)
    ts = toy.fold_time()
    f = Follower(toy, make_unsymmetric_solver("superlu", toy.pattern), options(step=0.05, max_step=0.05),
                 start=0.5, end=ts + 0.2, mechanical_solver=make_solver("superlu", toy.pattern))
    u = f.initial(toy.stable_state(0.5), lambda rec, u: None)
    # the states end at the fold (no energy to snap down by): the path stops there, its fold recorded
    with pytest.raises(ConvergenceError, match="steady states end at the fold"):
        f.run(u, 0.5, 0, lambda rec, u: None)
    found = [e for e in f.events if e.kind == "fold"]
    assert len(found) == 1
    assert abs(found[0].time - ts) <= 1e-3
    start = fd.FoldStart.from_record(found[0])
    res = fd.follow_fold(DriftingFold, (0.0, 0.5), start, _options(), _curve())
    assert res.stop == "end"
    assert res.points[0].time == pytest.approx(ts, abs=1e-10)
    assert max(abs(q.time - DriftingFold(q.parameter).fold_time()) for q in res.points) <= CURVE_TOL


def test_bad_starts_and_problems():
    with pytest.raises(ValueError, match="holds no state"):
        fd.FoldStart.from_record(records.Fold(time=0.4))

    class Linear(Steady):
        """F = u + t: J = I everywhere, no fold."""

        n = 2

        def residual(self, u, t):
            return u + t

        def jacobian(self, u, t):
            return np.eye(2)

        def load_residual(self, u, t):
            return np.ones(2)

    with pytest.raises(ConvergenceError, match="no fold found"):
        fd.locate_fold(Linear(), fd.FoldStart(0.0, np.zeros(2)), _options())

    class Potential(Linear):
        potential = True

    with pytest.raises(ValueError, match="non-potential"):
        fd.locate_fold(Potential(), fd.FoldStart(0.0, np.zeros(2)), _options())


def test_the_curves_record_and_its_dict():
    toy = DriftingFold(0.0)
    ts = toy.fold_time()
    res = fd.follow_fold(DriftingFold, (0.0, 0.2), fd.FoldStart(ts, toy.fold_state()), _options(),
                         _curve(step=0.1))
    rec = res.record()
    rec.parameter_name = "light.psi"
    d = rec.to_dict(lambda t: {"intensity": 10.0 * t, "psi": 0.0, "theta": 0.0})
    assert d["kind"] == "fold_curve" and d["parameter_name"] == "light.psi"
    assert d["intensity"] == pytest.approx([10.0 * t for t in d["time"]])
    assert records.KINDS["fold_curve"] is records.FoldCurve
    assert len(d["parameter"]) == len(d["time"]) == len(d["factorizations"]) == len(res.points)
