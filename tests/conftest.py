"""Shared fixtures (the helpers are in helpers.py) and the ``slow`` marker."""

from __future__ import annotations

import pytest


def pytest_configure(config):
    config.addinivalue_line("markers", "slow: runs for more than a few seconds (deselect with -m 'not slow')")


@pytest.fixture(scope="session")
def small_disc():
    from photoshell_cli.mesh.generate import disc

    return disc(1.0, 300)


@pytest.fixture
def small_case(tmp_path):
    """Write the small case (helpers.small_case_text's keywords) into ``tmp_path``; returns its path."""
    from helpers import write_small_case

    def write(name="small.toml", **kw):
        return write_small_case(tmp_path, name, **kw)

    return write
