"""The generated blocks of the kinetics, robustness, neutral-valley and bending-scheme studies,
from fabricated results: tables and numbers only, the numbers where the page expects them."""

from __future__ import annotations

import pytest

from studies import kinetics_scheme


def scheme_data():
    run = {"name": "tr_bdf2 tolerance=1e-05", "steps": 91, "steps_rise": 45, "rejected_steps": 2,
           "factorizations": 455, "wall_time": 322.6, "max_error_vs_reference": 6.84e-05}
    return {"case": "cases/kinetics_step.toml", "rim_static": 5.011502e-05, "source_digest": "abc123def456",
            "git": {"commit": "0123456789abcdef"}, "machine": "a test machine",
            "reference": {"tolerance": 1e-07, "max_departure_from_linear": 9.404e-06}, "runs": [run]}


def test_the_kinetic_scheme_block_is_a_reference_table_and_a_table_of_runs():
    text = kinetics_scheme.report(scheme_data())
    assert "| static rim height | 5.0115e-05 |" in text
    assert "| reference: TR-BDF2 tolerance | 1e-07 |" in text
    assert "| reference: largest departure from 1 - exp(-t/tau) | 9.4e-06 |" in text
    assert "| tr_bdf2 tolerance=1e-05 | 91 (45) | 2 | 455 | 323 | 6.8e-05 |" in text
    # no machine, digest or commit inside the block: they are the footer's
    assert "abc123def456" not in text and "a test machine" not in text and "0123456" not in text


def test_the_kinetic_scheme_provenance_names_the_code_and_the_machine():
    text = kinetics_scheme.provenance(scheme_data())
    assert "| commit | `0123456` |" in text
    assert "| source digest (`photoshell_cli`) | `abc123def456` |" in text
    assert "| machine | a test machine |" in text


def test_the_rise_of_k2_splits_into_the_rim_bands_and_the_rest():
    from studies import bending_schemes as B

    # five bands by reference radius (0-0.5, 0.5-0.8, 0.8-0.9, 0.9-0.95, 0.95-1)
    profile = {"12417": {"k2": 0.0150, "bands": [0.001, 0.002, 0.003, 0.004, 0.005]},
               "3000": {"k2": 0.0140, "bands": [0.002, 0.002, 0.002, 0.003, 0.004]}}
    [(n0, n1, rise, outer, inner)] = B.k2_rises(profile)
    assert (n0, n1) == ("3000", "12417")   # coarse to fine, whatever the dict's order
    assert rise == pytest.approx(0.0010)
    assert outer == pytest.approx(0.003)   # +0.001 +0.001 +0.001 from r >= 0.8
    assert inner == pytest.approx(-0.001)  # -0.001 +0 from r < 0.8
    text = "\n".join(B.profile_lines(profile))
    assert "| 3000 -> 12417 | 0.001000 | +0.003000 | -0.001000 |" in text
    assert B.k2_rises({"3000": profile["3000"]}) == []


def test_the_bending_schemes_provenance_lists_every_digest_once():
    from studies import bending_schemes as B

    data = {"machine": "a test machine",
            "members": {"a": {"source_digest": "bbb"}, "b": {"source_digest": "aaa"}, "c": {"source_digest": "bbb"},
                        "d": {}}}
    text = "\n".join(B.provenance_lines(data))
    assert "| source digest (`photoshell_cli`) | `aaa`, `bbb` |" in text
    assert "| machine | a test machine |" in text
    assert "| nu | 0.4 |" in text


def member(omega_tau, following, lamp=100.0):
    return {"omega_tau": omega_tau, "lamp_turn_deg": lamp, "axis_turn_deg": following * lamp, "following": following,
            "final_lag_deg": lamp * (1 - following), "axis_range_deg": 2.0, "steps": 50, "wall_time": 99.6,
            "vertices": 2000, "offset_deg": 6.62}


def test_the_tracking_block_counts_the_followers_and_sorts_by_rate():
    from studies import kinetics

    tr = [member(1.0, 0.02), member(0.01, 0.85), member(0.03, 0.1)]
    assert kinetics.followers(tr) == 2          # 0.85 and 0.1 (at the threshold) follow
    text = kinetics.tracking_block(tr, None)
    assert "| members whose axis turned at least 0.1 of the lamp's turn | 2 of 3 |" in text
    assert "none (the fit runs to its bound)" in text and "rms misfit" not in text
    rows = [ln for ln in text.splitlines() if ln.startswith("| 0.0") or ln.startswith("| 1 ")]
    assert [r.split(" | ")[0] for r in rows] == ["| 0.01", "| 0.03", "| 1"]
    assert "| 0.01 | 100.0 | 85.0 | 0.850 | 15.0 | 2.0 | 50 | 100 |" in text
    fitted = kinetics.tracking_block(tr, {"T": 12.34, "T_over_tau": 12.34, "rms_deg": 0.56})
    assert "| first-order follower fitted to omega tau <= 0.03 | T = 12.3 s = 12.3 tau |" in fitted
    assert "| its rms misfit (deg) | 0.6 |" in fitted


def shadow(tip_range, wall=10.0):
    return {"min_lit_fraction": 0.8, "min_lit_time": 1.243, "final_lit_fraction": 1.0, "final_tip_height": 1.63,
            "late_tip_range": tip_range, "steps": 84, "wall_time": wall, "vertices": 2001}


def test_a_strip_has_settled_when_its_tip_moves_less_than_the_threshold():
    from studies import kinetics

    text = kinetics.shadow_block({"shadow": shadow(3e-7), "shadow_psi60": shadow(2e-3)})
    assert "| from above | 0.800 | 1.24 | 1.000 | 1.630 | 3.0e-07 | yes | 84 | 10 |" in text
    assert "| psi = 60, behind the clamp | 0.800 | 1.24 | 1.000 | 1.630 | 2.0e-03 | no | 84 | 10 |" in text


def test_the_pages_compute_is_the_sum_of_every_runs_wall_time():
    from studies import kinetics

    res = {"step": {"wall_time": 100.0}, "static_wall_time": 20.0,
           "tracking": [{"wall_time": 300.0}, {"wall_time": 400.0}],
           "shadow": {"wall_time": 50.0}, "shadow_psi60": {"wall_time": 60.0}, "swivel": {"wall_time": 70.0}}
    assert kinetics.compute_seconds(res) == 1000.0


def test_the_swivel_block_gives_the_displacement_in_micrometres_at_one_centimetre():
    from studies import kinetics

    sw = {"vertices": 2000, "alpha": 0.1940736, "intensity_scale": 515.268, "lamp_turn_deg": 360.0,
          "axis_turn_deg": 3.83, "axis_range_deg": 8.07, "final_max_displacement": 1.2328e-3, "steps": 186,
          "wall_time": 299.5}
    text = kinetics.swivel_block(sw)
    assert "| the same at L = 1 cm (um) | 12.33 |" in text      # 1.2328e-3 of 1 cm
    assert "| omega tau | 0.31 |" in text                      # one turn in 20 s, tau = 1 s
    assert "| alpha (m/W) | 0.1941 |" in text


def robustness_steps():
    """Four load steps: two with cuts, a switch to the secondary branch, an unstable one."""
    return [{"intensity": 0.0, "step_cuts": 0},
            {"intensity": 0.04, "step_cuts": 1, "branch": "secondary", "shifted_iterations": 3},
            {"intensity": 0.2, "step_cuts": 4, "negative_pivots": 2, "neutral_modes": 1, "null_modes": 1},
            {"intensity": 0.3, "step_cuts": 0, "valley_walks": 2, "null_modes": 3, "shifted_iterations": 4}]


def test_the_solver_events_count_what_the_steps_record():
    from studies import robustness as R

    snaps = [{"kind": "snap", "intensity": 0.41, "jump": 0.16}, {"kind": "fold", "intensity": 0.4},
             {"kind": "snap", "intensity": 0.5, "theta": 30.0, "jump": 0.2}]
    ev = R.solver_events(robustness_steps(), snaps)
    assert ev["shifted_iterations"] == 7
    assert (ev["cut_steps"], ev["step_cuts"], ev["most_cuts"], ev["most_cuts_at"]) == (2, 5, 4, 0.2)
    assert ev["secondary_at"] == 0.04
    assert (ev["unstable_steps"], ev["negative_pivots"]) == (1, 2)
    assert (ev["null_modes"], ev["neutral_steps"], ev["valley_walks"]) == (3, 1, 2)
    assert ev["snaps"] == 2 and ev["snaps_at"] == [[0.41, 0.0], [0.5, 30.0]] and ev["largest_jump"] == 0.2
    cells = R.event_cells(ev)
    assert cells[:4] == ["7", "5 in 2 (most 4 at 0.2)", "0.04", "1 (2)"]
    assert cells[-1] == "2: 0.41, 0.5 (theta 30); 0.2"
    # nothing happened: every cell is a dash
    assert set(R.event_cells(R.solver_events([{"intensity": 0.0}]))) == {"—"}


def test_an_older_results_files_phrases_give_the_same_events():
    from studies import robustness as R

    story = ["7 shifted iterations", "5 step cuts in 2 steps (most 4 at I = 0.2)",
             "left a saddle to the secondary branch at I = 0.04", "1 steps end unstable (up to 2 negative pivots)",
             "up to 3 null modes", "1 steps with a neutral mode", "2 walks along a neutral valley",
             "2 snap(s) over a fold (I = 0.41, I = 0.5 theta = 30; largest jump 0.2)"]
    snaps = [{"kind": "snap", "intensity": 0.41, "jump": 0.16}, {"kind": "snap", "intensity": 0.5, "theta": 30.0,
                                                                 "jump": 0.2}]
    assert R.events_from_story(story) == R.solver_events(robustness_steps(), snaps)
    assert R.events({"solver_story": []}) == R.solver_events([])
    with pytest.raises(ValueError):
        R.events_from_story(["something else"])


def test_the_verdicts_count_by_their_head():
    from studies import robustness as R

    rows = [{"verdict": "converged"}, {"verdict": "clean stop (convergence)"}, {"verdict": "converged"},
            {"verdict": "BUG: a traceback on stderr"}, {"verdict": "clean stop (mesh)"}]
    assert R.verdict_counts(rows) == {"converged": 2, "clean stop": 2, "BUG": 1}
    text = R.verdicts_block({"rows": rows, "timeout": 1200.0})
    assert "| converged | **2** |" in text and "| rows | 5 |" in text and "| timeout per row (s) | 1200 |" in text


def test_the_thickness_ramps_go_far_past_each_buckle():
    from studies import robustness as R

    text = R.thickness_block({"quick": False})
    # I_c = 0.0324 t / 0.003: 0.00108 at t = 1e-4, ramped to 0.008 (7.4 times); 0.54 at t = 0.05, to 1 (1.9 times)
    assert "| 0.0001 | 0.008 | 0.0011 | 7.4 |" in text
    assert "| 0.05 | 1 | 0.54 | 1.9 |" in text
    assert "| 0.001 | 0.25 | 0.011 | 23.1 |" in text
