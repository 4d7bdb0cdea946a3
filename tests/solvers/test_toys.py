"""The solver layer on problems with exact answers (tests/solvers/toys.py)."""

from __future__ import annotations

import numpy as np
import pytest

from toys import (DoublePitchfork, DoubleWell, Monitor, Pitchfork, ShallowWell, SpectatorWell, TiltedHat, follow,
                  options)

TOL = 1e-6


def test_pitchfork_critical_load_and_branch():
    f, steps, states = follow(Pitchfork(), [0.0, 0.0], 0.0, 2.0, monitor=Monitor([0]), step=0.03, max_step=0.1,
                              bifurcation_tolerance=TOL)
    loss = [e for e in f.events if e.kind == "loss_of_stability"]
    assert len(loss) == 1
    assert abs(loss[0].time - 1.0) <= TOL
    assert loss[0].modes_held == 1
    for rec, u in zip(steps, states):
        if rec.branch == "primary":
            np.testing.assert_allclose(u, [0.0, rec.time], atol=1e-8)
        else:  # the supercritical branch x^2 = 2 (t - 1), y = 2 t - 1, with sign +1: x > 0
            np.testing.assert_allclose(u, [np.sqrt(2 * (rec.time - 1)), 2 * rec.time - 1], rtol=1e-7)
            assert rec.stable
    assert steps[-1].time == 2.0 and steps[-1].branch == "secondary"


P0 = -1.324717957244746  # p^3 - p = -1: the left branch at t = -1, where the paths start


def test_fold_located_and_snapped_at_fixed_load():
    toy = DoubleWell()
    # the curve past the fold returns to the stable branch beyond the right fold, at
    # t = -2/(3 sqrt 3): the path's load range must hold it
    f, steps, states = follow(toy, toy.state(P0), -1.0, 0.6, step=0.05, max_step=0.05,
                              bifurcation_tolerance=TOL)
    folds = [e for e in f.events if e.kind == "fold"]
    snaps = [e for e in f.events if e.kind == "snap"]
    assert len(folds) == 1 and len(snaps) == 1
    assert abs(folds[0].time - toy.FOLD_T) <= TOL
    assert abs(snaps[0].time - toy.FOLD_T) <= TOL and snaps[0].how == "arclength"
    e_before = toy.energy(toy.state(toy.FOLD_P), toy.FOLD_T)
    e_after = toy.energy(toy.state(toy.SNAP_P), toy.FOLD_T)
    assert abs(snaps[0].energy_released - (e_before - e_after)) <= 1e-5 * abs(e_before - e_after)
    for rec, u in zip(steps, states):   # every written step is a stable equilibrium
        p = toy.pq(u)[0]
        assert abs(p**3 - p - rec.time) < 1e-8 and 3 * p * p - 1 > 0 and rec.stable
    assert steps[-1].time == 0.6 and toy.pq(states[-1])[0] > 1.0


def test_arclength_writes_the_whole_curve():
    toy = DoubleWell()
    f, steps, states = follow(toy, toy.state(P0), -1.0, 0.6, step=0.05, max_step=0.05, path="arclength",
                              bifurcation_tolerance=TOL)
    ps = np.array([toy.pq(u)[0] for u in states])
    ts = np.array([r.time for r in steps])
    np.testing.assert_allclose(ps**3 - ps, ts, atol=1e-8)
    assert np.all(np.diff(ps) > 0)   # the curve is followed in one direction through both folds
    assert abs(ps[0] - P0) < 1e-12 and abs(ps[-1] ** 3 - ps[-1] - 0.6) < 1e-8 and ps[-1] > 1.0 and ts[-1] == 0.6
    assert (abs(ps) < -toy.FOLD_P).sum() >= 3   # points on the unstable part between the folds
    stable = np.array([r.stable for r in steps])
    np.testing.assert_array_equal(stable, 3 * ps**2 - 1 > 0)
    assert {r.path for r in steps} == {"load", "arclength"}
    folds = [e for e in f.events if e.kind == "fold"]
    assert abs(folds[0].time - toy.FOLD_T) <= TOL


def test_double_eigenvalue_critical_point_holds_both_modes():
    toy = DoublePitchfork(delta=0.5)
    f, steps, states = follow(toy, [0.0, 0.0, 0.0], 0.0, 1.5, monitor=Monitor([0, 1]), step=0.03, max_step=0.1,
                              bifurcation_tolerance=TOL)
    loss = [e for e in f.events if e.kind == "loss_of_stability"]
    assert len(loss) == 1 and abs(loss[0].time - 1.0) <= TOL
    assert loss[0].modes_held == 2
    lam = loss[0].critical_eigenvalues
    assert abs(lam[0]) < 1e-5 and abs(lam[1]) < 1e-5   # the double eigenvalue 1 - t at t_c
    x, y, z = states[-1]
    t = steps[-1].time
    r2 = 2 * (t - 1)
    assert min(abs(x), abs(y)) < 1e-7 and abs(max(abs(x), abs(y)) ** 2 - r2) < 1e-7 * r2
    assert abs(z - (2 * t - 1)) < 1e-7


def test_fold_whose_curve_leaves_the_load_range_snaps_by_minimisation():
    toy = DoubleWell()
    # from t = 0 the curve past the fold runs back below the path's start: no stable state
    # at the fold's load is found along it, so the structure is minimised just past the fold
    f, steps, states = follow(toy, toy.state(-1.0), 0.0, 0.6, step=0.05, max_step=0.05, bifurcation_tolerance=TOL)
    folds = [e for e in f.events if e.kind == "fold"]
    snaps = [e for e in f.events if e.kind == "snap"]
    assert len(folds) == 1 and abs(folds[0].time - toy.FOLD_T) <= TOL
    assert len(snaps) == 1 and snaps[0].how == "minimisation" and abs(snaps[0].time - toy.FOLD_T) <= 2 * TOL
    after = next(u for r, u in zip(steps, states) if r.time == snaps[0].time)
    p = toy.pq(after)[0]
    assert abs(p**3 - p - snaps[0].time) < 1e-8 and p > 1.0


def test_a_fold_record_names_the_fold_mode_not_a_softer_spectator():
    """Near a fold its eigenvalue goes like 2 sqrt(3) sqrt(t_fold - t) (p^3 - p = t), above a
    soft mode the load does not move: the record must give the fold mode's eigenvalue and
    its load alignment (1: the load pushes exactly along p)."""
    toy = SpectatorWell()
    f, _, _ = follow(toy, toy.state(P0), -1.0, 0.6, step=0.05, max_step=0.05, bifurcation_tolerance=TOL)
    fold = next(e for e in f.events if e.kind == "fold")
    assert abs(fold.time - toy.FOLD_T) <= TOL
    assert fold.load_alignment > 0.999
    assert abs(fold.smallest_eigenvalue) <= 2.0 * np.sqrt(3.0) * np.sqrt(2.0 * TOL)
    assert abs(fold.smallest_eigenvalue - toy.EPS) > 10 * toy.EPS


def test_a_neutral_mode_is_recorded_and_not_escaped():
    """x = 0 is unstable by 1e-9 along x, against 1 along y: below spectrum.NEUTRAL of the
    softest stable mode, so the path stays there (negative_pivots 1, neutral_modes 1,
    stable) instead of leaving along it."""
    f, steps, states = follow(ShallowWell(1e-9), [0.0, 0.0], 0.0, 0.2, step=0.1, eigenvalues=2)
    for rec, u in zip(steps, states):
        np.testing.assert_allclose(u, [0.0, rec.time], atol=1e-12)
        assert rec.negative_pivots == 1 and rec.neutral_modes == 1 and rec.stable
        assert rec.smallest_eigenvalues[0] == -1e-9


def test_an_unstable_mode_above_the_neutral_band_is_left():
    """The same well unstable by 0.01 (1e-2 of the stable mode): the path leaves x = 0 for
    the minimum x = +-0.1, where the eigenvalue is 2 a = 0.02."""
    f, steps, states = follow(ShallowWell(0.01), [0.0, 0.0], 0.0, 0.2, step=0.1, eigenvalues=2)
    for rec, u in zip(steps, states):
        np.testing.assert_allclose(abs(u[0]), 0.1, rtol=1e-6)
        assert rec.negative_pivots == 0 and rec.neutral_modes == 0 and rec.stable
        assert abs(rec.smallest_eigenvalues[0] - 0.02) < 1e-6


@pytest.mark.parametrize("turn", [1.5, 2.5])
def test_a_minimisation_walks_along_a_neutral_valley(turn):
    """The tilted hat's minimum at the lamp's angle 0, with the lamp turned to ``turn``
    (rad): the valley's stiffness (1e-7 against 1 and 2 across it, neutral) is positive at
    1.5 and negative at 2.5. The minimiser reaches the exact minimum (angle ``turn``, radius
    rho) by walking along the valley; without the walk it crawls and stops short."""
    from photoshell_cli.solvers import linear, newton
    from photoshell_cli.solvers.linear import make_solver
    from photoshell_cli.solvers.spectrum import eigensolver_for

    toy = TiltedHat(eps=1e-7)

    def run(**kw):
        f = linear.Factor(make_solver("superlu", toy.pattern), toy.pattern)
        return newton.minimize(toy, toy.state(0.0), turn, f, options(**kw).newton, eigensolver=eigensolver_for(toy))

    r = run(newton_valley_walks=8)
    assert r.converged and r.valley_walks >= 1
    np.testing.assert_allclose(r.u, toy.state(turn), atol=1e-6)
    assert abs(np.arctan2(r.u[1], r.u[0]) - turn) < 1e-6
    crawled = run(newton_valley_walks=0)
    assert not crawled.converged and abs(np.arctan2(crawled.u[1], crawled.u[0]) - turn) > 0.1


def test_a_pending_watchdog_does_not_undo_a_walk():
    """The tilted hat with its forces measured against 100 (the valley's force a relative
    1e-9, as on a shell): Newton's full steps along the valley overshoot, so the watchdog
    takes one and waits a step to judge it. A walk made meanwhile lands near the minimum;
    judging the next step against the point the watchdog left used to throw the walk away,
    and eight walks ended short of the lamp, unconverged. Now the minimisation converges,
    and within the angle its tolerance allows: a tangential force eps sin(error) at most
    tol |force_scale|."""
    from photoshell_cli.solvers import linear, newton
    from photoshell_cli.solvers.linear import make_solver
    from photoshell_cli.solvers.spectrum import eigensolver_for

    toy, turn, tol = TiltedHat(eps=1e-7, scale=100.0), 2.5, 1e-10
    f = linear.Factor(make_solver("superlu", toy.pattern), toy.pattern)
    r = newton.minimize(toy, toy.state(0.0), turn, f, options(newton_valley_walks=8, newton_tolerance=tol).newton,
                        eigensolver=eigensolver_for(toy))
    assert r.converged and 1 <= r.valley_walks < 8
    allowed = np.arcsin(tol * np.linalg.norm(r.evaluation.force_scale) / toy.eps)
    assert allowed < 0.2
    assert abs(np.arctan2(r.u[1], r.u[0]) - turn) <= allowed
    np.testing.assert_allclose(np.hypot(r.u[0], r.u[1]), toy.radius(), rtol=1e-6)


def test_a_valley_walk_needs_a_force_along_the_valley():
    """On the valley's floor with the lamp at the state's own angle there is nothing to walk
    for: no walk, and the state is the minimum."""
    from photoshell_cli.solvers import linear, newton
    from photoshell_cli.solvers.linear import make_solver
    from photoshell_cli.solvers.spectrum import eigensolver_for

    toy = TiltedHat(eps=1e-7)
    u = toy.state(0.7)
    ev = toy.evaluate(u, 0.7, 2)
    f = linear.Factor(make_solver("superlu", toy.pattern), toy.pattern)
    spectrum = eigensolver_for(toy)(ev.hessian, f, 3)
    assert newton.valley_walk(toy, u, ev, f, spectrum, 1e-9, lambda w, o: toy.evaluate(w, 0.7, o)) is None


def test_the_path_turns_with_the_lamp_in_one_step_by_walking():
    """The tilted hat's lamp turned by 2.5 rad in one load step: the corrector's
    minimisation walks along the valley (the step's record counts the walks) and lands on
    the exact minimum at the lamp's angle. Without walks the step is cut into several."""
    toy = TiltedHat(eps=1e-7)
    kw = dict(step=2.5, max_step=2.5, min_step=1e-3, newton_tolerance=1e-6)
    _, steps, states = follow(toy, toy.state(0.0), 0.0, 2.5, newton_valley_walks=8, **kw)
    assert [round(r.time, 12) for r in steps] == [0.0, 2.5]
    assert steps[-1].valley_walks >= 1 and steps[-1].stable
    np.testing.assert_allclose(states[-1], toy.state(2.5), atol=1e-6)
    _, crawled, states = follow(toy, toy.state(0.0), 0.0, 2.5, newton_valley_walks=0, **kw)
    assert len(crawled) > 3 and all(r.valley_walks == 0 for r in crawled)
    np.testing.assert_allclose(states[-1], toy.state(2.5), atol=1e-6)
