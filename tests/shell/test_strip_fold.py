"""The buckled strip's fold followed in psi (stability.follow = "fold", cases/strip_waves_steady.toml
at 200 vertices): the run-level wiring of solvers/continuation/fold.py on a shell."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_the_strips_fold_curve_meets_the_paths_fold(tmp_path):
    """The path at psi = 65 ends at its fold (a non-potential path cannot snap down) and the
    fold is followed both ways over [60, 70]: the curve's point at psi = 65 is the path's fold
    within the path's bracket (two independent locations: the path's regula falsi on the
    arclength tangent, the curve's Newton on the augmented system), and every point's state
    is converged."""
    from photoshell_cli.case import load_case
    from photoshell_cli.errors import ConvergenceError
    from photoshell_cli.run import run_case

    case = load_case(ROOT / "cases" / "strip_waves_steady.toml",
                     ["mesh.nodes=200", "stability.follow_range=[60.0, 70.0]", "stability.follow_step=2.5"])
    with pytest.raises(ConvergenceError, match="steady states end at the fold"):
        run_case(case, tmp_path / "run")
    import json

    s = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert s["status"] == "failed"
    [fold] = [b for b in s["bifurcations"] if b["kind"] == "fold"]
    [curve] = [b for b in s["bifurcations"] if b["kind"] == "fold_curve"]
    assert curve["parameter_name"] == "light.psi"
    assert curve["stops"] == ["end", "end"] and curve["toward"] == [70.0, 60.0], s.get("reason")
    p, inten = np.array(curve["parameter"]), np.array(curve["intensity"])
    assert p[0] == 60.0 and p[-1] == 70.0 and np.all(np.diff(p) > 0)
    k = int(np.flatnonzero(p == 65.0)[0])
    width = abs(fold["bracket_intensity"][1] - fold["bracket_intensity"][0])
    assert abs(inten[k] - fold["intensity"]) <= max(2 * width, 1e-6 * fold["intensity"])
    assert max(curve["state_residual"]) <= case.data["solver"]["tolerance"]
    assert all(a > 0.0 for a in curve["load_alignment"])   # a fold the load moves, not a branch point
    assert curve["total_factorizations"] == sum(curve["factorizations"])
