"""Director patterns: each against its formula, the defect's winding number,
the per-triangle file with its checks, and the ``director`` cell field of a run."""

from __future__ import annotations

import math
import os
import re

import numpy as np
import pytest
from typer.testing import CliRunner

from photoshell_cli.shell.director import defect_director, director_field
from photoshell_cli.errors import CaseError

SOURCE = "case.toml"


@pytest.fixture(scope="module")
def disc_mesh():
    from photoshell_cli.mesh.generate import disc

    return disc(1.0, 1500)


def centroids(mesh):
    X, T = mesh
    return X[T].mean(axis=1)


def angles_deg(d):
    """In-plane angle of each director, degrees in [0, 180) (a line field)."""
    return np.degrees(np.arctan2(d[:, 1], d[:, 0])) % 180.0


def same_line(a_deg, b_deg, tol=1e-9):
    """Whether two line directions (degrees) agree mod 180."""
    diff = (np.asarray(a_deg) - np.asarray(b_deg) + 90.0) % 180.0 - 90.0
    return np.all(np.abs(diff) < tol)


def winding_number(directors) -> float:
    """Turns of a line field along a closed loop of directors: the sum of the
    increments of its angle, each taken mod 180 into [-90, 90), over 360."""
    a = angles_deg(directors)
    inc = (np.diff(np.append(a, a[0])) + 90.0) % 180.0 - 90.0
    return float(inc.sum() / 360.0)


# ------------------------------------------------------------------ formulas


@pytest.mark.parametrize("angle", [0.0, 30.0, 90.0, 135.0, -20.0])
def test_uniform(disc_mesh, angle):
    d = director_field(*disc_mesh, {"pattern": "uniform", "angle": angle}, SOURCE)
    assert d.shape == (len(disc_mesh[1]), 3)
    assert np.allclose(d, [math.cos(math.radians(angle)), math.sin(math.radians(angle)), 0.0])


@pytest.mark.parametrize("center", [[0.0, 0.0], [0.2, -0.3]])
def test_radial_and_azimuthal(disc_mesh, center):
    c = centroids(disc_mesh)
    phi = np.degrees(np.arctan2(c[:, 1] - center[1], c[:, 0] - center[0]))
    radial = director_field(*disc_mesh, {"pattern": "radial", "center": center}, SOURCE)
    azimuthal = director_field(*disc_mesh, {"pattern": "azimuthal", "center": center}, SOURCE)
    assert same_line(angles_deg(radial), phi)
    assert same_line(angles_deg(azimuthal), phi + 90.0)
    # as vectors, not only as lines: e_r and e_phi
    rel = c[:, :2] - np.array(center)
    er = rel / np.linalg.norm(rel, axis=1)[:, None]
    assert np.allclose(radial[:, :2], er)
    assert np.allclose(azimuthal[:, :2], np.stack([-er[:, 1], er[:, 0]], axis=1))
    assert np.allclose(np.linalg.norm(radial, axis=1), 1.0) and np.all(radial[:, 2] == 0)


@pytest.mark.parametrize("charge", [0.5, -0.5, 1.0, -1.0, 1.5, 2.0])
@pytest.mark.parametrize("offset", [0.0, 40.0])
def test_defect_formula(disc_mesh, charge, offset):
    center = [0.1, 0.05]
    spec = {"pattern": "defect", "charge": charge, "angle": offset, "center": center}
    d = director_field(*disc_mesh, spec, SOURCE)
    c = centroids(disc_mesh)
    expected = charge * np.degrees(np.arctan2(c[:, 1] - center[1], c[:, 0] - center[0])) + offset
    assert same_line(angles_deg(d), expected, tol=1e-8)
    assert np.allclose(np.linalg.norm(d, axis=1), 1.0)


def test_named_defects_are_charge_one(disc_mesh):
    for pattern, offset in (("radial", 0.0), ("azimuthal", 90.0)):
        named = director_field(*disc_mesh, {"pattern": pattern, "center": [0.0, 0.0]}, SOURCE)
        general = director_field(*disc_mesh, {"pattern": "defect", "charge": 1.0, "angle": offset,
                                              "center": [0.0, 0.0]}, SOURCE)
        assert np.allclose(named, general)


@pytest.mark.parametrize("charge", [0.5, -0.5, 1.0, -1.0, 1.5, -2.0])
def test_winding_number_equals_charge(charge):
    # a loop of 720 points around the centre (the field has no jump larger than
    # |charge| * 0.5 degrees between neighbours, so each increment is unambiguous)
    center = np.array([0.3, -0.2])
    s = np.linspace(0.0, 2 * np.pi, 720, endpoint=False)
    loop = center + 0.4 * np.stack([np.cos(s), np.sin(s)], axis=1)
    d = defect_director(loop, charge, center, 25.0)
    assert winding_number(d) == pytest.approx(charge, abs=1e-9)
    # a loop that does not enclose the centre winds zero times
    far = center + np.array([2.0, 0.0]) + 0.4 * np.stack([np.cos(s), np.sin(s)], axis=1)
    assert winding_number(defect_director(far, charge, center, 25.0)) == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("charge", [0.5, -0.5, 1.0, -1.0])
def test_winding_number_on_the_mesh(disc_mesh, charge):
    """The field the model gets (per-triangle centroids) winds ``charge`` times
    around a ring of triangles about the centre."""
    d = director_field(*disc_mesh, {"pattern": "defect", "charge": charge, "center": [0.0, 0.0]}, SOURCE)
    c = centroids(disc_mesh)
    r = np.linalg.norm(c[:, :2], axis=1)
    ring = np.flatnonzero(np.abs(r - 0.5) < 0.04)
    ring = ring[np.argsort(np.arctan2(c[ring, 1], c[ring, 0]))]
    assert len(ring) > 50
    assert winding_number(d[ring]) == pytest.approx(charge, abs=1e-9)


def test_defect_needs_its_charge(disc_mesh):
    with pytest.raises(CaseError, match=r"director\.charge: required when pattern = 'defect'"):
        director_field(*disc_mesh, {"pattern": "defect"}, SOURCE)


LOADED = '[director]\n{director}\n[light]\nkeyframes = [{{ time = 0.0, intensity = 0.0, psi = 0.0, theta = 0.0 }}]\n'


@pytest.mark.parametrize("director, message", [
    ('pattern = "defect"', r"director\.charge: required key is missing when director\.pattern = 'defect' "
                           r"\(the charge k/2: 0\.5, -0\.5, 1, \.\.\.\)$"),
    ('pattern = "defect"\ncharge = "half"', r"director\.charge: expected a number, got 'half'$"),
    ('pattern = "defect"\ncharge = 0.5\ncenter = [0.0]', r"director\.center: expected \[x, y\] .*got \[0\.0\]$"),
    ('pattern = "file"', r"director\.file: required key is missing when director\.pattern = 'file'"),
    ('pattern = "file"\nfile = 2', r"director\.file: expected a string, got 2$"),
])
def test_director_keys_checked_when_loading(tmp_path, director, message):
    """A mistake in [director] is a CaseError of load_case, before any mesh is built."""
    from photoshell_cli.case import load_case

    path = tmp_path / "c.toml"
    path.write_text(LOADED.format(director=director))
    with pytest.raises(CaseError, match=rf"^{re.escape(str(path))}: {message}") as info:
        load_case(path)
    assert "\n" not in str(info.value)


def test_director_file_checked_when_loading(tmp_path):
    """A director file that is not there, or is a folder, fails load_case naming the case
    file, the key and the value; with another pattern an unused file is not looked for."""
    from photoshell_cli.case import load_case

    path = tmp_path / "c.toml"
    path.write_text(LOADED.format(director='pattern = "file"\nfile = "sub/d.npy"'))
    absent = tmp_path / "sub" / "d.npy"
    with pytest.raises(CaseError) as info:
        load_case(path)
    assert str(info.value) == (f"{path}: director.file: no such file {str(absent)!r} (relative to the "
                               "case file's folder), got 'sub/d.npy'")
    absent.mkdir(parents=True)
    with pytest.raises(CaseError, match=rf"^{re.escape(str(path))}: director\.file: is a folder, not a file"):
        load_case(path)
    with pytest.raises(CaseError, match=r"^--set: director\.file: no such file .*\(relative to the current "
                                        r"directory\), got 'x\.csv'$"):
        load_case(path, ["director.file=x.csv"])
    unused = load_case(path, ["director.pattern=uniform"])
    assert unused.data["director"]["file"] == str(absent)  # resolved, but not needed


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0,
                    reason="needs POSIX permissions, which root ignores")
def test_director_file_unreadable(tmp_path):
    from photoshell_cli.case import load_case

    (tmp_path / "d.npy").write_bytes(b"")
    (tmp_path / "d.npy").chmod(0o000)
    path = tmp_path / "c.toml"
    path.write_text(LOADED.format(director='pattern = "file"\nfile = "d.npy"'))
    try:
        with pytest.raises(CaseError, match=r"director\.file: cannot read .*d\.npy.*, got 'd\.npy'$"):
            load_case(path)
    finally:
        (tmp_path / "d.npy").chmod(0o644)


def test_charge_is_a_multiple_of_one_half(tmp_path):
    from photoshell_cli.case import load_case

    path = tmp_path / "c.toml"
    base = ('[director]\npattern = "defect"\ncharge = {q}\n[light]\n'
            "keyframes = [{{ time = 0.0, intensity = 0.0, psi = 0.0, theta = 0.0 }}]\n")
    path.write_text(base.format(q=-1.5))
    assert load_case(path).data["director"]["charge"] == -1.5
    for bad in ("0.3", "0"):
        path.write_text(base.format(q=bad))
        with pytest.raises(CaseError, match=rf"{path}: director\.charge: must be a nonzero multiple of 0\.5.*"
                                            rf"got {bad}"):
            load_case(path)


# ------------------------------------------------------------------- file


@pytest.fixture(scope="module")
def small_mesh():
    from photoshell_cli.mesh.generate import disc

    return disc(1.0, 120)


def _spec(path):
    return {"pattern": "file", "file": str(path)}


def test_file_vectors_and_angles(small_mesh, tmp_path):
    X, T = small_mesh
    F = len(T)
    rng = np.random.default_rng(7)
    a = rng.uniform(0.0, 360.0, F)
    unit = np.stack([np.cos(np.radians(a)), np.sin(np.radians(a)), np.zeros(F)], axis=1)
    np.save(tmp_path / "v2.npy", 3.0 * unit[:, :2])  # normalised when read
    np.save(tmp_path / "v3.npy", unit + [0.0, 0.0, 0.5])  # a normal part: projected by the model
    np.save(tmp_path / "deg.npy", a)
    np.savetxt(tmp_path / "v2.csv", 2.0 * unit[:, :2], delimiter=",", header="dx,dy")
    np.savetxt(tmp_path / "deg.csv", a, delimiter=",")
    for name in ("v2.npy", "deg.npy", "v2.csv", "deg.csv"):
        d = director_field(X, T, _spec(tmp_path / name), SOURCE)
        assert np.allclose(d, unit), name
    d3 = director_field(X, T, _spec(tmp_path / "v3.npy"), SOURCE)
    assert np.allclose(d3, (unit + [0, 0, 0.5]) / np.linalg.norm(unit + [0, 0, 0.5], axis=1)[:, None])


def test_file_relative_to_the_case_folder(small_mesh, tmp_path, monkeypatch):
    """The loader makes director.file absolute by mesh.file's rule: relative to the case
    file's folder, or to the current directory when given with --set."""
    from photoshell_cli.case import load_case

    X, T = small_mesh
    (tmp_path / "cases").mkdir()
    np.save(tmp_path / "cases" / "d.npy", np.full(len(T), 45.0))
    case = tmp_path / "cases" / "c.toml"
    case.write_text(LOADED.format(director='pattern = "file"\nfile = "d.npy"'))
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    spec = load_case(case).data["director"]
    assert spec["file"] == str(tmp_path / "cases" / "d.npy")
    d = director_field(X, T, spec, str(case))
    assert np.allclose(d[:, :2], np.sqrt(0.5))
    np.save(elsewhere / "e.npy", np.zeros(len(T)))
    assert load_case(case, ["director.file=e.npy"]).data["director"]["file"] == str(elsewhere / "e.npy")


@pytest.mark.parametrize("make, message", [
    (lambda F: np.zeros((F + 1, 2)) + 1, r"has \d+ rows, the mesh has \d+ triangles"),
    (lambda F: np.full((F, 4), 1.0), r"must hold \(F,\) angles or \(F, 2\) or \(F, 3\) vectors"),
    (lambda F: np.where(np.arange(F)[:, None] == 3, np.nan, np.ones((F, 2))), "row 3 is not finite"),
    (lambda F: np.where(np.arange(F) == 5, np.inf, np.zeros(F)), "row 5 is not finite"),
    (lambda F: np.where(np.arange(F)[:, None] == 2, 0.0, np.ones((F, 2))), "row 2 is a zero vector"),
    (lambda F: np.tile([0.0, 0.0, 1.0], (F, 1)), "row 0 is normal to its triangle"),
    (lambda F: np.array(["a"] * F), "not real numbers|not a numeric"),
])
def test_file_checks(small_mesh, tmp_path, make, message):
    X, T = small_mesh
    path = tmp_path / "bad.npy"
    np.save(path, make(len(T)))
    with pytest.raises(CaseError) as info:
        director_field(X, T, _spec(path), SOURCE)
    text = str(info.value)
    assert text.startswith(f"{SOURCE}: director.file: ") and "\n" not in text, text
    assert f"got {str(path)!r}" in text

    assert re.search(message, text), text


def test_file_missing_or_unreadable(small_mesh, tmp_path):
    X, T = small_mesh
    with pytest.raises(CaseError, match=r"director\.file: no such file .*nothere\.npy"):
        director_field(X, T, _spec(tmp_path / "nothere.npy"), SOURCE)
    with pytest.raises(CaseError, match=r"director\.file: required when pattern = 'file'"):
        director_field(X, T, {"pattern": "file"}, SOURCE)
    (tmp_path / "text.csv").write_text("1,2\nthree,4\n")
    with pytest.raises(CaseError, match=r"director\.file: not a CSV of numbers"):
        director_field(X, T, _spec(tmp_path / "text.csv"), SOURCE)
    (tmp_path / "broken.npy").write_bytes(b"not numpy")
    with pytest.raises(CaseError, match=r"director\.file: .*got '.*broken\.npy'"):
        director_field(X, T, _spec(tmp_path / "broken.npy"), SOURCE)


def test_file_suffix_checked_when_loading(tmp_path):
    from photoshell_cli.case import load_case

    path = tmp_path / "c.toml"
    path.write_text('[director]\npattern = "file"\nfile = "d.txt"\n[light]\n'
                    "keyframes = [{ time = 0.0, intensity = 0.0, psi = 0.0, theta = 0.0 }]\n")
    with pytest.raises(CaseError, match=rf"{path}: director\.file: must be a \.npy or \.csv file, got 'd\.txt'"):
        load_case(path)


# ------------------------------------------------- the run's director cell field

CASE = """
[mesh]
nodes = 150
[material]
thickness = 0.01
[director]
{director}
[light]
keyframes = [{{ time = 0.0, intensity = 0.05, psi = 0.0, theta = 0.0 }}]
"""

RUN_PATTERNS = {
    "uniform": 'pattern = "uniform"\nangle = 30.0',
    "azimuthal": 'pattern = "azimuthal"',
    "radial": 'pattern = "radial"\ncenter = [0.1, 0.0]',
    "defect": 'pattern = "defect"\ncharge = -0.5\nangle = 10.0',
    "file": 'pattern = "file"\nfile = "angles.csv"',
}


@pytest.mark.parametrize("pattern", list(RUN_PATTERNS))
def test_director_written_to_the_series(pattern, tmp_path):
    """Every pattern reaches the XDMF as the ``director`` cell field, equal to the field built."""
    from photoshell_cli.case import load_case
    from photoshell_cli.cli.main import app
    from photoshell_cli.output.xdmf import read_series
    from photoshell_cli.mesh.build import build_mesh

    path = tmp_path / "c.toml"
    path.write_text(CASE.format(director=RUN_PATTERNS[pattern]))
    if pattern == "file":  # the loader wants the file there; its rows are checked with the mesh
        (tmp_path / "angles.csv").write_text("0.0\n")
    case = load_case(path)
    X, T = build_mesh(case)
    if pattern == "file":
        np.savetxt(tmp_path / "angles.csv", np.linspace(0.0, 170.0, len(T)), delimiter=",")
    expected = director_field(X, T, case.data["director"], str(path))
    res = CliRunner().invoke(app, ["run", str(path), "-o", str(tmp_path / "out"), "-q"])
    assert res.exit_code == 0, res.output
    cells = read_series(tmp_path / "out")[-1]["cell_data"]
    assert "director" in cells
    assert np.allclose(cells["director"], expected)


def test_relative_director_file_runs_from_another_folder(tmp_path, monkeypatch):
    """A case with a relative director.file runs from another working directory; the
    resolved case written to the run folder holds the absolute path, so it loads from
    anywhere (a resume, or a sweep member whose folder is elsewhere)."""
    import json

    from photoshell_cli.case import load_case
    from photoshell_cli.cli.main import app
    from photoshell_cli.mesh.generate import disc
    from photoshell_cli.sweep.spec import load_sweep

    folder = tmp_path / "case"
    (folder / "data").mkdir(parents=True)
    _, T = disc(1.0, 200)  # the case's mesh: [geometry] and [mesh] below
    np.savetxt(folder / "data" / "angles.csv", np.linspace(0.0, 170.0, len(T)), delimiter=",")
    path = folder / "c.toml"
    path.write_text(
        '[mesh]\nnodes = 200\n[material]\nthickness = 0.01\n'
        '[director]\npattern = "file"\nfile = "data/angles.csv"\n'
        "[light]\nstep = 0.01\nkeyframes = [{ time = 0.0, intensity = 0.0, psi = 0.0, theta = 0.0 },\n"
        "  { time = 0.02, intensity = 0.02, psi = 0.0, theta = 0.0 }]\n")
    absolute = str(folder / "data" / "angles.csv")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    res = CliRunner().invoke(app, ["run", str(path), "-o", "out", "-q"])
    assert res.exit_code == 0, res.output
    summary = json.loads((elsewhere / "out" / "summary.json").read_text())
    assert summary["status"] == "complete" and len(summary["steps"]) == 3
    assert summary["case"]["director"]["file"] == absolute
    resolved = elsewhere / "out" / "case.toml"
    monkeypatch.chdir(tmp_path)
    assert load_case(resolved).data["director"]["file"] == absolute
    sweep = tmp_path / "sweeps" / "s.toml"
    sweep.parent.mkdir()
    sweep.write_text('base = "../case/c.toml"\n[parameters]\n"director.angle" = [0.0, 10.0]\n')
    assert {m.case.data["director"]["file"] for m in load_sweep(sweep).members} == {absolute}
