"""The tables of studies/coupling.py on fabricated measurements: the speed table and its
ratios, a critical record's cell, the code versions of every run, and which runs' renders make
the page's pictures."""

from __future__ import annotations

from studies import coupling as K


def run(status="complete", wall=100.0, cpu=50.0, steps=40, fact=200, digest="aaaa", **more):
    return {"status": status, "wall_time": wall, "cpu_time": cpu, "steps": steps, "factorizations": fact,
            "digest": digest, **more}


def test_the_speed_table_ends_with_the_state_coupling_over_the_energy():
    res = {"flat_normal": {"energy": run(wall=400.0, cpu=200.0, steps=40, fact=250),
                           "state": run(wall=600.0, cpu=500.0, steps=30, fact=300)}}
    rows = K.speed_rows(res)
    assert rows[0] == ("energy", "400", "200", 40, 250)
    assert rows[-1] == ("state / energy", "1.50", "2.50", "0.75", "1.20")
    # without the CPU times the ratio is left out, not made up
    res["flat_normal"]["state"]["cpu_time"] = None
    assert K.speed_rows(res)[-1][2] == "—"
    assert K.speed_rows({"flat_normal": {"energy": run()}}) is None
    assert "not run" in K.speed({"flat_normal": {"energy": run()}})


def test_a_critical_cell_gives_the_location_or_the_jump():
    assert K.ic({"critical": {"intensity": 0.0305664, "tolerance": 2.1e-6, "jump": False}}) == "0.030566 ± 2e-06"
    assert K.ic({"critical": {"jump": True, "bracket": [0.0359912, 0.0369551]}}) == "jump in [0.035991, 0.036955]"
    assert K.ic({"critical": None}) == "none" and K.ic(None) == "none"


def test_digests_of_every_run_and_member_each_once():
    res = {"flat_normal": {"energy": run(digest="b2"), "state": {"status": None}},
           "table1_flat": {"energy": [run(digest="a1"), {"member": "001", "status": "failed"}],
                           "state": [run(digest="b2")]}}
    assert K.digests(res) == ["a1", "b2"]


def test_the_pictures_are_renders_of_the_runs_measured():
    res = {"flat_normal": {"energy": run(), "state": {"status": None}},
           "swivel_flat_pinned": {"state": run()},
           "sunflower_hinge": {"energy": [run(member="000_boundary=v0", label="clamped (5 vertices)"),
                                          run(member="002_boundary=v2", label="pinned, k = 3e-05"),
                                          run(member="005_boundary=v5", label="pinned, no springs",
                                              status="failed")]}}
    rows = K.picture_rows(res)
    assert [name for name, _ in rows] == ["`img/coupling_flat_normal.png`", "`img/coupling_swivel_pinned.png`",
                                          "`img/coupling_hinge.png`"]
    assert rows[1][1] == ("`photoshell render results/coupling/state/swivel_flat_pinned -o "
                          "swivel_flat_pinned_state.png --time 1.45`")
    assert "000_boundary=v0" in rows[2][1]


def test_the_speed_provenance_names_the_flat_disc_runs_code_only():
    res = {"flat_normal": {"energy": run(digest="0123456789abcdef"), "state": run(digest="0123456789abcdef")},
           "table1_flat": {"energy": [run(digest="ffff")]}}
    text = K.speed_provenance(res, "a machine", {"flat_normal": "`nice -n 0`"})
    assert "| source digest (`photoshell_cli`) | `0123456789ab` |" in text
    assert "ffff" not in text and "| niceness | `nice -n 0` |" in text
