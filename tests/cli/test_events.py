"""A user's event from the case file, end to end: located between two steps of a real run,
recorded in summary.json, and the run stopped there when asked."""

from __future__ import annotations

import json

from helpers import small_case_text
from typer.testing import CliRunner

from photoshell_cli.cli.main import app

runner = CliRunner()


def _run(case, out, *sets):
    res = runner.invoke(app, ["run", str(case), "-o", str(out), "-q", *[a for s in sets for a in ("--set", s)]])
    assert res.exit_code == 0, res.output
    return json.loads((out / "summary.json").read_text())


def test_a_rim_height_crossing_is_located_recorded_and_stops_the_run(tmp_path):
    case = tmp_path / "disc.toml"
    case.write_text(small_case_text(nodes=150, step=0.02, end=0.2))
    plain = _run(case, tmp_path / "plain")
    rims = [s["rim_height"] for s in plain["steps"]]
    assert all(b > a for a, b in zip(rims, rims[1:]))            # the bowl rises with the light
    value = 0.5 * (rims[3] + rims[4])
    case.write_text(case.read_text() + f"""
[[events.crossing]]
name = "rim up"
observable = "rim_height"
value = {value!r}
direction = "up"
stop = true

[[events.crossing]]
name = "light"
observable = "intensity"
value = 0.05
""")
    watched = _run(case, tmp_path / "watched")
    records = {b["name"]: b for b in watched["bifurcations"] if b["kind"] == "crossing"}
    light, rim = records["light"], records["rim up"]
    # the intensity is the schedule's time on this ramp: its crossing is known exactly
    assert light["located"] and abs(light["time"] - 0.05) <= 1e-5 and light["direction"] == "up"
    assert abs(light["intensity"] - 0.05) <= 1e-5 and not light["stop"]
    t3, t4 = plain["steps"][3]["time"], plain["steps"][4]["time"]
    assert rim["located"] and t3 < rim["time"] < t4 and rim["tolerance"] <= 1e-5 and rim["stop"]
    # the run ended, complete, at the step past the crossing, which it wrote
    assert watched["status"] == "complete" and "rim up" in watched["reason"]
    assert watched["steps"][-1]["time"] == t4 and len(watched["steps"]) == 5
    # every step before it is the plain run's, to the bit: watching changes nothing else
    for a, b in zip(plain["steps"][:5], watched["steps"]):
        assert a["energy"] == b["energy"] and a["rim_height"] == b["rim_height"]


def test_an_event_can_be_given_with_set(tmp_path):
    case = tmp_path / "disc.toml"
    case.write_text(small_case_text(nodes=150, step=0.02, end=0.1))
    out = _run(case, tmp_path / "run", "events.crossing[0]={ name = \"half\", observable = \"intensity\", "
               "value = 0.05, stop = true }")
    assert out["bifurcations"][-1]["name"] == "half" and "half" in out["reason"]
    # 0.05 lies between the steps at 0.04 and 0.06: the run ends at 0.06
    assert [round(s["time"], 12) for s in out["steps"]] == [0.0, 0.02, 0.04, 0.06]


def test_a_run_watching_an_event_resumes_to_the_same_crossing(tmp_path):
    """Stopped cleanly before the crossing and resumed, the run finds the crossing the
    uninterrupted one finds, bitwise (the event takes up the step the state holds)."""
    from helpers import SigtermAtStep

    from photoshell_cli.case import load_case
    from photoshell_cli.run import run_case

    case_path = tmp_path / "disc.toml"
    case_path.write_text(small_case_text(nodes=150, step=0.02, end=0.2) + """
[[events.crossing]]
name = "light"
observable = "intensity"
value = 0.07
stop = true
""")
    case = load_case(case_path)
    full = run_case(case, tmp_path / "full")
    part = run_case(case, tmp_path / "part", reporter=SigtermAtStep(3))
    assert part["status"] == "interrupted" and part["bifurcations"] == []
    done = run_case(case, tmp_path / "part", resume=True)

    def numbers(records):
        return [{k: v for k, v in r.items() if k != "wall_time"} for r in records]

    assert numbers(done["bifurcations"]) == numbers(full["bifurcations"])
    assert len(done["bifurcations"]) == 1 and done["bifurcations"][0]["step"] == 4
    assert [s["time"] for s in done["steps"]] == [s["time"] for s in full["steps"]]
