"""Light off again: sheets and shells come back to a stress-free state.

At the end of a ramp down every force is round-off (a shell at its rest
shape, a pinned sheet standing edge-on to the light), so a relative residual
alone cannot certify convergence; the solver uses the energy (a sum of
non-negative terms) instead. These runs failed before that: a cap and a trough
at I = 0, the pinned sheet near I = 0.008. The last step also lands exactly on
the final keyframe (I = 0, not 5e-15)."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from photoshell_cli.cli.main import app

from helpers import light, make_model

UP_DOWN = ("light.keyframes=[{time=0,intensity=0,psi=30,theta=0},"
           "{time=0.05,intensity=0.05,psi=30,theta=0},{time=0.1,intensity=0,psi=30,theta=0}]")


def run(case, sets, out):
    from helpers import CASES

    args = ["run", str(CASES / f"{case}.toml"), "-o", str(out), "-q", "--overwrite"]
    for s in sets:
        args += ["--set", s]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    return json.loads((out / "summary.json").read_text())


@pytest.mark.parametrize("case", ["spherical_cap", "cylindrical_shell"])
def test_a_shell_returns_to_its_rest_shape(case, tmp_path):
    s = run(case, ["mesh.nodes=300", UP_DOWN, "light.step=0.01", "light.max_step=0.01"], tmp_path / case)
    assert s["status"] == "complete"
    last = s["steps"][-1]
    assert last["time"] == 0.1 and last["intensity"] == 0.0
    assert all(st["residual"] <= 1e-9 for st in s["steps"])
    # back at the rest shape: the clamped shell's only minimiser without light is u = 0
    assert last["max_displacement"] < 1e-6
    assert last["energy"] < 1e-20


def test_a_pinned_sheet_stays_edge_on_all_the_way_down(tmp_path):
    kf = ("light.keyframes=[{time=0,intensity=0,psi=60,theta=0},{time=0.02,intensity=0.02,psi=60,theta=0},"
          "{time=0.04,intensity=0,psi=60,theta=0}]")
    s = run("swivel_flat_pinned", ["mesh.nodes=300", kf, "light.step=0.0025", "light.max_step=0.0025"],
            tmp_path / "pinned")
    assert s["status"] == "complete"
    assert s["steps"][-1]["intensity"] == 0.0
    lit = [st for st in s["steps"] if st["intensity"] > 0.0]
    assert min(st["intensity"] for st in lit[len(lit) // 2:]) <= 0.0025 + 1e-12  # the ramp down got near zero
    for st in lit:
        assert abs(st["mean_m_dot_n"]) < 1e-6  # edge-on: no light reaches the sheet
        assert st["residual"] <= 1e-9


def test_an_edge_on_pinned_sheet_is_not_searched_for_a_rotation(small_disc, monkeypatch):
    """A pinned sheet standing edge-on has only round-off energy: no rotation can lower it,
    so the start is kept after one evaluation. Before, a BFGS search on the round-off
    torque took up to 50 evaluations every step (79 % of the 12417-vertex pinned swivel)."""
    import numpy as np

    from photoshell_cli.shell import rigid
    from photoshell_cli.shell.light import Schedule
    from photoshell_cli.shell.problem import ShellProblem

    model = make_model(small_disc, thickness=0.01, clamp=1)
    p = ShellProblem(model, Schedule.from_keyframes([dict(time=0, intensity=0.05, psi=60, theta=0)]))
    lit, pin = p.light(0.0), rigid.pin_of(model)
    # the flat sheet turned rigidly about the pin until its normal is perpendicular to the light
    z, d = np.array([0.0, 0.0, 1.0]), np.asarray(lit.direction, dtype=float)
    k = np.cross(z, d)
    alpha = np.arccos(z @ d / np.linalg.norm(d))
    u = rigid.rotated(model, np.zeros(model.n_dofs), (alpha - np.pi / 2) * k / np.linalg.norm(k), pin)
    assert np.max(np.abs(model.fields(u, lit)["m_dot_n"])) < 1e-12  # edge-on
    assert model.evaluate(u, lit, 0).energy <= p.roundoff_energy  # nothing but round-off left

    energies = []  # of every evaluation

    def counted(self, *a, _evaluate=type(model).evaluate, **k):
        ev = _evaluate(self, *a, **k)
        energies.append(ev.energy)
        return ev

    monkeypatch.setattr(type(model), "evaluate", counted)
    assert p.improve(u, 0.0) is u
    assert len(energies) == 1
    energies.clear()
    rigid.best_rotation(model, u, lit)  # without the floor a search runs on the round-off
    assert len(energies) > 1
    # the flat sheet facing the lamp is turned edge-on, and the search stops on reaching the floor
    energies.clear()
    flat = np.zeros(model.n_dofs)
    moved = p.improve(flat, 0.0)
    assert moved is not flat
    assert energies[-1] <= p.roundoff_energy and min(energies[:-1]) > p.roundoff_energy
    assert abs(np.mean(model.fields(moved, lit)["m_dot_n"])) < 1e-9


def test_the_light_energy_bound_bounds_the_reference_energy(small_disc):
    from photoshell_cli.shell.light import Schedule
    from photoshell_cli.shell.problem import ShellProblem

    p = ShellProblem(make_model(small_disc), Schedule.from_keyframes([dict(time=0, intensity=0, psi=0, theta=0)]))
    for intensity, psi in [(0.01, 0.0), (0.5, 60.0), (2.0, 30.0)]:
        lit = light(intensity, psi)
        assert 0.0 < p.reference_energy(lit) <= p.light_energy_bound(lit)
    assert p.reference_energy(light()) == 0.0 and p.light_energy_bound(light()) == 0.0
    # a state at the round-off floor of the energy is certified; one well above it is not
    assert p.is_global_minimum(0.5 * p.roundoff_energy, 0.0, 1e-9)
    assert not p.is_global_minimum(1e6 * p.roundoff_energy, 0.0, 1e-9)


@pytest.mark.slow
@pytest.mark.parametrize("path", ["load", "arclength"])
def test_the_dome_folds_and_snaps_through(path, tmp_path):
    """The dome (cases/spherical_dome.toml, 300 vertices) is flattened by the light
    and reaches a fold near I = 0.27: the fold is located to the tolerance (its
    smallest eigenvalue is zero, the load moves its mode), and the sheet snaps to a
    stable state at the fold's light, released energy and jump recorded. With
    solver.path = "arclength" the curve past the fold is written too, marked unstable."""
    kf = "light.keyframes=[{time=0,intensity=0,psi=0,theta=0},{time=0.5,intensity=0.5,psi=0,theta=0}]"
    s = run("spherical_dome", ["mesh.nodes=300", kf, "light.step=0.01", f"solver.path={path}"],
            tmp_path / f"dome_{path}")
    assert s["status"] == "complete" and s["steps"][-1]["intensity"] == 0.5
    folds = [b for b in s["bifurcations"] if b["kind"] == "fold"]
    snaps = [b for b in s["bifurcations"] if b["kind"] == "snap"]
    assert len(folds) == 1 and len(snaps) == 1
    fold, snap = folds[0], snaps[0]
    lo, hi = fold["bracket_intensity"]
    assert 0.2 < fold["intensity"] < 0.35 and lo <= fold["intensity"] <= hi and hi - lo <= 1e-5
    assert fold["load_alignment"] > 1e-3  # a fold's mode, not a symmetric bifurcation's
    # located to the tolerance, the fold's mode is softer than every mode of the last step
    # before it (its eigenvalue falls like the square root of the distance to the fold)
    upto = next((i for i, st in enumerate(s["steps"]) if st["intensity"] >= lo), len(s["steps"]))
    before = s["steps"][upto - 1]  # on the way up (the arclength curve comes back below lo)
    assert abs(fold["smallest_eigenvalue"]) < 0.5 * min(before["smallest_eigenvalues"])
    assert abs(snap["intensity"] - fold["intensity"]) <= 1e-5  # at the fold's light
    assert snap["jump"] > 0.05 and snap["energy_released"] > 0.0
    assert all(st["residual"] <= 1e-9 for st in s["steps"])
    assert all(0.0 <= st["time"] <= 0.5 for st in s["steps"])  # every step inside the schedule
    after = [st for st in s["steps"] if st["time"] >= snap["time"]]
    assert after and all(st["stable"] for st in after)
    k1, k2 = s["steps"][-1]["mean_principal_curvatures"]
    assert k1 > 0 and abs(k2) < 0.2 * abs(k1)  # snapped through into a cylinder curling toward the light
    arc = [st for st in s["steps"] if st["path"] == "arclength"]
    if path == "load":
        assert not arc and all(st["stable"] for st in s["steps"])
    else:
        assert len(arc) > 5 and sum(not st["stable"] for st in arc) > 5
        clock = [st["path_time"] for st in s["steps"]]
        assert all(b > a for a, b in zip(clock, clock[1:]))  # the series' clock only grows
