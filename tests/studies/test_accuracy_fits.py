"""The fits of studies/accuracy.py on synthetic sequences whose limit, constant and order are
known exactly, and the choice of reference they drive."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from studies import accuracy as A
from studies import lab

H = [0.08, 0.04, 0.02, 0.01, 0.005]


def sequence(q0, C, p, h=H):
    return [q0 + C * x**p for x in h]


@pytest.mark.parametrize("p", [1.0, 1.5, 2.0, 3.0])
def test_richardson_recovers_an_exact_power_law_through_three_members(p):
    r = A.richardson(H[-3:], sequence(0.25, -3.0, p)[-3:])
    assert r["p"] == pytest.approx(p, rel=1e-9)
    assert r["q0"] == pytest.approx(0.25, rel=1e-9)
    assert r["C"] == pytest.approx(-3.0, rel=1e-7)


def test_richardson_refuses_an_oscillating_or_non_contracting_sequence():
    assert A.richardson([0.04, 0.02, 0.01], [1.0, 0.9, 1.05])["q0"] is None
    # differences that grow as h shrinks imply no positive order
    assert A.richardson([0.04, 0.02, 0.01], [1.0, 1.1, 1.3])["p"] is None


def test_the_two_richardson_fits_agree():
    """studies/bending_schemes.py has its own three-point fit (points in any order)."""
    from studies import bending_schemes as B

    q = sequence(-1.5, 0.7, 1.25)[:3]
    q0, p = B.richardson(list(zip(H[:3], q))[::-1])
    assert (q0, p) == pytest.approx((-1.5, 1.25), rel=1e-8)
    r = A.richardson(H[:3], q)
    assert (r["q0"], r["p"]) == pytest.approx((q0, p), rel=1e-8)


def test_fixed_order_and_power_fits_recover_their_parameters():
    q = sequence(2.0, 5.0, 2.0)
    f = A.fixed_order_fit(H, q, 2.0)
    assert (f["q0"], f["C"]) == pytest.approx((2.0, 5.0), rel=1e-10)
    g = A.fixed_order_fit(H, q, 1.0)   # the wrong order: a limit off the true one
    assert abs(g["q0"] - 2.0) > 1e-3
    pf = A.power_fit(H, sequence(0.03, 0.4, 1.3))
    assert pf["p"] == pytest.approx(1.3, rel=1e-4)
    assert pf["q0"] == pytest.approx(0.03, rel=1e-5)
    assert pf["scatter"] < 1e-8
    assert A.power_fit(H[:3], sequence(0.03, 0.4, 1.3)[:3])["q0"] is None


def test_slope_and_consecutive_orders_of_an_exact_power_law():
    err = [0.3 * x**1.7 for x in H]
    s = A.slope_fit(H, err)
    assert s["p"] == pytest.approx(1.7, rel=1e-10) and s["C"] == pytest.approx(0.3, rel=1e-9)
    assert A.pairwise_orders(H, err) == pytest.approx([1.7] * 4, rel=1e-10)
    assert A.pairwise_orders(H, [0.1, 0.0, 0.01, 0.001, 0.0001])[:2] == [None, None]


def test_one_percent_finds_the_member_and_the_resolution_of_the_fit():
    area = math.pi
    members = [{"vertices": round(area / x**2)} for x in H]
    err = [2.0 * x for x in H]                      # 16 %, 8 %, 4 %, 2 %, 1 %: none below 1 %
    times = [n**1.5 for n in (m["vertices"] for m in members)]
    out = A.one_percent(members, err, {"p": 1.0, "C": 2.0}, area, times)
    assert out["member"] is None
    # err = 2 h = 0.01 at h = 0.005: N = area / h^2, the finest member's own size
    assert out["fitted_vertices"] == pytest.approx(area / 0.005**2, rel=1e-12)
    assert out["time_exponent"] == pytest.approx(1.5, abs=1e-3)
    err2 = [0.05, 0.02, 0.009, 0.004, 0.002]
    assert A.one_percent(members, err2, {}, area, times)["member"] == members[2]["vertices"]
    # a member within 1 % before a coarser one that is not does not count
    err3 = [0.005, 0.02, 0.009, 0.004, 0.002]
    assert A.one_percent(members, err3, {}, area, times)["member"] == members[2]["vertices"]


def test_time_law_recovers_the_exponent():
    members = [{"vertices": n, "wall_time": 3e-4 * n**1.25} for n in (1000, 4000, 16000)]
    a, b = A.time_law(members)
    assert a == pytest.approx(1.25, rel=1e-10) and math.exp(b) == pytest.approx(3e-4, rel=1e-8)
    assert A.time_law(members[:1]) is None


def quantity(values, h=H):
    return {"key": "x", "label": "x", "members": [{"vertices": round(math.pi / x**2), "h": x, "area": math.pi}
                                                  for x in h],
            "values": values, "times": [1.0] * len(h), "exact": None}


def test_the_reference_is_richardsons_when_its_order_is_plausible():
    q, = A.analyse([quantity(sequence(0.5, 0.2, 2.0))])
    assert q["reference_kind"] == "Richardson, three finest"
    assert q["reference"] == pytest.approx(0.5, rel=1e-9)
    assert q["monotone"] and A.richardson_used(q)
    # every triple of an exact power law gives its order: settled, so asymptotic
    assert [p for _, p in A.triple_orders(q)] == pytest.approx([2.0, 2.0, 2.0], rel=1e-8)
    assert A.settled(q) and A.asymptotic(q)


def test_an_implausible_order_falls_back_to_a_fit_over_every_member():
    q, = A.analyse([quantity(sequence(0.5, 0.2, 6.0))])      # p = 6 > SANE_ORDER[1]
    assert q["reference_kind"] != "Richardson, three finest"
    assert not A.asymptotic(q)


def test_an_exact_reference_is_the_closed_form():
    q = quantity(sequence(1.0, 0.3, 1.0))
    q["exact"] = 1.0
    q, = A.analyse([q])
    assert q["reference_kind"] == "closed form" and q["reference"] == 1.0 and A.asymptotic(q)
    assert q["errors"] == pytest.approx([0.3 * x for x in H])
    assert q["richardson"]["q0_error"] == pytest.approx(0.0, abs=1e-9)


def test_within_is_the_coarsest_member_from_which_all_finer_are_within_one_percent():
    q = quantity([1.05, 1.002, 1.02, 1.009, 1.001])
    assert A.within(q, 1.0) == f"{q['members'][3]['vertices']:,}"
    assert A.within(q, 2.0) == "no member"


def test_the_blocks_hold_tables_and_numbers_only():
    """Every line of every block of the committed results is a table row: no sentence."""
    data = json.loads((lab.RESULTS / "accuracy.json").read_text())
    series = A.analyse(A.quantity_series(data))
    blocks = A.blocks(data, series)
    assert {"provenance", "summary", "critical", "i05", "cylinder"} <= set(blocks)
    for name, text in blocks.items():
        rows = [ln for ln in text.splitlines() if ln.strip()]
        assert rows and all(ln.startswith("|") and ln.endswith("|") for ln in rows), name
        # a table's rows have its header's number of cells
        for table in text.strip().split("\n\n"):
            cells = {ln.count("|") - ln.count("\\|") for ln in table.splitlines()}
            assert len(cells) == 1, (name, table[:200])
    assert np.isfinite(float(blocks["summary"].splitlines()[2].split("|")[6]))
