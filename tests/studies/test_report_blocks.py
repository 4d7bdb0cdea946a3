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
