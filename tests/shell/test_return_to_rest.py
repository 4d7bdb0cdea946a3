"""Light off again: sheets and shells come back to a stress-free state.

At the end of a ramp down every force is round-off (a shell at its rest
shape, a pinned sheet standing edge-on to the light), so a relative residual
alone cannot certify convergence; the solver uses the energy (a sum of
non-negative terms) instead. These runs failed before that: a cap and a trough
at I = 0, the pinned sheet near I = 0.008. The last step also lands exactly on
the final keyframe (I = 0, not 5e-15)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from photoshell_cli.cli.main import app
from photoshell_cli.solvers.newton import light_energy_bound, stress_free_reference

from helpers import make_model

UP_DOWN = ("light.keyframes=[{time=0,intensity=0,psi=30,theta=0},"
           "{time=0.05,intensity=0.05,psi=30,theta=0},{time=0.1,intensity=0,psi=30,theta=0}]")


def run(case, sets, out):
    args = ["run", f"cases/{case}.toml", "-o", str(out), "-q", "--overwrite"]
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


def test_the_light_energy_bound_bounds_the_reference_energy(small_disc):
    m = make_model(small_disc)
    for intensity, psi in [(0.01, 0.0), (0.5, 60.0), (2.0, 30.0)]:
        m.set_light(intensity, psi, 0.0)
        e_ref = stress_free_reference(m)
        assert 0.0 < e_ref <= light_energy_bound(m)
    m.set_light(0.0, 0.0, 0.0)
    assert stress_free_reference(m) == 0.0 and light_energy_bound(m) == 0.0
    assert np.isfinite(light_energy_bound(m))


def test_a_fold_is_snapped_over_and_recorded(tmp_path):
    """A dome (the cap bulging toward the lamp, 300 vertices) is flattened by the
    light and snaps through near I = 0.29: its smallest eigenvalue falls to
    zero, every step cut fails, and before the fold handling the run stopped
    there. Now the stepper snaps over it, records where from, where to, how far
    and the energies, and goes on to the end of the schedule."""
    kf = "light.keyframes=[{time=0,intensity=0,psi=0,theta=0},{time=0.5,intensity=0.5,psi=0,theta=0}]"
    s = run("spherical_cap", ["mesh.nodes=300", kf, "light.step=0.01", "light.max_step=0.05"], tmp_path / "dome")
    assert s["status"] == "complete" and s["steps"][-1]["intensity"] == 0.5
    snaps = [b for b in s["bifurcations"] if b["kind"] == "snap"]
    assert len(snaps) == 1
    b = snaps[0]
    assert 0.25 < b["from_intensity"] < b["intensity"] <= b["from_intensity"] + 0.01 + 1e-12
    assert b["jump"] > 0.05  # a visible jump, not a creep
    assert b["energy_after"] < b["energy_before"]  # the old shape under the new light is worse
    assert b["smallest_eigenvalue_before"] < 0.2 * s["steps"][0]["smallest_eigenvalues"][0]
    assert all(st["residual"] <= 1e-9 for st in s["steps"])
    # before the fold the dome stays axisymmetric; after it the sheet has curled into a cylinder
    k1, k2 = s["steps"][-1]["mean_principal_curvatures"]
    assert abs(k2) < 0.2 * abs(k1)
