"""Parameter sweeps: expansion, selection, the member runner, the executors, collection.

Runs use a 200-node disc and a two- or three-keyframe schedule (about a second
each once the numba cache is warm)."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from helpers import REPO, FillingDisk, SigtermAtStep, small_case_text
from typer.testing import CliRunner

from photoshell_cli.case.schema import toml_inline
from photoshell_cli.cli.main import app
from photoshell_cli.errors import CaseError
from photoshell_cli.sweep.spec import (
    load_sweep,
    parse_shard,
    parse_values,
    select,
)

runner = CliRunner()

CASE = small_case_text()

NOWHERE = "{ radius = 0.001, center = [0.5, 0.5] }"  # valid, but selects no vertex: fails in run_case


@pytest.fixture()
def folder(tmp_path):
    (tmp_path / "base.toml").write_text(CASE)
    return tmp_path


def sweep_file(folder, text, name="sweep.toml"):
    path = folder / name
    path.write_text('base = "base.toml"\n' + text)
    return path


def _run(*args):
    return runner.invoke(app, ["sweep", *[str(a) for a in args]])


def _lines(output):
    return [ln for ln in output.splitlines() if ln.strip()]


# ---------------------------------------------------------------- expansion


def test_product_varies_the_last_parameter_fastest(folder):
    path = sweep_file(folder, '[parameters]\n"light.keyframes[*].psi" = [0, 20.5]\n'
                              '"mesh.nodes" = [200, 250, 300]\n')
    sweep = load_sweep(path)
    assert sweep.mode == "product" and len(sweep) == 6
    assert [m.folder for m in sweep.members[:4]] == [
        "000_psi=0_nodes=200", "001_psi=0_nodes=250", "002_psi=0_nodes=300", "003_psi=20.5_nodes=200"]
    for m in sweep.members:
        psi = m.values["light.keyframes[*].psi"]
        assert [kf["psi"] for kf in m.case.get("light.keyframes")] == [psi, psi]  # every keyframe
        assert m.case.get("mesh.nodes") == m.values["mesh.nodes"]
        assert m.directory == os.path.join(os.getcwd(), "results", "sweep", m.folder)
        assert m.case.get("output.directory") == m.directory


def test_zip_pairs_values_and_needs_equal_lengths(folder):
    path = sweep_file(folder, 'mode = "zip"\n[parameters]\n"light.keyframes[1].psi" = [10, 20]\n'
                              '"light.keyframes[1].theta" = [30, 40]\n')
    sweep = load_sweep(path)
    assert [m.folder for m in sweep.members] == ["000_psi=10_theta=30", "001_psi=20_theta=40"]
    assert sweep.members[1].case.get("light.keyframes[1].theta") == 40.0
    assert sweep.members[1].case.get("light.keyframes[0].theta") == 0.0  # only keyframe 1
    path.write_text(path.read_text().replace("[30, 40]", "[30, 40, 50]"))
    with pytest.raises(CaseError, match=r"sweep.toml: mode: .*same number of values.*3"):
        load_sweep(path)


def test_whole_arrays_as_values_with_labels_and_broadcast(folder):
    """A parameter whose values are whole schedules (a table of labelled schedules), and
    psi put into every keyframe of whichever schedule a member has."""
    path = sweep_file(folder, """
[parameters]
"light.keyframes[*].psi" = [0, 30]
[parameters."light.keyframes"]
short = [{ time = 0.0, intensity = 0.0, psi = 0.0, theta = 0.0 },
         { time = 0.02, intensity = 0.02, psi = 0.0, theta = 0.0 }]
long = [{ time = 0.0, intensity = 0.0, psi = 0.0, theta = 0.0 },
        { time = 0.02, intensity = 0.02, psi = 0.0, theta = 0.0 },
        { time = 0.04, intensity = 0.03, psi = 0.0, theta = 5.0 }]
""")
    sweep = load_sweep(path)
    assert [m.folder for m in sweep.members] == [
        "000_psi=0_keyframes=short", "001_psi=0_keyframes=long",
        "002_psi=30_keyframes=short", "003_psi=30_keyframes=long"]
    long30 = sweep.members[3].case.get("light.keyframes")
    assert len(long30) == 3 and [kf["psi"] for kf in long30] == [30.0] * 3
    assert long30[2]["theta"] == 5.0
    # the same with unlabelled values: folders then number the values
    arrays = tomllib.loads(path.read_text())["parameters"]["light.keyframes"]
    path.write_text('base = "base.toml"\n[parameters]\n"light.keyframes" = '
                    + toml_inline(list(arrays.values())) + "\n")
    assert [m.folder for m in load_sweep(path).members] == ["000_keyframes=v0", "001_keyframes=v1"]


def test_set_applies_to_every_member_and_cli_set_comes_after(folder):
    path = sweep_file(folder, '[set]\nmesh.nodes = 250\n"light.keyframes[*].theta" = 15\n'
                              '[set.material]\nthickness = 0.02\n'
                              '[parameters]\n"light.keyframes[*].psi" = [0, 10]\n')
    sweep = load_sweep(path)
    for m in sweep.members:
        assert m.case.get("mesh.nodes") == 250 and m.case.get("material.thickness") == 0.02
        assert [kf["theta"] for kf in m.case.get("light.keyframes")] == [15.0, 15.0]
    coarse = load_sweep(path, sets=["mesh.nodes=210", "light.keyframes[*].theta=7"])
    assert {m.case.get("mesh.nodes") for m in coarse.members} == {210}
    assert {kf["theta"] for m in coarse.members for kf in m.case.get("light.keyframes")} == {7.0}
    # a --set schedule is swept too: the parameters are applied after --set
    three = ("light.keyframes=[{time=0,intensity=0,psi=0,theta=0},{time=0.01,intensity=0.01,"
             "psi=0,theta=0},{time=0.02,intensity=0.02,psi=0,theta=0}]")
    m = load_sweep(path, sets=[three]).members[1]
    assert [kf["psi"] for kf in m.case.get("light.keyframes")] == [10.0] * 3
    with pytest.raises(CaseError, match=r"^--set: light.keyframes\[0\].psi: is varied by the sweep"):
        load_sweep(path, sets=["light.keyframes[0].psi=3"])


def test_case_file_with_param_options(folder):
    sweep = load_sweep(folder / "base.toml", params=["light.keyframes[*].psi=0,15", "mesh.nodes=200,220"])
    assert len(sweep) == 4 and sweep.directory.name == "base_sweep"
    zipped = load_sweep(folder / "base.toml", params=["light.keyframes[*].psi=0,15",
                                                      "mesh.nodes=200,220"], zip_mode=True)
    assert [m.folder for m in zipped.members] == ["000_psi=0_nodes=200", "001_psi=15_nodes=220"]
    with pytest.raises(CaseError, match="not a sweep file"):
        load_sweep(folder / "base.toml")


@pytest.mark.parametrize("text, where", [
    ('[parameters]\n"mesh.nodez" = [200]\n', "sweep.toml: parameters.\"mesh.nodez\": unknown case key; did you mean 'mesh.nodes'?"),
    ('mod = "zip"\n[parameters]\n"mesh.nodes" = [200]\n', "sweep.toml: mod: unknown key in a sweep file; did you mean 'mode'?"),
    ('mode = "grid"\n[parameters]\n"mesh.nodes" = [200]\n', "sweep.toml: mode: must be one of 'product', 'zip', got 'grid'"),
    ('[parameters]\n"mesh.nodes" = 200\n', "sweep.toml: parameters.\"mesh.nodes\": expected a non-empty array"),
    ('[parameters]\n', "sweep.toml: parameters: no parameters"),
    ('[parameters]\n"mesh.nodes" = [200, 5]\n',
     "sweep.toml: mesh.nodes: must be between 20 and 5000000, got 5 (sweep member 001_nodes=5"),
    ('[parameters]\n"light.keyframes[*].psi" = [0, "steep"]\n',
     ("sweep.toml: light.keyframes[0].psi: expected a number, got 'steep' (sweep member 001_psi=steep, "
     "from parameters.\"light.keyframes[*].psi\")")),
    ('[set]\n"light.step" = -1\n[parameters]\n"mesh.nodes" = [200]\n',
     "sweep.toml: light.step: must be > 0, got -1"),
    ('[parameters]\n"mesh.nodes[*]" = [200]\n', "sweep.toml: parameters.\"mesh.nodes[*]\": unknown case key"),
])
def test_errors_name_the_file_the_key_and_the_value(folder, text, where):
    path = sweep_file(folder, text)
    with pytest.raises(CaseError) as info:
        load_sweep(path)
    message = str(info.value)
    assert "\n" not in message and message.endswith(message.strip())
    assert message.replace(str(path), "sweep.toml").startswith(where), message


def test_missing_base_and_cli_errors(folder):
    path = folder / "s.toml"
    path.write_text('base = "nope.toml"\n[parameters]\n"mesh.nodes" = [200]\n')
    res = _run(path, "--list")
    assert res.exit_code == 2 and _lines(res.output) == [
        (f"photoshell: error: {path}: base: no such case file {str(folder / 'nope.toml')!r} "
        "(relative to the sweep file's folder), got 'nope.toml'")]
    ok = sweep_file(folder, '[parameters]\n"mesh.nodes" = [200, 210]\n')
    for args, needle in [(["--index", "2"], "--index: out of range: the sweep has 2 members"),
                         (["--shard", "2/2"], "--shard: expected i/n with 0 <= i < n"),
                         (["--index", "0", "--shard", "0/2"], "exclude each other"),
                         (["--collect", "--jobs", "2"], "--collect: runs nothing"),
                         (["--set", "mesh.nodez=3"], "--set: mesh.nodez: unknown key")]:
        res = _run(ok, *args)
        assert res.exit_code == 2 and len(_lines(res.output)) == 1, res.output
        assert needle in res.output, res.output


def test_toml_values_round_trip():
    import datetime

    values = [0, -7, 2**62, 0.1, -1e-300, 1e16, float("inf"), True, "", 'a "quoted" \\ path',
              "line\nbreak\ttab\x7f\x01", "ünïcødé 🎈", [], [1, [2.5, "x"]], {},
              {"a b": {"c": [1, 2]}, "time": 0.0}, datetime.date(2024, 1, 2),
              datetime.datetime(2024, 1, 2, 3, 4, 5)]
    for v in values:
        assert tomllib.loads(f"v = {toml_inline(v)}")["v"] == v, v
    assert parse_values("0, 15.5,[1, 2],{a = 1},'x,y',bare") == [0, 15.5, [1, 2], {"a": 1}, "x,y", "bare"]


# ---------------------------------------------------------------- selection


def test_indices_and_shards_cover_every_member_exactly_once(folder):
    path = sweep_file(folder, '[parameters]\n"light.keyframes[*].psi" = [0, 1, 2, 3, 4, 5, 6]\n')
    sweep = load_sweep(path)
    everyone = [m.index for m in sweep.members]
    assert everyone == list(range(7)) and [m.index for m in select(sweep)] == everyone
    for n in range(1, 9):
        shards = [[m.index for m in select(sweep, shard=(i, n))] for i in range(n)]
        assert sorted(k for s in shards for k in s) == everyone
        assert all(k % n == i for i, s in enumerate(shards) for k in s)
    assert [m.index for m in select(sweep, [3, 1, 3])] == [3, 1]
    assert sorted(m.index for k in everyone for m in select(sweep, [k])) == everyone
    assert parse_shard(" 1/4 ") == (1, 4)
    for bad in ("4/4", "-1/4", "1", "a/b", "0/0"):
        with pytest.raises(CaseError, match="--shard"):
            parse_shard(bad)


def test_list_prints_members_and_status(folder):
    path = sweep_file(folder, '[parameters]\n"light.keyframes[*].psi" = [0, 15, 30]\n')
    res = _run(path, "--list", "--shard", "1/2")
    assert res.exit_code == 0, res.output
    assert "001_psi=15" in res.output and "000_psi=0" not in res.output
    assert "shard 1 of 2" in res.output and "index % 2 == 1" in res.output


def test_help_imports_nothing_heavy():
    code = ("import sys; from photoshell_cli.cli.main import app; "
            "from typer.testing import CliRunner; r = CliRunner().invoke(app, ['sweep', '--help']); "
            "assert r.exit_code == 0, r.output; assert '--shard' in r.output; "
            "bad = [m for m in ('numba', 'scipy', 'distributed') if m in sys.modules]; "
            "assert not bad, bad; print('ok')")
    out = subprocess.run([sys.executable, "-c", code], check=False, capture_output=True, text=True)
    assert out.returncode == 0 and "ok" in out.stdout, out.stderr


# ---------------------------------------------------------------------- runs


def _summary(path):
    return json.loads((path / "summary.json").read_text())


def _csv(path):
    with open(path / "collected.csv", newline="") as f:
        return list(csv.DictReader(f))


def test_failing_member_is_reported_and_the_others_run_skip_resume(folder):
    """Member 1's clamp selects no vertex, which only run_case finds out: it fails with
    one line, members 0 and 2 still run, the exit code is 1. A second run skips the
    complete members; an interrupted member is resumed."""
    path = sweep_file(folder, f"""
mode = "zip"
[parameters]
"light.keyframes[*].psi" = [0, 20, 40]
"boundary.clamp" = {{ center = {{ nearest = 5 }}, nowhere = {NOWHERE}, near = {{ nearest = 4 }} }}
""")
    out = folder / "out"
    res = _run(path, "-o", out, "-q")
    assert res.exit_code == 1, res.output
    failed = [ln for ln in _lines(res.output) if ln.startswith("photoshell: member")]
    assert failed == [ln for ln in failed if "member 1 001_psi=20_clamp=nowhere failed: " in ln]
    assert len(failed) == 1 and "boundary.clamp" in failed[0] and "selects no vertex" in failed[0]
    assert "1 of 3 members failed (index 1)" in res.output
    assert [_summary(out / f)["status"] for f in ("000_psi=0_clamp=center", "002_psi=40_clamp=near")] \
        == ["complete", "complete"]
    record = json.loads((out / "001_psi=20_clamp=nowhere" / "member.json").read_text())
    assert record["status"] == "failed" and "selects no vertex" in record["reason"]
    rows = _csv(out)
    assert [r["status"] for r in rows] == ["complete", "failed", "complete"]
    assert rows[0]["light.keyframes[*].psi"] == "0" and rows[1]["boundary.clamp"] == "nowhere"

    # again: the complete members are skipped (their files untouched), the failed one retried
    stamp = os.stat(out / "000_psi=0_clamp=center" / "summary.json").st_mtime_ns
    res = _run(path, "-o", out, "-q")
    assert res.exit_code == 1 and "skipped" in res.output
    assert os.stat(out / "000_psi=0_clamp=center" / "summary.json").st_mtime_ns == stamp

    # an interrupted member is continued with resume=True
    from photoshell_cli.sweep.member import MemberTask, run_member


    member = load_sweep(path, directory=out).members[2]
    stopped = run_member(MemberTask.of(member, overwrite=True), SigtermAtStep(1))
    assert stopped.status == "interrupted" and _summary(out / member.folder)["status"] == "interrupted"
    res = _run(path, "-o", out, "-q", "--index", "2")
    assert res.exit_code == 0, res.output
    summary = _summary(out / member.folder)
    assert summary["status"] == "complete" and "wall_time_before_resume" in summary
    assert json.loads((out / member.folder / "member.json").read_text())["action"] == "resumed"

    # a complete folder of another case is not taken for this member's result
    res = _run(path, "-o", out, "-q", "--index", "0", "--set", "solver.tolerance=1e-8")
    assert res.exit_code == 1 and "different case" in res.output
    assert "differs from this member's at solver.tolerance" in res.output
    res = _run(path, "-o", out, "-q", "--index", "0", "--set", "solver.tolerance=1e-8", "--overwrite")
    assert res.exit_code == 0, res.output

    # a complete folder written before a key joined the schema is this member's result while
    # the new key is at its default, and another case's when it is not
    import tomli_w

    case_toml = out / "000_psi=0_clamp=center" / "case.toml"
    old = tomllib.loads(case_toml.read_text())
    del old["mesh"]["rim_grading"], old["solver"]["valley_walks"]
    case_toml.write_text(tomli_w.dumps(old))
    res = _run(path, "-o", out, "-q", "--index", "0", "--set", "solver.tolerance=1e-8")
    assert res.exit_code == 0 and "skipped" in res.output, res.output
    res = _run(path, "-o", out, "-q", "--index", "0", "--set", "solver.tolerance=1e-8",
               "--set", "solver.valley_walks=2")
    assert res.exit_code == 1 and "differs from this member's at solver.valley_walks" in res.output


def test_a_filling_disk_stops_the_sweep_and_the_next_run_goes_on(folder, monkeypatch):
    """The disk fills during member 0: it stops resumable (interrupted, its reason the
    disk's), the serial sweep runs no further member and says so (exit 130); run again
    with room, it resumes member 0 and runs member 1."""
    from photoshell_cli.output import run_folder as rf

    path = sweep_file(folder, """
[parameters]
"light.keyframes[*].psi" = [0, 20]
""")
    ref = folder / "ref"
    assert runner.invoke(app, ["run", str(folder / "base.toml"), "-o", str(ref), "-q"]).exit_code == 0
    held = sum(f.stat().st_size for f in ref.rglob("*") if f.is_file())
    out = folder / "out"
    out.mkdir()
    monkeypatch.setattr(rf.shutil, "disk_usage", FillingDisk(out, rf.DISK_FLOOR + held // 2))
    res = _run(path, "-o", out, "-q")
    assert res.exit_code == 130, res.output
    assert "left on its disk" in res.output and "sweep stopped" in res.output
    first, second = load_sweep(path, directory=out).members
    assert _summary(out / first.folder)["status"] == "interrupted"
    assert json.loads((out / first.folder / "member.json").read_text())["status"] == "interrupted"
    assert not (out / second.folder / "summary.json").exists()
    monkeypatch.undo()
    res = _run(path, "-o", out, "-q")
    assert res.exit_code == 0, res.output
    assert json.loads((out / first.folder / "member.json").read_text())["action"] == "resumed"
    assert [_summary(out / m.folder)["status"] for m in (first, second)] == ["complete", "complete"]


def test_local_pool_runs_members_in_parallel_and_warm(folder):
    path = sweep_file(folder, '[parameters]\n"light.keyframes[*].psi" = [0, 30]\n')
    out = folder / "pool"
    res = _run(path, "-o", out, "--jobs", "2")
    assert res.exit_code == 0, res.output
    assert "numba warm-up" in res.output
    rows = _csv(out)
    assert [r["status"] for r in rows] == ["complete", "complete"]
    records = [json.loads((out / r["folder"] / "member.json").read_text()) for r in rows]
    assert all(r["pid"] != os.getpid() and r["time_to_first_step"] > 0 for r in records)
    assert float(rows[1]["final_psi"]) == 30.0


@pytest.mark.slow
def test_dask_local_cluster_runs_two_members(folder):
    pytest.importorskip("distributed")
    path = sweep_file(folder, '[parameters]\n"light.keyframes[*].psi" = [0, 30]\n')
    out = folder / "dask"
    res = _run(path, "-o", out, "--scheduler", "local", "--jobs", "2")
    assert res.exit_code == 0, res.output
    assert "dask: started a local cluster of 2 worker processes" in res.output
    rows = _csv(out)
    assert [r["status"] for r in rows] == ["complete", "complete"]
    pids = {json.loads((out / r["folder"] / "member.json").read_text())["pid"] for r in rows}
    assert os.getpid() not in pids


def test_dask_scheduler_that_is_not_there(folder):
    pytest.importorskip("distributed")
    import dask

    path = sweep_file(folder, '[parameters]\n"light.keyframes[*].psi" = [0, 30]\n')
    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}):
        res = _run(path, "-o", folder / "x", "-q", "--scheduler", "tcp://127.0.0.1:1")
    assert res.exit_code == 1 and "cannot connect to a dask scheduler" in res.output


# ---------------------------------------------------------------- collection


def test_collect_reads_summaries_defensively(folder):
    """--collect runs nothing: it reads what the folders hold (here written by hand),
    including the first bifurcation, and leaves cells empty for what is missing."""
    path = sweep_file(folder, '[parameters]\n"light.keyframes[*].psi" = [0, 15, 30]\n')
    out = folder / "c"
    step = {"index": 0, "time": 0.04, "intensity": 0.04, "psi": 15.0, "theta": 0.0,
            "energy": 1.5e-11, "mean_principal_curvatures": [0.03, 0.02], "wall_time": 0.2,
            "curvature_direction_deg": 90.0, "stable": True}
    (out / "001_psi=15").mkdir(parents=True)
    (out / "001_psi=15" / "summary.json").write_text(json.dumps({
        "status": "complete", "reason": "", "wall_time": 3.0, "wall_time_before_resume": 1.0,
        "steps": [step], "solver": {"backend": "superlu"},
        "bifurcations": [{"intensity": 0.035, "time": 0.035, "psi": 15.0, "theta": 0.0}]}))
    (out / "002_psi=30").mkdir()
    (out / "002_psi=30" / "summary.json").write_text("{ not json")
    res = _run(path, "-o", out, "--collect")
    assert res.exit_code == 0, res.output
    rows = _csv(out)
    assert [r["status"] for r in rows] == ["not run", "complete", "not run"]
    r = rows[1]
    assert float(r["wall_time"]) == 4.0 and float(r["bifurcation_intensity"]) == 0.035
    assert float(r["final_mean_principal_curvature_2"]) == 0.02 and r["final_stable"] == "true"
    assert r["backend"] == "superlu" and rows[0]["final_energy"] == ""
    data = json.loads((out / "collected.json").read_text())
    assert data["parameters"] == ["light.keyframes[*].psi"] and len(data["members"]) == 3
    assert data["members"][1]["bifurcation_psi"] == 15.0
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        assert not (out / "collected.png").exists()
    else:
        assert (out / "collected.png").stat().st_size > 1000
    assert not (out / "000_psi=0").exists()  # nothing was run


def test_collected_plot_draws_what_the_sweep_varies():
    """collected.png: the last step's observables always (where a member has them), the
    critical intensity only where it varies between members (a theta sweep's does not)."""
    from photoshell_cli.sweep.collect import COLUMNS, panels

    def row(ic, axis):
        r = dict.fromkeys(COLUMNS)
        r.update(critical_intensity=ic, final_axis_direction_deg=axis, final_rim_height=0.1,
                 final_mean_principal_curvature_1=1.1, final_mean_principal_curvature_2=0.02)
        return r

    same = [row(0.0341256, a) for a in (0.0, 30.0, 60.0)]
    labels = [label for _, label in panels(same)]
    assert "critical intensity I_c" not in labels
    assert {"axis direction (deg)", "rim height", "mean principal\ncurvatures"} <= set(labels)
    assert "tracking error (deg)" not in labels  # no member has one
    varied = [row(ic, 0.0) for ic in (0.034, 0.036, 0.041)]
    assert [label for _, label in panels(varied)][0] == "critical intensity I_c"


def test_collect_draws_a_curve_of_onsets_over_the_members_limit_cycles(folder):
    """--collect --curve RUN (or its alias --hopf): each kinetic member's settled limit cycle
    (or none) in the table, and the oscillation map drawn under a hopf_curve or a fold_curve
    record; a run without one, and --curve without --collect, are one-line errors."""
    path = sweep_file(folder, '[parameters]\n"light.keyframes[*].psi" = [50, 70]\n'
                              '"light.keyframes[*].intensity" = [0.6, 0.9]\n')
    out = folder / "c"
    res = _run(path, "-o", out, "--list")
    assert res.exit_code == 0, res.output
    from photoshell_cli.sweep.spec import load_sweep

    sweep = load_sweep(path, directory=out)
    import math

    for m in sweep.members:
        cycle = m.values["light.keyframes[*].intensity"] > 0.8
        d = Path(m.directory)
        d.mkdir(parents=True)
        bif = [{"kind": "limit_cycle", "period": 12.5, "cycles": 4, "settled": True}] if cycle else []
        # the steps the detector reads again: a tilt swinging with period 12.5, or at rest
        steps = [{"index": k, "time": 0.25 * k, "intensity": 0.9, "psi": 50.0, "theta": 0.0,
                  "normal_tilt_deg": 12.0 + (2.0 * math.sin(2 * math.pi * 0.25 * k / 12.5) if cycle else 0.0)}
                 for k in range(400)]
        (d / "summary.json").write_text(json.dumps({
            "status": "complete", "reason": "", "wall_time": 1.0, "model": {"kinetics": {"tau": 1.0}},
            "steps": steps, "bifurcations": bif}))
    hopf = folder / "hopf"
    hopf.mkdir()
    (hopf / "summary.json").write_text(json.dumps({"bifurcations": [{
        "kind": "hopf_curve", "parameter_name": "light.psi", "parameter": [50.0, 60.0, 70.0],
        "intensity": [0.85, 0.77, 0.73], "frequency": [0.3, 0.45, 0.58]}]}))
    res = _run(path, "-o", out, "--collect", "--hopf", str(hopf))
    assert res.exit_code == 0, res.output
    rows = _csv(out)
    assert [r["limit_cycle"] for r in rows] == ["false", "true", "false", "true"]
    assert rows[1]["limit_cycle_period"] == "12.5" and rows[0]["limit_cycle_period"] == ""
    assert [r["motion"] for r in rows] == ["steady", "cycle", "steady", "cycle"]
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        pass
    else:
        assert (out / "collected_oscillation.png").stat().st_size > 1000
    res = _run(path, "-o", out, "--collect", "--curve", str(folder / "c"))
    assert res.exit_code != 0 and "summary.json" in res.output and "Traceback" not in res.output
    res = _run(path, "-o", out, "--curve", str(hopf))
    assert res.exit_code != 0 and "--curve" in res.output and "needs --collect" in res.output
    # a fold curve (stability.follow = "fold") is drawn the same way, through --curve
    fold = folder / "fold"
    fold.mkdir()
    (fold / "summary.json").write_text(json.dumps({"bifurcations": [{
        "kind": "fold_curve", "parameter_name": "light.psi", "parameter": [50.0, 60.0, 70.0],
        "intensity": [0.85, 0.77, 0.73]}]}))
    res = _run(path, "-o", out, "--collect", "--curve", str(fold))
    assert res.exit_code == 0, res.output


@pytest.mark.parametrize("name", ["flat_normal", "spherical_cap", "azimuthal_defect", "cylindrical_shell", "kinetics_cantilever"])
def test_kernel_key_names_the_terms_the_built_model_has(name):
    """The warm-up's key is read from the case alone; its energy terms must be the ones the
    model built on the case's mesh assembles (a coarse copy: the terms do not depend on it)."""
    from photoshell_cli.case.load import load_case
    from photoshell_cli.mesh.build import build_mesh
    from photoshell_cli.run import build_model, kernel_key

    case = load_case(REPO / "cases" / f"{name}.toml", ["mesh.nodes=120"])
    vertices, triangles = build_mesh(case)
    model = build_model(case, vertices, triangles)
    key = kernel_key(case)
    assert list(key[:len(model.terms())]) == model.terms()
    assert key[len(model.terms())] == model.bending


def test_warm_cases_keeps_one_case_per_kernel_key():
    from photoshell_cli.case.load import load_case
    from photoshell_cli.sweep.executors import warm_cases
    from photoshell_cli.sweep.member import MemberTask

    flat = [load_case(REPO / "cases" / "flat_normal.toml", [f"material.poisson={v}"]) for v in (0.3, 0.4)]
    other = [load_case(REPO / "cases" / "flat_normal.toml", ["model.bending=midedge_angle"]),
             load_case(REPO / "cases" / "flat_normal.toml", ["model.coupling=state"])]
    tasks = [MemberTask(i, f"m{i}", f"/tmp/m{i}", c) for i, c in enumerate(flat + other)]
    kept = warm_cases(tasks)
    assert len(kept) == 3 and kept[0] is flat[0]
