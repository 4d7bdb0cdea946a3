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
