"""Every case in tests/data/invalid/ is one mistake: the CLI must exit with the
expected code and one readable line naming the file and the offending key or
mesh, with no traceback and no result that looks complete.

The expectation is the first line of each file:
``# expect: exit N, message contains 'TEXT'``.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from typer.testing import CliRunner

from photoshell_cli.cli.main import app

INVALID = Path(__file__).parent / "data" / "invalid"
CASES = sorted(INVALID.glob("*.toml"))
EXPECT = re.compile(r"# expect: exit (\d+), message contains '(.+)'")


def test_there_are_invalid_cases():
    assert len(CASES) >= 15


@pytest.mark.parametrize("case", CASES, ids=[c.stem for c in CASES])
def test_invalid_case_gives_one_clear_line(case, tmp_path):
    m = EXPECT.match(case.read_text().splitlines()[0])
    assert m, f"{case.name}: first line must state the expectation"
    code, needle = int(m.group(1)), m.group(2)
    out = tmp_path / "out"
    res = CliRunner().invoke(app, ["run", str(case), "-o", str(out), "-q"])
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert res.exit_code == code, res.output
    assert len(lines) == 1, res.output
    assert needle in lines[0], lines[0]
    assert case.name in lines[0], lines[0]
    if code == 3:  # a mesh error names the key and the mesh file too
        assert "mesh.file" in lines[0], lines[0]
    assert "Traceback" not in res.output
    summary = out / "summary.json"
    assert not summary.exists() or json.loads(summary.read_text())["status"] != "complete"
