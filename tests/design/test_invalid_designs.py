"""Every design file in tests/data/designs/invalid/ is one mistake: ``photoshell design``
must exit with the expected code and one line naming the design file (or ``--set``) and the
offending key, with no traceback and no design.json. The expectation is each file's first
line, ``# expect: exit N, message contains 'TEXT'`` (as tests/data/invalid/'s cases)."""

from __future__ import annotations

import re

import pytest
from helpers import TESTS
from typer.testing import CliRunner

from photoshell_cli.cli.main import app

INVALID = TESTS / "data" / "designs" / "invalid"
FILES = sorted(INVALID.glob("*.toml"))
EXPECT = re.compile(r"# expect: exit (\d+), message contains '(.+)'")


def test_there_is_an_invalid_design_per_key():
    assert len(FILES) >= 40


@pytest.mark.parametrize("path", FILES, ids=[p.stem for p in FILES])
def test_an_invalid_design_gives_one_clear_line(path, tmp_path):
    m = EXPECT.match(path.read_text().splitlines()[0])
    assert m, f"{path.name}: no '# expect:' line"
    code, text = int(m.group(1)), m.group(2)
    out = tmp_path / "out"
    result = CliRunner().invoke(app, ["design", str(path), "-o", str(out), "-q"])
    message = result.output.strip()
    assert result.exit_code == code, (result.exit_code, message)
    assert text in message, message
    assert "Traceback" not in message and len(message.splitlines()) == 1, message
    where = "--set" if text.startswith("--set") else str(path)
    assert message.startswith(f"photoshell: error: {where}: "), message
    assert not (out / "design.json").exists()


def test_a_bad_override_on_the_command_line_names_set(tmp_path):
    design = tmp_path / "design.toml"
    design.write_text(f"""[design]
base = {str(INVALID.parent / "disc.toml")!r}
[[variables]]
kind = "light_weight"
[[objective]]
kind = "observable"
name = "rim_height"
value = 0.01
""")
    result = CliRunner().invoke(app, ["design", str(design), "-o", str(tmp_path / "out"), "-q",
                                      "--set", "mesh.nodez=100"])
    assert result.exit_code == 2
    assert result.output.strip().startswith("photoshell: error: --set: mesh.nodez: unknown key"), result.output


def test_a_missing_design_file_is_one_line(tmp_path):
    result = CliRunner().invoke(app, ["design", str(tmp_path / "nothing.toml"), "-q"])
    assert result.exit_code == 2
    assert result.output.strip() == f"photoshell: error: {tmp_path / 'nothing.toml'}: cannot read the design file: no such file"
