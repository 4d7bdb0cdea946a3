"""A kinetic run watched for a limit cycle (run.py's StepWriter and solvers/cycles.py), end to
end on a small disc under a constant light. The disc itself relaxes without oscillating, so
the oscillation is put in: ``run.cycle_values`` (what the detector is handed of each step)
is replaced by a cosine of the step's time with a period of 8 steps."""

from __future__ import annotations

import math

import pytest
from helpers import SigtermAtStep

import photoshell_cli.run as run_module

#: A constant light on a small disc, backward Euler at 0.01 s (tau = 0.05 s) to 0.36 s (the
#: fourth upward crossing of the cosine is at 0.296 s).
CASE = """\
[geometry]
shape = "disc"
radius = 1.0
[mesh]
nodes = 100
[material]
thickness = 0.01
[boundary]
clamp = {{ nearest = 5, point = [0.0, 0.0] }}
[light]
step = 0.01
keyframes = [
  {{ time = 0.0, intensity = 0.5, psi = 0.0, theta = 0.0 }},
  {{ time = {end!r}, intensity = 0.5, psi = 0.0, theta = 0.0 }},
]
[solver]
check_stability = false
[output]
every = 100
[light.kinetics]
tau = 0.05
scheme = "backward_euler"
{extra}
"""
PERIOD = 0.08


def _case(end=0.36, extra=""):
    import tomllib

    from photoshell_cli.case.load import load_case_data

    return load_case_data(tomllib.loads(CASE.format(end=end, extra=extra)))


@pytest.fixture
def oscillating(monkeypatch):
    def values(entry):
        return {"rim_height": 0.1 + 0.02 * math.cos(2 * math.pi * entry["time"] / PERIOD + 0.3)}
    monkeypatch.setattr(run_module, "cycle_values", values)


class Events:
    def start(self, schedule, resume_time=None):
        self.lines = []

    def step(self, entry):
        pass

    def event(self, line):
        self.lines.append(line)

    def stop(self):
        pass


def test_a_kinetic_run_records_its_limit_cycle(tmp_path, oscillating):
    """One ``limit_cycle`` record: the period of 8 steps, the amplitude 0.04, found at the first
    step past the fourth upward crossing (three cycles); the run goes on to its end; the
    progress display announces it once."""
    events = Events()
    summary = run_module.run_case(_case(), tmp_path / "out", reporter=events)
    assert summary["status"] == "complete" and summary["steps"][-1]["time"] == pytest.approx(0.36)
    (r,) = [b for b in summary["bifurcations"] if b["kind"] == "limit_cycle"]
    assert r["settled"] and r["observable"] == "rim_height" and r["intensity"] == pytest.approx(0.5)
    assert r["period"] == pytest.approx(PERIOD, rel=1e-9)
    assert r["amplitudes"]["rim_height"] == pytest.approx(0.04, rel=1e-2)  # a parabola through samples pi/4 apart
    fourth = (1.5 * math.pi - 0.3 + 2 * math.pi * 3) * PERIOD / (2 * math.pi)  # phase 3 pi / 2 + 2 pi k
    times = [s["time"] for s in summary["steps"]]
    k = next(i for i, t in enumerate(times) if t >= fourth - 1e-12)
    assert r["time"] == pytest.approx(times[k]) and r["last_time"] == pytest.approx(0.36)
    assert r["orbit_period"] is None
    assert sum("limit cycle" in line for line in events.lines) == 1


def test_limit_cycle_stop_ends_the_run_complete_once_settled(tmp_path, oscillating):
    summary = run_module.run_case(_case(extra='limit_cycle = "stop"'), tmp_path / "out")
    (r,) = [b for b in summary["bifurcations"] if b["kind"] == "limit_cycle"]
    assert summary["status"] == "complete" and "limit cycle" in summary["reason"]
    assert summary["steps"][-1]["time"] == pytest.approx(r["time"]) and r["time"] < 0.35


def test_a_resumed_run_finds_the_same_cycle(tmp_path, oscillating):
    """Stopped after step 12 (before the cycle settles) and resumed: the detector sees the
    steps before again, and the record is the uninterrupted run's."""
    full = run_module.run_case(_case(), tmp_path / "full")
    part = run_module.run_case(_case(), tmp_path / "part", reporter=SigtermAtStep(12))
    assert part["status"] == "interrupted" and not any(b["kind"] == "limit_cycle" for b in part["bifurcations"])
    done = run_module.run_case(_case(), tmp_path / "part", resume=True)
    (a,) = [b for b in full["bifurcations"] if b["kind"] == "limit_cycle"]
    (b,) = [b for b in done["bifurcations"] if b["kind"] == "limit_cycle"]
    assert a == b


def test_the_relaxing_disc_has_no_limit_cycle(tmp_path):
    summary = run_module.run_case(_case(end=0.15), tmp_path / "out")
    assert summary["status"] == "complete" and not any(b["kind"] == "limit_cycle" for b in summary["bifurcations"])


def test_limit_cycle_shoot_stops_and_shoots_from_the_last_state(tmp_path, oscillating):
    """"shoot" ends the run at the settled cycle as "stop" does, then shoots the orbit through
    the last state: the disc only relaxes toward rest (the oscillation is only in its
    observable), so shooting finds no orbit, only the steady state (its period collapses), and
    says so in the reason and the record."""
    summary = run_module.run_case(_case(extra='limit_cycle = "shoot"'), tmp_path / "out")
    assert summary["status"] == "complete"
    assert 'light.kinetics.limit_cycle = "shoot"' in summary["reason"]
    assert "shooting the limit cycle did not converge" in summary["reason"]
    assert "found a steady state" in summary["reason"]
    cycle = [b for b in summary["bifurcations"] if b["kind"] == "limit_cycle"][-1]
    assert cycle["period"] == pytest.approx(PERIOD, rel=1e-3)
    assert cycle["orbit_converged"] is False and cycle["orbit_steps"] == 64


def test_the_detector_times_a_snapping_buckle_by_where_it_is_raised():
    """A buckle snapping up and down (the strip of docs/report/oscillation.md): its anisotropy repeats
    twice a cycle with unequal halves, the raised centroid's height once. The detector, handed
    ``run.cycle_values`` of each step, settles on the full period."""
    from photoshell_cli.solvers.cycles import CycleDetector

    period, up = 3.9, 1.84
    detector = CycleDetector()
    verdict = None
    for k in range(4000):
        t = 0.005 * k
        phase = t % period
        side = 1.0 if phase < up else -1.0
        drift = phase / up if side > 0 else (phase - up) / (period - up)
        entry = {"time": t, "anisotropy": 0.9 + 0.05 * drift, "rim_height": 0.0,
                 "raised_centroid": [0.1 * side * drift, 0.0, 0.14 if side > 0 else -0.04]}
        verdict = detector.observe(t, run_module.cycle_values(entry), load=(8.0, 65.0, 0.0))
    assert detector.settled
    assert verdict.period == pytest.approx(period, rel=1e-2)
    assert verdict.observable.startswith("raised_centroid")
