"""The codes records carry (photoshell_cli/solvers/records.py ``CODES``): each one a record
can carry is listed, each listed one is documented in docs/guide/output.md, and an unlisted one is
refused."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from photoshell_cli.solvers import records
from photoshell_cli.solvers.continuation import fold, hopf

SOURCES = Path(records.__file__).parent
OUTPUT_DOC = Path(__file__).resolve().parents[2] / "docs" / "guide" / "output.md"


def test_every_code_the_solvers_set_is_listed():
    used = set()
    for path in SOURCES.rglob("*.py"):
        used |= set(re.findall(r"\bcode\(\"([a-z_]+)\"\)", path.read_text()))
    assert used, "no code() call found: the test reads the wrong files"
    assert used <= set(records.CODES), used - set(records.CODES)
    assert set(fold.STOPS) | set(hopf.STOPS) <= set(records.CODES)


def test_every_code_is_documented():
    text = OUTPUT_DOC.read_text()
    missing = [c for c in records.CODES if f"`{c}`" not in text]
    assert not missing, f"docs/guide/output.md does not list {missing}"


def test_an_unlisted_code_is_refused():
    assert records.code("held_stable") == "held_stable"
    with pytest.raises(ValueError, match="unknown record code 'nope'"):
        records.code("nope")
