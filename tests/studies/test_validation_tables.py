"""The tables of docs/report/validation.md from fabricated members with known answers: Table 1's
summaries (mesh convergence, the vertical component, the splits against the paper, the classical
threshold's excess), the cap's radius study and the analytic cylinder's pairs; and the blocks of
the committed results hold tables only."""

from __future__ import annotations

import json
import math

import pytest

from studies import cap_radius, cylinder_gap, lab, table1

PAPER = lab.PAPER_TABLE1
STEP = lab.PAPER_STEP


def member(geometry, psi, nodes, nu, sign, crossing, split):
    return {"key": [geometry, psi, nodes, nu, sign], "status": "complete", "crossing": crossing,
            "first_split": split, "tolerance": 2.5e-6, "wall_time": 10.0, "analysis_time": 1.0,
            "steps": 12, "vertices": nodes, "source_digest": "abc"}


def by_key(results):
    return {tuple(r["key"]): r for r in results}


def flat_series(nodes, nu, vertical, shift=0.0, splits=None):
    """The flat disc at psi = 0..60 whose crossing's vertical component is ``vertical + shift``."""
    splits = splits or {}
    return [member("flat", p, nodes, nu, 1, (vertical + shift) / math.cos(math.radians(p)),
                   splits.get(p, PAPER["flat"][p])) for p in (0, 15, 30, 45, 60)]


def test_a_split_is_counted_in_steps_of_the_papers_schedule():
    assert table1.steps_from_paper(0.0375, 0.0325) == 2
    assert table1.steps_from_paper(0.0325, 0.0375) == -2
    assert table1.steps_from_paper(0.0325 + 1e-12, 0.0325) == 0


def test_the_mesh_moves_the_crossing_by_the_largest_difference_over_psi():
    fine = flat_series(12417, 0.4, 0.03)
    coarse = flat_series(3000, 0.4, 0.03)
    coarse[2]["crossing"] += 0.0005        # psi = 30 moves most
    coarse[4]["crossing"] -= 0.0002
    out = table1.mesh_moves(by_key(fine + coarse), [12417, 3000], "flat", 1)
    assert len(out) == 1
    assert out[0]["coarse"] == 3000 and out[0]["fine"] == 12417 and out[0]["psi"] == 5
    assert out[0]["largest"] == pytest.approx(0.0005)
    assert out[0]["steps"] == pytest.approx(0.2)


def test_an_exact_cos_psi_law_has_no_spread():
    v = table1.vertical_component(by_key(flat_series(3000, 0.4, 0.031)), 3000, "flat", 1)
    assert v["least"] == pytest.approx(0.031) and v["most"] == pytest.approx(0.031)
    assert v["spread"] == pytest.approx(0.0, abs=1e-9)
    assert v["psi"] == [0, 15, 30, 45, 60]
    # one psi alone is no law
    assert table1.vertical_component(by_key(flat_series(3000, 0.4, 0.031)[:1]), 3000, "flat", 1) is None


def test_a_rising_vertical_component_has_its_spread_in_per_cent():
    rows = [member("cap", p, 3000, 0.4, -1, (0.06 + 0.0003 * i) / math.cos(math.radians(p)), 0.07)
            for i, p in enumerate((0, 15, 30, 45, 60))]
    v = table1.vertical_component(by_key(rows), 3000, "cap", -1)
    assert v["first"] == (0, pytest.approx(0.06)) and v["last"] == (60, pytest.approx(0.0612))
    assert v["spread"] == pytest.approx(2.0)


def test_the_splits_against_the_paper_count_hits_near_misses_and_late_crossings():
    # psi = 0 on the paper's step, 15 two steps early, 30 one late, 45 on it, 60 three late
    off = {0: 0, 15: -2, 30: 1, 45: 0, 60: 3}
    rows = flat_series(3000, 0.4, 0.03, splits={p: PAPER["flat"][p] + k * STEP for p, k in off.items()})
    rows[4]["crossing"] = rows[4]["first_split"] + 0.001      # this crossing lies above its split
    s = table1.split_against_paper(by_key(rows), "flat", 1, 0.4)
    assert s == {"members": 5, "on": 2, "within_one": 3, "least": -2, "most": 3, "crossing_above": 1}
    assert table1.split_against_paper(by_key(rows), "flat", 1, 0.3) is None


def test_the_classical_excess_grows_with_nu_and_the_mesh_change_is_in_per_cent():
    rows = []
    for nu, excess in ((0.3, 0.04), (0.4, 0.05), (0.5, 0.06)):
        ref = table1.classical_threshold(nu)
        rows += flat_series(12417, nu, ref * (1 + excess))
        rows += flat_series(3000, nu, ref * (1 + excess), shift=ref * 0.01)
    gap = table1.classical_gap(by_key(rows), [12417, 3000], [0.3, 0.4, 0.5])
    assert gap["least"] == pytest.approx(4.0) and gap["most"] == pytest.approx(7.0)
    assert gap["grows_with_nu"] is True
    assert gap["meshes"] == 2
    assert gap["mesh_change"] == pytest.approx(100 * 0.01 / 1.05)
    # a falling excess does not grow
    falling = flat_series(3000, 0.3, table1.classical_threshold(0.3) * 1.06) + \
        flat_series(3000, 0.5, table1.classical_threshold(0.5) * 1.04)
    assert table1.classical_gap(by_key(falling), [3000], [0.3, 0.5])["grows_with_nu"] is False
    assert table1.classical_gap({}, [3000], [0.4]) is None


def test_a_member_without_a_crossing_says_why():
    assert table1.crossing_cell({"status": "complete", "crossing": None, "first_split": 0.05}, "flat") == \
        "split, no crossing"
    assert table1.crossing_cell({"status": "complete", "crossing": None}, "cap") == "none up to 0.25"
    assert table1.crossing_cell({"status": "complete", "crossing": 0.03056}, "flat") == "0.0306"
    assert table1.crossing_cell({}, "flat") == "—"


def assert_tables_only(text, name):
    rows = [ln for ln in text.splitlines() if ln.strip()]
    assert rows and all(ln.startswith("|") and ln.endswith("|") for ln in rows), name
    for t in text.strip().split("\n\n"):
        assert len({ln.count("|") for ln in t.splitlines()}) == 1, (name, t[:200])


@pytest.mark.parametrize("name", ["table1", "table1_midedge_angle"])
def test_the_table1_blocks_of_the_committed_results_hold_tables_only(name):
    data = json.loads((lab.RESULTS / f"{name}.json").read_text())
    blocks = table1.blocks(data["members"], data["machine"], data.get("command"), lab.RESULTS / f"{name}.json")
    assert {"flat", "classical", "reading", "cost", "provenance"} <= set(blocks)
    for key, text in blocks.items():
        assert_tables_only(text, key)
    # the flat disc's psi = 0 row: the paper's entry, and the finest member's crossing
    finest = max(r["key"][2] for r in data["members"])
    m = next(r for r in data["members"] if r["key"][:3] == ["flat", 0, finest] and r["key"][3] == 0.4)
    row = blocks["flat"].splitlines()[2].split("|")
    assert row[2].strip() == "0.0325" and float(row[4]) == pytest.approx(m["crossing"], abs=5e-5)
    cost = blocks["cost"].splitlines()
    assert len(cost) == 2 + len(data["members"])


def test_the_caps_findings_on_an_exact_inverse_square_law():
    flat, A = {"1000": 0.031, "3000": 0.030}, 3.0
    members = []
    for n in (1000, 3000):
        for r in (7.5, 10.025, 15.0):
            extra = A / r**2 + (0.0004 if n == 1000 else 0.0)
            split = 0.0575 + 2 * STEP if r == 10.025 else 0.05
            members.append({"radius": r, "nodes": n, "poisson": 0.4, "crossing": flat[str(n)] + extra,
                            "first_split": split, "wall_time": 1.0, "source_digest": "abc"})
    f = cap_radius.findings({"members": members, "flat_crossing": flat})
    assert f["finest"] == 3000 and f["coarsest"] == 1000
    # each crossing on 1000 vertices is 0.0004 + 0.001 above its 3000-vertex twin
    assert f["mesh_move"] == pytest.approx(0.0014)
    assert f["exponent"] == pytest.approx(-2.0)
    assert f["split_steps"] == 2
    assert f["extra"] == pytest.approx(A / 10.025**2)
    assert f["paper_extra"] == pytest.approx(0.0575 - 0.0325)
    assert f["matched"] == pytest.approx(math.sqrt(A / 0.025))
    text = cap_radius.block({"members": members, "flat_crossing": flat})
    assert_tables_only(text, "cap_radius")
    assert "| the same, in schedule steps | 0.56 |" in text


def test_the_committed_cap_radius_blocks_hold_tables_only():
    data = json.loads(cap_radius.OUT.read_text())
    assert_tables_only(cap_radius.block(data), "cap_radius")
    assert_tables_only(cap_radius.provenance(data), "cap_radius:provenance")


def test_a_pair_splits_into_its_two_short_labels():
    assert cylinder_gap.sides("simulation total (12417) / ansatz, continuum") == ("total (12417)", "continuum")
    assert cylinder_gap.sides("simulation bending only (3000) / ansatz on the same mesh, curvature re-optimised") == \
        ("bending only (3000)", "on the same mesh, curvature re-optimised")
    assert cylinder_gap.sides("simulation extrapolated / ansatz, continuum") == ("extrapolated", "continuum")


def test_the_nearest_pair_is_the_one_closest_to_the_papers_gap():
    rows = [{"pair": "a", "gap": 0.05}, {"pair": "b", "gap": 0.09}, {"pair": "c", "gap": 0.075}]
    assert cylinder_gap.nearest(rows, 0.081)["pair"] == "c"
    assert cylinder_gap.nearest(rows, 0.088)["pair"] == "b"


def test_the_cylinder_gap_block_from_a_results_file():
    rows = [{"pair": "simulation total (100) / ansatz, continuum", "simulation": 1.0e-9, "ansatz": 1.05e-9,
             "gap": 0.05},
            {"pair": "simulation bending only (100) / ansatz on the same mesh", "simulation": 1.0e-9,
             "ansatz": 1.08e-9, "gap": 0.08}]
    data = {"rows": rows, "poisson": 0.4, "thickness": 0.003,
            "discrete_ansatz": {"continuum_curvature": 0.7, "optimal_curvature": 0.69}}
    text = cylinder_gap.block(data)
    assert_tables_only(text, "cylinder_gap")
    assert "| total (100) | continuum | 1.00000e-09 | 1.05000e-09 | +5.00 |" in text
    assert "| nearest: simulation | bending only (100) |" in text
    assert "| nearest: from the paper's (points) | 0.10 |" in text
    committed = json.loads(cylinder_gap.OUT.read_text())
    assert_tables_only(cylinder_gap.block(committed), "cylinder_gap")
    assert_tables_only(cylinder_gap.provenance(committed), "cylinder_gap:provenance")


def test_the_cylinder_gap_pairs_from_fabricated_runs(monkeypatch, tmp_path):
    """compute() forms each pair as ansatz / simulation - 1 from the runs' I = 0.5 step."""
    def summary(energy, bending, imperfection=0.0):
        return {"status": "complete", "wall_time": 5.0, "mesh": {"vertices": 100},
                "environment": {"source_digest": "abc"},
                "case": {"material": {"poisson": cylinder_gap.NU, "thickness": 0.003},
                         "stability": {"imperfection": imperfection}},
                "steps": [{"intensity": 0.25, "energy": 1.0, "bending_energy": 1.0},
                          {"intensity": 0.5, "energy": energy, "bending_energy": bending}]}

    runs = {"main": summary(2.0, 1.6), "angle": summary(1.5, 1.5, 2e-5)}
    monkeypatch.setattr(cylinder_gap.C, "read_summary", lambda folder: runs[folder.name])
    monkeypatch.setattr(cylinder_gap, "discrete_ansatz", lambda n, t, nu: {
        "vertices": n, "at_continuum_curvature": 2.4, "optimal": 2.2, "optimal_curvature": 0.69,
        "continuum": 1.8, "continuum_curvature": 0.7})
    monkeypatch.setattr(cylinder_gap, "extrapolated", lambda nu: None)
    data = cylinder_gap.compute(tmp_path / "main", tmp_path / "angle")
    gaps = {r["pair"]: r["gap"] for r in data["rows"]}
    assert gaps["simulation total (100) / ansatz, continuum"] == pytest.approx(1.8 / 2.0 - 1)
    assert gaps["simulation bending only (100) / ansatz on the same mesh"] == pytest.approx(2.4 / 1.6 - 1)
    assert gaps["simulation total (100) / ansatz on the same mesh, curvature re-optimised"] == pytest.approx(0.1)
    assert gaps["simulation with mid-edge angles (100) / ansatz, continuum"] == pytest.approx(0.2)
    assert len(gaps) == 6                       # no extrapolated row without accuracy.json's series
    # the re-optimised pair's 0.1 lies nearest the paper's 0.081 (the next nearest: 0.125)
    assert data["nearest"] == "simulation total (100) / ansatz on the same mesh, curvature re-optimised"
    assert data["angle_run"] == {"digest": "abc", "wall_time": 5.0, "imperfection": 2e-5}
