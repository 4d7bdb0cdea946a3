"""The reader of a run folder (photoshell_cli/output/reader.py) on a folder written here by
the writers themselves, with values chosen by the test: what goes in comes out."""

from __future__ import annotations

import numpy as np
import pytest

from photoshell_cli.errors import OutputError
from photoshell_cli.output.reader import Run, nonfinite_datasets
from photoshell_cli.output.summary import write_json_atomic
from photoshell_cli.output.xdmf import XdmfTimeSeries

TRIANGLES = np.array([[0, 1, 2], [0, 2, 3]])
REFERENCE = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]])
#: (summary index, time, written): step 1 is left out of the series (output.every)
STEPS = [(0, 0.0, True), (1, 0.25, False), (2, 0.5, True), (3, 1.0, True)]


def lifted(t: float) -> np.ndarray:
    return REFERENCE + np.array([0.0, 0.0, t]) * REFERENCE[:, :1]  # the x = 1 edge rises by t


@pytest.fixture()
def folder(tmp_path):
    with XdmfTimeSeries(tmp_path, TRIANGLES, fsync=False) as series:
        for _, t, written in STEPS:
            if written:
                points = lifted(t)
                series.write_step(t, points, {"displacement": points - REFERENCE, "mean_curvature": np.full(4, -t)},
                                  {"mean_curvature": np.array([t, 2 * t]),
                                   "principal_curvatures": np.array([[t, 0.5 * t], [2 * t, t]])})
    steps = [{"index": i, "time": t, "path_time": t, "written": w, "intensity": 2 * t, "branch": "primary",
              "stable": [True, True, None, False][i], "smallest_eigenvalues": [[1.0, 2.0], [1.5], None, [0.5, 0.7]][i]}
             for i, t, w in STEPS]
    for i, s in enumerate(steps):
        if i != 2:  # one step does not record it
            s["rim_height"] = 0.1 * i
    write_json_atomic(tmp_path / "summary.json", {
        "status": "complete", "case": {"mesh": {"nodes": 4}}, "steps": steps,
        "bifurcations": [{"kind": "fold", "intensity": 1.5}]})
    return tmp_path


def test_series_of_a_step_key(folder):
    run = Run(folder)
    assert run.status == "complete" and run.case == {"mesh": {"nodes": 4}}
    np.testing.assert_array_equal(run.series("intensity"), [0.0, 0.5, 1.0, 2.0])
    np.testing.assert_array_equal(run.series("rim_height"), [0.0, 0.1, np.nan, 0.1 * 3])
    np.testing.assert_array_equal(run.series("stable"), [1.0, 1.0, np.nan, 0.0])
    np.testing.assert_array_equal(run.series("smallest_eigenvalues"),
                                  [[1.0, 2.0], [1.5, np.nan], [np.nan, np.nan], [0.5, 0.7]])
    np.testing.assert_array_equal(run.series("smallest_eigenvalues[1]"), [2.0, np.nan, np.nan, 0.7])
    assert list(run.series("branch")) == ["primary"] * 4
    assert run.records == [{"kind": "fold", "intensity": 1.5}]
    with pytest.raises(OutputError, match=r"summary\.json: no step records 'rim_hieght'; step keys: index, time"):
        run.series("rim_hieght")


def test_written_steps_positions_and_fields(folder):
    run = Run(folder)
    assert [(w.index, w.series_index) for w in run.written] == [(0, 0), (2, 1), (3, 2)]
    np.testing.assert_array_equal(run.triangles, TRIANGLES)
    assert run.triangles.dtype == np.int64
    np.testing.assert_array_equal(run.positions(2), lifted(0.5))
    np.testing.assert_array_equal(run.positions(), lifted(1.0))  # the last written step
    assert run.select(time=0.3).index == 2 and run.select().index == 3
    np.testing.assert_array_equal(run.field("mean_curvature", 2), [0.5, 1.0])  # the cell field first
    np.testing.assert_array_equal(run.field("mean_curvature", 2, center="point"), np.full(4, -0.5))
    np.testing.assert_array_equal(run.field("principal_curvatures"), [[1.0, 0.5], [2.0, 1.0]])
    np.testing.assert_array_equal(run.field("principal_curvatures_2"), [0.5, 1.0])  # one stored column
    np.testing.assert_array_equal(run.positions(3) - run.field("displacement", 3), REFERENCE)
    assert run.field_names() == {"cell": ["mean_curvature", "principal_curvatures"],
                                 "point": ["displacement", "mean_curvature"]}


def test_errors_name_the_folder_and_what_is_missing(folder, tmp_path):
    run = Run(folder)
    with pytest.raises(OutputError, match=r"step 1 was not written to shell\.xdmf .*0 \(t=0\), 2 \(t=0\.5\)"):
        run.positions(1)
    with pytest.raises(OutputError, match=r"there is no step 9 in summary\.json \(steps 0\.\.3\)"):
        run.field("mean_curvature", 9)
    with pytest.raises(OutputError, match=r"step 3: no point field 'principal_curvatures'; point: displacement, "
                                          r"mean_curvature$"):
        run.field("principal_curvatures", center="point")
    with pytest.raises(OutputError, match=r"no state\.npz"):
        run.state()
    with pytest.raises(OutputError, match="no such run folder"):
        Run(tmp_path / "nowhere")
    (tmp_path / "empty").mkdir()
    with pytest.raises(OutputError, match=r"empty: no summary\.json; give the output folder of a photoshell run"):
        Run(tmp_path / "empty")
    (folder / "shell.h5").rename(folder / "elsewhere.h5")
    with pytest.raises(OutputError, match=r"shell\.xdmf is there but shell\.h5 is missing"):
        Run(folder).positions()
    (folder / "summary.json").write_text("{not json")
    with pytest.raises(OutputError, match=r"summary\.json: cannot read \("):
        Run(folder)


def test_state_and_modes(folder):
    np.savez(folder / "state.npz", index=3, u=np.arange(6.0))
    state = Run(folder).state()
    assert int(state["index"]) == 3 and np.array_equal(state["u"], np.arange(6.0))
    assert Run(folder).modes() == []  # no Hopf point was recorded


def test_nonfinite_datasets_names_each_bad_float_dataset(tmp_path):
    import h5py

    path = tmp_path / "f.h5"
    with h5py.File(path, "w") as f:
        f["ok"] = np.ones(3)
        f["ints"] = np.arange(3)
        f["step_0/nan"] = np.array([1.0, np.nan])
        f["step_0/inf"] = np.array([[np.inf, 0.0]])
    assert sorted(nonfinite_datasets(path)) == ["step_0/inf", "step_0/nan"]
    with h5py.File(path, "a") as f:
        del f["step_0"]
    assert nonfinite_datasets(path) == []
    with pytest.raises(OutputError, match="missing.h5"):
        nonfinite_datasets(tmp_path / "missing.h5")
