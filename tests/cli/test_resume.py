"""A run stopped cleanly (SIGTERM) after a step and resumed takes the same steps to the
same numbers as the run that was never stopped: state.npz is the state the next step
starts from (its step size included), written once the step is complete."""

from __future__ import annotations

import json

import numpy as np
import pytest
from helpers import CASES, SigtermAtStep


def _numbers(entry):
    """A summary entry less its wall times (every other number compared bitwise)."""
    if isinstance(entry, dict):
        return {k: _numbers(v) for k, v in entry.items() if k != "wall_time" and not k.startswith("time_")}
    if isinstance(entry, list):
        return [_numbers(v) for v in entry]
    return entry


def _summary(folder):
    return json.loads((folder / "summary.json").read_text())


def _assert_same_run(done, full):
    a, b = _summary(done), _summary(full)
    assert a["status"] == b["status"] == "complete"
    assert [s["time"] for s in a["steps"]] == [s["time"] for s in b["steps"]]
    for x, y in zip(a["steps"], b["steps"]):
        assert _numbers(x) == _numbers(y), f"step {y['index']}"
    assert _numbers(a["bifurcations"]) == _numbers(b["bifurcations"])


def _stopped_and_resumed(case, full, out, k):
    from photoshell_cli.run import run_case

    part = run_case(case, out, reporter=SigtermAtStep(k))
    assert part["status"] == "interrupted" and part["steps"][-1]["index"] == k
    run_case(case, out, resume=True)
    _assert_same_run(out, full)


def test_a_resume_just_past_the_critical_point_takes_the_uninterrupted_path(tmp_path):
    """The flat disc (cases/flat_normal.toml, 300 vertices) loses stability at step 12
    (I_c = 0.0315); stopped after the critical step, and after step 15 (the keyframe
    I = 0.0375, where the steps start to grow), the resumed run is the uninterrupted one,
    bitwise: every step's load, energy, eigenvalues, ... and the series' shapes. (The
    state used to hold the step size the stopped step was tried with, not the next one:
    the resume stepped 0.0375 -> 0.04 where the run goes on to 0.04125.)"""
    from photoshell_cli.case import load_case
    from photoshell_cli.output.xdmf import read_series
    from photoshell_cli.run import run_case

    case = load_case(CASES / "flat_normal.toml", ["mesh.nodes=300"])
    full = tmp_path / "full"
    summary = run_case(case, full)
    assert [b["step"] for b in summary["bifurcations"] if b["kind"] == "loss_of_stability"] == [12]
    for k in (12, 15):
        out = tmp_path / f"stopped_after_{k}"
        _stopped_and_resumed(case, full, out, k)
        a, b = read_series(out), read_series(full)
        assert len(a) == len(b) == len(summary["steps"])
        for ga, gb in zip(a, b):
            assert ga["time"] == gb["time"]
            np.testing.assert_array_equal(ga["points"], gb["points"])


def test_a_kinetic_resume_keeps_the_grown_time_step(tmp_path):
    """The time integrator's step grows after easy steps (light.max_step above light.step):
    stopped after step 2 and resumed, the run is the uninterrupted one, bitwise (the
    resume used to start again from the step size of step 2)."""
    from photoshell_cli.case import load_case
    from photoshell_cli.run import run_case

    case = load_case(CASES / "kinetics_step.toml", ["mesh.nodes=200", "light.max_step=0.4"])
    full = tmp_path / "full"
    summary = run_case(case, full)
    dt = np.diff([s["time"] for s in summary["steps"]])
    assert dt[2] > dt[1] > dt[0]  # the step grows past step 2
    _stopped_and_resumed(case, full, tmp_path / "part", 2)


def _stopped_after_every_step(case, tmp_path):
    """The case run once uninterrupted, and once stopped cleanly after every step (0, 1,
    2, ...), each stop resumed: every resumed step is the uninterrupted one, bitwise (each
    step of the second run is computed by a follower just taken up from state.npz)."""
    from photoshell_cli.run import run_case

    full = tmp_path / "full"
    ref = run_case(case, full)["steps"]
    out = tmp_path / "stopped"
    part = run_case(case, out, reporter=SigtermAtStep(0))
    while part["status"] == "interrupted":
        k = part["steps"][-1]["index"]
        assert k < len(ref) and _numbers(part["steps"][-1]) == _numbers(ref[k]), f"step {k}"
        part = run_case(case, out, resume=True, reporter=SigtermAtStep(k + 1))
    assert len(part["steps"]) == len(ref)
    _assert_same_run(out, full)


@pytest.mark.slow
def test_a_clean_stop_after_every_step_of_the_flat_disc_resumes_bitwise(tmp_path):
    from photoshell_cli.case import load_case

    _stopped_after_every_step(load_case(CASES / "flat_normal.toml", ["mesh.nodes=1000"]), tmp_path)


@pytest.mark.slow
def test_a_clean_stop_after_every_time_step_resumes_bitwise(tmp_path):
    from photoshell_cli.case import load_case

    _stopped_after_every_step(load_case(CASES / "kinetics_step.toml", ["mesh.nodes=200", "light.max_step=0.4"]),
                              tmp_path)


def _next_step_after_a_resume(case, tmp_path, k):
    """A run stopped cleanly after step ``k + 1``, and one stopped after step ``k``, resumed
    and stopped after ``k + 1``: the same steps, bitwise (the step after a resume costs the
    same factorisations too)."""
    from photoshell_cli.run import run_case

    ref = run_case(case, tmp_path / "ref", reporter=SigtermAtStep(k + 1))
    run_case(case, tmp_path / "part", reporter=SigtermAtStep(k))
    part = run_case(case, tmp_path / "part", resume=True, reporter=SigtermAtStep(k + 1))
    assert ref["status"] == part["status"] == "interrupted"
    assert [s["index"] for s in part["steps"]] == list(range(k + 2))
    for x, y in zip(part["steps"], ref["steps"]):
        assert _numbers(x) == _numbers(y), f"step {y['index']}"
    assert _numbers(part["bifurcations"]) == _numbers(ref["bifurcations"])
    return ref


def test_a_stress_free_state_resumes_as_it_was_found(tmp_path):
    """The pinned sheet (cases/swivel_flat_pinned.toml) is stress-free under normal light:
    its next step starts from the state itself, not from its tangent. The state keeps why
    Newton stopped, so the step after a resume is that one too (it used to take 153
    factorisations where the uninterrupted run takes 1)."""
    from photoshell_cli.case import load_case

    ref = _next_step_after_a_resume(load_case(CASES / "swivel_flat_pinned.toml", ["mesh.nodes=300"]), tmp_path, 1)
    assert ref["steps"][2]["factorizations"] == 1


@pytest.mark.slow
def test_the_snap_after_a_resume_starts_its_shifts_where_the_run_does(tmp_path):
    """The dome (cases/spherical_dome.toml, 300 vertices) snaps at step 17, by a
    minimisation through indefinite Hessians: its shifted factorisations start from the
    shift the run carries from step to step, which the state keeps (a resume after step
    16 used to start it again from the smallest and take one more factorisation)."""
    from photoshell_cli.case import load_case

    ref = _next_step_after_a_resume(load_case(CASES / "spherical_dome.toml", ["mesh.nodes=300"]), tmp_path, 16)
    assert ref["steps"][17]["shifted_iterations"] > 0
    assert [b["kind"] for b in ref["bifurcations"]] == ["fold", "snap"]
