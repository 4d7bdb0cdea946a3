"""The numba cache folder: per-user by default, one per kernel-source digest."""

from __future__ import annotations

import shutil

from photoshell_cli import __version__, _numba


def test_default_cache_dir_names_version_and_digest(monkeypatch, tmp_path):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    d = _numba.default_cache_dir()
    assert d.parent == tmp_path / "photoshell" / "numba"
    assert d.name == f"{__version__}-{_numba.kernel_digest()}"


def test_digest_changes_with_any_kernel_source(monkeypatch, tmp_path):
    """Numba keys a cached function by its own file only; a change in a kernel
    it calls must still move the default cache to a new folder."""
    pkg = tmp_path / "pkg"
    shutil.copytree(_numba._PACKAGE / "kernels", pkg / "kernels")
    (pkg / "shell").mkdir()
    shutil.copy(_numba._PACKAGE / "shell" / "assembly.py", pkg / "shell" / "assembly.py")
    monkeypatch.setattr(_numba, "_PACKAGE", pkg)
    before = _numba.kernel_digest()
    assert before == _numba.kernel_digest()
    geometry = pkg / "kernels" / "geometry.py"
    geometry.write_text(geometry.read_text() + "\n# changed\n")
    assert _numba.kernel_digest() != before
    changed = _numba.kernel_digest()
    driver = pkg / "shell" / "assembly.py"
    driver.write_text(driver.read_text() + "\n# changed\n")
    assert _numba.kernel_digest() != changed


def test_user_setting_is_kept(monkeypatch, tmp_path):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "mine"))
    assert _numba.configure_cache() == str(tmp_path / "mine")
    assert (tmp_path / "mine").is_dir()
