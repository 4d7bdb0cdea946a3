"""The Python API (photoshell_cli/api.py): the guide's example as it stands in docs/guide/api.md,
a case from a dict against the same case from a file, a callback that stops a run."""

from __future__ import annotations

import re
import subprocess
import sys

import numpy as np
import pytest
from helpers import REPO, small_case_text

from photoshell_cli import api
from photoshell_cli.errors import CaseError

GUIDE = REPO / "docs" / "guide" / "api.md"


def guide_code() -> str:
    """The page's ```python blocks, in order (the page's example is their concatenation)."""
    blocks = re.findall(r"^```python\n(.*?)^```", GUIDE.read_text(), re.S | re.M)
    assert len(blocks) >= 4, "docs/guide/api.md lost its example"
    return "\n".join(blocks)


def test_the_guide_runs_as_written(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    ns: dict = {}
    exec(compile(guide_code(), str(GUIDE), "exec"), ns)  # noqa: S102  (the page's own code)

    run = ns["run"]
    assert run.status == "complete" and run.dir.resolve() == (tmp_path / "results" / "disc_api")
    # the callback saw every step once, in order, and only after it was written
    assert ns["seen"] == [s["index"] for s in run.steps] == list(range(6))
    assert "step 5: I = 0.10" in capsys.readouterr().out
    # the defaults are filled in and the overrides applied
    assert run.case["material"]["poisson"] == 0.4 and run.case["mesh"]["nodes"] == 300
    intensity, rim = ns["intensity"], ns["rim"]
    np.testing.assert_allclose(intensity, np.linspace(0.0, 0.1, 6), atol=1e-12)
    assert rim[0] == pytest.approx(0.0, abs=1e-12) and np.all(np.diff(rim) > 0)  # it bends toward the lamp
    k1, k2 = ns["k1"], ns["k2"]
    assert np.all(k1[1:] >= k2[1:]) and np.all(k2[1:] > 0)  # curved toward the lamp both ways
    assert k1[1] == pytest.approx(k2[1], rel=0.05)  # in weak light a bowl: two equal curvatures

    positions, triangles = ns["positions"], ns["triangles"]
    n = run.summary["mesh"]["vertices"]
    assert positions.shape == (n, 3) and positions.dtype == np.float64
    assert triangles.shape == (run.summary["mesh"]["triangles"], 3) and triangles.max() == n - 1
    # the deformed positions less the displacement are the flat reference disc
    reference = positions - run.field("displacement")
    assert np.abs(reference[:, 2]).max() < 1e-12
    assert np.hypot(reference[:, 0], reference[:, 1]).max() == pytest.approx(1.0, abs=1e-9)
    assert positions[:, 2].max() > 0.01  # the last step is not the reference
    assert ns["curvature"].shape == (len(triangles),)

    result = ns["result"]
    assert [r.status for r in result.results] == ["complete", "complete"]
    (dim, dim_run), (full, full_run) = result.runs()
    key = "light.keyframes[1].intensity"
    assert (dim.values[key], full.values[key]) == (0.05, 0.1)
    assert [row["final_intensity"] for row in result.table] == [0.05, 0.1]
    assert dim_run.case["light"]["keyframes"][1]["intensity"] == 0.05
    assert 0 < dim_run.series("rim_height")[-1] < full_run.series("rim_height")[-1]
    # the brighter member is the case run above: the same steps to the same numbers
    np.testing.assert_allclose(full_run.series("rim_height"), rim, rtol=1e-10, atol=0)
    assert (tmp_path / "results" / "disc_light" / "collected.csv").is_file()


def test_a_dict_is_validated_as_the_file_is(tmp_path):
    import tomllib

    path = tmp_path / "small.toml"
    path.write_text(small_case_text())
    raw = tomllib.loads(path.read_text())
    from_file = api.load_case(path, ["mesh.nodes=300"])
    from_dict = api.load_case(raw, {"mesh.nodes": np.int64(300)})
    assert from_dict.data == from_file.data and from_dict.file is None and from_file.file == path
    raw["light"]["keyframes"] = tuple(raw["light"]["keyframes"])  # a tuple is a TOML array
    assert api.load_case(raw, ["mesh.nodes=300"]).data == from_file.data

    bad = small_case_text().replace("thickness = 0.01", "thickness = -0.01")
    path.write_text(bad)
    with pytest.raises(CaseError) as in_file:
        api.load_case(path)
    with pytest.raises(CaseError) as in_dict:
        api.load_case(tomllib.loads(bad))
    assert str(in_file.value) == f"{path}: " + str(in_dict.value).removeprefix("<dict>: ")
    assert str(in_dict.value).startswith("<dict>: material.thickness: ") and "-0.01" in str(in_dict.value)
    with pytest.raises(CaseError, match=r"^notebook: mesh\.nodez: unknown key; did you mean 'mesh\.nodes'"):
        api.load_case(raw | {"mesh": {"nodez": 3}}, source="notebook")
    with pytest.raises(CaseError, match=r"^--set: mesh\.nodes: cannot be written as a TOML value, got nothing"):
        api.load_case(raw, {"mesh.nodes": None})


def test_a_dict_case_needs_a_folder_to_run_into(tmp_path):
    import tomllib

    raw = tomllib.loads(small_case_text())
    with pytest.raises(CaseError, match=r"^<dict>: output\.directory: .*give output"):
        api.run(raw)
    with pytest.raises(CaseError, match=r"^<dict>: directory: .*needs a folder"):
        api.sweep(raw, {"mesh.nodes": [200, 300]})
    with pytest.raises(CaseError, match=r"^parameters: mesh\.nodez: unknown case key; did you mean"):
        api.sweep(raw, {"mesh.nodez": [200, 300]}, output=tmp_path / "s")
    assert not any(tmp_path.iterdir())  # nothing was written


def test_a_callback_that_returns_true_stops_the_run_and_resume_completes_it(tmp_path):
    import tomllib

    raw = tomllib.loads(small_case_text(end=0.08))
    whole = api.run(raw, tmp_path / "whole")
    calls = []
    stopped = api.run(raw, tmp_path / "part", on_step=lambda step: calls.append(step["index"]) or step["index"] == 1)
    assert calls == [0, 1] and stopped.status == "interrupted"
    assert stopped.summary["reason"] == "stopped by the caller after step 1" and len(stopped.steps) == 2
    resumed = api.run(raw, tmp_path / "part", resume=True)
    assert resumed.status == "complete"
    assert np.array_equal(resumed.series("rim_height"), whole.series("rim_height"))  # the same steps, bitwise
    assert np.array_equal(resumed.positions(), whole.positions())


def test_a_sweep_file_runs_once_and_is_skipped_when_run_again(tmp_path):
    (tmp_path / "small.toml").write_text(small_case_text())
    (tmp_path / "tilt.toml").write_text('base = "small.toml"\n[parameters]\n"light.keyframes[*].psi" = [0.0, 20.0]\n')
    first = api.sweep(tmp_path / "tilt.toml", output=tmp_path / "tilt")
    assert [(r.status, r.action) for r in first.results] == [("complete", "ran")] * 2
    assert [m.folder for m, _ in first.runs()] == ["000_psi=0", "001_psi=20"]
    assert [run.case["light"]["keyframes"][0]["psi"] for _, run in first.runs()] == [0.0, 20.0]
    again = api.sweep(tmp_path / "tilt.toml", output=tmp_path / "tilt")
    assert [(r.status, r.action) for r in again.results] == [("complete", "skipped")] * 2
    assert again.table == first.table  # the same files, read again
    with pytest.raises(CaseError, match=r"tilt\.toml: mode: must be 'product' or 'zip', got 'all'"):
        api.sweep(tmp_path / "tilt.toml", mode="all")


def test_importing_the_api_imports_no_solver():
    code = ("import sys; from photoshell_cli import api; "
            "assert not {'numba', 'scipy', 'h5py', 'meshio'} & set(sys.modules), sorted(sys.modules); print('ok')")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO)
    assert out.returncode == 0 and "ok" in out.stdout, out.stderr
