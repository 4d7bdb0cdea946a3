"""The other studies' fits and findings on synthetic data with exact answers: the kinetic
follower's time constant, the step response against the linear law, the cap's radius by
log-log interpolation, the mesh's hold on a buckled axis, the classical threshold's
scaling, and the period of a snapping strip."""

from __future__ import annotations

import math

import numpy as np
import pytest

from studies import cap_radius, kinetics, neutral_valley, oscillation_report, table1


def follower(T, omega, tau=1.0, n=60, length=5.0):
    """A member of the tracking sweep whose axis follows the lamp with time constant T."""
    t = np.linspace(0.0, length, n)
    turn = np.degrees(omega) * (t - T * (1 - np.exp(-t / T)))
    lamp = np.degrees(omega) * t
    return {"t": t.tolist(), "axis_turn": turn.tolist(), "omega": omega, "tau": tau,
            "omega_tau": omega * tau, "lamp_turn_deg": float(lamp[-1])}


def test_the_first_order_fit_recovers_the_followers_time_constant():
    members = [follower(0.7, 0.01), follower(0.7, 0.02), follower(0.7, 0.5)]   # the last too fast to fit
    fit = kinetics.first_order_fit(members)
    assert fit["T"] == pytest.approx(0.7, abs=1e-3)
    assert fit["members"] == [0.01, 0.02]
    assert fit["rms_deg"] < 1e-3
    # the lag the fitted law predicts at the end is the lamp's turn less the model's
    m = members[0]
    assert m["fit_final_lag_deg"] == pytest.approx(m["lamp_turn_deg"] - m["axis_turn"][-1], abs=1e-3)
    assert kinetics.first_order_fit([follower(0.7, 0.5)]) is None


def test_the_step_response_of_an_exact_first_order_law_has_no_error():
    tau, t_off = 0.5, 1.0
    t = np.linspace(0.0, 2.0, 81)
    ratio = np.where(t <= t_off, 1 - np.exp(-t / tau), (1 - np.exp(-t_off / tau)) * np.exp(-(t - t_off) / tau))
    s = {"steps": [{"time": float(x), "rim_height": float(0.2 * r)} for x, r in zip(t, ratio)],
         "case": {"light": {"kinetics": {"tau": tau}, "step": 0.025,
                            "keyframes": [{"time": 0.0}, {"time": t_off}, {"time": 2.0}]}},
         "wall_time": 1.0, "mesh": {"vertices": 10}}
    static = {"steps": [{"rim_height": 0.2}]}
    r = kinetics.step_response(s, static)
    assert r["max_error_vs_exact"] < 1e-12
    assert r["ratio_at_tau"] == pytest.approx(1 - math.exp(-1), abs=1e-3)
    # backward Euler on these steps lags the exact law by O(dt / tau)
    assert 1e-3 < r["max_error_vs_backward_euler"] < 0.05


def test_the_caps_radius_for_an_extra_light_is_interpolated_in_log_log():
    flat, A = 0.03, 0.5
    rows = [{"radius": r, "crossing": flat + A / r**2} for r in (5.0, 10.0, 20.0, 40.0)]
    assert cap_radius.radius_at(rows, flat, A / 15.0**2) == pytest.approx(15.0, rel=1e-12)
    assert cap_radius.radius_at(rows, flat, A / 80.0**2) is None      # outside the rows
    assert cap_radius.radius_at(rows[:1], flat, A / 5.0**2) is None


def test_axes_are_lines_mod_180():
    assert neutral_valley.turned(170.0, 10.0) == pytest.approx(20.0)
    assert neutral_valley.turned(10.0, 100.0) == pytest.approx(90.0)
    assert neutral_valley.turned(30.0, 30.0) == 0.0


def test_pinning_reads_the_hold_the_fold_and_the_jump():
    def st(t, intensity, axis, ev):
        return {"time": t, "intensity": intensity, "axis_direction_deg": axis, "smallest_eigenvalues": ev}

    steps = [st(0.01, 0.01, None, [1.0, 2.0]),
             st(0.05, 0.05, 40.0, [3e-9, 1e-6]), st(0.07, 0.07, 41.0, [2e-9, 1e-6]),
             st(0.08, 0.085, 42.0, [1e-9, 1e-6]), st(0.09, 0.09, 43.0, [-1e-9, 1e-6]),
             st(0.10, 0.10, 12.0, [1e-8, 1e-6])]
    s = {"steps": steps, "bifurcations": [{"kind": "loss_of_stability", "time": 0.03, "intensity": 0.035}]}
    out = neutral_valley.pinning(s)
    assert out["critical_intensity"] == 0.035
    assert out["pinning"]["intensity"] == 0.07 and out["pinning"]["eigenvalue"] == 2e-9
    assert out["fold"]["intensity"] == 0.09
    assert out["jump"] == {"intensity": 0.10, "from_deg": 43.0, "to_deg": 12.0, "valley_walks": 0}
    assert neutral_valley.pinning({"steps": steps, "bifurcations": []}) == {}


def test_the_classical_threshold_scales_with_thickness_over_radius_squared():
    """kappa R^2 / t = 8 / (1 + nu)^(3/2) (Mansfield), doubled by the model's t/4 membrane term."""
    assert table1.classical_threshold(0.0, 0.003, 1.0) == pytest.approx(2 * 8 * 0.003)
    assert table1.classical_threshold(0.3, 0.006, 2.0) == pytest.approx(table1.classical_threshold(0.3, 0.003, 1.0) / 2)
    assert (table1.classical_threshold(0.0) / table1.classical_threshold(1.0)) == pytest.approx(2**1.5)


class FakeRun:
    """What :func:`oscillation_report.time_run` reads of a reader ``Run``."""

    def __init__(self, steps, records):
        self.summary = {"status": "complete", "steps": steps, "bifurcations": records, "wall_time": 1.0}

    def series(self, key):
        v = [s.get(key) for s in self.summary["steps"]]
        return np.array([np.nan if x is None else x for x in v], dtype=float)

    def field_names(self, step=None):
        return {"cell": [], "point": []}


def test_the_strips_period_is_the_interval_between_snaps_to_the_same_side():
    period = 1.3
    t = np.round(np.arange(0.0, 8.0, 0.05), 10)
    snaps = [0.4] + [1.0 + k * period / 2 for k in range(8)]         # the dark buckling, then lit snaps
    side = {round(x, 10): (-1.0 if i % 2 else 1.0) for i, x in enumerate(snaps)}
    steps, z = [], 1.0
    for x in t:
        z = side.get(round(float(x), 10), z)
        steps.append({"index": len(steps), "time": float(x), "intensity": 0.0 if x < 0.9 else 1.0,
                      "raised_centroid": [0.0, 0.0, z], "factorizations": 2, "rejected_steps": 0})
    records = [{"kind": "snap", "time": x} for x in snaps]
    out = oscillation_report.time_run(FakeRun(steps, records))
    assert [s["side"] for s in out["snaps"][:3]] == ["up", "down", "up"]
    assert out["snap_periods"] == pytest.approx([period] * 6, abs=1e-9)
    cost = out["snap_period_cost"]
    assert cost["to"] - cost["from"] == pytest.approx(period) and cost["factorizations"] == 2 * cost["steps"]
    assert out["lamp_on"] == pytest.approx(0.9)
