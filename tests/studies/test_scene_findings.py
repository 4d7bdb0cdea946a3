"""The findings of studies/scene_findings.py on small fabricated summaries: what counts as a
jump of the axis or a valley walk, the distance from the paper in schedule steps, a swivel's
hysteresis, and the table a scene's block gets."""

from __future__ import annotations

import pytest

from studies import lab
from studies import scene_findings as F


def step(t, intensity, axis=None, *, theta=0.0, psi=0.0, anisotropy=0.5, k=(0.4, 0.1), walks=0, **more):
    return {"index": round(t * 1000), "time": t, "intensity": intensity, "theta": theta, "psi": psi,
            "anisotropy": anisotropy, "axis_direction_deg": axis, "mean_principal_curvatures": list(k),
            "valley_walks": walks, "rim_height": 0.1, "mean_m_dot_n": -0.9, "normal_tilt_deg": 2.0,
            "tracking_error_deg": None, **more}


def summary(steps, records=(), status="complete", split=0.1):
    return {"status": status, "steps": list(steps), "bifurcations": list(records),
            "case": {"stability": {"split": split}}}


def loss(t, intensity, **more):
    return {"kind": "loss_of_stability", "time": t, "intensity": intensity, **more}


def test_a_jump_is_a_turn_of_more_than_jump_degrees_under_a_fixed_lamp():
    s = summary([step(0.1, 0.1, 40.0), step(0.2, 0.2, 44.0), step(0.3, 0.3, 60.0),   # +16: a jump
                 step(0.4, 0.25, 62.0)])
    assert F.jumps(summary([step(0.4, 0.2, 178.0), step(0.5, 0.2, 5.0)])) == []     # +7 through 180
    jumps = F.jumps(s)
    assert [(a["axis_direction_deg"], b["axis_direction_deg"]) for a, b in jumps] == [(44.0, 60.0)]
    (label, value), = F.jump_rows(s)
    assert value == "0.3 (rising) 44.0 -> 60.0"
    # the same turn while the lamp's azimuth moves, or on a shape below the split level, is none
    assert F.jumps(summary([step(0.2, 0.2, 44.0), step(0.3, 0.3, 60.0, theta=5.0)])) == []
    assert F.jumps(summary([step(0.2, 0.2, 44.0), step(0.3, 0.3, 60.0, anisotropy=0.05)])) == []
    assert F.jump_rows(summary([step(0.2, 0.2, 44.0)])) == []


def test_a_jump_on_falling_light_says_so():
    s = summary([step(0.1, 0.5, 10.0), step(0.2, 0.4, 90.0)])
    assert F.jump_rows(s)[0][1].startswith("0.4 (falling)")


def test_valley_walks_are_counted_by_walks_and_by_steps():
    s = summary([step(0.1, 0.1, 30.0), step(0.2, 0.2, 35.0, walks=2), step(0.3, 0.3, 50.0),
                 step(0.4, 0.4, 52.0, walks=1)])
    rows = dict(F.walk_rows(s))
    assert rows["valley walks (steps)"] == "3 (2)"
    assert "30.0 -> 35.0" in rows["valley walks: axis before -> after (deg)"]
    assert F.walk_rows(summary([step(0.1, 0.1)])) == []


def test_the_distance_from_the_paper_is_counted_in_its_schedule_steps():
    paper = 0.0325
    assert F.paper_steps(paper, paper) == "0"
    assert F.paper_steps(paper + 2 * lab.PAPER_STEP, paper) == "+2.0"
    assert F.paper_steps(paper - 0.5 * lab.PAPER_STEP, paper) == "-0.5"
    assert F.paper_steps(None, paper) == "—"


def runs(single=None, members=None):
    single, members = single or {}, members or {}
    return F.Runs(lambda name: single.get(name), lambda name: members.get(name, []))


def test_flat_normal_reports_its_critical_point_against_table_1():
    s = summary([step(0.0, 0.0), step(0.025, 0.025, anisotropy=0.001, k=(0.02, 0.0198)),
                 step(1.0, 1.0, 70.0, k=(1.2, 0.03), anisotropy=0.95)],
                [loss(0.0306, 0.0306, first_split_time=0.0325 + lab.PAPER_STEP)])
    rows = dict(F.flat_normal(runs({"flat_normal": s})))
    assert rows["I_c"] == "0.0306"
    assert rows["Table 1"] == f"{lab.PAPER_TABLE1['flat'][0]:g}"
    assert rows["first split - Table 1 (schedule steps)"] == "+1.0"
    assert rows["bowl: I"] == "0.025" and rows["bowl: k2"] == "0.0198"
    assert rows["last step: axis (deg)"] == "70.0"


def test_a_run_still_running_has_no_findings():
    s = summary([step(0.0, 0.0), step(0.5, 0.5, 10.0)], status="running")
    assert F.flat_normal(runs({"flat_normal": s})) == []
    assert F.rows("flat_normal", runs({"flat_normal": s})) == []


def test_a_swivel_measures_its_turn_and_its_hysteresis():
    turn = [step(t, 1.0, 20.0 + 10 * i, theta=100.0 * i, k=(0.9 + 0.01 * i, 0.05))
            for i, t in enumerate((1.0, 1.5, 2.0, 2.8))]
    s = summary([step(0.0, 0.0, k=(0.0, 0.0)), *turn, step(3.5, 0.02, None, k=(0.01, 0.01))],
                [loss(0.04, 0.04, split_intensity=0.05),
                 {"kind": "return", "time": 3.4, "intensity": 0.03, "rose_intensity": 0.045}])
    rows = dict(F.swivel("swivel_x")(runs({"swivel_x": s})))
    assert rows["turn, first -> last step: theta (deg)"] == "0 -> 300"
    assert rows["turn, first -> last step: axis (deg)"] == "20.0 -> 50.0"
    assert rows["turn, first vs last step: largest difference of k1, k2, rim height"] == "0.03"
    assert rows["ramp up, split: I"] == "0.045" and rows["hysteresis in I"] == "0.015"
    assert rows["every step: max |k1|"] == "0.93"


def test_a_sweep_with_members_still_running_counts_them():
    done = summary([step(0.0, 0.0), step(1.0, 1.0, 12.0, psi=30.0)], [loss(0.04, 0.0375)])
    running = summary([step(0.0, 0.0)], status="running")
    r = runs(members={"flat_psi_sweep": [("psi = 30", done, None), ("psi = 45", running, None)]})
    rows = F.rows("flat_psi_sweep", r, sweep=True)
    assert rows[0] == ("members finished", "1 of 2")
    assert dict(rows)["I_c"] == "0.0375" and dict(rows)["Table 1"] == str(lab.PAPER_TABLE1["flat"][30])


def test_the_table_escapes_a_bar_and_has_no_rows_for_no_findings():
    out = F.table([("a|b", "1"), ("c", "2")])
    assert out[:2] == ["| measured | value |", "|---|---|"]
    assert out[2] == "| a\\|b | 1 |"
    assert F.table([]) == []


@pytest.mark.parametrize("name", sorted(F.FINDINGS))
def test_every_finding_is_a_short_label_and_a_value(name):
    """Fed one generic finished run per scene (and per member), every scene's findings are
    (label, value) pairs of text: no paragraph."""
    class Member:
        case = type("Case", (), {"data": {"director": {"angle": 30.0}}})()

    steps = [step(0.0, 0.0, k=(0.1, 0.1), tracking_error_deg=None),
             *[step(t, t, 10.0 + 40 * t, theta=360 * max(0.0, t - 1.0) / 1.8, tracking_error_deg=1.0,
                    psi=30.0) for t in (0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.0, 2.8, 3.0)]]
    s = summary(steps, [loss(0.04, 0.04, psi=30.0, first_split_time=0.0375),
                        {"kind": "fold", "time": 0.5, "intensity": 0.5, "smallest_eigenvalue": -1e-3},
                        {"kind": "return", "time": 3.0, "intensity": 0.03}])
    r = runs({n: s for n in F.FINDINGS}, {n: [("member A", s, Member()), ("no springs", s, Member())]
                                          for n in F.FINDINGS})
    rows = F.FINDINGS[name](r)
    assert rows
    for label, value in rows:
        assert isinstance(label, str) and isinstance(value, str)
        assert len(label) <= 80 and ". " not in value, (label, value)
