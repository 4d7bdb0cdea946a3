"""Every case in tests/data/invalid/ is one mistake: the CLI must exit with the
expected code and one readable line naming the file and the offending key or
mesh, with no traceback and no result that looks complete.

The expectation is the first line of each file:
``# expect: exit N, message contains 'TEXT'``. Optional header lines after it:

* ``# args: ARGS`` - the arguments after ``run CASE`` (default ``-o {out}``;
  ``{out}`` is a fresh folder in tmp_path, ``{case}`` the case file; ``-q`` is
  always added). An output error about a folder given with ``-o`` names
  ``--output`` and that folder instead of the case file.
* ``# existing: NAME ...`` - files of a previous result created in ``{out}``
  before the run; a refused run must leave them as they were.
* ``# known bug: TEXT`` - the case is a strict xfail until the library is fixed.
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

import pytest
from typer.testing import CliRunner

from photoshell_cli.cli.main import app

from helpers import INVALID  # noqa: E402
CASES = sorted(INVALID.glob("*.toml"))
EXPECT = re.compile(r"# expect: exit (\d+), message contains '(.+)'")
HEADER = re.compile(r"# (args|existing|known bug):(.*)")
PREVIOUS = '{"status": "complete", "steps": []}\n'


def _header(case: Path) -> dict:
    out = {}
    for line in case.read_text().splitlines()[1:]:
        m = HEADER.match(line)
        if m:
            out[m.group(1)] = m.group(2).strip()
        elif not line.startswith("#"):
            break
    return out


def _params():
    for case in CASES:
        bug = _header(case).get("known bug")
        marks = [pytest.mark.xfail(reason=bug, strict=True)] if bug else []
        yield pytest.param(case, id=case.stem, marks=marks)


def test_there_are_invalid_cases():
    assert len(CASES) >= 15


@pytest.mark.parametrize("case", list(_params()))
def test_invalid_case_gives_one_clear_line(case, tmp_path):
    m = EXPECT.match(case.read_text().splitlines()[0])
    assert m, f"{case.name}: first line must state the expectation"
    code, needle = int(m.group(1)), m.group(2)
    header = _header(case)
    out = tmp_path / "out"
    args = [a.format(out=out, case=case) for a in header.get("args", "-o {out}").split()]
    previous = {}
    for name in header.get("existing", "").split():
        out.mkdir(exist_ok=True)
        (out / name).write_text(PREVIOUS)
        previous[name] = PREVIOUS
    res = CliRunner().invoke(app, ["run", str(case), *args, "-q"])
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert res.exit_code == code, res.output
    assert len(lines) == 1, res.output
    assert lines[0].startswith("photoshell: error: "), lines[0]
    assert needle in lines[0], lines[0]
    folder = args[args.index("-o") + 1] if "-o" in args else None
    if code == 5 and folder is not None:  # the folder came from the command line: name the option
        assert f"--output: {folder}" in lines[0], lines[0]
    else:
        assert case.name in lines[0], lines[0]
    if code == 3:  # a mesh error names the key and the mesh file too
        assert "mesh.file" in lines[0], lines[0]
    assert "Traceback" not in res.output
    for name, text in previous.items():  # a refused run leaves the previous result alone
        assert (out / name).read_text() == text
    summary = out / "summary.json"
    if "summary.json" not in previous:
        assert not summary.exists() or json.loads(summary.read_text())["status"] != "complete"


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0,
                    reason="needs POSIX permissions, which root ignores")
def test_read_only_output_folder(tmp_path):
    case = INVALID.parent / "invalid" / "existing_result.toml"  # a valid case otherwise
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        for folder, needle in ((ro, "not writable"), (ro / "out", "cannot create the output folder")):
            res = CliRunner().invoke(app, ["run", str(case), "-o", str(folder), "-q"])
            lines = [ln for ln in res.output.splitlines() if ln.strip()]
            assert res.exit_code == 5 and len(lines) == 1, res.output
            assert str(folder) in lines[0] and needle in lines[0], lines[0]
    finally:
        ro.chmod(0o755)
