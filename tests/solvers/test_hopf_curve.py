"""A Hopf point located at a fixed second parameter and followed in it
(photoshell_cli/solvers/continuation/hopf.py), on toys whose Hopf curves are known in closed
form (toys.py: DriftingHopf, FadingHopf, FoldingHopf)."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from toys import DriftingHopf, FadingHopf, FoldingHopf, Pitchfork, SteadyFold, follow, options

from photoshell_cli.errors import ConvergenceError
from photoshell_cli.solvers import records
from photoshell_cli.solvers.continuation import hopf as hp
from photoshell_cli.solvers.problem import hessian_matrix

#: What the tests ask of every point of a curve, in load and in frequency (the brief's).
CURVE_TOL = 1e-6


def _options(tolerance=None, **kw):
    newton = options().newton
    if tolerance is not None:
        newton = dataclasses.replace(newton, tolerance=tolerance)
    return hp.HopfOptions(newton=newton, **kw)


def _curve(**kw):
    o = dict(step=0.05, min_step=1e-6, max_step=0.2)
    o.update(kw)
    return hp.CurveOptions(**o)


def _matrices(toy, u, t):
    """The dense ``J`` (with its low-rank part) and ``B`` of ``toy`` at ``(u, t)``."""
    ev = toy.evaluate(u, t, 2)
    J = hessian_matrix(toy, ev.hessian).toarray()
    lr = getattr(ev, "low_rank", None)
    if lr is not None:
        J = J + lr[0] @ lr[1].T
    return J, hessian_matrix(toy, toy.relaxation(u, t)).toarray()


def _errors(points, family):
    """Largest errors in load and in frequency of ``points`` against ``family``'s closed forms."""
    dt = max(abs(q.time - family(q.parameter).hopf_time()) for q in points)
    dw = max(abs(q.frequency - family(q.parameter).frequency()) for q in points)
    return dt, dw


# -- one point ------------------------------------------------------------------------------
@pytest.mark.parametrize("low_rank", [False, True])
def test_a_hopf_point_is_located_quadratically_with_its_modes(low_rank):
    """From a start off in load and frequency (no mode): the exact point, Newton's errors
    squared at each iteration (dg/dt through the state's tangent is right), the critical and
    adjoint modes null vectors of J - i omega B, the tangent the state's closed-form rate, and
    one complex factorisation per iteration."""
    toy = DriftingHopf(0.3, low_rank=low_rank)
    tc, om = toy.hopf_time(), toy.frequency()
    pt = hp.locate_hopf(toy, hp.HopfStart(tc + 0.05, 1.1 * om, toy.state(tc + 0.05)), _options())
    assert pt.time == pytest.approx(tc, abs=1e-12)
    assert pt.frequency == pytest.approx(om, abs=1e-12)
    np.testing.assert_allclose(pt.state, toy.state(tc), atol=1e-12)
    np.testing.assert_allclose(pt.tangent, toy.state_rate(tc), rtol=1e-9, atol=1e-12)
    errors = [max(abs(t - tc), abs(w - om)) for t, w, _ in pt.history]
    assert errors[0] > 0.04 and len(errors) <= 5
    for e0, e1 in zip(errors, errors[1:]):
        if e0 > 1e-7:
            assert e1 <= e0**2, errors      # quadratic, with a constant below 1
    J, B = _matrices(toy, toy.state(tc), tc)
    A = J - 1j * om * B
    assert np.linalg.norm(A @ pt.mode) <= 1e-11 and np.linalg.norm(pt.mode) == pytest.approx(1.0)
    assert np.linalg.norm(A.conj().T @ pt.adjoint) <= 1e-11
    # the costs: one complex factorisation per iteration, one real one for each tangent
    assert pt.complex_factorizations == pt.iterations == len(pt.history)
    assert pt.factorizations == pt.iterations + pt.newton_iterations
    assert pt.residual < 1e-13 and pt.state_residual <= options().newton.tolerance


def test_a_start_mode_of_either_sign_is_taken():
    """The path's mode may be of ``J + i omega B`` (the conjugate pair): the start takes
    whichever fits, and a start at the point itself needs one iteration."""
    toy = DriftingHopf(0.2)
    tc, om = toy.hopf_time(), toy.frequency()
    J, B = _matrices(toy, toy.state(tc), tc)
    mu, V = np.linalg.eig(np.linalg.solve(B, J))
    mode = V[:, np.argmin(np.abs(mu + 1j * om))]     # of -i omega: the conjugate's
    pt = hp.locate_hopf(toy, hp.HopfStart(tc, om, toy.state(tc), mode), _options())
    assert pt.iterations == 1
    assert abs(np.vdot(pt.mode, np.conj(mode))) == pytest.approx(np.linalg.norm(mode), rel=1e-9)


# -- curves ----------------------------------------------------------------------------------
@pytest.mark.parametrize("direction", [1, -1])
def test_a_hopf_curve_moving_linearly_with_p(direction):
    """DriftingHopf: t_c(p) = a + b p and omega(p) = omega0 (1 + slope p), followed over
    [0, 1] either way, to 1e-6 at every point (1e-9 is reached: the steady state's Newton
    tolerance); three or four iterations a point from the secant predictor."""
    p_range = (0.0, 1.0)[::direction]
    toy = DriftingHopf(p_range[0])
    tc = toy.hopf_time()
    start = hp.HopfStart(tc + 0.02, 1.05 * toy.frequency(), toy.state(tc + 0.02))
    res = hp.follow_hopf(DriftingHopf, p_range, start, _options(), _curve())
    assert res.stop == "end", res.note
    p = res.parameters
    assert p[0] == p_range[0] and p[-1] == pytest.approx(p_range[1], abs=1e-12)
    assert np.all(direction * np.diff(p) > 0) and len(p) >= 6
    dt, dw = _errors(res.points, DriftingHopf)
    assert dt <= CURVE_TOL and dw <= CURVE_TOL
    for q in res.points[1:]:
        f = DriftingHopf(q.parameter)
        np.testing.assert_allclose(q.state, f.state(f.hopf_time()), atol=CURVE_TOL)
        assert q.iterations <= 4 and q.cuts == 0
        assert q.complex_factorizations == q.iterations
    # the step grew after easy points, within max_step
    steps = np.abs(np.diff(p))
    assert steps.max() <= 1.25 * 0.2 and steps[1] > steps[0]    # the last may stretch to the end
    assert res.total("complex_factorizations") == sum(q.complex_factorizations for q in res.points)


def test_a_hopf_curve_ends_at_a_bogdanov_takens_point():
    """FadingHopf: omega(p)^2 = omega0^2 (1 - p) with t_c = a + b p: the curve is followed
    toward p = 1, omega halving per step at most, to 1e-6 at every point, and stops there as a
    Bogdanov-Takens point, estimated at (1, a + b) by omega^2's secant."""
    toy = FadingHopf(0.0)
    curve = _curve(min_step=1e-8)
    # the steady state's tolerance is tightened: next to the BT point J is nearly singular and
    # the state's error (so the point's) grows like 1 / omega^2 (8.6e-7 at omega = 0.04 at 1e-9)
    res = hp.follow_hopf(FadingHopf, (0.0, 2.0), hp.HopfStart(0.4, 0.7, toy.state(0.4)), _options(1e-12), curve)
    assert res.stop == "bogdanov_takens", res.note
    assert "Bogdanov-Takens" in res.note
    dt, dw = _errors(res.points, FadingHopf)
    assert dt <= CURVE_TOL and dw <= CURVE_TOL
    w = res.frequencies
    assert w[-1] < curve.bt_frequency * w.max() <= w[-2]
    assert np.all(w[1:] / w[:-1] >= curve.bt_approach * (1 - 1e-6))
    p = res.parameters
    assert np.all(np.diff(p) > 0) and 1.0 - 1e-5 < p[-1] < 1.0
    p_bt, t_bt = res.bogdanov_takens
    assert p_bt == pytest.approx(1.0, abs=1e-8) and t_bt == pytest.approx(0.9, abs=1e-8)


def test_a_hopf_curve_folding_in_p_stops_where_the_correction_fails():
    """FoldingHopf: the two Hopf points t = a -+ sqrt(p_f - p) meet at p_f = 0.5; the lower one
    is followed up to within 1e-5 of p_f (the steps halving there), and the curve stops with
    the correction failed past it."""
    toy = FoldingHopf(0.0)
    tc = toy.hopf_time()
    res = hp.follow_hopf(FoldingHopf, (0.0, 1.0), hp.HopfStart(tc, toy.frequency(), toy.state(tc)), _options(),
                         _curve())
    assert res.stop == "correction_failed"
    assert "no correction at p" in res.note
    p = res.parameters
    assert 0.5 - 1e-5 < p[-1] < 0.5 and np.all(np.diff(p) > 0)
    dt, dw = _errors(res.points, FoldingHopf)
    assert dt <= CURVE_TOL and dw <= CURVE_TOL
    assert res.points[-1].cuts > 0


@pytest.mark.parametrize("t_start", [0.12, 0.1])
def test_a_curve_taken_up_from_the_path_followers_hopf_record(t_start):
    """Integration: the steady path follower finds DriftingHopf(0)'s Hopf point along t and
    records it (its state and mode kept); the curve in p continues from that record. (From
    0.1 a step lands on the Hopf point itself and the record keeps the state and rates of the
    step past it, 0.05 away.)"""
    toy = DriftingHopf(0.0)
    f, _, _ = follow(toy, toy.state(t_start), t_start, 0.7, step=0.05, max_step=0.05)
    found = [e for e in f.events if e.kind == "hopf"]
    assert len(found) == 1
    rec = found[0]
    assert abs(rec.time - 0.4) <= f.options.bifurcation.tolerance
    start = hp.HopfStart.from_record(rec)
    assert start.mode is not None
    res = hp.follow_hopf(DriftingHopf, (0.0, 0.6), start, _options(), _curve())
    assert res.stop == "end"
    dt, dw = _errors(res.points, DriftingHopf)
    assert dt <= CURVE_TOL and dw <= CURVE_TOL
    assert res.points[0].time == pytest.approx(0.4, abs=1e-10)


def test_a_record_without_a_state_is_no_start():
    rec = records.Hopf(time=0.4, frequency=0.7)
    with pytest.raises(ValueError, match="holds no state"):
        hp.HopfStart.from_record(rec)


# -- the low-rank part ----------------------------------------------------------------------
def test_the_shifted_factor_applies_the_low_rank_part():
    """J - i omega B + U V^T: the solves with it and with its conjugate transpose by the
    Woodbury identity on the pattern part's complex LU, against dense linear algebra; the
    coupling lies outside the pattern and changes the matrix (it matters)."""
    toy = DriftingHopf(0.3, low_rank=True)
    t, om = 0.5, 0.8
    u = toy.state(t) + 0.01
    ev = toy.evaluate(u, t, 2)
    U, V = ev.low_rank
    outside = ~toy.pattern.toarray().astype(bool)
    assert np.abs((U @ V.T)[outside]).max() > 0.1
    J, B = _matrices(toy, u, t)
    A = J - 1j * om * B
    op = hp.ShiftedFactor(toy, ev.hessian, toy.relaxation(u, t), om, ev.low_rank)
    rng = np.random.default_rng(2)
    r = rng.standard_normal(toy.n) + 1j * rng.standard_normal(toy.n)
    np.testing.assert_allclose(op.solve(r), np.linalg.solve(A, r), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(op.solve_h(r), np.linalg.solve(A.conj().T, r), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(op.matvec(r), A @ r, rtol=1e-13, atol=1e-13)
    assert op.scale() >= np.abs(A).sum(axis=0).max() * (1 - 1e-12)
    # the real factor of the state's Newton: J's solves with the same part
    from photoshell_cli.solvers.linear import Factor
    from photoshell_cli.solvers.unsymmetric import make_unsymmetric_solver

    factor = Factor(make_unsymmetric_solver("superlu", toy.pattern), toy.pattern)
    factor.exact(ev.hessian, low_rank=ev.low_rank)
    np.testing.assert_allclose(factor.solve(r.real), np.linalg.solve(J, r.real), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(factor.solve(r.real, transpose=True), np.linalg.solve(J.T, r.real),
                               rtol=1e-12, atol=1e-12)
    assert factor.count == 1


def test_a_low_rank_jacobian_gives_the_dense_jacobians_curve():
    """DriftingHopf with its coupling handed over as low_rank (outside a banded pattern) and
    with the full dense Jacobian: the same curve (the same points, to 1e-10 of each other) and
    the closed forms. Without the coupling the pattern part has no Hopf point there."""
    start_toy = DriftingHopf(0.0)
    start = hp.HopfStart(0.41, 0.72, start_toy.state(0.41))
    got = {}
    for low_rank in (False, True):
        got[low_rank] = hp.follow_hopf(lambda p, lr=low_rank: DriftingHopf(p, low_rank=lr), (0.0, 1.0), start,
                                       _options(), _curve())
        assert got[low_rank].stop == "end"
        dt, dw = _errors(got[low_rank].points, DriftingHopf)
        assert dt <= CURVE_TOL and dw <= CURVE_TOL
    dense, low = got[False], got[True]
    np.testing.assert_allclose(low.parameters, dense.parameters, atol=1e-14)
    np.testing.assert_allclose(low.times, dense.times, atol=1e-10)
    np.testing.assert_allclose(low.frequencies, dense.frequencies, atol=1e-10)
    # the pattern part alone is far from singular at the Hopf point: the coupling decides it
    toy = DriftingHopf(0.0, low_rank=True)
    tc, om = toy.hopf_time(), toy.frequency()
    ev = toy.evaluate(toy.state(tc), tc, 2)
    B = hessian_matrix(toy, toy.relaxation(toy.state(tc), tc)).toarray()
    S = hessian_matrix(toy, ev.hessian).toarray() - 1j * om * B
    assert np.linalg.svd(S, compute_uv=False).min() > 1e-2


# -- bad starts ---------------------------------------------------------------------------------
def test_bad_starts_raise_a_convergence_error():
    """No complex pair at all (SteadyFold's rates are real): the frequency falls to zero or
    through it; no steady state at the start (past SteadyFold's fold); too few iterations
    from a far start; a curve from a bad start; an energy (no relaxation): each a typed error
    that names why, in a bounded number of iterations."""
    fold = SteadyFold(beta=0.5, t_f=0.93)
    state = np.array([-1.0 + math.sqrt(0.93 - 0.5), 0.0])
    why = "no Hopf point found .*(does not contract|frequency fell|no steady state)"
    with pytest.raises(ConvergenceError, match=why):
        hp.locate_hopf(fold, hp.HopfStart(0.5, 1.0, state), _options())
    with pytest.raises(ConvergenceError, match="no steady state at load 1.2") as exc:
        hp.locate_hopf(fold, hp.HopfStart(1.2, 1.0, state), _options())
    assert exc.value.time == 1.2
    toy = DriftingHopf(0.0)
    with pytest.raises(ConvergenceError, match="no convergence in 2 iterations"):
        hp.locate_hopf(toy, hp.HopfStart(0.9, 2.0, toy.state(0.9)), _options(max_iterations=2))
    with pytest.raises(ConvergenceError, match="no Hopf point found"):
        hp.follow_hopf(lambda p: SteadyFold(beta=0.5, t_f=0.93 + p), (0.0, 1.0), hp.HopfStart(0.5, 1.0, state),
                       _options(), _curve())
    with pytest.raises(ValueError, match="non-potential"):
        hp.locate_hopf(Pitchfork(), hp.HopfStart(0.5, 1.0, np.zeros(2)), _options())
    with pytest.raises(ValueError, match="must be positive"):
        hp.locate_hopf(toy, hp.HopfStart(0.4, -0.7, toy.state(0.4)), _options())


def test_max_points_ends_a_curve():
    toy = DriftingHopf(0.0)
    res = hp.follow_hopf(DriftingHopf, (0.0, 1.0), hp.HopfStart(0.4, 0.7, toy.state(0.4)), _options(),
                         _curve(max_points=3))
    assert res.stop == "max_points" and len(res.points) == 3


# -- the record ---------------------------------------------------------------------------------
def test_the_curves_record_and_its_dict():
    """The result as a HopfCurve record (kind "hopf_curve", one entry per point in each
    column, the load described), as a plain JSON dict, and through a state file's events."""
    toy = FadingHopf(0.0)
    res = hp.follow_hopf(FadingHopf, (0.0, 2.0), hp.HopfStart(0.4, 0.7, toy.state(0.4)), _options(),
                         _curve(min_step=1e-8))
    rec = res.record()
    assert isinstance(rec, records.HopfCurve) and records.KINDS["hopf_curve"] is records.HopfCurve
    n = len(res.points)
    for name in ("parameter", "time", "frequency", "residual", "iterations", "factorizations",
                 "complex_factorizations", "wall_times", "cuts"):
        assert len(getattr(rec, name)) == n
    assert rec.time == list(res.times) and rec.stops == ["bogdanov_takens"] and rec.toward == [2.0]
    assert rec.total_complex_factorizations == sum(rec.complex_factorizations) == res.total("complex_factorizations")
    out = rec.to_dict(lambda t: {"intensity": 2.0 * t, "psi": 0.0, "theta": 0.0})
    assert out["kind"] == "hopf_curve"
    assert out["intensity"] == pytest.approx([2.0 * t for t in res.times])
    assert out["bogdanov_takens_intensity"] == pytest.approx(2.0 * res.bogdanov_takens[1])
    plain = res.as_dict()
    assert json.loads(json.dumps(plain)) == plain
    assert plain["kind"] == "hopf_curve" and plain["frequency"] == pytest.approx(list(res.frequencies))
    back = records.load_events(json.loads(json.dumps(records.dump_events([rec]))))[0]
    assert isinstance(back, records.HopfCurve)
    assert list(back.time) == rec.time and back.bogdanov_takens_parameter == rec.bogdanov_takens_parameter
