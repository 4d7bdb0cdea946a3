"""The generated blocks of the kinetics, robustness, neutral-valley and bending-scheme studies,
from fabricated results: tables and numbers only, the numbers where the page expects them."""

from __future__ import annotations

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
