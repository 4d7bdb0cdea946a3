"""Every file in cases/ loads (case files with the case loader, sweep files with
the sweep loader), and every case, and every distinct member of every sweep,
runs through ``photoshell run`` on a coarse copy: 200 vertices, a two-keyframe
schedule of two steps. Also: the swivel schedules turn the light as written."""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from photoshell_cli.case import load_case
from photoshell_cli.cli.main import app

from helpers import CASES  # noqa: E402
FILES = sorted(CASES.glob("*.toml"))
#: the paper's scenes (docs/report/derivation.md), each must exist, with a comment naming the paper's figure;
#: docs/report/scenes.md shows each (studies/scenes.py runs, draws and measures them)
SCENES = ["flat_normal", "flat_angled", "flat_theta_sweep", "flat_psi_sweep", "sunflower_hinge",
          "azimuthal_defect", "rectangle_director", "spherical_cap", "spherical_cap_psi",
          "spherical_cap_theta", "cylindrical_shell_theta", "cylindrical_shell_psi",
          "swivel_flat_clamped", "swivel_flat_pinned", "swivel_cap", "swivel_cylinder"]
COARSE = ["mesh.nodes=200", "light.step=0.01", "light.max_step=0.01"]
#: beyond the paper (docs/report/kinetics.md; the buckled strip of docs/guide/cases.md "Clamp motion"): run at a
#: resolution their header states, not the paper's
BEYOND = ("kinetics_", "strip_")


def resolution_ok(path: Path, nodes: int) -> bool:
    if path.stem.startswith(BEYOND):
        return f"{nodes} vertices" in path.read_text() or f"nodes = {nodes}" in path.read_text()
    return nodes in (10965, 12417)


def is_sweep(path: Path) -> bool:
    return "base" in tomllib.loads(path.read_text())


def coarse(first_keyframe: dict) -> list[str]:
    """Overrides for a quick run: 200 vertices, I 0 -> 0.02 in two steps at the case's light direction."""
    psi, theta = first_keyframe["psi"], first_keyframe["theta"]
    kf = (f"light.keyframes=[{{time=0,intensity=0,psi={psi},theta={theta}}},"
          f"{{time=0.02,intensity=0.02,psi={psi},theta={theta}}}]")
    return [*COARSE, kf]


def run(case_file, sets, out):
    args = ["run", str(case_file), "-o", str(out), "-q"]
    for s in sets:
        args += ["--set", s]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "complete" and len(summary["steps"]) == 3
    return summary


def test_the_scenes_have_files():
    names = {p.stem for p in FILES}
    for name in SCENES:
        assert name in names, name
        text = (CASES / f"{name}.toml").read_text()
        assert text.startswith("#") and any(w in text for w in ("Figure", "Fig.", "movie")), name


@pytest.mark.parametrize("path", FILES, ids=[p.stem for p in FILES])
def test_loads(path):
    if is_sweep(path):
        from photoshell_cli.sweep.spec import load_sweep

        sweep = load_sweep(path)
        assert len(sweep.members) >= 2
        for m in sweep.members:  # every member is a full, validated case at the paper's resolution
            assert resolution_ok(Path(sweep.base), m.case.data["mesh"]["nodes"]), m.folder
    else:
        case = load_case(path)
        assert resolution_ok(path, case.data["mesh"]["nodes"])
        assert case.data["solver"]["check_stability"] is True


CASE_FILES = [p for p in FILES if not is_sweep(p)]


@pytest.mark.parametrize("path", CASE_FILES, ids=[p.stem for p in CASE_FILES])
def test_case_runs_coarse(path, tmp_path):
    case = load_case(path)
    summary = run(path, coarse(case.data["light"]["keyframes"][0]), tmp_path / "out")
    assert abs(summary["mesh"]["vertices"] - 200) <= 5  # the generators land within a few vertices
    last = summary["steps"][-1]
    scale = summary["model"].get("intensity_scale", 1.0) if case.data["light"]["intensity_unit"] == "W/m2" else 1.0
    assert last["intensity"] == pytest.approx(0.02 / scale)
    assert "axis_direction_deg" in last and "rim_height" in last


def _distinct_members():
    """(sweep file, member) pairs: the first member of every sweep, and every member
    that changes the boundary conditions (the sunflower's hinges). Members that
    differ only in the light or in a director angle run the same code as the first."""
    from photoshell_cli.sweep.spec import load_sweep

    out = []
    for path in FILES:
        if not is_sweep(path):
            continue
        sweep = load_sweep(path)
        for m in sweep.members:
            varied = [k for k in m.values if k.startswith("boundary")]
            if m.index == 0 or varied:
                out.append(pytest.param(path, m.index, id=f"{path.stem}-{m.folder}"))
    return out


@pytest.mark.parametrize("path, index", _distinct_members())
def test_sweep_member_runs_coarse(path, index, tmp_path):
    """The member's own overrides (as ``photoshell sweep`` applies them) on its base, coarsened."""
    from photoshell_cli.sweep.spec import load_sweep

    sweep = load_sweep(path)
    m = sweep.members[index]
    sets = [s for s in m.overrides if not s.startswith("output.directory")]
    summary = run(sweep.base, [*sets, *coarse(m.case.data["light"]["keyframes"][0])], tmp_path / "out")
    if "sunflower" in path.stem:
        b = m.case.data["boundary"]
        assert len(summary["model"]["clamped_vertices"]) == b["clamp"]["nearest"]
        assert len(summary["model"]["spring_vertices"]) == (4 if b.get("springs") else 0)


def test_sunflower_members():
    from photoshell_cli.sweep.spec import load_sweep

    ms = load_sweep(CASES / "sunflower_hinge.toml").members
    assert [m.case.data["boundary"]["clamp"]["nearest"] for m in ms] == [5, 1, 1, 1, 1, 1]
    assert [m.case.data["boundary"].get("springs", {}).get("stiffness") for m in ms] == \
        [None, 3e-4, 3e-5, 3e-6, 3e-7, None]
    assert all(m.case.data["light"]["keyframes"][-1] == {"time": 1.0, "intensity": 1.0, "psi": 30.0,
                                                          "theta": 0.0} for m in ms)


def test_series_values():
    from photoshell_cli.sweep.spec import load_sweep

    def values(name, key):
        return [m.case.data["light"]["keyframes"][-1][key] for m in load_sweep(CASES / f"{name}.toml").members]

    assert values("flat_theta_sweep", "theta") == [0, 30, 60, 90]
    # the paper's construction: each member ramps at its own theta (not turned at I = 1)
    for m in load_sweep(CASES / "flat_theta_sweep.toml").members:
        frames = m.case.data["light"]["keyframes"]
        assert len({f["theta"] for f in frames}) == 1 and frames[-1]["intensity"] == 1.0
    assert values("flat_theta_sweep", "psi") == [30] * 4
    assert values("flat_psi_sweep", "psi") == [15, 30, 45, 60]  # the paper's psi sweep, at I = 1
    assert values("cylindrical_shell_theta", "theta") == [0, 30, 60, 90]
    assert values("cylindrical_shell_psi", "psi") == [15, 30, 45, 60]
    assert values("spherical_cap_theta", "theta") == [0, 30, 60, 90]
    assert values("spherical_cap_theta", "psi") == [30] * 4
    assert values("spherical_cap_psi", "psi") == [15, 30, 45, 60]
    for name in ("spherical_cap_theta", "spherical_cap_psi"):  # the bowl, as swivel_cap
        assert {m.case.data["geometry"]["curvature_radius"]
                for m in load_sweep(CASES / f"{name}.toml").members} == {-10.025}
    rect = load_sweep(CASES / "rectangle_director.toml").members
    assert [m.case.data["director"]["angle"] for m in rect] == [0, 45, 90, 135]
    assert {m.case.data["mesh"]["nodes"] for m in rect} == {10965}
    assert {m.case.data["light"]["keyframes"][-1]["intensity"] for m in rect} == {5.0}


# ---------------------------------------------------------------- the swivel


SWIVELS = sorted(CASES.glob("swivel_*.toml"))


@pytest.mark.parametrize("path", SWIVELS, ids=[p.stem for p in SWIVELS])
def test_swivel_schedule(path):
    """I 0 -> 1 at theta = 0, theta 0 -> 360 at I = 1, I 1 -> 0: one full turn,
    the angle interpolated as the numbers are written."""
    from photoshell_cli.shell.light import Schedule

    kf = load_case(path).data["light"]["keyframes"]
    s = Schedule.from_keyframes(kf)
    assert [k["intensity"] for k in kf] == [0.0, 1.0, 1.0, 0.0]
    assert [k["theta"] for k in kf] == [0.0, 0.0, 360.0, 360.0]
    t0, t1 = kf[1]["time"], kf[2]["time"]
    thetas = [s.at(t0 + f * (t1 - t0))[2] for f in np.linspace(0.0, 1.0, 37)]
    assert np.allclose(thetas, np.linspace(0.0, 360.0, 37))  # every angle of the turn, in order
    assert all(s.at(t)[0] == 1.0 for t in np.linspace(t0, t1, 11))
    assert s.at(0.5 * t0)[2] == 0.0 and s.at(0.5 * t0)[0] == pytest.approx(0.5)


def test_schedule_interpolates_angles_as_written():
    from photoshell_cli.shell.light import light_direction
    from photoshell_cli.shell.light import Schedule

    def frames(*thetas):
        return Schedule.from_keyframes([{"time": float(i), "intensity": 1.0, "psi": 30.0, "theta": th}
                                        for i, th in enumerate(thetas)])

    # 350 -> 370 goes the short way, through 360 (= 0)
    s = frames(350.0, 370.0)
    assert s.at(0.5)[2] == pytest.approx(360.0)
    assert np.allclose(light_direction(30.0, s.at(0.5)[2]), light_direction(30.0, 0.0), atol=1e-15)
    assert np.allclose(light_direction(30.0, s.at(0.75)[2]), light_direction(30.0, 5.0), atol=1e-15)
    # 0 -> 360 is a full turn, not a standstill; 0 -> -90 turns clockwise
    s = frames(0.0, 360.0)
    assert [s.at(t)[2] for t in (0.25, 0.5, 0.75)] == pytest.approx([90.0, 180.0, 270.0])
    assert frames(0.0, -90.0).at(0.5)[2] == pytest.approx(-45.0)
    # theta = 360 is the same light as 0, for every psi (and -360, 720)
    for psi in (0.0, 15.0, 30.0, 60.0, 90.0):
        for turn in (360.0, -360.0, 720.0):
            assert np.allclose(light_direction(psi, turn), light_direction(psi, 0.0), atol=1e-15)
    m = light_direction(30.0, 0.0)
    assert m == pytest.approx([0.5, 0.0, -math.sqrt(3) / 2])


def test_theta_360_same_equilibrium(small_disc):
    """The model sees theta = 360 as theta = 0: same energy and gradient."""
    from helpers import make_model

    model = make_model(small_disc)
    u = np.random.default_rng(3).normal(scale=1e-3, size=model.n_dofs)
    from photoshell_cli.shell.light import Light

    a = model.evaluate(u, Light.of(0.5, 30.0, 0.0), order=1)
    b = model.evaluate(u, Light.of(0.5, 30.0, 360.0), order=1)
    assert b.energy == pytest.approx(a.energy, rel=1e-14)
    assert np.allclose(b.gradient, a.gradient, rtol=1e-12, atol=1e-18)
