"""The tables of studies/oscillation_report.py on small fabricated runs: how a steady path
ended, the period and amplitude after the first lit snap, the estimate of a period's cost from
a shared stretch, a curve read at a psi, and which of scene 1's cost tables a run at 3000
vertices gets while it runs and once it has a period."""

from __future__ import annotations

import pytest

from studies import oscillation_report as R


def both(res) -> str:
    """The strip's two blocks as the page has them: its time runs, then the run at 3000 vertices."""
    return R.strip_block(res, None, {}) + "\n\n" + R.strip_3000_block(res)


def test_a_rate_and_how_a_path_ended():
    assert R.rate([-0.781, -1.87]) == "-0.781 ± 1.87i"
    assert R.rate([0.0427, 0.0]) == "0.0427"
    assert R.rate(None) == "-"
    fold = {"folds": [{"intensity": 6.1}], "losses": [{"intensity": 5.0, "cause": "mechanical"}]}
    assert R.path_end(fold) == ("fold", 6.1)                      # a fold first, whatever else
    assert R.path_end({"losses": [{"intensity": 6.47, "cause": "mechanical"}]}) == (
        "mechanical loss of stability", 6.47)
    assert R.path_end({"status": "complete"}) == ("complete", None)


def test_steady_rows_one_per_psi_and_not_run_kept():
    res = {"strip_steady": {"status": "failed", "last_intensity": 6.09375, "folds": [{"intensity": 6.13514}],
                            "hopf": [], "rates": [{"intensity": 6.0, "leading": [-0.5, 1.0]}],
                            "converged_rates": 3, "lit_steps": 4, "steps": 26, "factorizations": 460,
                            "wall_time": 335.2}}
    rows = R.steady_rows(res)
    assert [r[0] for r in rows] == [55, 65, 75]
    assert rows[0][1] == "not run" and len(rows[0]) == 11
    assert rows[1] == (65, "failed", "6.0938", "fold", "6.1351", "none", "-0.5 ± 1i", "3 of 4", 26, 460, "335")


def test_period_and_amplitude_after_the_first_snap_under_the_lamp():
    q = {"snaps": [{"time": 0.05, "side": "up"}, {"time": 2.0, "side": "down"}, {"time": 3.0, "side": "up"},
                   {"time": 4.5, "side": "down"}, {"time": 5.0, "side": "up"}],
         "snap_periods": [2.0, 2.5], "last": {"intensity": 8.0},
         "series": {"time": [0, 1, 2, 3, 4, 5], "z": [0.9, 0.5, -0.1, 0.1, -0.1, 0.1],
                    "x": [-1.0, 0.0, 0.0, 0.05, 0.1, 0.02]}}
    i, n, per, half, amp, drift = R.period_amplitude(q)
    assert (i, n, per) == (8.0, 4, [2.0, 2.5])
    assert half == pytest.approx([1.0, 1.5, 0.5])
    assert amp == pytest.approx(0.2)       # the dark buckle's 0.9 and the x of -1 lie before the lit snaps
    assert drift == pytest.approx(0.1)
    assert R.period_amplitude({**q, "snaps": q["snaps"][:2]}) is None


def test_a_period_estimated_from_the_stretch_to_the_first_lit_snap():
    q = {"to_first_lit_snap": {"from": 1.0, "to": 2.0, "steps": 30, "factorizations": 300},
         "cpu_time": 600.0, "factorizations": 1200}
    r = {"to_first_lit_snap": {"from": 1.0, "to": 1.9, "steps": 10, "factorizations": 100},
         "period_cost": {"factorizations": 50}}
    est = R.stretch_estimate(q, r)
    assert est["ratio"] == pytest.approx(3.0)
    assert est["cpu_per_factorization"] == pytest.approx(0.5)
    assert est["period_factorizations"] == pytest.approx(150.0)
    assert est["period_cpu_hours"] == pytest.approx(75.0 / 3600)
    assert "period_factorizations" not in R.stretch_estimate(q, {**r, "period_cost": None})
    assert R.stretch_estimate(q, {"to_first_lit_snap": {**r["to_first_lit_snap"], "factorizations": 0}}) is None


def test_before_its_first_lit_snap_the_stretch_ends_where_the_run_stands():
    q = {"window": {"time": [0.5, 1.0, 1.5, 2.0], "factorizations": [1, 2, 3, 4]}, "lamp_on": 1.0,
         "cpu_time": 10.0, "factorizations": 10}
    r = {"window": {"time": [1.0, 1.2, 1.8, 2.0, 2.5], "factorizations": [5, 1, 1, 1, 9]}}
    est = R.stretch_estimate(q, r)
    assert (est["this"]["steps"], est["this"]["factorizations"]) == (2, 7)        # t = 1.5, 2
    assert (est["reference"]["steps"], est["reference"]["factorizations"]) == (3, 3)  # t = 1.2, 1.8, 2
    assert est["ratio"] == pytest.approx(7 / 3)


def test_a_curve_read_at_psi_and_an_intensity_above_its_onset():
    curve = {"parameter": [70.0, 50.0, 60.0], "intensity": [0.7, 0.9, 0.8]}
    assert R.curve_at(55.0, curve["parameter"], curve["intensity"]) == pytest.approx(0.85)
    assert R.curve_at(80.0, curve["parameter"], curve["intensity"]) is None
    assert R.above_onset(55.0, 0.935, curve) == pytest.approx(10.0)
    assert R.above_onset(60.0, 0.6, curve) == pytest.approx(-25.0)
    assert R.above_onset(60.0, 0.6, None) is None


def test_sampled_points_end_with_the_last_once():
    assert R.sampled(41, 5) == [0, 5, 10, 15, 20, 25, 30, 35, 40]
    assert R.sampled(10, 4) == [0, 4, 8, 9]
    assert R.sampled(3, 0) == [0, 1, 2]


def strip_res(q3000: dict) -> dict:
    r600 = {"status": "complete", "steps": 100, "factorizations": 900, "wall_time": 50.0, "motion": "oscillating",
            "snaps": [], "last": {"intensity": 8.0, "time": 7.0},
            "to_first_lit_snap": {"from": 1.0, "to": 2.7, "steps": 20, "factorizations": 100},
            "snap_period_cost": {"from": 3.0, "to": 7.0, "steps": 40, "factorizations": 400, "rejected": 5}}
    return {"strip_time": r600, "strip_period_3000": q3000}


def test_the_3000_vertex_run_gets_an_estimate_while_it_has_no_period():
    running = {"status": "running", "steps": 50, "factorizations": 500, "wall_time": 90.0, "cpu_time": 250.0,
               "last": {"time": 2.9}, "to_first_lit_snap": {"from": 1.0, "to": 2.8, "steps": 40,
                                                             "factorizations": 300}}
    text = both(strip_res(running))
    assert "| status | running |" in text
    assert "| 3000 vertices against 600 | value |" in text
    assert "| factorisations over the stretch, ratio | 3 |" in text
    assert "| one period, estimated: factorisations | 1.2e+03 |" in text      # 3 x 400
    assert "| 600 | 3 | 7 | 40 | 400 | 5 |" in text
    # its one row is the shared stretch's: no measured period of its own
    assert [line for line in text.splitlines() if line.startswith("| 3000 |")] == ["| 3000 | 1 | 2.8 | 40 | 300 |"]


def test_the_3000_vertex_run_with_a_period_gets_its_measured_cost():
    done = {"status": "complete", "steps": 80, "factorizations": 900, "wall_time": 190.0, "cpu_time": 450.0,
            "last": {"time": 7.0}, "snap_period_cost": {"from": 2.8, "to": 6.7, "steps": 60, "factorizations": 1300,
                                                        "rejected": 9}}
    text = both(strip_res(done | {"snaps": [{"time": 0.05, "side": "up"}, {"time": 2.81, "side": "down"},
                                             {"time": 4.738, "side": "up"}]}))
    assert "| 3000 | 2.8 | 6.7 | 60 | 1300 | 9 |" in text
    assert "| snaps under the lamp (t: side after) | 2.81: down; 4.738: up |" in text   # the dark one left out
    assert "estimated" not in text
    assert "| status | complete |" in text
    assert "| I | not run |" not in text and "| strip_time_I6 | not run |" in text


def test_the_grid_table_gives_each_run_against_the_onset_at_its_psi():
    curve = {"parameter": [50.0, 60.0, 70.0], "intensity": [0.8, 0.75, 0.7], "frequency": [0.3, 0.4, 0.5],
             "total_factorizations": 30, "total_complex_factorizations": 20, "wall_time": 12.0, "stop": "end"}
    member = {"status": "complete", "cycles": [], "motion": "decaying", "factorizations": 100, "wall_time": 5.0,
              "cpu_time": 4.0, "steps": 50, "last": {"time": 80.0}}
    res = {"swivel_hopf": {"status": "complete", "hopf_curve": [curve], "factorizations": 90, "wall_time": 30.0},
           "swivel_grid": {"000_psi=60_intensity=0.9": member,
                           "001_psi=70_intensity=0.56": {**member, "motion": "growing"}}}
    text = R.boundary_block(res, None, {})
    assert "| 60 | 0.9 | 20 | 80 | decaying | no | 50 | 100 | 5 |" in text       # 0.9 / 0.75 - 1
    assert "| 70 | 0.56 | -20 | 80 | growing | no | 50 | 100 | 5 |" in text      # 0.56 / 0.7 - 1
    assert "| Hopf curve: factorisations, real and complex | 50 |" in text
    assert "| grid: factorisations | 200 |" in text
    assert text.count("| 70 | 0.7 | 0.5 |") == 1                                   # the last point once


def test_the_first_period_under_the_lamp_compared_at_both_resolutions():
    r600 = strip_res({})["strip_time"] | {"cpu_time": 90.0,     # 0.1 CPU s a factorisation
                                          "first_period_cost": {"from": 2.7, "to": 6.6, "steps": 300,
                                                                "factorizations": 1800, "rejected": 100}}
    q = {"status": "complete", "steps": 1000, "factorizations": 2000, "wall_time": 900.0, "cpu_time": 1000.0,
         "last": {"time": 7.0},                                   # 0.5 CPU s a factorisation
         "snap_period_cost": {"from": 2.8, "to": 6.7, "steps": 900, "factorizations": 7200, "rejected": 300},
         "first_period_cost": {"from": 2.8, "to": 6.7, "steps": 900, "factorizations": 7200, "rejected": 300}}
    text = both({"strip_time": r600, "strip_period_3000": q})
    assert "| time steps | 300 | 900 | 3 |" in text
    assert "| factorisations | 1800 | 7200 | 4 |" in text
    # 1800 x 0.1 s = 0.05 h against 7200 x 0.5 s = 1 h
    assert "| CPU hours (the run's mean CPU s a factorisation) | 0.05 | 1 | 20 |" in text
    assert R.first_period_comparison({"strip_time": r600, "strip_period_3000": {"status": "running"}}) is None


def test_an_update_measures_only_the_named_scene_and_keeps_the_rest_and_the_pictures(tmp_path, monkeypatch):
    import json

    img = tmp_path / "img"
    img.mkdir()
    (img / "oscillation_strip.png").write_bytes(b"png")
    page = tmp_path / "oscillation.md"
    page.write_text("# page\n\n<!-- oscillation:strip:begin (generated) -->\n\n| I | status |\n|---|---|\n"
                    "| 8 | complete |\n\n| the run at 3000 vertices | value |\n|---|---|\n| status | running |\n\n"
                    "![raised centroid against time](img/oscillation_strip.png)\n\n<!-- oscillation:strip:end -->\n"
                    "\n<!-- oscillation:strip_3000:begin (generated) -->\n\nTHE OLD BLOCK\n\n"
                    "<!-- oscillation:strip_3000:end -->\n"
                    "\nhand prose\n\n<!-- oscillation:provenance:begin (generated) -->\n\n| picture | command |\n"
                    "|---|---|\n| `img/oscillation_cantilever.png` | `photoshell render results/oscillation/cantilever"
                    " --field lit -o docs/report/img/oscillation_cantilever.png` |\n\n<!-- oscillation:provenance:end -->\n")
    saved = {"timestamp": "2026-12-20T10:00:00", "git": {"commit": "abc"}, "source_digest": "d0",
             "results": {"strip_time": strip_res({})["strip_time"] | {"digest": "d0"},
                         "strip_period_3000": {"status": "running", "digest": "d0"},
                         "cantilever": {"status": "complete", "digest": "d0"}}}
    results = tmp_path / "oscillation.json"
    results.write_text(json.dumps(saved))
    monkeypatch.setattr(R, "IMG", img)
    monkeypatch.setattr(R, "PAGE", page)
    monkeypatch.setattr(R, "RESULTS", results)
    done = {"status": "interrupted", "steps": 80, "factorizations": 900, "wall_time": 190.0, "cpu_time": 450.0,
            "digest": "d1", "last": {"time": 6.8}, "series": {"time": [0.0]}, "window": {"time": [0.0]},
            "snap_period_cost": {"from": 2.8, "to": 6.7, "steps": 60, "factorizations": 1300, "rejected": 9}}
    asked = []
    monkeypatch.setattr(R, "measure", lambda scenes, folder: asked.append(sorted(scenes)) or {"strip_period_3000": done})
    scenes = {"strip_time": None, "strip_period_3000": None, "cantilever": None}
    R.update(["strip_period_3000"], scenes, lambda n: tmp_path / n, lambda n: f"photoshell run {n}.toml")
    assert asked == [["strip_period_3000"]]
    out = json.loads(results.read_text())
    assert out["measured_now"] == ["strip_period_3000"]
    assert out["carried_over"]["from"] == "2026-12-20T10:00:00"
    assert out["results"]["cantilever"] == {"status": "complete", "digest": "d0"}          # kept as saved
    assert out["results"]["strip_period_3000"]["status"] == "interrupted"
    assert "series" not in out["results"]["strip_period_3000"]                            # per-step data left out
    text = page.read_text()
    assert "| 3000 | 2.8 | 6.7 | 60 | 1300 | 9 |" in text and "THE OLD BLOCK" not in text
    assert "hand prose" in text
    # the time runs' folders are gone: their block keeps its tables and pictures, less the 3000 one's
    strip = R.block_text(page, "oscillation:strip")
    assert "| 8 | complete |" in strip and "![raised centroid against time](img/oscillation_strip.png)" in strip
    assert "| status | running |" not in text and "| status | interrupted |" in text
    assert "| strip_period_3000 | d1 | `photoshell run strip_period_3000.toml` |" in text
    assert "| cantilever | d0 |" in text
    assert "`img/oscillation_cantilever.png`" in text                                     # its picture's row kept
    assert "sunflower" not in text                                                        # none but the page's
    with pytest.raises(SystemExit, match="no run in"):
        monkeypatch.setattr(R, "measure", lambda scenes, folder: {"strip_period_3000": {"status": "not run"}})
        R.update(["strip_period_3000"], scenes, lambda n: tmp_path / n, lambda n: n)


def test_a_block_without_the_tables_of_the_runs_measured_again():
    block = ("| I | status |\n|---|---|\n| 8 | complete |\n\n| the same stretch | from t |\n|---|---|\n| 3000 | 1 |\n\n"
             "![a plot](img/x.png)\n\n| vertices | period from t | to t |\n|---|---|---|\n| 600 | 10 | 14 |")
    kept = R.without_tables(block, R.TABLES_3000)
    assert kept == "| I | status |\n|---|---|\n| 8 | complete |\n\n![a plot](img/x.png)"


def test_an_update_of_a_scene_the_study_has_not_is_refused(capsys):
    from studies import oscillation as O

    with pytest.raises(SystemExit) as e:
        O.main(["--update", "strip_period_9000"])
    assert e.value.code == 2
    assert "no scene strip_period_9000" in capsys.readouterr().err


def test_the_scenes_without_a_folder_here(tmp_path, monkeypatch):
    """What decides between the full report and an update after ``--only`` runs: the scenes
    whose folders hold no summary."""
    import json

    from studies import oscillation as O

    monkeypatch.setattr(O, "RUNS", tmp_path)
    (tmp_path / "cantilever").mkdir()
    (tmp_path / "cantilever" / "summary.json").write_text(json.dumps({"status": "complete", "steps": []}))
    (tmp_path / "sunflower").mkdir()                          # a folder without a summary: absent
    assert O.absent(["cantilever", "sunflower", "strip_time"]) == ["sunflower", "strip_time"]
